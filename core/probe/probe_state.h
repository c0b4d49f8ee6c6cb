#pragma once
// The 5-DOF TEE probe state, its limits and actions.
//
//  advanceMm      along the oesophagus centreline from its superior end (+ = advance)
//  rotationDeg    axial rotation of the shaft (+ = clockwise seen from the head: the
//                 transducer turns towards the patient's right)
//  omniplaneDeg   electronic rotation of the scan plane about the beam axis, 0..180
//                 (0 = transverse with the patient's right on the screen's left, 90 = longitudinal)
//  anteflexDeg    tip flexion (+ = anteflexion towards the transducer face, - = retroflexion)
//  lateralFlexDeg tip flexion sideways (+ = towards the patient's right, - = left)

#include "probe/dof_fields.h"

#include <array>
#include <string>

namespace teesim::probe {

struct ProbeState : DofFields<ProbeState> {
    static constexpr DofVector kDefaults{};
    bool operator==(const ProbeState&) const = default;
};

// Names and units of the DOFs, in toArray() order.
const std::array<const char*, kDof>& dofNames();
const std::array<const char*, kDof>& dofUnits();

// Mechanical limits of each DOF (adult multiplane TEE probe; advance range from the
// patient's centreline). Values are inclusive bounds.
struct ProbeLimits {
    double advanceMinMm = 0.0;
    double advanceMaxMm = 250.0;      // set per patient from the centreline length
    double rotationMinDeg = -90.0;
    double rotationMaxDeg = 90.0;
    double omniplaneMinDeg = 0.0;
    double omniplaneMaxDeg = 180.0;
    double anteflexMinDeg = -90.0;    // retroflexion
    double anteflexMaxDeg = 90.0;
    double lateralFlexMinDeg = -45.0;
    double lateralFlexMaxDeg = 45.0;

    ProbeState clamp(const ProbeState& s) const;
    bool contains(const ProbeState& s) const;
    DofVector lower() const;
    DofVector upper() const;
    void validate() const;
};

// Largest step per DOF for an action component of +-1.
struct ActionScale : DofFields<ActionScale> {
    static constexpr DofVector kDefaults = {2.0, 3.0, 5.0, 3.0, 3.0};  // mm, then deg
    void validate() const;
};

// Applies an action (each component clipped to [-1, 1], scaled) and clamps to the limits.
ProbeState applyAction(const ProbeState& s, const DofVector& action, const ActionScale& scale, const ProbeLimits& limits);

std::string toString(const ProbeState& s);

} // namespace teesim::probe
