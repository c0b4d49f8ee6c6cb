#pragma once
// What `tee-cli calibrate` computes beside the meter's bands (docs/ARCHITECTURE.md §7): the
// default guidance of a model and the trainer's unsure rule, fitted on the calibration's
// episodes. Free of libtorch.

#include "eval/evaluator.h"
#include "eval/goal_confidence.h"
#include "eval/guidance_choice.h"
#include "rl/model_info.h"

#include <functional>
#include <memory>
#include <string>

namespace teesim::rl {
class CrlAgent;
}

namespace teesim::guidance {

// A goal-conditioned model: its agent (weights only) and what its file says.
struct GoalModel {
    std::shared_ptr<rl::CrlAgent> agent;
    rl::ModelInfo info;
};
// Reads the model file once; a model of another anatomy version gets a warning on stderr.
// Throws teesim::Error naming the file for a per-view baseline or a bad file.
GoalModel loadGoalModel(const std::string& modelPath);

// The guidance the trainer uses by default for `policy`: its actor, its critic search and
// their hybrid (with `calibration`'s thresholds) on the calibration's patients, Patient goals
// and view to view, as trained (eval/guidance_choice.h).
// `episodes`: the episodes it ran (the unsure rule is fitted on the actor's view-to-view starts).
eval::GuidanceChoice chooseDefaultGuidance(const GoalModel& policy, const eval::CalibrationConfig& c,
                                           const eval::GoalConfidence& calibration, int runs, int threads,
                                           const std::function<void(const std::string&)>& progress, eval::EvalResult* episodes);

// How often `mode` (the model's default guidance, with `calibration`'s thresholds) reaches
// each kind of goal on the calibration's patients: every library view as a bookmark, Template
// goals and random reachable poses, `runs` episodes each (the trainer's "guidance not
// available for this goal" below eval::kGuidanceAvailableShare).
eval::GoalReach measureGoalReach(const GoalModel& policy, const eval::CalibrationConfig& c, const eval::GoalConfidence& calibration,
                                 eval::GuidanceMode mode, int runs, int threads, const std::function<void(const std::string&)>& progress);

// The trainer's unsure rule (eval/goal_confidence.h) fitted on the actor's view-to-view starts
// of `episodes` into `g`, with the forecast check's figures for goals with a pose; the starts
// also go to `csvPath` when given. Too few starts (or a policy that reaches all or none) keep
// the quantile rule. Returns the report: the rules compared and the one chosen, or why none was
// fitted.
std::string fitTrainerUnsureRule(const eval::EvalResult& episodes, eval::GoalConfidence& g, const std::string& csvPath);

} // namespace teesim::guidance
