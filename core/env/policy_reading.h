#pragma once
#include "probe/probe_state.h"
// What a goal-conditioned policy reads at one observation and goal: its suggestion and the
// critic's scores (rl::CrlAgent::guideHybrid fills it; the trainer's guidance pipeline,
// eval/trainer_guidance.h, and the goal-confidence calibration read it). Plain data, no libtorch.

#include <array>
#include <limits>
#include <optional>

namespace teesim::env {

struct PolicyReading {
    probe::DofVector action{};            // the guidance's suggestion (action units, [-1, 1] per DOF)
    bool searched = false;                // the suggestion is the critic search's move (else the actor's)
    double goalScore = 0;                 // the best critic score over the search's candidates (the meter's score)
    double holdScore = 0;                 // the critic score of holding still
    double actorScore = 0;                // the critic score of the deterministic actor's action
    double meanScore = 0;                 // the mean critic score over the search's candidates
    probe::DofVector actorAction{};       // the deterministic actor's action (also when the search's move is suggested)
    // The goal score where following this guidance ends (eval/guidance_forecast.h); NaN when
    // no forecast was made. Filled by the trainer's pipeline, not by the policy.
    double forecastScore = std::numeric_limits<double>::quiet_NaN();
    // The forecast's end image against the goal image: normalised cross-correlation, [-1, 1].
    double forecastImageMatch = std::numeric_limits<double>::quiet_NaN();
    // How much the forecast still moves at its end: the mean largest action component of its
    // last suggestions (0: it settled).
    double forecastEndMotion = std::numeric_limits<double>::quiet_NaN();
    // For a goal with a pose: whether the forecast reaches it (within the success thresholds
    // at some step: where the autopilot would stop), and how close it comes (mm, deg).
    std::optional<bool> forecastReachesGoal;
    double forecastClosestMm = std::numeric_limits<double>::quiet_NaN();
    double forecastClosestDeg = std::numeric_limits<double>::quiet_NaN();
};

} // namespace teesim::env
