#pragma once
// Which of a goal-conditioned policy's two ways of guiding the trainer and `tee-cli navigate`
// use by default: its actor (one 5-DOF action), or the critic's search over single-DOF moves
// (rl::CrlAgent::guide). Chosen by `tee-cli calibrate` on validation episodes (Patient goals
// and view to view, the goals a trainee picks) and recorded in the model file: the one that
// reaches more goals wins, a tie (within kGuidanceTieShare) goes to the lower mean angle error.

#include "common/json_util.h"
#include "eval/evaluator.h"

#include <optional>
#include <string>

namespace teesim::eval {

// The key of the choice in a model file's header extra.
constexpr const char* kDefaultGuidanceKey = "default_guidance";
// Reached shares closer than this are a tie (one episode in a hundred).
constexpr double kGuidanceTieShare = 0.01;
// The goal types the choice is made on.
inline const std::vector<std::string>& guidanceChoiceGoalTypes() {
    static const std::vector<std::string> types = {"patient", "cross"};
    return types;
}

struct GuidanceScore {
    double reached = 0;      // share of episodes ending within the reached thresholds
    double angleDeg = 0;     // mean final angle error
    double positionMm = 0;   // mean final position error
    int episodes = 0;
};

struct GuidanceChoice {
    bool search = true;      // true: the critic's search; false: the actor
    GuidanceScore actor, critic;
    // What it was measured on.
    std::string cohort, split;
    int patients = 0, runs = 0;
    uint64_t seed = 0;
    const char* modeName() const { return search ? "critic search" : "actor"; }
    // One line for people: "critic search (validation: 72 % vs 65 % of goals reached)".
    std::string summary() const;
    std::string markdown() const;
    Json toJson() const;
    // Throws teesim::Error naming `context` and the field for a malformed record.
    static GuidanceChoice fromJson(const Json& j, const std::string& context);
};

// Scores the episodes of the two named policies (every goal type in `result`) and chooses.
// Throws teesim::Error when either has no episodes.
GuidanceChoice chooseGuidance(const EvalResult& result, const std::string& actorName, const std::string& searchName);

// The choice a model file records (its header extra), if any; throws teesim::Error naming
// `context` for a malformed record.
std::optional<GuidanceChoice> recordedGuidance(const Json& extra, const std::string& context);

} // namespace teesim::eval
