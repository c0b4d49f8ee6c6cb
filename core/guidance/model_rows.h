#pragma once
// A trained model put to work in the evaluator (docs/ARCHITECTURE.md §6, §7): its rows (actor,
// critic search, hybrid; per-view baselines by goal view), its readings, the trainer's
// confidence meter and the trainer's whole guidance pipeline as an evaluation policy. Above
// core/rl and core/eval (eval takes policies as functions and never includes rl); used by
// tee-cli's eval, calibrate and navigate and by the tests. Free of libtorch.

#include "eval/evaluator.h"
#include "eval/goal_confidence.h"
#include "eval/guidance_choice.h"
#include "eval/guidance_forecast.h"
#include "probe/probe_state.h"
#include "rl/agent.h"
#include "rl/model_info.h"

#include <map>
#include <memory>
#include <mutex>
#include <optional>
#include <string>

namespace teesim::rl {
class CrlAgent;
}

namespace teesim::guidance {

// A model the evaluator's worker threads share, one call at a time.
struct SharedModel {
    std::shared_ptr<rl::Agent> agent;
    std::shared_ptr<std::mutex> mutex = std::make_shared<std::mutex>();
};

// Episodes as the model's training run had them: its action scale, observation size, episode
// length and simulator, and (with crossViewsFromModel: the user gave no --cross-views) cross
// goals between its start views.
void evaluateAsTrained(eval::EvalConfig& c, const rl::ModelInfo& model, bool crossViewsFromModel);

// The goal score from which `mode` takes the critic search's move for `model`
// (eval::searchFromScore with the model's calibration); the hybrid without a calibration is a
// usage error naming the remedy (`option`: the flag that asked for it).
double searchFromScoreOf(eval::GuidanceMode mode, const rl::ModelInfo& model, const std::string& option);
// The near score guideHybrid takes for `mode`'s suggestion (nearScore: the hybrid's).
double nearScoreOf(eval::GuidanceMode mode, double nearScore);
// A CRL model's reading, one call at a time.
eval::ReadingFn modelReading(const SharedModel& model, const std::shared_ptr<rl::CrlAgent>& crl, double near);

// Models as one evaluation policy: `byView` maps a goal view to its model ("" for every
// view: a goal-conditioned model). `mode`: the actor, the critic-guided action selection, or
// the hybrid of both (the search from goal score `nearScore` up). It acts for one episode
// (make) and for the evaluator's lockstep episodes at once (batch: one forward pass per model
// and step).
eval::NamedPolicy modelPolicy(const std::string& name, const std::map<std::string, SharedModel>& byView,
                              eval::GuidanceMode mode = eval::GuidanceMode::Actor, double nearScore = 0);
// The model's reading at an episode's start with the forecasts of its guidance from there (the
// trainer's "unsure" data): NamedPolicy::read for the calibration's actor. The forecast's
// figures are the image-only goal's (run to its end, as the trainer runs it without a pose);
// whether it reaches the goal comes from the one checked against the goal's pose (stopping
// there, as the trainer runs it for a goal with a pose).
void readWithForecast(eval::NamedPolicy& p, const SharedModel& model, const probe::ActionScale& step);
// The model as the trainer guides with it (eval/trainer_guidance.h): the observation rendered
// as the window renders it, `mode`'s suggestion with its forecast (computed again only where
// the probe leaves the forecast path), through the trainer's gating (no move while unsure,
// hold still at the goal); as the trainer's autopilot does, the episode ends where the probe
// first reaches the goal.
eval::NamedPolicy trainerPolicy(const std::string& name, const SharedModel& model, eval::GuidanceMode mode, double nearScore,
                                const std::optional<eval::GoalConfidence>& calibration, const probe::ActionScale& step);
// The trainer's goal-confidence meter of a calibrated CRL model, read the way the trainer
// reads it (the critic's goal score over the search's candidates); none for other models.
eval::MeterFn modelMeter(const SharedModel& model, const rl::ModelInfo& info);

} // namespace teesim::guidance
