#include "eval/goal_reach.h"

#include "common/error.h"
#include "eval/evaluator.h"

#include <cstdio>

namespace teesim::eval {

std::optional<double> GoalReach::share(const std::string& key) const {
    const auto it = goals.find(key);
    if (it == goals.end() || it->second.episodes == 0) return std::nullopt;
    return it->second.reached;
}

bool GoalReach::available(const std::string& key) const {
    const std::optional<double> s = share(key);
    return !s || *s >= kGuidanceAvailableShare;
}

GoalReach GoalReach::fromEpisodes(const EvalResult& r, const std::string& policy) {
    GoalReach g;
    g.guidance = policy;
    std::map<std::string, int> reached;
    for (const EpisodeRecord& e : r.episodes) {
        if (e.policy != policy) continue;
        std::string key;
        if (e.goalType == "bookmarks") key = e.view;
        else if (e.goalType == "template") key = kTemplateGoalKey;
        else if (e.goalType == "random") key = kRandomGoalKey;
        else continue;
        ++g.goals[key].episodes;
        reached[key] += e.everReached();
    }
    for (auto& [key, entry] : g.goals) entry.reached = double(reached[key]) / double(entry.episodes);
    return g;
}

std::string GoalReach::markdown() const {
    std::string md = "| goal | reached (" + guidance + ") | episodes | guidance offered |\n|---|---|---|---|\n";
    char line[256];
    for (const auto& [key, e] : goals) {
        std::snprintf(line, sizeof line, "| %s | %.0f %% | %d | %s |\n", key.c_str(), 100 * e.reached, e.episodes,
                      e.reached >= kGuidanceAvailableShare ? "yes" : "no: \"guidance not available for this goal\"");
        md += line;
    }
    return md;
}

void GoalReach::validate(const std::string& ctx) const {
    for (const auto& [key, e] : goals) {
        if (e.episodes < 1) throwFieldError(ctx, "goals", "'" + key + "' has no episodes");
        if (!(e.reached >= 0 && e.reached <= 1)) throwFieldError(ctx, "goals", "'" + key + "' has a reached share outside [0, 1]");
    }
    if (patients < 0 || runs < 0) throwFieldError(ctx, patients < 0 ? "patients" : "runs", "must be >= 0");
}

Json GoalReach::toJson() const {
    Json g = Json::object();
    for (const auto& [key, e] : goals) g[key] = {{"episodes", e.episodes}, {"reached", e.reached}};
    return {{"goals", g}, {"guidance", guidance}, {"cohort", cohort}, {"split", split}, {"patients", patients}, {"runs", runs}, {"seed", seed}};
}

GoalReach GoalReach::fromJson(const Json& j, const std::string& ctx) {
    if (!j.is_object()) throw Error(ctx + ": must be an object");
    GoalReach g;
    const Json goals = requireField<Json>(j, "goals", ctx);
    if (!goals.is_object()) throwFieldError(ctx, "goals", "must be an object");
    for (const auto& [key, e] : goals.items()) {
        const std::string at = ctx + ": goals: " + key;
        g.goals[key] = {requireField<int>(e, "episodes", at), requireField<double>(e, "reached", at)};
    }
    g.guidance = requireField<std::string>(j, "guidance", ctx);
    g.cohort = requireField<std::string>(j, "cohort", ctx);
    g.split = requireField<std::string>(j, "split", ctx);
    g.patients = requireField<int>(j, "patients", ctx);
    g.runs = requireField<int>(j, "runs", ctx);
    g.seed = requireField<uint64_t>(j, "seed", ctx);
    g.validate(ctx);
    return g;
}

} // namespace teesim::eval
