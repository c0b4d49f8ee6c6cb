#pragma once
// One value per degree of freedom of the probe, under the DOFs' names (docs/ARCHITECTURE.md §2).
//
// A pose, a step per DOF, a perturbation's half-widths: each is five doubles named after the
// DOFs and, for the code that loops over the DOFs, one vector. DofFields<Derived> declares the
// named members once and gives every such struct the vector view: operator[], toArray(),
// fromArray() and scaling. Derived supplies its defaults as `static constexpr DofVector
// kDefaults`; it stays an aggregate, so `ProbeState{40, 10, 30, 5, 0}` lists the DOFs in order.

#include <array>
#include <cstddef>

namespace teesim::probe {

// The probe's degrees of freedom: advance, rotation, omniplane, anteflex, lateral flex
// (docs/ARCHITECTURE.md §2). Every per-DOF array is this long.
inline constexpr int kDof = 5;

// The DOFs' values in order: advance (mm), rotation, omniplane, anteflex, lateral flex (deg).
using DofVector = std::array<double, kDof>;

template <class Derived>
struct DofFields {
    static constexpr int kDof = probe::kDof;

    double advanceMm = Derived::kDefaults[0];
    double rotationDeg = Derived::kDefaults[1];
    double omniplaneDeg = Derived::kDefaults[2];
    double anteflexDeg = Derived::kDefaults[3];
    double lateralFlexDeg = Derived::kDefaults[4];

    // The named members in DofVector order.
    static constexpr std::array<double DofFields::*, kDof> kFields = {&DofFields::advanceMm, &DofFields::rotationDeg,
                                                                       &DofFields::omniplaneDeg, &DofFields::anteflexDeg,
                                                                       &DofFields::lateralFlexDeg};

    double& operator[](int i) { return this->*kFields[size_t(i)]; }
    const double& operator[](int i) const { return this->*kFields[size_t(i)]; }

    DofVector toArray() const {
        DofVector a;
        for (int i = 0; i < kDof; ++i) a[size_t(i)] = (*this)[i];
        return a;
    }
    static Derived fromArray(const DofVector& a) {
        Derived d;
        for (int i = 0; i < kDof; ++i) d[i] = a[size_t(i)];
        return d;
    }
    // Every DOF times k.
    friend Derived operator*(Derived d, double k) {
        for (int i = 0; i < kDof; ++i) d[i] *= k;
        return d;
    }
    bool operator==(const DofFields&) const = default;
};

} // namespace teesim::probe
