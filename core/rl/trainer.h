#pragma once
// Headless training of the CRL agents and the per-view baselines: parallel environments
// collect with a copy of the current policy while the learner trains (asynchronous, in
// lock-step phases so a seed makes the run reproducible), a replay buffer tagged by patient
// and trajectory feeds the learner, metrics and checkpoints go to the run directory
// (atomically), and a run resumes exactly from its last checkpoint. Free of libtorch.

#include "anatomy/phantom_generator.h"
#include "env/navigation_env.h"
#include "rl/agent_config.h"
#include "rl/distributed.h"
#include "rl/model_info.h"
#include "usim/simulator.h"

#include <cstdint>
#include <functional>
#include <memory>
#include <string>

namespace teesim {
class FileLock;
}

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
    std::string device = "cpu";         // "cpu" or "cuda"
    uint64_t seed = 1;                  // makes the run reproducible
    int worldSize = 1;                  // data-parallel ranks the run was started with (its --world-size)
    void validate() const;
    Json toJson() const;
    static TrainConfig fromJson(const Json& j, const std::string& context);
    // A recorded run config (toJson) without the fields a resumed run may change because
    // they change nothing in the training (the snapshots): what two models of one run agree on.
    static Json trainingPart(Json recorded);
};


// Files in a run directory.
struct RunFiles {
    static std::string config(const std::string& dir) { return dir + "/config.json"; }
    static std::string checkpoint(const std::string& dir) { return dir + "/checkpoint.teemodel"; }
    static std::string model(const std::string& dir) { return dir + "/model.teemodel"; }
    static std::string metrics(const std::string& dir) { return dir + "/metrics.jsonl"; }
    static std::string curve(const std::string& dir) { return dir + "/learning_curve.png"; }
};

class Trainer {
public:
    // A new run in `outDir` (created; refused if it already holds a run). `initModel`
    // (optional) starts from a model's weights, for fine-tuning.
    Trainer(TrainConfig config, std::string outDir, std::string initModel = "");
    // Continues the run in `outDir` from its checkpoint. A run folder moved to another
    // machine without its replay buffer (config.json, checkpoint.teemodel and metrics.jsonl
    // are ~13 MB; the replay is hundreds) is refused naming the missing file, unless
    // `refillReplay`: then the replay starts empty, the learner waits until it again holds
    // learningStarts steps collected with the checkpoint's policy, and the run records the
    // step of the refill (extra "replay_refills"); from there it is no longer bit-identical
    // to the run that kept its replay.
    static Trainer resume(const std::string& outDir, bool refillReplay = false);

    // Trains until totalSteps or until `stop()` returns true (checked every iteration);
    // `progress` receives each progress line.
    void run(const std::function<bool()>& stop = {}, const std::function<void(const std::string&)>& progress = {});

    const TrainConfig& config() const { return m_config; }
    // Makes this process one rank of a data-parallel run (before run(); every rank runs the
    // same config; a new run records the world size, a resumed one must match it).
    void setDistributed(const DistConfig& dist);
    // Changes the policy snapshots of a run (before run(), after setDistributed; rank 0
    // records them in config.json). Throws teesim::Error for negative values.
    void setSnapshots(int64_t everySteps, int64_t fromSteps);
    // Changes the learning-rate decay of a resumed run (like setSnapshots). Throws
    // teesim::Error, naming the steps, when the old or the new schedule would already have
    // lowered the rates before the checkpoint's step (the run so far would not be that run).
    void setLrDecay(int64_t fromSteps, double finalFraction);
    static std::string snapshotPath(const std::string& dir, int64_t runSteps);

private:
    struct Session;
    Trainer() = default;
    std::string configHash() const;
    // Takes this rank's lock on the run folder before anything there is written (a second
    // process training the same run as the same rank is refused, naming the holder's pid).
    void lockRun();
    // DIR/config.json <- m_config (atomic).
    void writeConfig() const;
    // A setting a resumed run may change (setSnapshots, setLrDecay), already validated: taken
    // under the run's lock and recorded by rank 0.
    void adoptResumeSetting(const TrainConfig& c);
    TrainConfig m_config;
    std::string m_dir;
    std::string m_init;
    bool m_resume = false;
    bool m_refillReplay = false;
    int64_t m_resumeSteps = 0;  // the checkpoint's run steps (resumed runs)
    std::shared_ptr<FileLock> m_lock;
    int m_lockRank = -1;
    DistConfig m_dist;
};

} // namespace teesim::rl
