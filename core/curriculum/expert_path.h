#pragma once
// The expert reference of a task: the trainer's autopilot on the exact hint, which knows the
// planned goal pose and steps every DOF towards it by at most one action step per move (the
// way the trainee's keys move the probe), until the goal is reached or the step limit.

#include "probe/kinematics.h"
#include "probe/probe_state.h"

#include <array>
#include <functional>
#include <vector>

namespace teesim::curriculum {

inline constexpr int kExpertMaxSteps = 300;  // as the trainer's autopilot

// Per DOF, the step towards the goal in action units, clamped to [-1, 1].
std::array<double, probe::kDof> exactHintAction(const probe::ProbeState& current, const probe::ProbeState& goal, const probe::ActionScale& step);

struct ExpertPath {
    std::vector<probe::ProbeState> states;  // from the start, one per move
    double pathMm = 0;                      // the transducer tip's path
    bool reached = false;
    probe::PoseError finalError;
    int moves() const { return int(states.size()) - 1; }
};

ExpertPath expertPath(const probe::Kinematics& kinematics, const probe::ProbeLimits& limits, const probe::ProbeState& start,
                      const probe::ProbeState& goal, const probe::ActionScale& step = {}, int maxSteps = kExpertMaxSteps);

// The autopilot on any guide (the action for the probe's state, in [-1, 1] per DOF): one move
// per step until the goal pose is reached, the probe is held at a limit, or the step limit.
using Guide = std::function<std::array<double, probe::kDof>(const probe::ProbeState&)>;
ExpertPath autopilotPath(const probe::Kinematics& kinematics, const probe::ProbeLimits& limits, const probe::ProbeState& start,
                         const probe::ProbeState& goal, const Guide& guide, const probe::ActionScale& step = {},
                         int maxSteps = kExpertMaxSteps);

} // namespace teesim::curriculum
