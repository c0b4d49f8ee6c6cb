#pragma once
// Which of a goal-conditioned policy's ways of guiding the trainer and `tee-cli navigate` use
// by default: its actor (one 5-DOF action), the critic's search over single-DOF moves
// (rl::CrlAgent::guide), or the hybrid of the two (the search where the calibrated goal score
// says the goal is near, the actor elsewhere). Chosen by `tee-cli calibrate` on validation
// episodes (Patient goals and view to view, the goals a trainee picks) and recorded in the
// model file: the one that reaches more goals wins, a tie (within kGuidanceTieShare) goes to
// the lower mean angle error.

#include "common/json_util.h"
#include "eval/evaluator.h"
#include "eval/goal_confidence.h"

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

enum class GuidanceMode { Actor, Search, Hybrid };
// "actor", "critic search", "hybrid": as people read it (and the calibration's rows).
const char* guidanceModeName(GuidanceMode mode);
// "actor", "search", "hybrid": as model files record it.
const char* guidanceModeKey(GuidanceMode mode);
// Throws teesim::Error naming the valid keys.
GuidanceMode guidanceModeFromKey(const std::string& key);
// The goal score from which the hybrid takes the critic search's move: the calibration's
// "at the goal" threshold (within 5 mm and 10 degrees), where the search's single-DOF moves
// of at most one step finish the approach; farther out the actor makes the long manoeuvres.
// (From the "closer" threshold instead, 15 mm and 30 degrees, the shipped model's hybrid
// reached fewer validation goals on the standard views: the model card, models/README.md.)
inline double hybridNearScore(const GoalConfidence& calibration) { return calibration.atGoalScore; }
// The goal score from which a guidance takes the critic search's move (the nearScore of
// rl::CrlAgent::guideHybrid): never for the actor, always for the search, from
// hybridNearScore for the hybrid. Throws teesim::Error for the hybrid without a calibration.
double searchFromScore(GuidanceMode mode, const GoalConfidence* calibration);

struct GuidanceChoice {
    GuidanceMode mode = GuidanceMode::Search;
    GuidanceScore actor, critic;
    std::optional<GuidanceScore> hybrid;  // absent in the records of models calibrated before the hybrid
    // What it was measured on.
    std::string cohort, split;
    int patients = 0, runs = 0;
    uint64_t seed = 0;
    const char* modeName() const { return guidanceModeName(mode); }
    // One line for people: "hybrid (validation: 72 % of goals reached vs 67 % with the actor,
    // 62 % with the critic search)".
    std::string summary() const;
    std::string markdown() const;
    Json toJson() const;
    // Throws teesim::Error naming `context` and the field for a malformed record.
    static GuidanceChoice fromJson(const Json& j, const std::string& context);
};

// Scores the episodes of the named policies (every goal type in `result`) and chooses; no
// hybridName: between the actor and the search only. Throws teesim::Error when one has no
// episodes.
GuidanceChoice chooseGuidance(const EvalResult& result, const std::string& actorName, const std::string& searchName,
                              const std::string& hybridName = "");

// The choice a model file records (its header extra), if any; throws teesim::Error naming
// `context` for a malformed record.
std::optional<GuidanceChoice> recordedGuidance(const Json& extra, const std::string& context);
// The guidance the trainer and navigate use for a model: its recorded choice, else the critic search.
GuidanceMode defaultGuidanceMode(const std::optional<GuidanceChoice>& recorded);

} // namespace teesim::eval
