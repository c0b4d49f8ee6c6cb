#include "probe/probe_state.h"

#include "common/error.h"

#include <algorithm>
#include <cmath>
#include <cstdio>

namespace teesim::probe {

const std::array<const char*, kDof>& dofNames() {
    static const std::array<const char*, kDof> n = {"advance", "rotation", "omniplane", "anteflex", "lateral_flex"};
    return n;
}

const std::array<const char*, kDof>& dofUnits() {
    static const std::array<const char*, kDof> u = {"mm", "deg", "deg", "deg", "deg"};
    return u;
}

DofVector ProbeLimits::lower() const {
    return {advanceMinMm, rotationMinDeg, omniplaneMinDeg, anteflexMinDeg, lateralFlexMinDeg};
}
DofVector ProbeLimits::upper() const {
    return {advanceMaxMm, rotationMaxDeg, omniplaneMaxDeg, anteflexMaxDeg, lateralFlexMaxDeg};
}

ProbeState ProbeLimits::clamp(const ProbeState& s) const {
    ProbeState c = s;
    const auto lo = lower(), hi = upper();
    for (int i = 0; i < kDof; ++i) c[i] = std::clamp(c[i], lo[i], hi[i]);
    return c;
}

bool ProbeLimits::contains(const ProbeState& s) const {
    const auto lo = lower(), hi = upper();
    for (int i = 0; i < kDof; ++i)
        if (!(s[i] >= lo[i] && s[i] <= hi[i])) return false;
    return true;
}

void ProbeLimits::validate() const {
    const auto lo = lower(), hi = upper();
    for (int i = 0; i < kDof; ++i)
        if (!(lo[i] < hi[i]))
            throw Error(std::string("ProbeLimits: ") + dofNames()[i] + " minimum must be below its maximum");
    if (omniplaneMinDeg < 0 || omniplaneMaxDeg > 180) throw Error("ProbeLimits: omniplane must stay within 0..180 deg");
}

void ActionScale::validate() const {
    for (int i = 0; i < kDof; ++i)
        if (!((*this)[i] > 0)) throw Error(std::string("ActionScale: step for ") + dofNames()[i] + " must be > 0");
}

ProbeState applyAction(const ProbeState& s, const DofVector& action, const ActionScale& scale, const ProbeLimits& limits) {
    ProbeState next = s;
    for (int i = 0; i < kDof; ++i) {
        const double u = std::isfinite(action[i]) ? std::clamp(action[i], -1.0, 1.0) : 0.0;
        next[i] += u * scale[i];
    }
    return limits.clamp(next);
}

std::string toString(const ProbeState& s) {
    char buf[160];
    std::snprintf(buf, sizeof buf, "advance %.1f mm, rotation %.1f deg, omniplane %.1f deg, anteflex %.1f deg, lateral %.1f deg",
                  s.advanceMm, s.rotationDeg, s.omniplaneDeg, s.anteflexDeg, s.lateralFlexDeg);
    return buf;
}

} // namespace teesim::probe
