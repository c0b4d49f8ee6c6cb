#pragma once
// A training run's configuration (DIR/config.json, recorded in every model it writes): the
// agent, the environment, the simulator and the run's own settings, each declared once
// (common/settings.h, docs/ARCHITECTURE.md §9). Free of libtorch.

#include "anatomy/phantom_generator.h"
#include "common/settings.h"
#include "env/navigation_env.h"
#include "rl/agent_config.h"
#include "usim/simulator.h"

#include <cstdint>
#include <string>

namespace teesim::rl {

struct TrainConfig {
    AgentConfig crl = AgentConfig::fromPreset("crl-ba");  // agent and loss settings (preset sac / rl-tee: a baseline)
    std::string view;                   // per-view baselines: the view they learn to reach (start = its perturbation)
    env::EnvConfig env;                 // environment (observation size follows crl.observationSize)
    usim::SimulatorConfig sim;          // the simulator that renders the observations (a run config without it: SimulatorConfig::legacy())
    int anatomyVersion = anatomy::kAnatomyVersion;  // the procedural anatomy the run trains on (a run config without it: 1)
    std::string cohort = "default";     // cohort name
    std::string split = "train";        // patients to train on
    int maxPatients = 0;                // use only the first N patients of the split (0 = all)
    // Patient rotation (env::PatientRotation): this many of a rank's patients active at a time
    // (0 = all), sliding by one patient every rotateEverySteps run steps (at episode boundaries).
    int patientWindow = 0;
    int64_t rotateEverySteps = 2000;
    int64_t totalSteps = 100000;        // environment steps to collect
    int numEnvs = 8;                    // parallel environments
    int threads = 2;                    // worker threads for the environments
    int learnerThreads = 2;             // libtorch intra-op threads of the learner (its critic branches run one per thread)
    int64_t learningStarts = 2000;      // random actions until this many steps are stored
    double updatesPerStep = 0.125;      // learner updates per environment step
    size_t replayCapacity = 50000;      // steps kept in the replay buffer
    int64_t logEverySteps = 2000;       // progress line + metrics record interval
    int64_t checkpointEverySteps = 20000; // checkpoint interval (taken at the next episode boundary; the run also ends on one)
    // Policy snapshots for weight averaging late in a run (`tee-cli average`): every this many
    // run steps (0 = none) from snapshotFromSteps on, at the next episode boundary, the model
    // as it is then goes to DIR/snapshots/model-<steps>.teemodel (~4 MB each, no replay). They
    // change nothing in the training, so a resumed run may change them.
    int64_t snapshotEverySteps = 0;
    int64_t snapshotFromSteps = 0;
    // Learning-rate decay late in a run: from lrDecayFromSteps run steps (0 = none, constant
    // rates) the critic's and actor's learning rates fall linearly to lrFinalFraction of the
    // configured ones at totalSteps. A resumed run may set or change it while neither the old
    // nor the new schedule has started (Trainer::setLrDecay).
    int64_t lrDecayFromSteps = 0;
    double lrFinalFraction = 0.1;
    // The factor on the configured learning rates at `runSteps`.
    double lrScaleAt(int64_t runSteps) const;
    // A near-to-far curriculum for the extra start views: their share of starts grows
    // linearly from 0 to env.extraStartShare over the first extraStartRampSteps run steps
    // (0 = the whole share from the start), set at episode boundaries.
    int64_t extraStartRampSteps = 0;
    // The share of starts around an extra start view at `runSteps`.
    double extraStartShareAt(int64_t runSteps) const;
    // DAgger's collection schedule: the share of environment steps the simulator's expert drives
    // (its action taken in place of the policy's; every step still stores the expert's label),
    // falling linearly from expertShare at the start to 0 at expertShareUntilSteps run steps
    // (0: the whole share throughout). 0: the policy (or, before learningStarts, random
    // actions) drives every step.
    double expertShare = 0.0;
    int64_t expertShareUntilSteps = 0;
    // The share of expert-driven steps at `runSteps`.
    double expertShareAt(int64_t runSteps) const;
    std::string device = "cpu";         // "cpu" or "cuda"
    uint64_t seed = 1;                  // makes the run reproducible
    int worldSize = 1;                  // data-parallel ranks the run was started with (its --world-size)
    void validate() const;
    Json toJson() const;
    static TrainConfig fromJson(const Json& j, const std::string& context);
    // Every top-level field, declared once (common/settings.h); the agent's (AgentConfig::fields),
    // the environment's (env::EnvConfig::fields, but its per-DOF arrays: five numbers each) and the
    // simulator's (usim::SectorConfig::fields, usim::EchoConfig::fields) are theirs.
    static const settings::Table<TrainConfig>& fields();
    // A recorded run config (toJson) without the fields a resumed run may change because
    // they change nothing in the training (the snapshots): what two models of one run agree on.
    static Json trainingPart(Json recorded);
};

} // namespace teesim::rl
