// The evaluation's configuration: its declared fields (common/settings.h) and the rules between
// them.

#include "eval/evaluator.h"

#include "common/error.h"

#include <algorithm>

namespace teesim::eval {

const settings::Table<EvalConfig>& EvalConfig::fields() {
    using settings::between, settings::any;
    using C = EvalConfig;
    constexpr double kMaxPatients = 100000, kMaxRuns = 10000, kMaxSteps = 100000, kMaxThreads = 64;
    static const settings::Table<C> table = {
        {"cohort", &C::cohort, any(), "", "default or laa", "cohort", "NAME"},
        {"split", &C::split, any(), "", "train, val or test", "split", "NAME"},
        {"patients", &C::maxPatients, between(0, kMaxPatients), "patients", "the first N patients of the split", "patients", "N", "all"},
        {"runs", &C::runs, between(1, kMaxRuns), "episodes", "episodes per patient and goal", "runs", "N"},
        {"goals", &C::goalTypes, any(), "", "comma-separated: patient, 5ch, template, laa, cross, bookmarks (every library\n"
         "view, starts around it), random (random reachable poses), custom", "goals", "LIST",
         "patient,5ch,template; laa for --cohort laa"},
        {"cross_views", &C::crossViews, any(), "", "the views view-to-view goals pair up"},
        {"cross_goal_only", &C::crossGoalOnly, any(), "", "views that are view-to-view goals only, never starts"},
        {"cross_steps", &C::crossSteps, between(1, kMaxSteps), "steps", "steps per cross episode", "cross-steps", "N"},
        {"template_patient", &C::templatePatient, any(), "", "the template goals' patient (\"\": the first validation patient)"},
        {"goal_file", &C::goalFile, any(), "",
         "the goals for --goals custom: a goals file of the trainer's \"Save as goal\"\n"
         "(~/.local/share/tee-trainer/goals/goals.json); goals with a pose, each on its\n"
         "own patient, episodes from starts around it; image-only goals are listed, not run;\n"
         "bookmarks at library views (tee-cli goals) are tabled per view, the goal's name\n"
         "in episodes.csv's start_view",
         "goal-file", "PATH", ""},
        {"threads", &C::threads, between(1, kMaxThreads), "threads", "episodes in parallel", "threads", "N", nullptr, /*resumable=*/true},
        {"seed", &C::seed, between(0, double(int64_t(1) << 62)), "", "the episodes' seed (the same episodes for every policy)", "seed", "N"},
    };
    return table;
}

void EvalConfig::validate() const {
    settings::validate(*this, fields(), "EvalConfig");
    if (goalTypes.empty()) throw Error("EvalConfig: no goal types");
    for (const auto& g : goalTypes)
        if (std::find(goalTypeNames().begin(), goalTypeNames().end(), g) == goalTypeNames().end())
            throw Error("EvalConfig: unknown goal type '" + g + "' (expected " + goalTypeList() + ")");
    if (std::count(goalTypes.begin(), goalTypes.end(), "custom") && goalFile.empty())
        throw Error("EvalConfig: goal type 'custom' needs a goals file (--goal-file)");
    if (std::count(goalTypes.begin(), goalTypes.end(), "cross") && crossViews.size() < 2)
        throw Error("EvalConfig: field 'cross_views' needs two views or more for view-to-view goals");
    for (int d = 0; d < probe::kDof; ++d)
        if (!(crossStartPerturbation[d] >= 0)) throw Error("EvalConfig: field 'crossStartPerturbation' must be >= 0");
    env.validate();
}

} // namespace teesim::eval
