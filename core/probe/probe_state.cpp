#include "probe/probe_state.h"

#include "common/error.h"

#include <algorithm>
#include <cmath>
#include <cstdio>

namespace teesim::probe {

const std::array<const char*, ProbeState::kDof>& dofNames() {
    static const std::array<const char*, ProbeState::kDof> n = {"advance", "rotation", "omniplane", "anteflex",
                                                                "lateral_flex"};
    return n;
}

const std::array<const char*, ProbeState::kDof>& dofUnits() {
    static const std::array<const char*, ProbeState::kDof> u = {"mm", "deg", "deg", "deg", "deg"};
    return u;
}

std::array<double, ProbeState::kDof> ProbeLimits::lower() const {
    return {advanceMinMm, rotationMinDeg, omniplaneMinDeg, anteflexMinDeg, lateralFlexMinDeg};
}
std::array<double, ProbeState::kDof> ProbeLimits::upper() const {
    return {advanceMaxMm, rotationMaxDeg, omniplaneMaxDeg, anteflexMaxDeg, lateralFlexMaxDeg};
}

ProbeState ProbeLimits::clamp(const ProbeState& s) const {
    auto a = s.toArray();
    const auto lo = lower(), hi = upper();
    for (int i = 0; i < ProbeState::kDof; ++i) a[i] = std::clamp(a[i], lo[i], hi[i]);
    return ProbeState::fromArray(a);
}

bool ProbeLimits::contains(const ProbeState& s) const {
    const auto a = s.toArray();
    const auto lo = lower(), hi = upper();
    for (int i = 0; i < ProbeState::kDof; ++i)
        if (!(a[i] >= lo[i] && a[i] <= hi[i])) return false;
    return true;
}

void ProbeLimits::validate() const {
    const auto lo = lower(), hi = upper();
    for (int i = 0; i < ProbeState::kDof; ++i)
        if (!(lo[i] < hi[i]))
            throw Error(std::string("ProbeLimits: ") + dofNames()[i] + " minimum must be below its maximum");
    if (omniplaneMinDeg < 0 || omniplaneMaxDeg > 180) throw Error("ProbeLimits: omniplane must stay within 0..180 deg");
}

void ActionScale::validate() const {
    const auto a = toArray();
    for (int i = 0; i < ProbeState::kDof; ++i)
        if (!(a[i] > 0)) throw Error(std::string("ActionScale: step for ") + dofNames()[i] + " must be > 0");
}

ProbeState applyAction(const ProbeState& s, const std::array<double, ProbeState::kDof>& action,
                       const ActionScale& scale, const ProbeLimits& limits) {
    auto a = s.toArray();
    const auto step = scale.toArray();
    for (int i = 0; i < ProbeState::kDof; ++i) {
        const double u = std::isfinite(action[i]) ? std::clamp(action[i], -1.0, 1.0) : 0.0;
        a[i] += u * step[i];
    }
    return limits.clamp(ProbeState::fromArray(a));
}

std::string toString(const ProbeState& s) {
    char buf[160];
    std::snprintf(buf, sizeof buf, "advance %.1f mm, rotation %.1f deg, omniplane %.1f deg, anteflex %.1f deg, lateral %.1f deg",
                  s.advanceMm, s.rotationDeg, s.omniplaneDeg, s.anteflexDeg, s.lateralFlexDeg);
    return buf;
}

} // namespace teesim::probe
