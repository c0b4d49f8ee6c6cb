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
#include "rl/train_config.h"
#include "usim/simulator.h"

#include <cstdint>
#include <functional>
#include <memory>
#include <string>

namespace teesim {
class FileLock;
}

namespace teesim::rl {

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
