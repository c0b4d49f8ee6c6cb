#include "rl/trainer.h"

#include "common/atomic_file.h"
#include "common/error.h"
#include "common/file_lock.h"
#include "env/patient_rotation.h"
#include "env/vector_env.h"
#include "rl/agent.h"
#include "rl/crl_agent.h"
#include "rl/distributed.h"
#include "rl/model_file.h"
#include "rl/replay_buffer.h"
#include "views/view_catalogue.h"
#include "probe/probe_state.h"

#include <opencv2/imgproc.hpp>
#include <opencv2/imgcodecs.hpp>

#include <chrono>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <condition_variable>
#include <exception>
#include <functional>
#include <future>
#include <mutex>
#include <thread>
#include <utility>

#include <ATen/Parallel.h>
#include <omp.h>
#include <sstream>

namespace teesim::rl {

namespace fs = std::filesystem;

Trainer::Trainer(TrainConfig config, std::string outDir, std::string initModel)
    : m_config(std::move(config)), m_dir(std::move(outDir)), m_init(std::move(initModel)) {
    m_config.env.observationSize = m_config.crl.observationSize;
    if (!m_config.view.empty()) {
        m_config.env.startViews = {m_config.view};
        m_config.env.goalAtView = true;
    }
    m_config.validate();
    if (fs::exists(RunFiles::checkpoint(m_dir)))
        throw Error(m_dir + ": already holds a training run (use --resume to continue it)");
    fs::create_directories(m_dir);
    // A run killed before its first checkpoint starts over here: its interrupted writes' temp files go.
    removeStaleTempFiles(m_dir);
    writeConfig();
}

void Trainer::writeConfig() const { writeFileAtomic(RunFiles::config(m_dir), m_config.toJson().dump(2) + "\n"); }

void Trainer::adoptResumeSetting(const TrainConfig& c) {
    lockRun();
    m_config = c;
    if (m_dist.rank == 0) writeConfig();
}

void Trainer::lockRun() {
    if (m_lock && m_lockRank == m_dist.rank) return;
    m_lock.reset();
    m_lock = std::make_shared<FileLock>(m_dir + "/.train-rank" + std::to_string(m_dist.rank) + ".lock",
                                        m_dir + (m_dist.worldSize > 1 ? " (rank " + std::to_string(m_dist.rank) + ")" : ""));
    m_lockRank = m_dist.rank;
}

void Trainer::setDistributed(const DistConfig& dist) {
    dist.validate();
    m_dist = dist;
    lockRun();
    if (!m_resume && m_config.worldSize != dist.worldSize) {
        m_config.worldSize = dist.worldSize;
        writeConfig();
    }
}

void Trainer::setSnapshots(int64_t everySteps, int64_t fromSteps) {
    TrainConfig c = m_config;
    c.snapshotEverySteps = everySteps;
    c.snapshotFromSteps = fromSteps;
    c.validate();
    adoptResumeSetting(c);
}

void Trainer::setLrDecay(int64_t fromSteps, double finalFraction) {
    TrainConfig c = m_config;
    c.lrDecayFromSteps = fromSteps;
    c.lrFinalFraction = finalFraction;
    c.validate();
    if (c.lrDecayFromSteps == m_config.lrDecayFromSteps && c.lrFinalFraction == m_config.lrFinalFraction) return;
    // The steps so far must be those of the new schedule too: both at the full rates.
    auto started = [&](const TrainConfig& t) { return t.lrDecayFromSteps > 0 && t.lrDecayFromSteps < m_resumeSteps; };
    if (m_resume && (started(m_config) || started(c)))
        throw Error("the learning-rate decay can only change before it starts: the run is at " + std::to_string(m_resumeSteps) +
                    " steps, its decay starts at " + std::to_string(m_config.lrDecayFromSteps) + " and the new one at " +
                    std::to_string(c.lrDecayFromSteps) + " (0: none)");
    adoptResumeSetting(c);
}

std::string Trainer::snapshotPath(const std::string& dir, int64_t runSteps) {
    return dir + "/snapshots/model-" + std::to_string(runSteps) + ".teemodel";
}

Trainer Trainer::resume(const std::string& outDir, bool refillReplay) {
    if (!fs::exists(RunFiles::checkpoint(outDir))) throw Error(outDir + ": no checkpoint to resume from");
    Trainer t;
    t.m_dir = outDir;
    t.m_config = TrainConfig::fromJson(loadJsonFile(RunFiles::config(outDir)), RunFiles::config(outDir));
    if (t.m_config.anatomyVersion != anatomy::kAnatomyVersion)
        throw Error(outDir + ": the run trained on anatomy version " + std::to_string(t.m_config.anatomyVersion) +
                    " and this build generates version " + std::to_string(anatomy::kAnatomyVersion) +
                    "; its replay and checkpoint describe other patients. Start a new run (--init " +
                    RunFiles::checkpoint(outDir) + " starts from its weights)");
    // Rank 0's replay (the other ranks' shards are checked when they load): refused before
    // anything starts, unless it is to be collected again.
    const Json extra = ModelInfo::read(RunFiles::checkpoint(outDir)).extra;
    const std::string replayPath = outDir + "/" + extra.value("replay_file", std::string());
    if (!refillReplay && !fs::is_regular_file(replayPath))
        throw Error(replayPath + ": missing replay buffer of the checkpoint (a run folder moved without it resumes with "
                    "--refill-replay: the replay is collected again with the checkpoint's policy before learning goes on)");
    t.m_resume = true;
    t.m_refillReplay = refillReplay;
    t.m_resumeSteps = extra.value("env_steps", int64_t(0));
    // The temp files of writes a kill interrupted (the committed files are intact).
    removeStaleTempFiles(outDir);
    return t;
}

namespace {
// The run steps of the next event of an interval: the first multiple of `every` after
// `steps`, and not before `from`.
int64_t nextMultipleAfter(int64_t steps, int64_t every, int64_t from = 0) {
    const int64_t after = std::max(steps + 1, from);
    return (after + every - 1) / every * every;
}

Json rngToJson(const Rng::State& s) { return Json::array({s.s[0], s.s[1], s.s[2], s.s[3], s.spare, s.hasSpare}); }
Rng::State rngFromJson(const Json& j) {
    return {{j.at(0), j.at(1), j.at(2), j.at(3)}, j.at(4).get<double>(), j.at(5).get<bool>()};
}

void poseOf(const probe::ImagePlane& p, float out[kPoseDim]) {
    for (int i = 0; i < 3; ++i) out[i] = float(p.originMm[i]);
    for (int r = 0; r < 3; ++r)
        for (int c = 0; c < 3; ++c) out[3 + 3 * r + c] = float(p.rotation(r, c));
}

// The observation's twin image for the replay (null without twin images).
const uint8_t* twinOf(const env::Observation& o) { return o.twin.empty() ? nullptr : o.twin.data; }

// A step's expert label as the replay and the actors hold actions.
std::array<float, probe::kDof> expertLabelOf(const env::StepResult& r) {
    std::array<float, probe::kDof> a;
    for (int d = 0; d < probe::kDof; ++d) a[size_t(d)] = float(r.expertAction[size_t(d)]);
    return a;
}

// Episodes that last as long as their manoeuvre (EnvConfig::horizonFactor) end together: every
// environment's new episode is lengthened to the longest one's, so the run still reaches
// boundaries where all have ended (checkpoints are taken there).
void keepEpisodesInStep(env::VectorEnv& venv, const env::EnvConfig& c) {
    if (c.horizonFactor <= 0) return;
    int longest = 0;
    for (int i = 0; i < venv.size(); ++i) longest = std::max(longest, venv.env(i).neededLength());
    for (int i = 0; i < venv.size(); ++i) venv.env(i).setEpisodeLength(longest);
}

// A small learning-curve plot: one panel per key, x = environment steps.
void plotCurves(const std::vector<Json>& records, const std::vector<std::string>& keys, const std::string& path) {
    const int w = 640, panelH = 180;
    cv::Mat img(panelH * int(keys.size()), w, CV_8UC3, cv::Scalar(255, 255, 255));
    if (records.size() < 2) return;
    const double xMax = records.back().value("env_steps", 1.0);
    for (size_t k = 0; k < keys.size(); ++k) {
        std::vector<cv::Point2d> pts;
        double lo = 1e300, hi = -1e300;
        for (const auto& r : records)
            if (r.contains(keys[k])) {
                const double y = r[keys[k]].get<double>();
                pts.emplace_back(r.value("env_steps", 0.0), y);
                lo = std::min(lo, y);
                hi = std::max(hi, y);
            }
        const int top = int(k) * panelH;
        cv::rectangle(img, {50, top + 20}, {w - 10, top + panelH - 25}, cv::Scalar(200, 200, 200));
        char label[128];
        std::snprintf(label, sizeof label, "%s  [%.3g, %.3g]", keys[k].c_str(), lo, hi);
        cv::putText(img, label, {55, top + 15}, cv::FONT_HERSHEY_SIMPLEX, 0.45, cv::Scalar(0, 0, 0), 1, cv::LINE_AA);
        if (pts.size() < 2 || hi <= lo) continue;
        std::vector<cv::Point> poly;
        for (const auto& p : pts)
            poly.emplace_back(50 + int((w - 60) * p.x / std::max(1.0, xMax)),
                              top + panelH - 25 - int((panelH - 45) * (p.y - lo) / (hi - lo)));
        cv::polylines(img, poly, false, cv::Scalar(180, 90, 20), 2, cv::LINE_AA);
    }
    cv::putText(img, "environment steps", {w / 2 - 60, int(keys.size()) * panelH - 6}, cv::FONT_HERSHEY_SIMPLEX, 0.45,
                cv::Scalar(0, 0, 0), 1, cv::LINE_AA);
    std::vector<unsigned char> bytes;
    cv::imencode(".png", img, bytes);
    writeFileAtomic(path, bytes);
}

} // namespace

// One long-lived thread for the learner phases: a thread per phase would also start a new
// OpenMP team for libtorch's intra-op work every phase.
class LearnerThread {
public:
    LearnerThread() : m_thread([this] { loop(); }) {}
    ~LearnerThread() {
        {
            std::lock_guard<std::mutex> lock(m_mutex);
            m_quit = true;
        }
        m_wake.notify_all();
        m_thread.join();
    }
    void start(std::function<void()> job) {
        std::lock_guard<std::mutex> lock(m_mutex);
        m_job = std::move(job);
        m_error = nullptr;
        m_busy = true;
        m_wake.notify_all();
    }
    // Waits for the running job; rethrows its exception.
    void wait() {
        std::unique_lock<std::mutex> lock(m_mutex);
        m_done.wait(lock, [this] { return !m_busy; });
        if (m_error) std::rethrow_exception(std::exchange(m_error, nullptr));
    }

private:
    void loop() {
        std::unique_lock<std::mutex> lock(m_mutex);
        while (true) {
            m_wake.wait(lock, [this] { return m_quit || m_busy; });
            if (m_quit) return;
            auto job = std::move(m_job);
            lock.unlock();
            std::exception_ptr error;
            try {
                job();
            } catch (...) {
                error = std::current_exception();
            }
            lock.lock();
            m_error = error;
            m_busy = false;
            m_done.notify_all();
        }
    }
    std::mutex m_mutex;
    std::condition_variable m_wake, m_done;
    std::function<void()> m_job;
    std::exception_ptr m_error;
    bool m_busy = false, m_quit = false;
    std::thread m_thread;
};

// The state of one process's training: its patient shard and environments, the learner and
// the actors' copy of its policy, the replay buffer, the random streams and the counters.
// run() is its steps in order; a data-parallel run takes the same steps on every rank.
struct Trainer::Session {
    const TrainConfig& C;
    const std::string& dir;
    Distributed* dist = nullptr;          // null: a single-process run
    int rank = 0, world = 1;
    std::vector<std::string> ids;         // this rank's patients
    std::map<std::string, int> patientIndex;
    std::unique_ptr<env::VectorEnv> venv;
    std::shared_ptr<const env::PatientBank> bank;
    std::unique_ptr<env::PatientRotation> rotation;  // null: every patient active
    int64_t rotationIndex = -1;           // the window the environments draw from
    std::future<void> prefetch;           // builds the next window's entering patient
    std::unique_ptr<Agent> agent, actor;
    LearnerThread learnerThread;
    ReplayBuffer replay;
    Rng rng, learnerRng;                  // actors: random phase and exploration seeds; learner: batches
    int64_t envSteps = 0;                 // this rank's steps (the run's: envSteps * world)
    int64_t stepsTarget = 0;              // this rank's share of totalSteps
    int64_t iteration = 0;
    int64_t nextCheckpoint = 0;           // run steps of the next checkpoint (taken at the next boundary)
    int64_t nextLog = 0;                  // run steps of the next progress line and metrics record
    int64_t nextSnapshot = 0;             // run steps of the next policy snapshot (taken at the next boundary)
    std::vector<Json> records;
    std::vector<env::StepResult> res;
    std::vector<uint64_t> traj;
    std::vector<std::string> shardFiles;  // this rank's files of the committed checkpoint
    bool refillReplay = false;            // a resume whose replay is missing collects it again
    std::vector<int64_t> replayRefills;   // run steps at which the replay was collected again
    size_t learnAfterStored = 0;          // after a refill: the learner waits for this many stored steps
    Metrics last;
    double lrScale = 1.0;  // the factor on the learning rates of the last learner phase
    bool atBoundary = true;
    double finalPos = 0, finalAng = 0, finalReached = 0;
    int finals = 0;
    // Where the time goes since the last line: the learner's phases (wall time, updates), the
    // actors' phases that overlap them (wall time, steps) and the actors' wait for the learner.
    struct PhaseTimes {
        double learnerSecs = 0, actorSecs = 0, waitSecs = 0;
        int64_t updates = 0, actorSteps = 0;
    } phaseTimes;
    // Progress-line rates: since the last line.
    std::chrono::steady_clock::time_point t0, lastLineTime;
    int64_t stepsAtStart = 0, updatesAtStart = 0, lastLineSteps = 0, lastLineUpdates = 0;

