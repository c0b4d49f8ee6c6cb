#include "curriculum/expert_path.h"
#include "probe/probe_state.h"

#include <algorithm>

namespace teesim::curriculum {

std::array<double, probe::kDof> exactHintAction(const probe::ProbeState& current, const probe::ProbeState& goal, const probe::ActionScale& step) {
    const auto cur = current.toArray(), g = goal.toArray(), s = step.toArray();
    std::array<double, probe::kDof> a;
    for (size_t i = 0; i < size_t(probe::kDof); ++i) a[i] = std::clamp((g[i] - cur[i]) / s[i], -1.0, 1.0);
    return a;
}

ExpertPath expertPath(const probe::Kinematics& kinematics, const probe::ProbeLimits& limits, const probe::ProbeState& start,
                      const probe::ProbeState& goal, const probe::ActionScale& step, int maxSteps) {
    return autopilotPath(
        kinematics, limits, start, goal, [&](const probe::ProbeState& s) { return exactHintAction(s, goal, step); }, step, maxSteps);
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

} // namespace teesim::curriculum
