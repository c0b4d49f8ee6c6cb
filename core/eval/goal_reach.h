#pragma once
// How often the trainer's guidance reached each kind of goal on the validation split
// (docs/ARCHITECTURE.md §7): measured by `tee-cli calibrate` and recorded with the calibration,
// so that the trainer can say "guidance not available for this goal" where the policy does not
// lead a trainee there, instead of arrows that lead away.

#include "common/json_util.h"

#include <map>
#include <optional>
#include <string>

namespace teesim::eval {

struct EvalResult;

// Below this validation reached share the trainer shows no arrows for a goal.
inline constexpr double kGuidanceAvailableShare = 0.5;

// The keys of goals that are not a library view of the patient's own image.
inline constexpr const char* kTemplateGoalKey = "template";  // another patient's image of a view
inline constexpr const char* kRandomGoalKey = "random";      // a pose that is no library view (a saved pose)

struct GoalReach {
    struct Entry {
        int episodes = 0;
        double reached = 0;  // share of the episodes reached (where the autopilot would stop)
    };
    std::map<std::string, Entry> goals;  // library view id, kTemplateGoalKey or kRandomGoalKey
    std::string guidance;                // the guidance measured (the model's default)
    std::string cohort, split;
    int patients = 0, runs = 0;
    uint64_t seed = 0;

    // Whether the guidance is offered for a goal: every key that describes it measured at or
    // above kGuidanceAvailableShare (a key not measured does not count against it).
    bool available(const std::string& key) const;
    std::optional<double> share(const std::string& key) const;
    // The episodes of `policy` in `r` (goal types "bookmarks", "template" and "random"), by goal.
    static GoalReach fromEpisodes(const EvalResult& r, const std::string& policy);
    std::string markdown() const;
    void validate(const std::string& context = "GoalReach") const;
    Json toJson() const;
    static GoalReach fromJson(const Json& j, const std::string& context);
};

} // namespace teesim::eval