    Session(const TrainConfig& config, const std::string& runDir, Distributed* d)
        : C(config), dir(runDir), dist(d), replay(ReplayConfig{config.crl.observationSize, config.replayCapacity, config.crl.twinGoalShare > 0, config.crl.usesExpert()}),
          rng(config.seed ^ 0xC0FFEEull), learnerRng(config.seed ^ 0x1EA4E4ull) {
        if (dist) {
            rank = dist->rank();
            world = dist->worldSize();
            // Each rank its own streams, derived from the run's seed and the rank.
            rng = Rng((config.seed ^ 0xC0FFEEull) + 0x9E3779B97F4A7C15ull * uint64_t(rank));
            learnerRng = Rng((config.seed ^ 0x1EA4E4ull) + 0x9E3779B97F4A7C15ull * uint64_t(rank));
        }
        stepsTarget = (C.totalSteps + world - 1) / world;
    }
    ~Session() {
        if (mainThreadsBefore > 0) omp_set_num_threads(mainThreadsBefore);
    }
    int mainThreadsBefore = 0;            // this thread's intra-op threads before the run
    int64_t runSteps() const { return envSteps * world; }
    bool master() const { return rank == 0; }

    void buildPatientsAndEnvironments();
    void applyRunSchedule();
    void buildAgents(bool resume, const std::string& init);
    void loadCheckpoint();
    void beginEpisodes();
    void collectAndLearn();
    void endEpisodes();
    void checkpoint();
    void snapshot();
    void log(const std::function<void(const std::string&)>& progress);
    Json policyExtra() const;
    void saveModel() const { if (master()) agent->saveModel(RunFiles::model(dir), policyExtra()); }
};

void Trainer::Session::buildPatientsAndEnvironments() {
    auto cohort = anatomy::Cohort::byName(C.cohort);
    const std::vector<std::string> all = cohort->splitIds(anatomy::parseSplit(C.split), C.maxPatients);
    // Rank r trains on patients r, r + N, ...: contrastive patient batching stays within a rank.
    for (size_t i = size_t(rank); i < all.size(); i += size_t(world)) ids.push_back(all[i]);
    if (ids.empty())
        throw Error("cohort '" + C.cohort + "' has no patients in split '" + C.split + "'" +
                    (world > 1 ? " for rank " + std::to_string(rank) + " of " + std::to_string(world) : std::string()));
    for (size_t i = 0; i < all.size(); ++i) patientIndex[all[i]] = int(i);
    // Without rotation keeps up to 64 patients built (each with its ray-tracing scene: the
    // README's memory figures); beyond that resets rebuild patients. With rotation the window and
    // the patient built ahead of it stay built. Each plans its start views only (and ME 5CH,
    // which random goals keep away from).
    std::vector<std::string> planned = C.env.allStartViews();
    if (std::find(planned.begin(), planned.end(), "me_5ch") == planned.end()) planned.push_back("me_5ch");
    rotation = std::make_unique<env::PatientRotation>(ids, C.patientWindow, C.seed ^ 0x5107A7E5ull);
    if (!rotation->rotates()) rotation.reset();
    const size_t capacity = rotation ? size_t(rotation->window()) + 2 : std::clamp<size_t>(ids.size(), size_t(C.numEnvs) * 2, 64);
    bank = std::make_shared<const env::PatientBank>(cohort, C.sim, capacity, planned, C.env.heartBeats() ? C.env.heartKeyframes : 0);
    env::EnvConfig envConfig = C.env;
    envConfig.twinImages = C.crl.twinGoalShare > 0;  // cross-patient goals need every step's twin image
    venv = std::make_unique<env::VectorEnv>(bank, rotation ? rotation->active(0) : ids, envConfig, C.numEnvs,
                                            C.seed + 7919ull * uint64_t(rank), C.threads);
}

void Trainer::Session::applyRunSchedule() {
    // At episode boundaries only: the window follows the run's steps, so a resumed run draws
    // from the same patients as the run that went on. So does the curriculum's share of
    // starts around the extra start views.
    if (!C.env.extraStartViews.empty()) venv->setExtraStartShare(C.extraStartShareAt(runSteps()));
    if (!rotation) return;
    const int64_t index = runSteps() / C.rotateEverySteps;
    if (index == rotationIndex) return;
    const std::vector<std::string> active = rotation->active(index);
    if (prefetch.valid()) prefetch.get();  // rethrows a failed build
    // Touched in order, the window's patients are the bank's most recent: the patient built
    // ahead joins them, and only the one that left can be evicted.
    for (const auto& id : active) bank->get(id);
    venv->setPatients(active);
    rotationIndex = index;
    prefetch = std::async(std::launch::async, [b = bank, id = rotation->entering(index)] { b->get(id); });
}

void Trainer::Session::buildAgents(bool resume, const std::string& init) {
    setTorchThreads(C.learnerThreads);
    // The actors' batched inference on this thread is small: one intra-op thread, so that it
    // does not start a second OpenMP team next to the learner's.
    at::internal::lazy_init_num_threads();
    mainThreadsBefore = omp_get_max_threads();
    omp_set_num_threads(1);
    // The learner, and the actors' copy of its policy (refreshed after every learner phase).
    agent = makeAgent(C.crl, C.device, C.seed + 104729ull * uint64_t(rank));
    actor = makeAgent(C.crl, C.device, C.seed + 1 + 104729ull * uint64_t(rank));
    if (dist) agent->setDataParallel(dist->dataParallel());
    if (resume)
        loadCheckpoint();
    else if (!init.empty())
        agent->load(init, /*weightsOnly=*/true);
    // Every rank starts from rank 0's weights (a resume loads the same weights everywhere;
    // the broadcast makes that certain).
    if (dist) agent->synchroniseWeights();
    actor->copyPolicyFrom(*agent);
}

namespace {
std::string rankCheckpointName(int rank, int64_t runSteps) { return "rank" + std::to_string(rank) + "-" + std::to_string(runSteps) + ".teemodel"; }
} // namespace

void Trainer::Session::loadCheckpoint() {
    // Rank 0's checkpoint is the commit: its step and world size decide what every rank loads.
    int64_t committed = 0, committedWorld = 1;
    if (master()) {
        const Json header = ModelInfo::read(RunFiles::checkpoint(dir)).extra;
        committed = header.at("env_steps").get<int64_t>();
        committedWorld = header.value("world_size", int64_t(1));
    }
    if (dist) {
        committed = dist->broadcastValue(committed);
        committedWorld = dist->broadcastValue(committedWorld);
    }
    if (committedWorld != world)
        throw Error(dir + ": the run was started with --world-size " + std::to_string(committedWorld) + "; resume it with " +
                    std::to_string(committedWorld) + " ranks, not " + std::to_string(world));
    const std::string path = master() ? RunFiles::checkpoint(dir) : dir + "/" + rankCheckpointName(rank, committed);
    if (!fs::exists(path)) throw Error(path + ": missing checkpoint of rank " + std::to_string(rank) + " at step " + std::to_string(committed));
    const Json extra = agent->load(path);
    envSteps = extra.at("env_steps").get<int64_t>() / world;
    if (extra.contains("replay_refills")) replayRefills = extra.at("replay_refills").get<std::vector<int64_t>>();
    const std::string replayPath = dir + "/" + extra.at("replay_file").get<std::string>();
    std::ifstream in(replayPath, std::ios::binary);
    if (in) {
        try {
            replay = ReplayBuffer::load(in);
        } catch (const Error& e) {
            throw Error(replayPath + ": " + e.what());
        }
        if (replay.config().twinImages != (C.crl.twinGoalShare > 0))
            throw Error(replayPath + (replay.config().twinImages ? ": holds twin images, but the run has no cross-patient goals"
                                                                 : ": holds no twin images, but the run has cross-patient goals"));
    } else if (refillReplay) {
        // The replay starts empty; the actors keep acting with the checkpoint's policy.
        replayRefills.push_back(runSteps());
        learnAfterStored = std::min(size_t(std::max<int64_t>(C.learningStarts, 1)), C.replayCapacity);
    } else {
        throw Error(replayPath + ": missing replay buffer of the checkpoint of rank " + std::to_string(rank));
    }
    rng.setState(rngFromJson(extra.at("rng")));
    if (extra.contains("learner_rng")) learnerRng.setState(rngFromJson(extra.at("learner_rng")));
    const auto& envRng = extra.at("env_rng");
    for (int i = 0; i < venv->size(); ++i) venv->env(i).setRngState(rngFromJson(envRng.at(size_t(i))));
    shardFiles = {extra.at("replay_file").get<std::string>()};
    if (!master()) shardFiles.push_back(rankCheckpointName(rank, committed));
    if (master() && fs::exists(RunFiles::metrics(dir))) {
        std::ifstream m(RunFiles::metrics(dir));
        std::string line;
        while (std::getline(m, line))
            if (!line.empty()) {
                Json r = Json::parse(line);
                if (r.value("env_steps", int64_t(0)) <= runSteps()) records.push_back(r);
            }
    }
}

Json Trainer::Session::policyExtra() const {
    // What a policy file records of its run (checkpoints too, so that any of them can be
    // evaluated or averaged on its own).
    Json extra{{"env_steps", runSteps()}, {"action_scale", C.env.actionScale.toArray()}, {"cohort", C.cohort}, {"view", C.view},
               {"train_config", C.toJson()}, {"world_size", world}};
    if (!replayRefills.empty()) extra["replay_refills"] = replayRefills;
    return extra;
}

void Trainer::Session::checkpoint() {
    // Each rank writes its shard (replay buffer, and for ranks > 0 its learner state with
    // its random streams), atomically and named by the step; after a barrier rank 0 writes
    // checkpoint.teemodel, which commits the step; after a second barrier every rank removes
    // its previous shard. A kill anywhere leaves the previous commit and its shards intact.
    Json envRng = Json::array();
    for (int i = 0; i < venv->size(); ++i) envRng.push_back(rngToJson(venv->env(i).rngState()));
    const std::string steps = std::to_string(runSteps());
    const std::string replayName = master() ? "replay-" + steps + ".bin" : "replay-r" + std::to_string(rank) + "-" + steps + ".bin";
    std::ostringstream buf(std::ios::binary);
    replay.save(buf);
    writeFileAtomic(dir + "/" + replayName, buf.str());
    Json extra = policyExtra();
    extra.update({{"rng", rngToJson(rng.state())}, {"learner_rng", rngToJson(learnerRng.state())}, {"env_rng", envRng},
                  {"replay_file", replayName}});
    std::vector<std::string> files = {replayName};
    if (!master()) {
        files.push_back(rankCheckpointName(rank, runSteps()));
        agent->saveCheckpoint(dir + "/" + files.back(), extra);
    }
    if (dist) dist->barrier("the checkpoint at step " + steps + " (shards written)");
    if (master()) {
        agent->saveCheckpoint(RunFiles::checkpoint(dir), extra);
        saveModel();
    }
    if (dist) dist->barrier("the checkpoint at step " + steps + " (committed)");
    for (const auto& old : shardFiles)
        if (std::find(files.begin(), files.end(), old) == files.end()) fs::remove(dir + "/" + old);
    shardFiles = files;
}

void Trainer::Session::snapshot() {
    if (!master()) return;
    fs::create_directories(dir + "/snapshots");
    agent->saveModel(Trainer::snapshotPath(dir, runSteps()), policyExtra());
}

void Trainer::Session::beginEpisodes() {
    t0 = lastLineTime = std::chrono::steady_clock::now();
    stepsAtStart = lastLineSteps = runSteps();
    updatesAtStart = lastLineUpdates = agent->updates();
    nextCheckpoint = nextMultipleAfter(runSteps(), C.checkpointEverySteps);
    nextLog = nextMultipleAfter(runSteps(), C.logEverySteps);
    // Every snapshot due up to this step was written before the checkpoint a resume starts from.
    if (C.snapshotEverySteps > 0) nextSnapshot = nextMultipleAfter(runSteps(), C.snapshotEverySteps, C.snapshotFromSteps);
    applyRunSchedule();
    res = venv->resetAll();
    keepEpisodesInStep(*venv, C.env);
    traj.assign(size_t(venv->size()), 0);
    for (int i = 0; i < venv->size(); ++i) {
        float goalPose[kPoseDim];
        poseOf(venv->env(i).goalPlane(), goalPose);
        traj[size_t(i)] = replay.beginTrajectory(patientIndex.at(venv->env(i).episode().patientId), venv->env(i).goalImage().data, goalPose);
    }
}

void Trainer::Session::collectAndLearn() {
    // Learner phase, concurrent with the actors' phase below: the updates due for the steps
    // stored so far. The actors only touch open trajectories, which sampling never sees, and
    // act with their own copy of the policy, so the schedule is deterministic. In a
    // data-parallel run every rank must take the same decision (each update averages its
    // gradients with the other ranks').
    const int samplePatients = agent->samplePatients();
    bool learn = envSteps >= C.learningStarts && replay.size() > 0 && replay.size() >= learnAfterStored &&
                 (samplePatients == 0 || int(replay.patientCount()) >= samplePatients);
    if (dist) learn = dist->allOf(learn);
    const int64_t due = learn ? int64_t(double(envSteps - C.learningStarts) * C.updatesPerStep) : 0;
    const bool learning = learn && agent->updates() < due;
    using Clock = std::chrono::steady_clock;
    if (learning) {
        lrScale = C.lrScaleAt(runSteps());
        agent->setLearningRateScale(lrScale);
        learnerThread.start([this, due, samplePatients] {
            const auto t = Clock::now();
            const int64_t before = agent->updates();
            while (agent->updates() < due)
                last = agent->update(
                    replay.sample(C.crl.batchSize, samplePatients, agent->sampleGamma(), learnerRng, C.crl.twinGoalShare));
            phaseTimes.learnerSecs += std::chrono::duration<double>(Clock::now() - t).count();
            phaseTimes.updates += agent->updates() - before;
        });
    }
    const auto actorsStart = Clock::now();

    const int n = venv->size();
    std::vector<probe::DofVector> actions(static_cast<size_t>(n));
    try {
        actor->reseed(rng.nextU64());
        std::vector<std::array<float, probe::kDof>> a(static_cast<size_t>(n));
        if (envSteps < C.learningStarts) {
            for (auto& x : a) x = actor->randomAction(rng);
        } else {
            // One batched forward pass for all environments.
            std::vector<const uint8_t*> obs(static_cast<size_t>(n)), goals(static_cast<size_t>(n));
            for (int i = 0; i < n; ++i) {
                obs[size_t(i)] = res[size_t(i)].observation.image.data;
                goals[size_t(i)] = venv->env(i).goalImage().data;
            }
            a = actor->actBatch(obs, goals, false);
        }
        const double expertShare = C.expertShareAt(runSteps());
        for (int i = 0; i < n; ++i) {
            const std::array<float, probe::kDof> expert = expertLabelOf(res[size_t(i)]);
            // DAgger's mixing: the expert drives a share of the steps (no draw without one).
            if (expertShare > 0 && rng.uniform() < expertShare) a[size_t(i)] = expert;
            float pose[kPoseDim];
            poseOf(res[size_t(i)].observation.plane, pose);
            replay.addStep(traj[size_t(i)], res[size_t(i)].observation.image.data, a[size_t(i)].data(), pose,
                           twinOf(res[size_t(i)].observation), replay.config().expertLabels ? expert.data() : nullptr);
            for (int d = 0; d < probe::kDof; ++d) actions[size_t(i)][size_t(d)] = a[size_t(i)][size_t(d)];
        }
        res = venv->stepAll(actions);
        phaseTimes.actorSecs += std::chrono::duration<double>(Clock::now() - actorsStart).count();
        phaseTimes.actorSteps += n;
    } catch (...) {
        if (learning) {
            try {
                learnerThread.wait();
            } catch (...) {
            }
        }
        throw;
    }
    if (learning) {
        const auto t = Clock::now();
        learnerThread.wait();
        phaseTimes.waitSecs += std::chrono::duration<double>(Clock::now() - t).count();
    }
    actor->copyPolicyFrom(*agent);
    envSteps += n;
    ++iteration;
}

void Trainer::Session::endEpisodes() {
    std::vector<bool> ended(size_t(venv->size()), false);
    bool anyEnded = false;
    for (int i = 0; i < venv->size(); ++i)
        if (res[size_t(i)].truncated) {
            float pose[kPoseDim];
            poseOf(res[size_t(i)].observation.plane, pose);
            const float zero[probe::kDof] = {};
            const std::array<float, probe::kDof> expert = expertLabelOf(res[size_t(i)]);
            replay.addStep(traj[size_t(i)], res[size_t(i)].observation.image.data, zero, pose, twinOf(res[size_t(i)].observation),
                           replay.config().expertLabels ? expert.data() : nullptr);
            replay.endTrajectory(traj[size_t(i)]);
            ended[size_t(i)] = anyEnded = true;
            finalPos += res[size_t(i)].error.positionMm;
            finalAng += res[size_t(i)].error.angleDeg;
            finalReached += res[size_t(i)].reached;
            ++finals;
        }
    // Checkpoints at episode boundaries, so a resume restarts from identical states. Episodes
    // have one length, so every rank reaches its boundaries at the same iterations.
    atBoundary = std::all_of(ended.begin(), ended.end(), [](bool b) { return b; });
    // Before the checkpoint of the same boundary, so that a resume from it never misses one.
    if (atBoundary && C.snapshotEverySteps > 0 && runSteps() >= nextSnapshot) {
        snapshot();
        nextSnapshot = nextMultipleAfter(runSteps(), C.snapshotEverySteps, C.snapshotFromSteps);
    }
    if (atBoundary && (runSteps() >= nextCheckpoint || envSteps >= stepsTarget)) {
        checkpoint();
        nextCheckpoint = nextMultipleAfter(runSteps(), C.checkpointEverySteps);
    }
    if (atBoundary) applyRunSchedule();
    if (anyEnded) {
        venv->resetSome(ended, res);
        if (atBoundary) keepEpisodesInStep(*venv, C.env);
        for (int i = 0; i < venv->size(); ++i)
            if (ended[size_t(i)]) {
                float goalPose[kPoseDim];
                poseOf(venv->env(i).goalPlane(), goalPose);
                traj[size_t(i)] = replay.beginTrajectory(patientIndex.at(venv->env(i).episode().patientId),
                                                         venv->env(i).goalImage().data, goalPose);
            }
    }
}

void Trainer::Session::log(const std::function<void(const std::string&)>& progress) {
    const bool finishing = envSteps >= stepsTarget && atBoundary;
    if (!master()) {  // only rank 0 reports
        phaseTimes = {};
        return;
    }
    if (!(runSteps() >= nextLog || finishing)) return;
    nextLog = nextMultipleAfter(runSteps(), C.logEverySteps);
    const auto now = std::chrono::steady_clock::now();
    const double secs = std::chrono::duration<double>(now - t0).count();
    const double interval = std::max(std::chrono::duration<double>(now - lastLineTime).count(), 1e-9);
    // Rates since the previous line (what the run does now, not since it started).
    const double stepsPerSec = double(runSteps() - lastLineSteps) / interval;
    const double updatesPerSec = double(agent->updates() - lastLineUpdates) / interval;
    lastLineTime = now;
    lastLineSteps = runSteps();
    lastLineUpdates = agent->updates();
    Json rec = {{"env_steps", runSteps()}, {"updates", agent->updates()}, {"time_s", secs},
                {"perf/env_steps_per_s", stepsPerSec}, {"perf/updates_per_s", updatesPerSec}, {"world_size", world}};
    if (finals > 0) {
        // Errors at the end of the episodes that ended since the last record (rank 0's).
        rec["env/final_position_error_mm"] = finalPos / finals;
        rec["env/final_angle_error_deg"] = finalAng / finals;
        rec["env/reached"] = finalReached / finals;
        finalPos = finalAng = finalReached = 0;
        finals = 0;
    }
    if (dist && agent->updates() > updatesAtStart) {
        // What data parallelism costs per update: the gradient bytes and allreduce time.
        rec["perf/gradient_mb_per_update"] = dist->gradientBytes() / 1e6 / double(agent->updates() - updatesAtStart);
        rec["perf/allreduce_ms_per_update"] = dist->gradientSeconds() * 1e3 / double(agent->updates() - updatesAtStart);
    }
    if (phaseTimes.updates > 0) rec["perf/learner_ms_per_update"] = phaseTimes.learnerSecs * 1e3 / double(phaseTimes.updates);
    if (phaseTimes.actorSteps > 0) rec["perf/actor_ms_per_step"] = phaseTimes.actorSecs * 1e3 / double(phaseTimes.actorSteps);
    rec["perf/actor_wait_s"] = phaseTimes.waitSecs;
    if (C.lrDecayFromSteps > 0) rec["learner/lr_scale"] = lrScale;
    if (!C.env.extraStartViews.empty()) rec["env/extra_start_share"] = venv->env(0).config().extraStartShare;
    phaseTimes = {};
    for (const auto& [k, v] : last) rec[k] = v;
    records.push_back(rec);
    std::string lines;
    for (const auto& r : records) lines += r.dump() + "\n";
    writeFileAtomic(RunFiles::metrics(dir), lines);
    plotCurves(records, {"critic/loss", "critic/accuracy", "env/final_position_error_mm", "env/final_angle_error_deg"}, RunFiles::curve(dir));
    const double overall = double(runSteps() - stepsAtStart) / std::max(secs, 1e-9);
    const double eta = overall > 0 ? std::max(0.0, double(C.totalSteps - runSteps()) / overall) : 0;
    char buf[200];
    std::snprintf(buf, sizeof buf, "steps %lld/%lld  updates %lld  %.2f upd/s  %.1f env steps/s", (long long)runSteps(),
                  (long long)C.totalSteps, (long long)agent->updates(), updatesPerSec, stepsPerSec);
    std::string line = buf;
    if (rec.contains("perf/learner_ms_per_update") && rec.contains("perf/actor_ms_per_step")) {
        std::snprintf(buf, sizeof buf, "  (learner %.0f ms/update, actors %.2f ms/step)", rec["perf/learner_ms_per_update"].get<double>(),
                      rec["perf/actor_ms_per_step"].get<double>());
        line += buf;
    }
    if (world > 1) {
        line += "  (" + std::to_string(world) + " ranks";
        if (rec.contains("perf/allreduce_ms_per_update")) {
            std::snprintf(buf, sizeof buf, ", allreduce %.2f MB in %.1f ms per update", rec["perf/gradient_mb_per_update"].get<double>(),
                          rec["perf/allreduce_ms_per_update"].get<double>());
            line += buf;
        }
        line += ")";
    }
    // The metrics this agent reports (the baselines have no critic accuracy, RL-TEE no actor).
    for (const auto& [key, label] : std::vector<std::pair<std::string, std::string>>{
             {"critic/loss", "critic loss"}, {"critic/accuracy", "acc"}, {"actor/loss", "actor loss"}, {"actor/alpha", "alpha"},
             {"actor/epsilon", "epsilon"}, {"env/final_angle_error_deg", "final deg"}, {"env/final_position_error_mm", "final mm"}})
        if (rec.contains(key)) {
            std::snprintf(buf, sizeof buf, "  %s %.3f", label.c_str(), rec[key].get<double>());
            line += buf;
        }
    std::snprintf(buf, sizeof buf, "  ETA %.0f s", eta);
    line += buf;
    if (progress) progress(line);
}

void Trainer::run(const std::function<bool()>& stop, const std::function<void(const std::string&)>& progress) {
    lockRun();
    std::unique_ptr<Distributed> dist;
    if (m_dist.enabled()) {
        if (m_config.worldSize != m_dist.worldSize)
            throw Error(m_dir + ": the run was started with --world-size " + std::to_string(m_config.worldSize) + "; resume it with " +
                        std::to_string(m_config.worldSize) + " ranks, not " + std::to_string(m_dist.worldSize));
        dist = std::make_unique<Distributed>(m_dist, configHash());
    } else if (m_config.worldSize != 1) {
        throw Error(m_dir + ": the run was started with --world-size " + std::to_string(m_config.worldSize) +
                    "; resume it with the same --world-size, --rank and --master on every rank");
    }
    Session s(m_config, m_dir, dist.get());
    s.refillReplay = m_refillReplay;
    s.buildPatientsAndEnvironments();
    s.buildAgents(m_resume, m_init);
    if (s.learnAfterStored > 0 && s.master() && progress)
        progress("the checkpoint's replay buffer is missing: collecting " + std::to_string(s.learnAfterStored) +
                 " steps with its policy before learning goes on");
    s.beginEpisodes();
    // Runs on past the step target to the end of the current episodes, so the final
    // checkpoint falls on an episode boundary (the only states a resume restarts from exactly).
    auto stopping = [&] {
        const bool local = stop && stop();
        return dist ? dist->anyOf(local) : local;
    };
    while ((s.envSteps < s.stepsTarget || !s.atBoundary) && !stopping()) {
        s.collectAndLearn();
        s.endEpisodes();
        s.log(progress);
    }
    // The latest weights, also after a stop between checkpoints (the checkpoint itself stays
    // at the last episode boundary).
    s.saveModel();
}

std::string Trainer::configHash() const {
    // FNV-1a of the run config as written: every rank must have been started with the same.
    uint64_t h = 1469598103934665603ull;
    for (unsigned char ch : m_config.toJson().dump()) h = (h ^ ch) * 1099511628211ull;
    char buf[24];
    std::snprintf(buf, sizeof buf, "%016llx", (unsigned long long)h);
    return buf;
}

} // namespace teesim::rl
