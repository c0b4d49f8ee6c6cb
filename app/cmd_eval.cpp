// tee-cli eval: the evaluation protocol.

#include "commands.h"

#include "cli_args.h"
#include "cli_common.h"
#include "cli_settings.h"
#include "common/error.h"
#include "common/json_util.h"
#include "guidance/calibration_fit.h"
#include "guidance/model_rows.h"
#include "anatomy/cohort.h"
#include "anatomy/nifti_io.h"
#include "anatomy/segmentation_export.h"
#include "anatomy/segmentation_import.h"
#include "anatomy/tissue_table.h"
#include "rl/agent.h"
#include "rl/crl_agent.h"
#include "rl/trainer.h"
#include "eval/evaluator.h"
#include "eval/goal_confidence.h"
#include "eval/guidance_choice.h"
#include "eval/guidance_forecast.h"
#include "eval/trainer_guidance.h"
#include "usim/benchmark.h"
#include "usim/image_io.h"
#include "usim/simulator.h"
#include "views/view_planner.h"
#include "common/digest.h"
#include "common/atomic_file.h"
#include "probe/probe_state.h"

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

namespace fs = std::filesystem;

namespace teesim::app {

using namespace guidance;  // the model's rows and calibration (core/guidance)

const char* const kEvalUsageTemplate =
    "usage: tee-cli eval [--model FILES] [--baselines FILES] --out DIR [options]\n"
    "\n"
    "Runs the evaluation protocol: for each test patient and goal, N episodes from random starts;\n"
    "prints mean +- std of the final angle and position errors as Markdown tables for the model\n"
    "and two trivial policies (stay still, uniformly random) on the same episodes; writes\n"
    "DIR/results.md, DIR/episodes.csv and error-distribution plots DIR/errors_<goals>_*.png.\n"
    "For a calibrated model (tee-cli calibrate) it also tables what the trainer's goal-confidence\n"
    "meter showed at each episode's first and last step (far, closer, at the goal, or unsure where the\n"
    "model's unsure rule reads no forecast; the trainer's forecast check is in the --as-trainer rows), and\n"
    "how often it said \"at the goal\" where the episode missed, or ended far (more than 15 mm or 30 deg\n"
    "off; episodes.csv: start_meter, end_meter).\n"
    "Every finished chunk of 32 episodes goes to DIR/journal.jsonl as it ends: --resume continues\n"
    "a stopped evaluation from there (the same command again, with --resume) and ends with the\n"
    "results of one that never stopped.\n"
    "\n"
    "options:\n"
    "  --resume            continue the evaluation whose journal is in DIR (none there: start it);\n"
    "                      refused, naming what differs, when its options (but --threads), the model\n"
    "                      files or the patients differ\n"
    "  --model FILES       comma-separated goal-conditioned model files (tee-cli train writes\n"
    "                      DIR/model.teemodel), one row each (named by file when more than one);\n"
    "                      without it (and without --baselines) only the trivial policies\n"
    "  --search            also evaluate the model with critic-guided action selection (best critic score\n"
    "                      among holding still and single-DOF moves of +-1/4, +-1/2, +-1 steps)\n"
    "  --guidance LIST     the model's rows, comma-separated: actor, search, hybrid (the critic search\n"
    "                      where the calibrated goal score says \"at the goal\", the actor elsewhere;\n"
    "                      needs a calibrated model) [actor; actor,search with --search]\n"
    "  --as-trainer        also two rows per guidance: \"... as the trainer\", the guidance as the trainer\n"
    "                      shows it (observations rendered as the window renders them, the trainer's\n"
    "                      gating: no move while the policy is unsure, hold still at the goal), the\n"
    "                      episode ending where the probe first reaches the goal, as the trainer's\n"
    "                      autopilot stops there; and \"... stopping at the goal\", the same policy\n"
    "                      ungated with that stop, so the two rows' difference is what the gating costs\n"
    "  --expert            also a row for the simulator's expert (the trainer's exact hint: it knows the\n"
    "                      goal's pose and reads no image), the reference for the policies\n"
    "  --baselines FILES   comma-separated per-view baseline models (sac, rl-tee; one per view); each\n"
    "                      kind becomes a row, evaluated on the goals of the views it has models for\n"
    "@cohort\n"
    "@split\n"
    "@patients\n"
    "@runs\n"
    "@goals\n"
    "                      cross: view to view, from near one view (+-2 mm / +-3 deg) to another view of\n"
    "                      the same patient, every ordered pair, ME 5CH as a goal only; a table per pair\n"
    "  --cross-views LIST  the views cross goals pair up [the model's training start views, else\n"
    "                      me_4ch,me_2ch,me_lax,me_av_sax]\n"
    "@cross-steps\n"
    "@goal-file\n"
    "  --episode-length N  steps per episode [the model's training episode length, else 50]\n"
    "  --cardiac-phase MODE the heart's phase in the images: still (the static patient), episode or\n"
    "                      step (random phases, drawn per episode or per step; the goal's its own),\n"
    "                      or one phase for all: ed, es or a number in [0, 1) [still]\n"
    "  --heart-keyframes N keyframes of each patient's beating heart [8]\n"
    "@threads\n"
    "@seed\n";

std::string evalUsage() {
    static const std::string usage = withDeclaredOptions(kEvalUsageTemplate, [](const std::string& flag) {
        return usageLineOf(eval::EvalConfig::fields(), flag, eval::EvalConfig{});
    });
    return usage;
}


namespace {

// The evaluation's options (but the models and the output): goals, patients, cross views.
eval::EvalConfig evalConfigOf(const app::Args& args) {
    eval::EvalConfig c;
    applyFlags(args, eval::EvalConfig::fields(), c);
    anatomy::Cohort::byName(c.cohort);
    anatomy::parseSplit(c.split);
    if (c.cohort == "laa" && !args.has("goals")) c.goalTypes = {"laa"};
    if (!c.goalFile.empty() && !std::count(c.goalTypes.begin(), c.goalTypes.end(), "custom"))
        throw UsageError("--goal-file is for --goals custom");
    // --cross-views by hand: its names become view ids, and its default is the model's (its usage
    // line is written out in the usage text).
    if (args.has("cross-views")) {
        c.crossViews.clear();
        const auto& catalogue = views::ViewCatalogue::defaultCatalogue();
        for (const auto& v : args.getList("cross-views")) {
            try {
                c.crossViews.push_back(catalogue.find(v).id);
            } catch (const Error& e) {
                throw UsageError(std::string("--cross-views: ") + e.what());
            }
        }
        if (std::count(c.crossViews.begin(), c.crossViews.end(), "me_5ch"))
            throw UsageError("--cross-views: me_5ch is a goal only (never a start: it is the unseen view)");
    }
    return c;
}

// The model's rows: its actor unless --guidance says otherwise, and the search with --search.
std::vector<eval::GuidanceMode> guidanceModesOf(const app::Args& args) {
    std::vector<eval::GuidanceMode> guidances;
    for (const auto& key : args.has("guidance") ? args.getList("guidance") : std::vector<std::string>{"actor"}) {
        try {
            const eval::GuidanceMode m = eval::guidanceModeFromKey(key);
            if (std::find(guidances.begin(), guidances.end(), m) != guidances.end()) throw UsageError("--guidance: " + key + " twice");
            guidances.push_back(m);
        } catch (const UsageError&) {
            throw;
        } catch (const Error& e) {
            throw UsageError(std::string("--guidance: ") + e.what());
        }
    }
    if (guidances.empty()) throw UsageError("--guidance needs at least one of actor, search, hybrid");
    if (args.has("search") && std::find(guidances.begin(), guidances.end(), eval::GuidanceMode::Search) == guidances.end())
        guidances.push_back(eval::GuidanceMode::Search);
    return guidances;
}

// results.md (the tables, under the warnings and the goals left out), episodes.csv and the plots.
void writeEvalResults(const eval::EvalResult& r, const std::vector<std::string>& warnings, const std::string& out) {
    std::string md = r.markdown();
    if (!r.skippedGoals.empty()) {
        std::string list;
        for (const auto& g : r.skippedGoals) list += (list.empty() ? "" : ", ") + g;
        md = "> Not evaluated (no ground-truth pose on this cohort's patients): " + list + ".\n\n" + md;
    }
    for (const auto& w : warnings) md = "> **Warning:** " + w + ".\n\n" + md;
    std::printf("\n%s", md.c_str());
    writeFileAtomic(out + "/results.md", md);
    writeFileAtomic(out + "/episodes.csv", r.csv());
    r.writePlots(out + "/errors_");
}

} // namespace

namespace {

// The models of one evaluation: each loaded once, known to the journal by the bytes loaded (a
// training run rewrites its model.teemodel: the same path may hold another model on --resume),
// and checked against the others (one action scale, observation size and simulator: they share
// the episodes). The first model's training run sets the episodes' environment.
struct EvalModels {
    EvalModels(eval::EvalConfig& config, bool crossViewsFromModel) : c(config), crossViewsFromModel(crossViewsFromModel) {}
    eval::EvalConfig& c;
    bool crossViewsFromModel;
    std::optional<probe::DofVector> actionScale;
    bool haveEnv = false;
    std::vector<std::string> warnings;  // models trained on another anatomy version
    Json modelFiles = Json::object();

