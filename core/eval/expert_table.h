#pragma once
// The simulator's expert (probe::expertAction: what the exact hint shows and the autopilot
// follows) measured on a split: on each patient, from every library view it can show to every
// other, whether it reaches the goal, in how many moves, and the transducer tip's path against
// the straight distance between the two views' tips. Kinematics only: nothing is rendered.

#include "env/patient_bank.h"

#include <string>
#include <vector>

namespace teesim::eval {

struct ExpertEpisode {
    std::string patient, startView, goalView, startGroup, goalGroup;
    probe::DofVector start{}, goal{};  // the two views' planned states
    bool reached = false;
    int moves = 0;
    double pathMm = 0;      // the tip's path
    double straightMm = 0;  // the straight distance from the start view's tip to the goal's
    double finalPositionMm = 0, finalAngleDeg = 0;
};

struct ExpertTable {
    std::vector<ExpertEpisode> episodes;
    std::string digest;  // of the episode list (patients, views and their poses)
    // Rows per start group and goal group, and all: episodes, reached share, moves (mean and
    // most), the path over the straight distance (median, where that distance is at least
    // kMinStraightMm).
    std::string markdown() const;
    std::string csv() const;
};

inline constexpr double kMinStraightMm = 5.0;  // shorter journeys are mostly turning: their path ratio says little

// Every ordered pair of distinct views each patient can show (all library views; `views` to
// restrict them). `maxMoves`: the expert's step limit per episode.
ExpertTable runExpertTable(const env::PatientBank& bank, const std::vector<std::string>& patients, const std::vector<std::string>& views,
                           int maxMoves, int threads);

} // namespace teesim::eval
