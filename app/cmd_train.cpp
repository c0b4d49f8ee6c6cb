// tee-cli train: a policy trained headless.

#include "commands.h"

#include "cli_args.h"
#include "cli_common.h"
#include "cli_settings.h"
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
#include "views/view_catalogue.h"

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

const char* const kTrainUsageHead =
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
    "options:\n";

// The options in the order the usage lists them: the declared ones (rl/train_config.h,
// rl/agent_config.h) with their help and defaults; --preset and --init are the command's own.
const char* const kTrainOptionOrder[] = {"preset", "view", "cohort", "start-views", "split", "patients", "patient-window", "rotate-every",
                                          "steps", "envs", "threads", "batch", "gamma", "episode-length", "cross-goals", "random-goals",
                                          "random-starts", "template-goals", "horizon-factor", "cardiac-phase", "heart-keyframes", "extra-start-views", "extra-start-share", "extra-start-ramp", "twin-goals",
                                          "imitation-weight", "critic-actor-weight", "critic-actor-from", "imitation-until", "expert-share",
                                          "expert-share-until",
                                          "updates-per-step", "learning-starts", "replay", "log-every", "checkpoint-every", "device", "seed",
                                          "init", "learner-threads", "snapshot-every", "snapshot-from", "lr-decay-from", "lr-final"};

const char* const kTrainUsageTail =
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



// A declared option's usage line, from whichever table declares it.
std::string declaredOptionLine(const std::string& flag) {
    const rl::TrainConfig defaults;
    std::string line = usageLineOf(rl::TrainConfig::fields(), flag, defaults);
    if (line.empty()) line = usageLineOf(env::EnvConfig::fields(), flag, defaults.env);
    if (line.empty()) line = usageLineOf(rl::AgentConfig::fields(), flag, defaults.crl);
    return line;
}

std::string trainUsage() {
    static const std::string usage = [] {
        std::string u = kTrainUsageHead;
        for (const std::string flag : kTrainOptionOrder) {
            if (flag == "preset") u += "  --preset NAME       crl-d, crl-b, crl-ba; from the expert crl-il, crl-bc, crl-ilft;\n"
                                         "                      per-view sac or rl-tee [crl-ba]\n";
            else if (flag == "init") u += "  --init MODEL        start from a model's weights (fine-tuning)\n";
            else u += declaredOptionLine(flag);
        }
        u += "  --snapshot-every, --snapshot-from, --lr-decay-from and --lr-final may be given with --resume\n"
             "                      (the snapshots change nothing in the training; the decay while neither\n"
             "                      the run's decay nor the new one has started); other options given with\n"
             "                      --resume must equal the run's settings\n";
        return u + kTrainUsageTail;
    }();
    return usage;
}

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
    applyFlags(args, rl::TrainConfig::fields(), c);
    applyFlags(args, env::EnvConfig::fields(), c.env);
    applyFlags(args, rl::AgentConfig::fields(), c.crl);
    if (c.env.startViews == std::vector<std::string>{"all"}) {  // every library view but the held-out ME 5CH
        c.env.startViews.clear();
        for (const auto& v : views::ViewCatalogue::defaultCatalogue().views())
            if (v.id != "me_5ch") c.env.startViews.push_back(v.id);
    }
    anatomy::Cohort::byName(c.cohort);
    anatomy::parseSplit(c.split);
    if (args.has("lr-final") && c.lrDecayFromSteps == 0)
        throw UsageError("--lr-final is the final fraction of a learning-rate decay: give --lr-decay-from S too");
}

} // namespace

int cmdTrain(const std::vector<std::string>& argv) {
    std::set<std::string> options = {"preset", "init", "out", "resume", "world-size", "rank", "master", "master-port-file", "dist-timeout"};
    addFlagNames(rl::TrainConfig::fields(), options);
    addFlagNames(env::EnvConfig::fields(), options);
    addFlagNames(rl::AgentConfig::fields(), options);
    const app::Args args(argv, options, {"help", "refill-replay"});
    if (args.has("help")) {
        std::cout << trainUsage();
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
