#include "guidance/calibration_fit.h"
#include "guidance/model_rows.h"

#include "common/atomic_file.h"
#include "common/error.h"
#include "eval/guidance_forecast.h"
#include "eval/trainer_guidance.h"
#include "rl/crl_agent.h"

#include <algorithm>
#include <cstdio>
#include <limits>
#include <mutex>

namespace teesim::guidance {

GoalModel loadGoalModel(const std::string& modelPath) {
    const rl::ModelFile file = rl::ModelFile::read(modelPath);
    GoalModel p{rl::loadCrlAgent(file), file.info};
    if (const std::string w = p.info.anatomyWarning(); !w.empty()) std::fprintf(stderr, "warning: %s\n", w.c_str());
    return p;
}

namespace {
// The calibration's patients as an evaluation of `goalTypes`, `runs` episodes each, as trained.
eval::EvalConfig calibrationEpisodes(const GoalModel& policy, const eval::CalibrationConfig& c, int runs, int threads,
                                     std::vector<std::string> goalTypes) {
    eval::EvalConfig e;
    e.cohort = c.cohort;
    e.split = c.split;
    e.maxPatients = c.maxPatients;
    e.runs = runs;
    e.threads = threads;
    e.seed = c.seed;
    e.goalTypes = std::move(goalTypes);
    evaluateAsTrained(e, policy.info, true);
    return e;
}
} // namespace

eval::GuidanceChoice chooseDefaultGuidance(const GoalModel& policy, const eval::CalibrationConfig& c,
                                           const eval::GoalConfidence& calibration, int runs, int threads,
                                           const std::function<void(const std::string&)>& progress, eval::EvalResult* episodes) {
    eval::EvalConfig e = calibrationEpisodes(policy, c, runs, threads, eval::guidanceChoiceGoalTypes());
    const SharedModel model{policy.agent};
    const double near = eval::searchFromScore(eval::GuidanceMode::Hybrid, &calibration);
    eval::NamedPolicy actor = modelPolicy("actor", {{"", model}});
    readWithForecast(actor, model, e.env.actionScale);  // the unsure rule's data
    const eval::EvalResult r = eval::evaluate(e,
                                              {actor, modelPolicy("critic search", {{"", model}}, eval::GuidanceMode::Search),
                                               modelPolicy("hybrid", {{"", model}}, eval::GuidanceMode::Hybrid, near)},
                                              progress);
    eval::GuidanceChoice choice = eval::chooseGuidance(r, "actor", "critic search", "hybrid");
    if (episodes) *episodes = r;
    choice.cohort = e.cohort;
    choice.split = e.split;
    choice.runs = runs;
    choice.seed = e.seed;
    return choice;
}

eval::GoalReach measureGoalReach(const GoalModel& policy, const eval::CalibrationConfig& c, const eval::GoalConfidence& calibration,
                                 eval::GuidanceMode mode, int runs, int threads, const std::function<void(const std::string&)>& progress) {
    const eval::EvalConfig e = calibrationEpisodes(policy, c, runs, threads, {"bookmarks", "template", "random"});
    const SharedModel model{policy.agent};
    const std::string name = eval::guidanceModeName(mode);
    const eval::EvalResult r =
        eval::evaluate(e, {modelPolicy(name, {{"", model}}, mode, eval::searchFromScore(mode, &calibration))}, progress);
    eval::GoalReach g = eval::GoalReach::fromEpisodes(r, name);
    g.cohort = e.cohort;
    g.split = e.split;
    g.patients = e.maxPatients;
    g.runs = runs;
    g.seed = e.seed;
    return g;
}

std::string fitTrainerUnsureRule(const eval::EvalResult& episodes, eval::GoalConfidence& g, const std::string& csvPath) {
    std::string report;
    char line[512];
    std::vector<eval::UnsureSample> starts;
    // An episode is reached where the trainer's autopilot would have stopped: within the
    // success thresholds at some step (the raw episode may go on past the goal).
    std::string csv = "patient,start_view,view,reached_at_end,reached,goal_score,hold_score,actor_score,mean_score,forecast_score,"
                      "forecast_image_match,forecast_end_motion,forecast_reaches_goal,forecast_closest_mm,forecast_closest_deg\n";
    int poseFlagged[2] = {0, 0}, poseStarts[2] = {0, 0};  // [missed, reached]
    for (const auto& e : episodes.episodes) {
        if (e.policy != "actor" || e.goalType != "cross" || !e.startReading) continue;
        const bool reached = e.everReached();
        starts.push_back({*e.startReading, reached});
        const env::PolicyReading& x = *e.startReading;
        char row[512];
        std::snprintf(row, sizeof row, "%s,%s,%s,%d,%d,%.4f,%.4f,%.4f,%.4f,%.4f,%.4f,%.4f,%d,%.3f,%.3f\n", e.patient.c_str(),
                      e.startView.c_str(), e.view.c_str(), int(e.reached), int(reached), x.goalScore, x.holdScore, x.actorScore, x.meanScore,
                      x.forecastScore, x.forecastImageMatch, x.forecastEndMotion, x.forecastReachesGoal ? int(*x.forecastReachesGoal) : -1,
                      x.forecastClosestMm, x.forecastClosestDeg);
        csv += row;
        if (x.forecastReachesGoal) ++poseStarts[reached], poseFlagged[reached] += !*x.forecastReachesGoal;
    }
    if (!csvPath.empty()) writeFileAtomic(csvPath, csv);
    std::vector<eval::UnsureRule> candidates;
    try {
        g.unsureRule = eval::fitUnsureRule(starts, &candidates);
    } catch (const Error& e) {
        std::snprintf(line, sizeof line, "\nno unsure rule fitted (%s); the trainer calls scores below %.3f unsure\n", e.what(), g.unsureScore);
        return line;
    }
    if (poseStarts[0] > 0 && poseStarts[1] > 0) {
        g.unsureRule->poseCheckReachedUnsureShare = double(poseFlagged[1]) / poseStarts[1];
        g.unsureRule->poseCheckMissedUnsureShare = double(poseFlagged[0]) / poseStarts[0];
    }
    std::snprintf(line, sizeof line, "\nunsure rules compared on %zu view-to-view starts of the actor:\n", starts.size());
    report += line;
    for (const auto& r : candidates) report += "  " + r.summary() + "\n";
    report += "the trainer's unsure rule: " + g.unsureRule->summary() + "\n";
    return report;
}

} // namespace teesim::guidance
