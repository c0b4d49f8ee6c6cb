#include "probe/expert.h"
#include "probe/probe_state.h"

#include <algorithm>
#include <cmath>

namespace teesim::probe {

namespace {
// The DOFs in ProbeState::toArray's order.
constexpr size_t kAdvance = 0, kRotation = 1, kOmniplane = 2, kAnteflex = 3, kLateralFlex = 4;
} // namespace

std::array<double, probe::kDof> expertAction(const probe::ProbeState& current, const probe::ProbeState& goal, const probe::ActionScale& step) {
    const auto c = current.toArray(), g = goal.toArray(), s = step.toArray();
    auto toward = [&](size_t i, double target) { return std::clamp((target - c[i]) / s[i], -1.0, 1.0); };
    std::array<double, probe::kDof> a{};
    if (std::abs(g[kAdvance] - c[kAdvance]) > kTravelMm) {
        // Never travel with a flexed tip: straighten it first.
        if (std::abs(c[kAnteflex]) > kTravelFlexDeg || std::abs(c[kLateralFlex]) > kTravelFlexDeg) {
            a[kAnteflex] = toward(kAnteflex, 0);
            a[kLateralFlex] = toward(kLateralFlex, 0);
            return a;
        }
        a[kAdvance] = toward(kAdvance, g[kAdvance]);
        return a;
    }
    a[kAdvance] = toward(kAdvance, g[kAdvance]);
    a[kRotation] = toward(kRotation, g[kRotation]);
    a[kOmniplane] = toward(kOmniplane, g[kOmniplane]);
    const bool aimed = std::abs(g[kRotation] - c[kRotation]) <= s[kRotation] && std::abs(g[kOmniplane] - c[kOmniplane]) <= s[kOmniplane];
    if (aimed) {
        a[kAnteflex] = toward(kAnteflex, g[kAnteflex]);
        a[kLateralFlex] = toward(kLateralFlex, g[kLateralFlex]);
    }
    return a;
}

ExpertPath expertPath(const probe::Kinematics& kinematics, const probe::ProbeLimits& limits, const probe::ProbeState& start,
                      const probe::ProbeState& goal, const probe::ActionScale& step, int maxSteps) {
    return autopilotPath(
        kinematics, limits, start, goal, [&](const probe::ProbeState& s) { return expertAction(s, goal, step); }, step, maxSteps);
}

ExpertPath autopilotPath(const probe::Kinematics& kinematics, const probe::ProbeLimits& limits, const probe::ProbeState& start,
                         const probe::ProbeState& goal, const Guide& guide, const probe::ActionScale& step, int maxSteps) {
    ExpertPath p;
    const probe::ImagePlane goalPlane = kinematics.forward(goal).plane;
    probe::ProbeState s = limits.clamp(start);
    probe::ImagePlane plane = kinematics.forward(s).plane;
    p.states.push_back(s);
    p.finalError = probe::poseError(plane, goalPlane);
    for (int k = 0; k < maxSteps && !probe::reached(p.finalError); ++k) {
        const probe::ProbeState next = probe::applyAction(s, guide(s), step, limits);
        if (next == s) break;  // held at a limit
        const probe::ImagePlane nextPlane = kinematics.forward(next).plane;
        p.pathMm += (nextPlane.originMm - plane.originMm).norm();
        s = next;
        plane = nextPlane;
        p.states.push_back(s);
        p.finalError = probe::poseError(plane, goalPlane);
    }
    p.reached = probe::reached(p.finalError);
    return p;
}

} // namespace teesim::probe