    static Json fileDigest(const std::string& path) {
        std::ifstream in(path, std::ios::binary);
        const std::string bytes((std::istreambuf_iterator<char>(in)), {});
        return Json{{"file", fs::path(path).filename().string()}, {"bytes", bytes.size()}, {"digest", Digest().add(bytes.data(), bytes.size()).hex()}};
    }

    std::pair<std::shared_ptr<rl::Agent>, rl::ModelInfo> load(const std::string& path, const char* option) {
        rl::ModelInfo info;
        const Json digest = fileDigest(path);
        std::shared_ptr<rl::Agent> agent = rl::loadAgent(path, &info);
        if (fileDigest(path) != digest)
            throw Error(path + ": the file changed while it was read (is a training run writing it?); evaluate a copy of it");
        modelFiles[option].push_back(digest);
        if (info.actionScale) {
            if (actionScale && *actionScale != *info.actionScale)
                throw Error(path + ": trained with another action scale than the other models; they cannot share episodes");
            actionScale = info.actionScale;
        }
        // Observations rendered as in the model's training run (its simulator config); the
        // patients are this build's, so a model of another anatomy version gets a warning.
        const usim::SimulatorConfig& sim = info.simulator;
        if (const std::string w = info.anatomyWarning(); !w.empty()) {
            std::cerr << "tee-cli: warning: " << w << "\n";
            warnings.push_back(w);
        }
        if (!haveEnv) {
            evaluateAsTrained(c, info, crossViewsFromModel);
            haveEnv = true;
        } else if (agent->config().observationSize != c.env.observationSize) {
            throw Error(path + ": observation size " + std::to_string(agent->config().observationSize) + " differs from the other models'");
        } else if (sim.toJson() != c.sim.toJson()) {
            throw Error(path + ": trained with another simulator configuration than the other models (polar grid \"" +
                        sim.sector.polarGrid + "\" vs \"" + c.sim.sector.polarGrid + "\"); evaluate them apart");
        }
        return {agent, info};
    }
};

// A model of another anatomy version is marked in its rows too (beside the warning above the tables).
std::string marked(std::string name, const rl::ModelInfo& info) {
    const int v = info.anatomyVersion;
    return v == anatomy::kAnatomyVersion ? name : name + " (anatomy v" + std::to_string(v) + ")";
}

// The rows of --model: each model's guidances, and with --as-trainer each also as the trainer
// shows it and ungated but stopping at the goal.
void addModelRows(const app::Args& args, EvalModels& models, const std::vector<eval::GuidanceMode>& guidances,
                  std::vector<eval::NamedPolicy>& policies) {
    const eval::EvalConfig& c = models.c;
    const std::vector<std::string> paths = args.getList("model");
    if (paths.empty()) throw UsageError("--model needs a file");
    for (const auto& path : paths) {
        auto [agent, info] = models.load(path, "model");
        if (!agent->goalConditioned())
            throw UsageError(path + ": a per-view " + agent->config().preset + " model; pass it with --baselines");
        // Several models: each row names its file.
        const std::string name = marked(
            agent->config().preset + (paths.size() > 1 ? " [" + fs::path(path).stem().string() + "]" : std::string()), info);
        const SharedModel model{agent};
        const eval::MeterFn meter = modelMeter(model, info);
        for (const eval::GuidanceMode g : guidances) {
            if (g == eval::GuidanceMode::Actor) {
                policies.push_back(modelPolicy(name, {{"", model}}));
            } else {
                const double nearScore = searchFromScoreOf(g, info, "--guidance hybrid");
                policies.push_back(modelPolicy(name + " + " + eval::guidanceModeName(g), {{"", model}}, g, nearScore));
            }
            policies.back().meter = meter;
        }
        if (args.has("as-trainer")) {
            const std::optional<eval::GoalConfidence>& cal = info.calibration;
            for (const eval::GuidanceMode g : guidances) {
                const double nearScore = g == eval::GuidanceMode::Hybrid ? searchFromScoreOf(g, info, "--guidance hybrid") : 0;
                const std::string row = g == eval::GuidanceMode::Actor ? name : name + " + " + eval::guidanceModeName(g);
                // The same suggestions ungated but stopping at the goal: what the gating costs.
                policies.push_back(modelPolicy(row + " stopping at the goal", {{"", model}}, g, nearScore));
                policies.back().stopAtGoal = true;
                policies.back().meter = meter;
                policies.push_back(trainerPolicy(row + " as the trainer", model, g, nearScore, cal, c.env.actionScale));
                policies.back().meter = meter;
            }
        }
    }
}

// The rows of --baselines: one per kind, its models by goal view.
void addBaselineRows(const app::Args& args, EvalModels& models, std::vector<eval::NamedPolicy>& policies) {
    std::map<std::string, std::map<std::string, SharedModel>> byKind;  // kind -> view -> model
    std::vector<std::string> order;
    for (const auto& path : args.getList("baselines")) {
        auto [agent, info] = models.load(path, "baselines");
        const std::string kind = marked(agent->config().preset, info), view = info.view;
        if (agent->goalConditioned() || view.empty())
            throw UsageError(path + ": not a per-view baseline model (pass goal-conditioned models with --model)");
        if (byKind[kind].count(view)) throw UsageError(path + ": a second " + kind + " model for " + view);
        if (std::find(order.begin(), order.end(), kind) == order.end()) order.push_back(kind);
        byKind[kind][view] = SharedModel{agent};
    }
    for (const auto& kind : order) policies.push_back(modelPolicy(kind, byKind[kind]));
}

} // namespace

int cmdEval(const std::vector<std::string>& argv) {
    std::set<std::string> options = {"model",         "baselines",       "episode-length", "cardiac-phase",
                                     "heart-keyframes", "out", "cross-views",    "guidance"};
    addFlagNames(eval::EvalConfig::fields(), options);
    const app::Args args(argv, options, {"help", "search", "resume", "as-trainer", "expert"});
    if (args.has("help")) {
        std::cout << evalUsage();
        return 0;
    }
    if (!args.positional().empty()) throw UsageError("unexpected argument '" + args.positional().front() + "'");
    if (!args.has("out")) throw UsageError("eval needs --out DIR");
    eval::EvalConfig c = evalConfigOf(args);
    std::vector<eval::NamedPolicy> policies;
    rl::setTorchThreads(1);
    EvalModels models{c, !args.has("cross-views")};
    if ((args.has("search") || args.has("guidance") || args.has("as-trainer")) && !args.has("model"))
        throw UsageError("--search, --guidance and --as-trainer need --model");
    const std::vector<eval::GuidanceMode> guidances = guidanceModesOf(args);
    if (args.has("model")) addModelRows(args, models, guidances, policies);
    if (args.has("baselines")) addBaselineRows(args, models, policies);
    // The environment's --episode-length, --cardiac-phase and --heart-keyframes (of its flags the
    // ones eval takes), over the models' own; their usage lines are written out.
    applyFlags(args, env::EnvConfig::fields(), c.env);
    if (args.has("expert")) policies.push_back(eval::expertPolicy(c.env.actionScale));
    policies.push_back(eval::stayStillPolicy());
    policies.push_back(eval::randomPolicy());
    try {
        c.validate();
    } catch (const Error& e) {
        throw UsageError(e.what());
    }
    const std::string out = args.get("out");
    fs::create_directories(out);
    eval::EvalJournal journal{out + "/journal.jsonl", models.modelFiles, args.has("resume")};
    eval::EvalResult r;
    try {
        r = eval::evaluate(c, policies, [](const std::string& l) { std::printf("%s\n", l.c_str()); std::fflush(stdout); }, &journal);
    } catch (const eval::GoalTypeError& e) {
        throw UsageError(std::string(e.what()) + "; goal types: " + eval::goalTypeList());
    } catch (const eval::JournalMismatchError& e) {
        throw UsageError(e.what());
    }
    writeEvalResults(r, models.warnings, out);
    std::printf("\nwritten: %s/results.md, %s/episodes.csv, %s/errors_*.png\n", out.c_str(), out.c_str(), out.c_str());
    return 0;
}

} // namespace teesim::app
