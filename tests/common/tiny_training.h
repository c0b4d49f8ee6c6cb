#pragma once
// A tiny-budget training run shared by the trainer tests: 2 patients, 2 environments,
// episodes of 8 steps, a small network; deterministic, so that runs can be compared exactly.

#include "rl/trainer.h"

namespace teesim::testing {

inline rl::TrainConfig tinyTrainConfig() {
    rl::TrainConfig c;
    c.crl = rl::AgentConfig::fromPreset("crl-ba");
    c.crl.batchSize = 16;
    c.crl.encoderChannels = 8;
    c.crl.featureDim = 32;
    c.crl.hiddenDim = 32;
    c.crl.reprDim = 16;
    c.maxPatients = 2;
    c.totalSteps = 150;  // not on an episode boundary (16 steps): the run ends at 160
    c.numEnvs = 2;
    c.threads = 2;
    c.env.episodeLength = 8;
    c.learningStarts = 32;
    c.updatesPerStep = 0.1;
    c.replayCapacity = 1000;
    c.logEverySteps = 32;
    c.checkpointEverySteps = 80;
    return c;
}

} // namespace teesim::testing
