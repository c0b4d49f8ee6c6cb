// The environment's configuration: its declared fields (common/settings.h) and the rules the
// table cannot say (the per-DOF arrays, the view lists, the shares between them).

#include "env/navigation_env.h"

#include "anatomy/cardiac_cycle.h"
#include "common/error.h"

#include <cstdio>
#include <set>

namespace teesim::env {

namespace {
constexpr double kMaxEpisodeSteps = 100000;
constexpr double kMinObservationPx = 64, kMaxObservationPx = 512;
constexpr double kShareTolerance = 1e-12;  // two shares' sum may exceed 1 by rounding only

// Each of the five numbers of a per-DOF array (JSON key `key`) in `range`.
void checkDofArray(const std::string& context, const char* key, const std::array<double, probe::ProbeState::kDof>& values,
                   const settings::Range& range) {
    for (size_t i = 0; i < values.size(); ++i) {
        if (range.contains(values[i])) continue;
        char value[32];
        std::snprintf(value, sizeof value, "%g", values[i]);
        throwFieldError(context, key, std::string("entry ") + std::to_string(i) + " (" + probe::dofNames()[i] + ") is " + value + ", outside " +
                                          range.text(false));
    }
}
} // namespace

const settings::Table<EnvConfig>& EnvConfig::fields() {
    using settings::between, settings::above, settings::any;
    using E = EnvConfig;
    static const settings::Table<E> table = {
        {"start_views", &E::startViews, any(), "",
         "comma-separated views episodes start (and goals lie) around, or all (every\n"
         "library view but me_5ch); never me_5ch", "start-views", "LIST",
         "me_4ch,me_2ch,me_lax,me_av_sax; plus me_laa for --cohort laa"},
        {"episode_length", &E::episodeLength, between(1, kMaxEpisodeSteps), "steps", "steps per episode", "episode-length", "N"},
        {"cross_view_goal_share", &E::crossViewGoalShare, between(0, 1), "",
         "share of episodes whose goal is another start view of the patient", "cross-goals", "X"},
        {"random_goal_share", &E::randomGoalShare, between(0, 1), "",
         "share of episodes whose goal is a random reachable pose (never near ME 5CH)", "random-goals", "X"},
        {"random_start_share", &E::randomStartShare, between(0, 1), "", "share of episodes that start at a random reachable pose",
         "random-starts", "X"},
        {"extra_start_views", &E::extraStartViews, any(), "",
         "more views episodes start around (stations beyond the start views;\n"
         "never me_5ch), drawn for --extra-start-share of the view-started episodes;\n"
         "view-to-view and random goals range over both lists",
         "extra-start-views", "LIST", ""},
        {"extra_start_share", &E::extraStartShare, between(0, 1), "", "share of the view-started episodes that start around an extra view",
         "extra-start-share", "X"},
        {"template_goal_share", &E::templateGoalShare, between(0, 1), "",
         "share of episodes whose goal is another start view as another patient shows it", "template-goals", "X", nullptr, false,
         /*omitWhenDefault=*/true},
        {"horizon_factor", &E::horizonFactor, between(0, 100), "",
         "episodes last this many times the expert's moves to the goal, at least\n"
         "--episode-length (0: every episode --episode-length steps)",
         "horizon-factor", "X", nullptr, false, /*omitWhenDefault=*/true},
        {"cardiac_phase", &E::cardiacPhase, any(), "",
         "the heart's phase in the images: still (the static patient), episode (a\n"
         "random phase per episode, the goal's its own), step (a random phase per\n"
         "step), or one phase for all: ed, es or a number in [0, 1)",
         "cardiac-phase", "MODE", nullptr, false, /*omitWhenDefault=*/true},
        {"heart_keyframes", &E::heartKeyframes, between(usim::kMinHeartKeyframes, usim::kMaxHeartKeyframes), "",
         "keyframes of each patient's beating heart (--cardiac-phase but still)", "heart-keyframes", "N", nullptr, false,
         /*omitWhenDefault=*/true},
        {"success_position_mm", &E::successPositionMm, above(0), "mm", "a goal is reached within this distance"},
        {"success_angle_deg", &E::successAngleDeg, above(0), "deg", "and within this angle"},
        {"goal_at_view", &E::goalAtView, settings::any(), "", "the goal is the start view's own pose (per-view baselines)"},
    };
    return table;
}

void EnvConfig::validate(const std::string& context) const {
    // The observation size is the agent's (its observation_size), not a field of the table.
    static const settings::Field<EnvConfig> observationField{"observation_size", &EnvConfig::observationSize,
                                                             settings::between(kMinObservationPx, kMaxObservationPx), "px",
                                                             "side of the square observation"};
    settings::checkRange(*this, observationField, context);
    settings::validate(*this, fields(), context);
    auto bad = [&](const std::string& what) { throw Error(context + ": " + what); };
    if (startViews.empty()) bad("field 'start_views' must name at least one view");
    checkDofArray(context, "start_perturbation", startPerturbation.toArray(), settings::atLeast(0));
    checkDofArray(context, "goal_perturbation", goalPerturbation.toArray(), settings::atLeast(0));
    checkDofArray(context, "action_scale", actionScale.toArray(), settings::above(0));
    if (crossViewGoalShare + randomGoalShare + templateGoalShare > 1 + kShareTolerance)
        bad("fields 'cross_view_goal_share' + 'random_goal_share' + 'template_goal_share' must be at most 1");
    if (templateGoalShare > 0 && allStartViews().size() < 2) bad("field 'template_goal_share' needs two start views or more");
    if (crossViewGoalShare > 0 && allStartViews().size() < 2) bad("field 'cross_view_goal_share' needs two start views or more");
    if (extraStartShare > 0 && extraStartViews.empty()) bad("field 'extra_start_share' needs extra_start_views");
    if (cardiacPhase != "still" && cardiacPhase != "episode" && cardiacPhase != "step") {
        try {
            anatomy::CardiacCycle().phaseOfText(cardiacPhase);
        } catch (const Error&) {
            bad("field 'cardiac_phase' is '" + cardiacPhase + "': give still, episode, step, ed, es or a number in [0, 1)");
        }
    }
    std::set<std::string> seen(startViews.begin(), startViews.end());
    for (const auto& v : extraStartViews)
        if (!seen.insert(v).second) bad("field 'extra_start_views' names '" + v + "' twice or as a start view too");
}

std::vector<std::string> EnvConfig::allStartViews() const {
    std::vector<std::string> all = startViews;
    all.insert(all.end(), extraStartViews.begin(), extraStartViews.end());
    return all;
}

} // namespace teesim::env
