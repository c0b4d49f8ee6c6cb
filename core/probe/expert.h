#pragma once
// The expert reference of a task: the trainer's autopilot on the exact hint (the simulator's
// expert, expertAction), which knows the planned goal pose and moves by at most one action step
// per DOF and move (the way the trainee's keys move the probe), until the goal is reached or the
// step limit.

#include "probe/kinematics.h"
#include "probe/probe_state.h"

#include <array>
#include <functional>
#include <vector>

namespace teesim::probe {

inline constexpr int kExpertMaxSteps = 300;  // as the trainer's autopilot

// The simulator's expert: the move a sonographer makes towards a goal pose, in the order taught.
// A tip flexed beyond kTravelFlexDeg is straightened before the probe travels along the
// oesophagus; the depth is set while the goal's advance is more than kTravelMm away; then the
// rotation and the omniplane; the tip's flexion last, once they are within one step. Each DOF
// moves by at most one action step (action units in [-1, 1]). It is what the exact hint shows,
// what the autopilot follows on it, and the expert reference of an attempt; from any state
// within the limits it reaches any goal within them.
inline constexpr double kTravelMm = 6.0;        // an advance farther than this is a journey along the oesophagus
inline constexpr double kTravelFlexDeg = 10.0;  // the most flexion (ante/retro or lateral) the probe travels with
std::array<double, probe::kDof> expertAction(const probe::ProbeState& current, const probe::ProbeState& goal, const probe::ActionScale& step);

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

} // namespace teesim::probe
