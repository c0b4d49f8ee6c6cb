#pragma once
// The training benchmark (tee-cli bench --train): real training in a scratch run directory
// for a while, and the speed of its learning phase (after the random-action warm-up) from
// the run's metrics. The CLI prints the figures; tests never assert speed. Free of libtorch.

#include "rl/train_config.h"

#include <cstdint>
#include <functional>
#include <optional>
#include <string>

namespace teesim::rl {

struct TrainBenchFigures {
    double envStepsPerSec = 0.0;    // environment steps per second of the learning phase
    double updatesPerSec = 0.0;     // learner updates per second of the learning phase
    // What the figures above are computed from: the learning phase runs from the first metrics
    // record with updates to the last record; its wall time (s), and the environment steps
    // and updates between the two records.
    double learningSeconds = 0.0;
    int64_t envSteps = 0;
    int64_t updates = 0;
    double totalSeconds = 0.0;      // the run's time at its last record (warm-up included)
};

// The benchmark's run: crl-ba and the trainer's defaults (8 environments, 0.1 updates per
// step, its threads), on 8 training patients, without a step budget (a caller stops it by
// time), logging every 400 steps.
TrainConfig trainBenchConfig();

// Trains `config` (validated first; throws teesim::Error for an invalid one) in a fresh
// `scratchDir` (empty: a folder named after the process in the system's temporary folder),
// removed after its metrics are read, until its totalSteps, for `seconds` of wall time
// after the trainer is set up, or until `stop()` (optional) returns true. nullopt: the run
// did not reach its learning phase (no two metrics records from the first with updates).
std::optional<TrainBenchFigures> benchmarkTraining(const TrainConfig& config, double seconds,
                                                   const std::function<bool()>& stop = {}, const std::string& scratchDir = "");

} // namespace teesim::rl
