// tee-cli calibrate: a policy's goal-confidence meter, default guidance and unsure rule.

#include "commands.h"

#include "cli_args.h"
#include "cli_common.h"
#include "cli_settings.h"
#include "common/error.h"
#include "common/json_util.h"
#include "guidance/calibration_fit.h"
#include "guidance/model_rows.h"
#include "rl/crl_agent.h"
#include "eval/evaluator.h"
#include "eval/goal_confidence.h"
#include "eval/guidance_choice.h"
#include "eval/guidance_forecast.h"
#include "eval/trainer_guidance.h"
#include <opencv2/imgproc.hpp>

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
#include <set>
#include <sstream>

namespace fs = std::filesystem;

namespace teesim::app {

using namespace guidance;  // the model's rows and calibration (core/guidance)

const char* const kCalibrateUsageTemplate =
    "usage: tee-cli calibrate --model PATH [--out PATH] [options]\n"
    "\n"
    "Calibrates the trainer's goal-confidence meter for a guidance policy: on the validation\n"
    "split, observations from each view's own pose to three times the training perturbation away\n"
    "are scored by the critic (its best score over the critic search's moves); the thresholds\n"
    "that best separate 'at the goal' (within 5 mm and 10 degrees), 'closer' (within 15 mm and\n"
    "30 degrees) and 'far' are written into the model file (atomically), with the confusion table\n"
    "printed. The observations include the trainer's starts: each goal seen from other views of the\n"
    "library, slightly perturbed.\n"
    "\n"
    "It also chooses the guidance the trainer and navigate use by default: on the same patients,\n"
    "--guidance-runs episodes per Patient goal and per ordered pair of the model's start views\n"
    "(view to view) with the actor, the critic search and their hybrid (the search where the new\n"
    "calibration says \"at the goal\", the actor elsewhere); the one that reaches the most goals\n"
    "(a tie: the lower angle error) is recorded beside the calibration. On the actor's view-to-view\n"
    "starts it fits the trainer's \"unsure\" rule for image-only goals: of the policy's signals there\n"
    "(the critic's scores of the best move, of holding still and of the actor's move; the end of the\n"
    "forecast of its guidance: score, image against the goal, settling), the one and its threshold\n"
    "that call at most 5 % of the starts the actor goes on to reach (at some step) unsure and the most\n"
    "of those it misses; and it measures the check goals with a pose get (the forecast does not reach\n"
    "the goal). Both are recorded with their figures. With --guidance-runs 0 the recorded rule is kept.\n"
    "\n"
    "Last, it measures where the default guidance leads: --reach-runs episodes per patient at every\n"
    "library view as a bookmark (starts around the view), at Template goals and at random reachable\n"
    "poses. The reached share per goal is recorded; the trainer shows \"guidance not available for\n"
    "this goal\" in place of arrows for a goal below 50 %.\n"
    "\n"
    "options:\n"
    "  --model PATH        the policy (crl-d, crl-b, crl-ba)\n"
    "  --out PATH          where to write the calibrated model [the model itself]\n"
    "@cohort\n"
    "@split\n"
    "@patients\n"
    "@samples\n"
    "  --guidance-runs N   episodes per patient and goal for the choice of the default guidance;\n"
    "                      0 keeps the model's recorded choice [1]\n"
    "  --reach-runs N      episodes per patient and goal for the reached shares; 0 keeps the\n"
    "                      model's recorded shares [1]\n"
    "  --reach-only        keep the model's calibration and default guidance; measure the reached\n"
    "                      shares only\n"
    "  --starts-csv PATH   also write the view-to-view starts the unsure rule is fitted on (one row\n"
    "                      each: the critic's scores, the forecast's, whether the actor reached)\n"
    "  --threads N         episodes in parallel [2]\n"
    "@seed\n";

std::string calibrateUsage() {
    static const std::string usage = withDeclaredOptions(kCalibrateUsageTemplate, [](const std::string& flag) {
        return usageLineOf(eval::CalibrationConfig::fields(), flag, eval::CalibrationConfig{});
    });
    return usage;
}


namespace {
// Where the default guidance (the trainer's for `recorded`) leads a trainee, per goal, printed.
eval::GoalReach reportGoalReach(const GoalModel& policy, const eval::CalibrationConfig& c, const eval::GoalConfidence& g,
                                const std::optional<eval::GuidanceChoice>& recorded, int runs, int threads,
                                const std::function<void(const std::string&)>& progress) {
    const eval::GuidanceMode mode = eval::defaultGuidanceMode(recorded);
    eval::GoalReach reach = measureGoalReach(policy, c, g, mode, runs, threads, progress);
    std::printf("\nwhere the default guidance reaches the goal (%s, on %s):\n\n%s", eval::guidanceModeName(mode), c.split.c_str(),
                reach.markdown().c_str());
    return reach;
}

// --reach-only: the model's calibration and default guidance kept, the reach table measured anew.
int measureReachOnly(const GoalModel& policy, const eval::CalibrationConfig& c, int reachRuns, int threads, const std::string& out,
                     const std::function<void(const std::string&)>& progress) {
    if (!policy.info.calibration) throw UsageError("--reach-only keeps the model's calibration, and this model has none: calibrate it first");
    if (reachRuns < 1) throw UsageError("--reach-only measures the reach table: --reach-runs must be 1 or more");
    eval::GoalConfidence g = *policy.info.calibration;
    g.reach = reportGoalReach(policy, c, g, policy.info.defaultGuidance, reachRuns, threads, progress);
    Json extra = policy.info.extra;
    extra[eval::kGoalConfidenceKey] = g.toJson();
    policy.agent->saveModel(out, extra);
    std::printf("reach table written to %s\n", out.c_str());
    return 0;
}
} // namespace

int cmdCalibrate(const std::vector<std::string>& argv) {
    std::set<std::string> options = {"model", "out", "guidance-runs", "reach-runs", "threads", "starts-csv"};
    addFlagNames(eval::CalibrationConfig::fields(), options);
    const app::Args args(argv, options, {"help", "reach-only"});
    if (args.has("help")) {
        std::cout << calibrateUsage();
        return 0;
    }
    if (!args.positional().empty()) throw UsageError("unexpected argument '" + args.positional().front() + "'");
    if (!args.has("model")) throw UsageError("calibrate needs --model MODEL");
    eval::CalibrationConfig c;
    applyFlags(args, eval::CalibrationConfig::fields(), c);
    const int guidanceRuns = int(args.getInt("guidance-runs", 1, 0, 1000));
    const int reachRuns = int(args.getInt("reach-runs", 1, 0, 1000));
    const int threads = int(args.getInt("threads", 2, 1, 64));
    try {
        c.validate();
    } catch (const Error& e) {
        throw UsageError(e.what());
    }
    const std::string modelPath = args.get("model"), out = args.get("out", modelPath);
    const GoalModel policy = loadGoalModel(modelPath);
    c.observationSize = policy.agent->config().observationSize;
    c.sim = policy.info.simulator;
    auto progress = [](const std::string& line) { std::fprintf(stderr, "%s\n", line.c_str()); };
    if (args.has("reach-only")) return measureReachOnly(policy, c, reachRuns, threads, out, progress);
    eval::GoalConfidence g = eval::calibrateGoalConfidence(
        c, [&](const cv::Mat& o, const cv::Mat& goal) { return policy.agent->guide(o.data, goal.data, true).goalScore; }, progress);
    Json extra = policy.info.extra;
    std::optional<eval::GuidanceChoice> choice = policy.info.defaultGuidance;
    if (guidanceRuns > 0) {
        eval::EvalResult episodes;
        choice = chooseDefaultGuidance(policy, c, g, guidanceRuns, threads, progress, &episodes);
        std::printf("\ndefault guidance: %s\n\n%s", choice->summary().c_str(), choice->markdown().c_str());
        extra[eval::kDefaultGuidanceKey] = choice->toJson();
        // The unsure rule, fitted on where the trainer's view-to-view starts lead the actor.
        std::printf("%s", fitTrainerUnsureRule(episodes, g, args.get("starts-csv", "")).c_str());
    } else if (policy.info.calibration) {
        g.unsureRule = policy.info.calibration->unsureRule;
    }
    if (reachRuns > 0) {
        g.reach = reportGoalReach(policy, c, g, choice, reachRuns, threads, progress);  // on the same patients
    } else if (policy.info.calibration) {
        g.reach = policy.info.calibration->reach;
    }
    extra[eval::kGoalConfidenceKey] = g.toJson();
    std::printf("\n%s", g.markdown().c_str());
    policy.agent->saveModel(out, extra);
    std::printf("calibration written to %s\n", out.c_str());
    return 0;
}

} // namespace teesim::app
