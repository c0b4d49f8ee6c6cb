// tee-cli train: a policy trained headless.

#include "commands.h"

#include "cli_args.h"
#include "cli_common.h"
#include "common/error.h"
#include "common/json_diff.h"
#include "common/json_util.h"
#include "anatomy/cohort.h"
#include "anatomy/nifti_io.h"
#include "anatomy/segmentation_export.h"
#include "anatomy/segmentation_import.h"
#include "anatomy/tissue_table.h"
#include "rl/agent.h"
#include "rl/crl_agent.h"
#include "rl/trainer.h"

#include <algorithm>
#include <cerrno>
#include <chrono>
#include <csignal>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <functional>
#include <iostream>
#include <map>
#include <mutex>
#include <optional>
#include <sstream>

namespace fs = std::filesystem;

namespace teesim::app {

const char* const kTrainUsage =
    "usage: tee-cli train --out DIR [options]\n"
    "       tee-cli train --resume DIR [--refill-replay] [--snapshot-every N] [--snapshot-from STEPS]\n"
    "                     [--lr-decay-from STEPS [--lr-final X]]\n"
    "\n"
    "Trains a goal-conditioned Contrastive RL policy, or a per-view baseline (--preset sac or rl-tee\n"
    "with --view: one model per view, started around that view and rewarded for moving towards it).\n"
    "Writes DIR/config.json, DIR/metrics.jsonl,\n"
    "DIR/learning_curve.png, DIR/checkpoint.teemodel + DIR/replay-<steps>.bin (atomic, at episode\n"
    "boundaries; the run ends on one) and DIR/model.teemodel (the policy alone, ~4 MB). Ctrl-C\n"
    "stops (the checkpoint stays at the last boundary); --resume continues exactly. A run folder\n"
    "moved to another machine without its replay-<steps>.bin (config.json, checkpoint.teemodel and\n"
    "metrics.jsonl suffice) resumes with --refill-replay: the replay is collected again with the\n"
    "checkpoint's policy before learning goes on (no longer bit-identical from there; the model\n"
    "records the step).\n"
    "\n"
    "options:\n"
    "  --preset NAME       crl-d, crl-b, crl-ba, sac or rl-tee [crl-ba]\n"
    "  --view NAME         the view a per-view baseline learns: me_4ch, me_2ch, me_lax or me_av_sax\n"
    "  --cohort NAME       default or laa [default]\n"
    "  --start-views LIST  comma-separated views episodes start (and goals lie) around; never me_5ch\n"
    "                      [me_4ch,me_2ch,me_lax,me_av_sax; plus me_laa for --cohort laa]\n"
    "  --split NAME        train, val or test [train]\n"
    "  --patients N        use the first N patients of the split [all]\n"
    "  --patient-window N  patients active at a time, rotating through all of them: one in, one out\n"
    "                      every --rotate-every steps (bounds memory: ~73 MB per built patient) [all]\n"
    "  --rotate-every N    environment steps between patient rotations [2000]\n"
    "  --steps N           environment steps [100000]\n"
    "  --envs N            parallel environments [8]\n"
    "  --threads N         environment worker threads [2]\n"
    "  --batch N           batch size (rows of the contrastive matrix) [256]\n"
    "  --gamma X           discount; CRL's positive goals lie Geom(1 - gamma) steps ahead [0.99]\n"
    "  --episode-length N  steps per episode [50]\n"
    "  --cross-goals X     share of episodes whose goal is another start view of the patient [0]\n"
    "  --random-goals X    share of episodes whose goal is a random reachable pose (never near ME 5CH) [0]\n"
    "  --random-starts X   share of episodes that start at a random reachable pose [0]\n"
    "  --extra-start-views LIST more views episodes start around (stations beyond the start views;\n"
    "                      never me_5ch), drawn for --extra-start-share of the view-started episodes;\n"
    "                      view-to-view and random goals range over both lists\n"
    "  --extra-start-share X share of the view-started episodes that start around an extra view [0]\n"
    "  --extra-start-ramp S a near-to-far curriculum: that share grows linearly from 0 over the first\n"
    "                      S steps [0: the whole share from the start]\n"
    "  --twin-goals X      share of CRL training rows whose positive goal is seen in another of the\n"
    "                      active patients, at the same offset from the same library view (for goal\n"
    "                      images of another patient, as Template goals are; renders each step twice) [0]\n"
    "  --updates-per-step X learner updates per environment step [0.125]\n"
    "  --learning-starts N random-action steps before learning [2000]\n"
    "  --replay N          replay capacity in steps [50000]\n"
    "  --log-every N       progress / metrics interval in steps [2000]\n"
    "  --checkpoint-every N checkpoint interval in steps [20000]\n"
    "  --device NAME       cpu or cuda [cpu]\n"
    "  --seed N            run seed [1]\n"
    "  --init MODEL        start from a model's weights (fine-tuning)\n"
    "  --learner-threads N libtorch threads of the learner [2]\n"
    "  --snapshot-every N  also keep the policy every N steps (at the next episode boundary) as\n"
    "                      DIR/snapshots/model-<steps>.teemodel, for `tee-cli average` [0: none]\n"
    "  --snapshot-from S   the first snapshot at or after step S [0]. Both may be given with\n"
    "                      --resume (they change nothing in the training)\n"
    "  --lr-decay-from S   from step S the critic's and actor's learning rates fall linearly to\n"
    "                      --lr-final times their value at --steps [0: constant rates]\n"
    "  --lr-final X        the rates' final fraction, in (0, 1] [0.1]. Both may be given with\n"
    "                      --resume while neither the run's decay nor the new one has started;\n"
    "                      other options given with --resume must equal the run's settings\n"
    "\n"
    "data-parallel training (c10d, Gloo): start one process per rank, same options on each\n"
    "  --world-size N      ranks in the run [1; else WORLD_SIZE]\n"
    "  --rank R            this process, 0..N-1; rank 0 is the master and writes the run's files [RANK]\n"
    "  --master HOST:PORT  rank 0's address [MASTER_ADDR:MASTER_PORT, else 127.0.0.1:29500]\n"
    "  --master-port-file FILE rank 0 writes the port it listens on to FILE; with --master HOST:0 it\n"
    "                      listens on a port the system picks and the others read it there\n"
    "  --dist-timeout S    rendezvous and collective timeout; a rank that dies or never joins\n"
    "                      stops the others within it, naming the rank [300]\n"
    "  --steps counts the run's steps over all ranks; rank r trains on patients r, r+N, ...\n";


namespace {

// --world-size N --rank R --master HOST:PORT [--dist-timeout S]; without them torchrun's
// WORLD_SIZE, RANK, MASTER_ADDR and MASTER_PORT.
rl::DistConfig distConfigOf(const app::Args& args) {
    rl::DistConfig d = rl::DistConfig::fromEnvironment();
    if (args.has("world-size")) d.worldSize = int(args.getInt("world-size", 1, -1000000, 1000000));
    if (args.has("rank")) d.rank = int(args.getInt("rank", 0, -1000000, 1000000));
    if (args.has("master")) {
        const std::string m = args.get("master");
        const auto colon = m.rfind(':');
        if (colon == std::string::npos || colon == 0 || colon + 1 == m.size())
            throw UsageError("--master must be HOST:PORT (got '" + m + "')");
        d.masterAddr = m.substr(0, colon);
        try {
            size_t used = 0;
            d.masterPort = std::stoi(m.substr(colon + 1), &used);
            if (used != m.size() - colon - 1) throw std::invalid_argument(m);
        } catch (const std::exception&) {
            throw UsageError("--master must be HOST:PORT with a numeric port (got '" + m + "')");
        }
    }
    d.portFile = args.get("master-port-file", d.portFile);
    d.timeoutS = args.getDouble("dist-timeout", d.timeoutS);
    d.validate();
    return d;
}

// The run options of `train` applied on top of `c`: an option not given keeps c's value.
void applyTrainOptions(const app::Args& args, rl::TrainConfig& c) {
    if (args.has("preset")) {
        try {
            c.crl = rl::AgentConfig::fromPreset(args.get("preset"));
        } catch (const Error& e) {
            throw UsageError(e.what());
        }
    }
    c.view = args.get("view", c.view);
    c.cohort = args.get("cohort", c.cohort);
    anatomy::Cohort::byName(c.cohort);
    c.split = args.get("split", c.split);
    anatomy::parseSplit(c.split);
    if (args.has("start-views")) c.env.startViews = args.getList("start-views");
    c.maxPatients = int(args.getInt("patients", c.maxPatients, 0, 100000));
    c.patientWindow = int(args.getInt("patient-window", c.patientWindow, 0, 100000));
    c.rotateEverySteps = args.getInt("rotate-every", c.rotateEverySteps, 1, 1L << 40);
    c.totalSteps = args.getInt("steps", c.totalSteps, 1, 1L << 40);
    c.numEnvs = int(args.getInt("envs", c.numEnvs, 1, 256));
    c.threads = int(args.getInt("threads", c.threads, 1, 64));
    c.crl.batchSize = int(args.getInt("batch", c.crl.batchSize, 2, 65536));
    c.crl.gamma = args.getDouble("gamma", c.crl.gamma);
    c.env.episodeLength = int(args.getInt("episode-length", c.env.episodeLength, 2, 100000));
    c.env.crossViewGoalShare = args.getDouble("cross-goals", c.env.crossViewGoalShare);
    c.env.randomGoalShare = args.getDouble("random-goals", c.env.randomGoalShare);
    c.env.randomStartShare = args.getDouble("random-starts", c.env.randomStartShare);
    if (args.has("extra-start-views")) c.env.extraStartViews = args.getList("extra-start-views");
    c.env.extraStartShare = args.getDouble("extra-start-share", c.env.extraStartShare);
    c.extraStartRampSteps = args.getInt("extra-start-ramp", c.extraStartRampSteps, 0, 1L << 40);
    c.crl.twinGoalShare = args.getDouble("twin-goals", c.crl.twinGoalShare);
    c.updatesPerStep = args.getDouble("updates-per-step", c.updatesPerStep);
    c.learningStarts = args.getInt("learning-starts", c.learningStarts, 0, 1L << 40);
    c.replayCapacity = size_t(args.getInt("replay", long(c.replayCapacity), 2, 1L << 32));
    c.logEverySteps = args.getInt("log-every", c.logEverySteps, 1, 1L << 40);
    c.checkpointEverySteps = args.getInt("checkpoint-every", c.checkpointEverySteps, 1, 1L << 40);
    c.device = args.get("device", c.device);
    c.seed = uint64_t(args.getInt("seed", long(c.seed), 0, 1L << 62));
    c.learnerThreads = int(args.getInt("learner-threads", c.learnerThreads, 1, 64));
    c.snapshotEverySteps = args.getInt("snapshot-every", c.snapshotEverySteps, 0, 1L << 40);
    c.snapshotFromSteps = args.getInt("snapshot-from", c.snapshotFromSteps, 0, 1L << 40);
    c.lrDecayFromSteps = args.getInt("lr-decay-from", c.lrDecayFromSteps, 0, 1L << 40);
    c.lrFinalFraction = args.getDouble("lr-final", c.lrFinalFraction);
    if (args.has("lr-final") && c.lrDecayFromSteps == 0)
        throw UsageError("--lr-final is the final fraction of a learning-rate decay: give --lr-decay-from S too");
}

} // namespace

int cmdTrain(const std::vector<std::string>& argv) {
    const app::Args args(argv, {"preset", "view", "start-views", "cohort", "split", "patients", "steps", "envs", "threads", "batch", "gamma", "episode-length",
                                "cross-goals", "random-goals", "random-starts", "extra-start-views", "extra-start-share",
                                "extra-start-ramp", "twin-goals", "patient-window", "rotate-every", "updates-per-step", "learning-starts", "replay", "log-every", "checkpoint-every", "device",
                                "seed", "init", "out", "resume", "learner-threads", "snapshot-every", "snapshot-from", "world-size", "rank", "master",
                                "master-port-file", "dist-timeout", "lr-decay-from", "lr-final"},
                         {"help", "refill-replay"});
    if (args.has("help")) {
        std::cout << kTrainUsage;
        return 0;
    }
    if (!args.positional().empty()) throw UsageError("unexpected argument '" + args.positional().front() + "'");
    std::signal(SIGINT, [](int) { g_stop = 1; });
    std::signal(SIGTERM, [](int) { g_stop = 1; });
    auto print = [](const std::string& line) { std::printf("%s\n", line.c_str()); std::fflush(stdout); };
    const rl::DistConfig dist = distConfigOf(args);
    if (args.has("resume")) {
        if (args.has("out")) throw UsageError("give either --out (new run) or --resume (continue a run)");
        if (args.has("init")) throw UsageError("--init starts a new run from a model's weights; it does not go with --resume");
        rl::Trainer t = rl::Trainer::resume(args.get("resume"), args.has("refill-replay"));
        t.setDistributed(dist);
        // A resumed run keeps its settings (DIR/config.json): the run options may be given
        // again (the command that started it, with --resume for --out) but not changed; only
        // the snapshots may.
        rl::TrainConfig asked = t.config();
        applyTrainOptions(args, asked);
        const std::string changed =
            describeDifferences(rl::TrainConfig::trainingPart(t.config().toJson()), rl::TrainConfig::trainingPart(asked.toJson()));
        if (!changed.empty()) {
            throw UsageError("--resume keeps the run's settings (" + args.get("resume") + "/config.json), and the options given would change " +
                             changed + "; only --snapshot-every, --snapshot-from, --lr-decay-from and --lr-final may change on --resume");
        }
        // Everything checked before anything is written: a refused resume leaves config.json as it was.
        try {
            asked.validate();
        } catch (const Error& e) {
            throw UsageError(e.what());
        }
        try {
            t.setLrDecay(asked.lrDecayFromSteps, asked.lrFinalFraction);  // refuses a decay that would have started
        } catch (const Error& e) {
            throw UsageError(args.get("resume") + ": " + e.what());
        }
        if (asked.snapshotEverySteps != t.config().snapshotEverySteps || asked.snapshotFromSteps != t.config().snapshotFromSteps)
            t.setSnapshots(asked.snapshotEverySteps, asked.snapshotFromSteps);
        if (dist.rank == 0) std::printf("resuming %s\n%s\n", args.get("resume").c_str(), ompWaitPolicyDescription().c_str());
        t.run([] { return g_stop != 0; }, print);
        return 0;
    }
    if (!args.has("out")) throw UsageError("train needs --out DIR (or --resume DIR)");
    if (args.has("refill-replay")) throw UsageError("--refill-replay goes with --resume DIR");
    rl::TrainConfig c;
    applyTrainOptions(args, c);
    if (!args.has("start-views") && c.cohort == "laa") {
        // Fine-tuning on the LAA cohort: the LAA view joins the standard start views.
        c.env.startViews.push_back("me_laa");
    }
    c.worldSize = dist.worldSize;
    try {
        c.validate();
    } catch (const Error& e) {
        throw UsageError(e.what());
    }
    rl::Trainer t(c, args.get("out"), args.get("init", ""));
    t.setDistributed(dist);
    if (dist.rank == 0)
        std::printf("training %s%s on %s/%s, %lld steps, %d environments -> %s\n", c.crl.preset.c_str(),
                c.view.empty() ? "" : (" for " + c.view).c_str(), c.cohort.c_str(), c.split.c_str(), (long long)c.totalSteps,
                c.numEnvs, args.get("out").c_str());
    if (dist.rank == 0) std::printf("%s\n", ompWaitPolicyDescription().c_str());
    std::fflush(stdout);
    t.run([] { return g_stop != 0; }, print);
    return 0;
}

} // namespace teesim::app
