#pragma once
// Scoring one attempt at a task, with the kinematic metrics of simulator-based TEE training
// studies (Matyal et al. 2014: time, path length of the transducer tip, movements, peak
// movements; idle time) and the final pose errors against the planned (expert) pose.
//
// Definitions (hand-computable from the recorded trajectory):
//  - path length: the sum of the transducer tip's displacements between consecutive samples;
//  - a movement: a contiguous run of input on one DOF — inputs on the same DOF less than
//    kMovementGapS apart, with no input on another DOF between them;
//  - peak movements: bursts of tip speed. The tip's position is sampled on a grid of
//    kTrajectorySampleHz from the attempt's start (the last recorded position at or before
//    each grid time); a peak movement is a maximal run of grid intervals in which the tip moved
//    faster than kPeakSpeedMmPerS;
//  - idle time: the sum of the pauses without input (from the start to the first input,
//    between inputs, and from the last input to the end) longer than kIdleGapS, counted whole.

#include "common/geometry.h"
#include "probe/kinematics.h"
#include "curriculum/curriculum.h"
#include "probe/probe_state.h"

#include <array>
#include <optional>
#include <string>
#include <vector>

namespace teesim::curriculum {

inline constexpr double kTrajectorySampleHz = 10.0;
inline constexpr double kMovementGapS = 0.5;
inline constexpr double kIdleGapS = 1.0;
inline constexpr double kPeakSpeedMmPerS = 5.0;

// One recorded moment of an attempt: at each input, and whenever the guidance shown changes.
struct TrajectorySample {
    double tS = 0;                  // seconds since the attempt started
    probe::ProbeState state;
    Vec3 tipMm = Vec3::Zero();      // the transducer's position (world, mm)
    int inputDof = -1;              // the DOF this input moved (0..4); -1: no input (a guidance change), 5: several (autopilot, slider jump)
    bool autopilot = false;         // the move was the autopilot's
    std::optional<probe::DofVector> guidance;  // the arrows shown after this moment (none: hidden or none yet)
};

struct KinematicMetrics {
    double seconds = 0;
    double pathMm = 0;
    int movements = 0;
    int peakMovements = 0;
    double idleS = 0;
};

// `samples` in time order, within [0, endS].
KinematicMetrics kinematicMetrics(const std::vector<TrajectorySample>& samples, double endS);

enum class AttemptEnd { Submitted, Reached, TimedOut, Abandoned };
const char* toString(AttemptEnd e);
AttemptEnd parseAttemptEnd(const std::string& s);  // throws teesim::Error

struct AttemptScore {
    KinematicMetrics metrics;
    probe::PoseError finalError;
    AttemptEnd end = AttemptEnd::Submitted;
    bool passed = false;
    std::string verdict;  // "passed", or why not: "position 7.2 mm > 5 mm", "time limit of 180 s reached"
};

// Passed: ended by the trainee's "this is my view" (or, in practice, by reaching the goal)
// within the time limit, with both final errors within the task's thresholds.
AttemptScore scoreAttempt(const CurriculumTask& task, const KinematicMetrics& metrics, const probe::PoseError& finalError,
                          AttemptEnd end);

// The better of two attempts at a task (a task's "best attempt"): a passed one, then the smaller
// sum of the final position (mm) and angle (degrees) errors.
bool betterScore(const AttemptScore& a, const AttemptScore& b);

} // namespace teesim::curriculum
