#include "eval/goal_confidence.h"

#include "anatomy/cohort.h"
#include "common/error.h"
#include "common/rng.h"
#include "env/navigation_env.h"
#include "env/patient_bank.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <memory>

namespace teesim::eval {

namespace {
// Observation distances from the goal, in units of the training perturbation: from the goal
// itself to three times as far (the probe's limits clamp the farthest).
constexpr double kDistanceScales[] = {0.0, 0.05, 0.1, 0.2, 0.3, 0.45, 0.6, 0.8, 1.0, 1.5, 2.0, 3.0};
constexpr int kScaleCount = int(sizeof kDistanceScales / sizeof kDistanceScales[0]);
// The trainer's starts at another view: that view's pose perturbed as view-to-view episodes
// start (EvalConfig::crossStartPerturbation).
const env::Perturbation kCrossStartPerturbation{2, 3, 3, 3, 3};

struct Sample {
    double score;
    GoalBand truth;
};

// The threshold t maximising the balanced accuracy of "score >= t" for `positive` samples
// against the rest, over the samples' own scores (ties broken towards the lower threshold).
double bestThreshold(std::vector<Sample> samples, const std::function<bool(const Sample&)>& positive) {
    std::sort(samples.begin(), samples.end(), [](const Sample& a, const Sample& b) { return a.score < b.score; });
    double pos = 0, neg = 0;
    for (const auto& s : samples) (positive(s) ? pos : neg) += 1;
    if (pos == 0 || neg == 0)
        throw Error("goal confidence: every calibration sample fell on one side of a band's edge (" + std::to_string(samples.size()) +
                    " samples): calibrate on more patients or samples (--patients, --samples)");
    // Threshold at samples[i].score: samples [0, i) are predicted negative.
    double negBelow = 0, posBelow = 0, best = -1, bestT = samples.front().score;
    for (size_t i = 0; i < samples.size(); ++i) {
        if (i == 0 || samples[i].score > samples[i - 1].score) {
            const double balanced = 0.5 * ((pos - posBelow) / pos + negBelow / neg);
            if (balanced > best) best = balanced, bestT = samples[i].score;
        }
        (positive(samples[i]) ? posBelow : negBelow) += 1;
    }
    return bestT;
}
} // namespace

const char* bandName(GoalBand band) {
    switch (band) {
    case GoalBand::Far: return "far";
    case GoalBand::Closer: return "closer";
    case GoalBand::AtGoal: return "at the goal";
    }
    return "?";
}

GoalBand bandOfError(const probe::PoseError& e) {
    if (probe::reached(e)) return GoalBand::AtGoal;
    if (e.positionMm <= kCloserPositionMm && e.angleDeg <= kCloserAngleDeg) return GoalBand::Closer;
    return GoalBand::Far;
}

const char* unsureFeatureKey(UnsureFeature f) {
    switch (f) {
    case UnsureFeature::GoalScore: return "goal_score";
    case UnsureFeature::ActorAdvantage: return "actor_advantage";
    case UnsureFeature::SearchMargin: return "search_margin";
    case UnsureFeature::Spread: return "spread";
    case UnsureFeature::ForecastScore: return "forecast_score";
    case UnsureFeature::ForecastImageMatch: return "forecast_image_match";
    case UnsureFeature::ForecastSettled: return "forecast_settled";
    }
    return "?";
}

namespace {
constexpr UnsureFeature kUnsureFeatures[] = {UnsureFeature::GoalScore, UnsureFeature::ActorAdvantage, UnsureFeature::SearchMargin,
                                             UnsureFeature::Spread, UnsureFeature::ForecastScore, UnsureFeature::ForecastImageMatch,
                                             UnsureFeature::ForecastSettled};
} // namespace

UnsureFeature unsureFeatureFromKey(const std::string& key, const std::string& context) {
    std::string known;
    for (UnsureFeature f : kUnsureFeatures) {
        if (key == unsureFeatureKey(f)) return f;
        known += (known.empty() ? "" : ", ") + std::string(unsureFeatureKey(f));
    }
    throw Error(context + ": unknown unsure feature '" + key + "' (one of " + known + ")");
}

double unsureFeatureValue(UnsureFeature f, const PolicyReading& r) {
    switch (f) {
    case UnsureFeature::GoalScore: return r.goalScore;
    case UnsureFeature::ActorAdvantage: return r.actorScore - r.holdScore;
    case UnsureFeature::SearchMargin: return r.goalScore - r.holdScore;
    case UnsureFeature::Spread: return r.goalScore - r.meanScore;
    case UnsureFeature::ForecastScore: return r.forecastScore;
    case UnsureFeature::ForecastImageMatch: return r.forecastImageMatch;
    case UnsureFeature::ForecastSettled: return -r.forecastEndMotion;
    }
    return 0;
}

std::string UnsureRule::summary() const {
    char buf[480];
    int n = std::snprintf(buf, sizeof buf,
                          "image-only goals: unsure when %s < %.3f (validation view-to-view starts: %.1f %% of %d reached, %.1f %% of %d missed)",
                          unsureFeatureKey(feature), threshold, 100 * reachedUnsureShare, reachedStarts, 100 * missedUnsureShare, missedStarts);
    if (!std::isnan(poseCheckReachedUnsureShare) && n > 0 && size_t(n) < sizeof buf)
        std::snprintf(buf + n, sizeof buf - size_t(n), "; goals with a pose: unsure when the forecast does not reach the goal (%.1f %% of the "
                      "reached, %.1f %% of the missed)", 100 * poseCheckReachedUnsureShare, 100 * poseCheckMissedUnsureShare);
    return buf;
}

const settings::Table<UnsureRule>& UnsureRule::fields() {
    using settings::atLeast, settings::between;
    using C = UnsureRule;
    static const settings::Table<C> table = {
        {.key = "threshold", .member = &C::threshold, .range = settings::finite(), .unit = "",
         .help = "unsure when the feature is below this", .required = true},
        {"reached_starts", &C::reachedStarts, atLeast(0), "episodes", "validation episodes the actor went on to reach"},
        {"missed_starts", &C::missedStarts, atLeast(0), "episodes", "validation episodes the actor did not reach"},
        {"reached_unsure_share", &C::reachedUnsureShare, between(0, 1), "", "share of the reached episodes' starts called unsure"},
        {"missed_unsure_share", &C::missedUnsureShare, between(0, 1), "", "share of the missed episodes' starts called unsure"},
    };
    return table;
}

void UnsureRule::validate(const std::string& context) const { settings::validate(*this, fields(), context); }

// The feature (a key) and the pose check's figures (an object, absent where not measured) are
// written beside the table: neither is a plain number or string.
Json UnsureRule::toJson() const {
    Json j = {{"feature", unsureFeatureKey(feature)}};
    settings::write(*this, fields(), j);
    if (!std::isnan(poseCheckReachedUnsureShare))
        j["pose_check"] = {{"reached_unsure_share", poseCheckReachedUnsureShare}, {"missed_unsure_share", poseCheckMissedUnsureShare}};
    return j;
}

UnsureRule UnsureRule::fromJson(const Json& j, const std::string& ctx) {
    if (!j.is_object()) throw Error(ctx + ": the unsure rule must be an object");
    UnsureRule r;
    r.feature = unsureFeatureFromKey(requireField<std::string>(j, "feature", ctx), ctx + ": feature");
    settings::read(r, fields(), j, ctx);
    r.validate(ctx);
    if (j.contains("pose_check")) {
        r.poseCheckReachedUnsureShare = requireField<double>(j["pose_check"], "reached_unsure_share", ctx + ": pose_check");
        r.poseCheckMissedUnsureShare = requireField<double>(j["pose_check"], "missed_unsure_share", ctx + ": pose_check");
    }
    return r;
}

UnsureRule fitUnsureRule(const std::vector<UnsureSample>& samples, std::vector<UnsureRule>* candidates) {
    const auto reachedCount = std::count_if(samples.begin(), samples.end(), [](const UnsureSample& s) { return s.reached; });
    const int reached = int(reachedCount), missed = int(samples.size()) - reached;
    if (reached == 0 || missed == 0)
        throw Error("unsure rule: the validation episodes need starts the actor reached and starts it missed (" +
                    std::to_string(reached) + " reached, " + std::to_string(missed) + " missed): use more patients or runs");
    std::optional<UnsureRule> best;
    for (UnsureFeature f : kUnsureFeatures) {
        // The highest threshold that calls at most the allowed share of reached starts unsure:
        // just above the k-th lowest reached value, k = floor(share * reached).
        std::vector<double> rv;
        bool complete = true;
        for (const auto& s : samples) {
            const double v = unsureFeatureValue(f, s.reading);
            complete &= !std::isnan(v);
            if (s.reached) rv.push_back(v);
        }
        if (!complete) continue;
        std::sort(rv.begin(), rv.end());
        const size_t k = size_t(std::floor(kUnsureMaxReachedShare * reached));
        const double t = rv[std::min(k, rv.size() - 1)];  // values < t: at most k reached starts
        UnsureRule r;
        r.feature = f;
        r.threshold = t;
        r.reachedStarts = reached;
        r.missedStarts = missed;
        int rFlag = 0, mFlag = 0;
        for (const auto& s : samples)
            if (r.unsure(s.reading)) ++(s.reached ? rFlag : mFlag);
        r.reachedUnsureShare = double(rFlag) / reached;
        r.missedUnsureShare = double(mFlag) / missed;
        if (candidates) candidates->push_back(r);
        if (!best || r.missedUnsureShare > best->missedUnsureShare) best = r;
    }
    return *best;
}

GoalBand GoalConfidence::band(double score) const {
    if (score >= atGoalScore) return GoalBand::AtGoal;
    if (score >= closerScore) return GoalBand::Closer;
    return GoalBand::Far;
}

double GoalConfidence::accuracy() const {
    double right = 0, all = 0;
    for (int t = 0; t < 3; ++t)
        for (int p = 0; p < 3; ++p) {
            all += confusion[size_t(t)][size_t(p)];
            if (t == p) right += confusion[size_t(t)][size_t(p)];
        }
    return all > 0 ? right / all : 0.0;
}

std::string GoalConfidence::markdown() const {
    std::string out = "| true band \\ meter | far | closer | at the goal | recall |\n|---|---|---|---|---|\n";
    char buf[200];
    for (int t = 0; t < 3; ++t) {
        const auto& row = confusion[size_t(t)];
        const int n = row[0] + row[1] + row[2];
        std::snprintf(buf, sizeof buf, "| %s | %d | %d | %d | %.0f %% |\n", bandName(GoalBand(t)), row[0], row[1], row[2],
                      n > 0 ? 100.0 * row[size_t(t)] / n : 0.0);
        out += buf;
    }
    std::snprintf(buf, sizeof buf, "\n%d samples on %d %s patients of cohort %s; %.0f %% in their band. Thresholds: closer >= %.3f, "
                  "at the goal >= %.3f, unsure < %.3f.\n", samples, patients, split.c_str(), cohort.c_str(), 100.0 * accuracy(),
                  closerScore, atGoalScore, unsureScore);
    out += buf;
    if (unsureRule) out += "The trainer's unsure rule: " + unsureRule->summary() + ".\n";
    return out;
}

const settings::Table<GoalConfidence>& GoalConfidence::fields() {
    using settings::atLeast, settings::any, settings::finite;
    using C = GoalConfidence;
    static const settings::Table<C> table = {
        {.key = "closer_score", .member = &C::closerScore, .range = finite(), .unit = "",
         .help = "goal score from which the meter says closer", .required = true},
        {.key = "at_goal_score", .member = &C::atGoalScore, .range = finite(), .unit = "",
         .help = "goal score from which the meter says at the goal", .required = true},
        {.key = "unsure_score", .member = &C::unsureScore, .range = finite(), .unit = "",
         .help = "goal score below which the critic is unsure (the quantile rule)", .required = true},
        {"cohort", &C::cohort, any(), "", "the cohort calibrated on"},
        {"split", &C::split, any(), "", "the split calibrated on"},
        {"patients", &C::patients, atLeast(0), "patients", "patients calibrated on"},
        {"samples", &C::samples, atLeast(0), "observations", "observations scored"},
        {"seed", &C::seed, any(), "", "the calibration's seed"},
    };
    return table;
}

void GoalConfidence::validate(const std::string& context) const {
    settings::validate(*this, fields(), context);
    if (closerScore > atGoalScore) throwFieldError(context, "closer_score", "must not exceed at_goal_score");
    for (const auto& row : confusion)
        for (int n : row)
            if (n < 0) throwFieldError(context, "confusion", "counts must be >= 0");
    if (unsureRule) unsureRule->validate(context + ": unsure_rule");
}

// Beside the table: the bands' definitions (constants of this build, recorded for the reader),
// the confusion matrix (3 x 3 counts) and the unsure rule (an object of its own, absent for a
// model calibrated before it).
Json GoalConfidence::toJson() const {
    Json c = Json::array();
    for (const auto& row : confusion) c.push_back(row);
    Json j = {{"closer_position_mm", kCloserPositionMm}, {"closer_angle_deg", kCloserAngleDeg},
              {"at_goal_position_mm", probe::kReachedPositionMm}, {"at_goal_angle_deg", probe::kReachedAngleDeg}, {"confusion", c}};
    settings::write(*this, fields(), j);
    if (unsureRule) j["unsure_rule"] = unsureRule->toJson();
    if (reach) j["goal_reach"] = reach->toJson();
    return j;
}

GoalConfidence GoalConfidence::fromJson(const Json& j, const std::string& ctx) {
    if (!j.is_object()) throw Error(ctx + ": the goal-confidence calibration must be an object");
    GoalConfidence g;
    settings::read(g, fields(), j, ctx);
    if (j.contains("unsure_rule")) g.unsureRule = UnsureRule::fromJson(j["unsure_rule"], ctx + ": unsure_rule");
    if (j.contains("goal_reach")) g.reach = GoalReach::fromJson(j["goal_reach"], ctx + ": goal_reach");
    if (j.contains("confusion")) {
        const auto rows = requireField<std::vector<std::vector<int>>>(j, "confusion", ctx);
        if (rows.size() != 3) throwFieldError(ctx, "confusion", "must be 3 x 3");
        for (size_t t = 0; t < 3; ++t) {
            if (rows[t].size() != 3) throwFieldError(ctx, "confusion", "must be 3 x 3");
            std::copy(rows[t].begin(), rows[t].end(), g.confusion[t].begin());
        }
    }
    g.validate(ctx);
    return g;
}

const settings::Table<CalibrationConfig>& CalibrationConfig::fields() {
    using settings::between, settings::atLeast, settings::any;
    using C = CalibrationConfig;
    constexpr double kMaxPatients = 100000, kMaxSamples = 100000, kMinObservationPx = 16;
    static const settings::Table<C> table = {
        {"cohort", &C::cohort, any(), "", "default or laa", "cohort", "NAME"},
        {"split", &C::split, any(), "", "train, val or test", "split", "NAME"},
        {"max_patients", &C::maxPatients, between(0, kMaxPatients), "patients", "the first N patients of the split (0: all)", "patients", "N"},
        {"samples_per_goal", &C::samplesPerGoal, between(1, kMaxSamples), "observations", "observations per patient and view", "samples",
         "N"},
        {"goal_views", &C::goalViews, any(), "", "the goal views (none: every view the patient shows)"},
        {"cross_samples_per_goal", &C::crossSamplesPerGoal, between(0, kMaxSamples), "observations",
         "observations per patient and goal view at the library's other views (the trainer's starts)"},
        {"observation_size", &C::observationSize, atLeast(kMinObservationPx), "px", "side of the square observation (the model's)"},
        {"seed", &C::seed, between(0, double(int64_t(1) << 62)), "", "the seed of the sampled observations", "seed", "N"},
    };
    return table;
}

void CalibrationConfig::validate() const {
    anatomy::Cohort::byName(cohort);
    anatomy::parseSplit(split);
    settings::validate(*this, fields(), "calibration");
}

GoalConfidence calibrateGoalConfidence(const CalibrationConfig& config, const GoalScoreFn& score,
                                       const std::function<void(const std::string&)>& progress) {
    config.validate();
    auto cohort = anatomy::Cohort::byName(config.cohort);
    const std::vector<std::string> ids = cohort->splitIds(anatomy::parseSplit(config.split), config.maxPatients);
    if (ids.empty()) throw Error("calibration: cohort '" + config.cohort + "' has no patients in split '" + config.split + "'");
    const env::PatientBank bank(cohort, config.sim, 1, config.goalViews);
    const env::Perturbation reach;  // the training perturbation: the unit of the distances
    Rng rng(config.seed);
    std::vector<Sample> samples;
    const int side = config.observationSize;
    int goals = 0;
    for (size_t p = 0; p < ids.size(); ++p) {
        const env::PatientContextPtr ctx = bank.get(ids[p]);
        for (const auto& [view, goal] : ctx->viewStates) {
            const probe::ImagePlane goalPlane = ctx->kinematics->forward(goal).plane;
            const cv::Mat goalImage = ctx->simulator->renderBmode(goalPlane, side, side, rng.nextU64());
            // The samples spread over the distances, each goal starting at another one.
            for (int i = 0; i < config.samplesPerGoal; ++i) {
                const double k = kDistanceScales[(i * kScaleCount / config.samplesPerGoal + goals) % kScaleCount];
                const probe::ProbeState s = env::perturb(goal, reach * k, ctx->limits, rng);
                const probe::ImagePlane plane = ctx->kinematics->forward(s).plane;
                const cv::Mat obs = ctx->simulator->renderBmode(plane, side, side, rng.nextU64());
                samples.push_back({score(obs, goalImage), bandOfError(probe::poseError(plane, goalPlane))});
            }
            // The trainer's starts: another view of the library, slightly perturbed.
            for (int i = 0; i < config.crossSamplesPerGoal && ctx->viewStates.size() > 1; ++i) {
                auto other = ctx->viewStates.begin();
                do {
                    other = std::next(ctx->viewStates.begin(), long(rng.nextU64() % ctx->viewStates.size()));
                } while (other->first == view);
                const probe::ProbeState s = env::perturb(other->second, kCrossStartPerturbation, ctx->limits, rng);
                const probe::ImagePlane plane = ctx->kinematics->forward(s).plane;
                const cv::Mat obs = ctx->simulator->renderBmode(plane, side, side, rng.nextU64());
                samples.push_back({score(obs, goalImage), bandOfError(probe::poseError(plane, goalPlane))});
            }
            ++goals;
        }
        if (progress)
            progress("calibrated on " + std::to_string(p + 1) + "/" + std::to_string(ids.size()) + " patients (" +
                     std::to_string(samples.size()) + " samples)");
    }
    GoalConfidence g;
    g.cohort = config.cohort;
    g.split = config.split;
    g.patients = int(ids.size());
    g.samples = int(samples.size());
    g.seed = config.seed;
    g.atGoalScore = bestThreshold(samples, [](const Sample& s) { return s.truth == GoalBand::AtGoal; });
    std::vector<Sample> belowGoal;
    for (const auto& s : samples)
        if (s.score < g.atGoalScore) belowGoal.push_back(s);
    // Closer-or-better against far, among the samples the meter does not call at the goal.
    auto notFar = [](const Sample& s) { return s.truth != GoalBand::Far; };
    const bool bothSides = std::any_of(belowGoal.begin(), belowGoal.end(), notFar) && !std::all_of(belowGoal.begin(), belowGoal.end(), notFar);
    g.closerScore = bothSides ? bestThreshold(belowGoal, notFar) : g.atGoalScore;
    std::vector<double> scores;
    for (const auto& s : samples) scores.push_back(s.score);
    std::sort(scores.begin(), scores.end());
    g.unsureScore = scores[size_t(std::floor(kUnsureQuantile * double(scores.size() - 1)))];
    for (const auto& s : samples) ++g.confusion[size_t(s.truth)][size_t(g.band(s.score))];
    return g;
}

} // namespace teesim::eval
