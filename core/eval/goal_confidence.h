#pragma once
// How sure the guidance policy is of reaching the goal from here: the critic's goal score
// (rl::CrlAgent::Guidance::goalScore), calibrated on the validation split into the three
// bands of a commercial guidance's quality meter: far / closer / at the goal. The bands'
// truth is the pose error to the goal; the calibration picks the two score thresholds that
// separate them best on sampled (observation, goal) pairs and records how well they do.

#include "common/json_util.h"
#include "common/settings.h"
#include "env/policy_reading.h"
#include "eval/goal_reach.h"
#include "probe/kinematics.h"
#include "usim/simulator.h"

#include <opencv2/core.hpp>

#include <array>
#include <cmath>
#include <functional>
#include <limits>
#include <optional>
#include <string>
#include <vector>

namespace teesim::eval {

// "Closer": within these of the goal (and not within the reached thresholds).
constexpr double kCloserPositionMm = 15.0;
constexpr double kCloserAngleDeg = 30.0;
// The share of calibration scores below the "unsure" threshold: scores lower than nearly
// any the critic gave on the validation pairs mean it does not recognise the pair.
constexpr double kUnsureQuantile = 0.05;

enum class GoalBand { Far = 0, Closer = 1, AtGoal = 2 };

using PolicyReading = env::PolicyReading;  // what the policy reads at an observation and goal

// The features an "unsure" rule may read. The trainer's starts are whole views away from
// their goals, where every score is low; what tells a pair the policy knows from one it does
// not is how the scores compare at one observation, not how high they are.
enum class UnsureFeature {
    GoalScore,       // the goal score itself (the rule of models calibrated before the rule was fitted)
    ActorAdvantage,  // actorScore - holdScore: how much the critic prefers the actor's move to holding still
    SearchMargin,    // goalScore - holdScore: the best single-DOF move over holding still
    Spread,          // goalScore - meanScore: how much the critic tells the moves apart
    ForecastScore,   // forecastScore: the goal score where following the guidance ends (eval/guidance_forecast.h)
    ForecastImageMatch,  // forecastImageMatch: the forecast's end image against the goal image
    ForecastSettled,     // -forecastEndMotion: how still the forecast ends (higher: settled)
};
const char* unsureFeatureKey(UnsureFeature f);  // "goal_score", ..., "forecast_settled"
UnsureFeature unsureFeatureFromKey(const std::string& key, const std::string& context);
double unsureFeatureValue(UnsureFeature f, const PolicyReading& r);

// "Unsure": the feature below the threshold. Fitted on the starts of the validation split's
// view-to-view episodes with the actor (fitUnsureRule); the figures say how it did there.
struct UnsureRule {
    UnsureFeature feature = UnsureFeature::GoalScore;
    double threshold = 0;
    int reachedStarts = 0, missedStarts = 0;  // episodes the actor went on to reach / not
    double reachedUnsureShare = 0;            // share of the reached episodes' starts called unsure
    double missedUnsureShare = 0;             // share of the missed episodes' starts called unsure
    // The check goals with a pose get instead (eval/trainer_guidance.h: the forecast does not
    // reach the goal), measured on the same starts; NaN when not measured.
    double poseCheckReachedUnsureShare = std::numeric_limits<double>::quiet_NaN();
    double poseCheckMissedUnsureShare = std::numeric_limits<double>::quiet_NaN();
    // A feature the reading lacks (NaN: no forecast made) is no reason to be unsure.
    bool unsure(const PolicyReading& r) const { return unsureFeatureValue(feature, r) < threshold; }
    bool needsForecast() const { return std::isnan(unsureFeatureValue(feature, PolicyReading{})); }
    std::string summary() const;  // one line for people
    void validate(const std::string& context = "UnsureRule") const;  // the table's ranges
    Json toJson() const;
    static UnsureRule fromJson(const Json& j, const std::string& context);
    // The threshold and the figures, declared once (common/settings.h); the feature and the pose
    // check's figures are written beside them.
    static const settings::Table<UnsureRule>& fields();
};

// The most the fitted rule may call unsure among the starts the actor goes on to reach, and
// the least it should among those it misses (what the trainer promises a trainee).
constexpr double kUnsureMaxReachedShare = 0.05;
constexpr double kUnsureMinMissedShare = 0.50;

// One start of a validation episode: what the policy read there and whether it went on to reach.
struct UnsureSample {
    PolicyReading reading;
    bool reached = false;
};
// Of every feature and threshold that calls at most kUnsureMaxReachedShare of the reached
// starts unsure, the one calling the most missed starts unsure (features the samples lack,
// NaN, are left out). Throws teesim::Error without
// both kinds of starts.
// `candidates`: every feature's best rule, as the fit compared them.
UnsureRule fitUnsureRule(const std::vector<UnsureSample>& samples, std::vector<UnsureRule>* candidates = nullptr);
const char* bandName(GoalBand band);  // "far", "closer", "at the goal"
// The band a pose error is in (the truth the calibration separates).
GoalBand bandOfError(const probe::PoseError& error);

struct GoalConfidence {
    double closerScore = 0;   // score >= this: closer
    double atGoalScore = 0;   // score >= this: at the goal
    double unsureScore = 0;   // score < this: the critic is unsure (kUnsureQuantile of the calibration scores)
    // How and how well it was calibrated.
    std::string cohort, split;
    int patients = 0, samples = 0;
    uint64_t seed = 0;
    std::array<std::array<int, 3>, 3> confusion{};  // [true band][band from the score]
    double accuracy() const;  // share of samples in their true band
    GoalBand band(double score) const;
    // The fitted rule, when the model was calibrated with one; else unsureScore's quantile rule.
    std::optional<UnsureRule> unsureRule;
    bool unsure(const PolicyReading& r) const { return unsureRule ? unsureRule->unsure(r) : r.goalScore < unsureScore; }
    // How often the default guidance reached each kind of goal on the split, when measured.
    std::optional<GoalReach> reach;
    // A Markdown table of the confusion matrix with per-band recall.
    std::string markdown() const;
    // The table's ranges, the thresholds' order and the counts; errors name `context` and the key.
    void validate(const std::string& context = "GoalConfidence") const;
    Json toJson() const;
    // Throws teesim::Error naming `context` and the field for a malformed record.
    static GoalConfidence fromJson(const Json& j, const std::string& context);
    // The thresholds and how they were calibrated, declared once (common/settings.h); the bands'
    // definitions, the confusion matrix and the unsure rule are written beside them.
    static const settings::Table<GoalConfidence>& fields();
};

// The key of the calibration in a model file's header extra.
constexpr const char* kGoalConfidenceKey = "goal_confidence";

// The goal score of an observation and a goal image (observation-sized CV_8UC1 each).
using GoalScoreFn = std::function<double(const cv::Mat& observation, const cv::Mat& goal)>;

struct CalibrationConfig {
    std::string cohort = "default";
    std::string split = "val";
    int maxPatients = 24;            // first N patients of the split (0: all)
    int samplesPerGoal = 16;         // observations per patient and goal view
    std::vector<std::string> goalViews;  // goal views ("": every view the patient shows)
    // Observations per patient and goal view at other views of the library (slightly
    // perturbed): the trainer's starts, a whole view away from the goal.
    int crossSamplesPerGoal = 4;
    int observationSize = 64;
    usim::SimulatorConfig sim;       // the model's (rl::simulatorOfModel)
    uint64_t seed = 7;
    void validate() const;  // the cohort, the split and the table's ranges
    // Every field but the simulator (the model's), declared once (common/settings.h): the flags
    // of `tee-cli calibrate` and their usage lines. No file records it: the calibration's own
    // record is GoalConfidence.
    static const settings::Table<CalibrationConfig>& fields();
};

// Samples, for every patient and goal view, observations from the goal itself to far from it
// (the goal pose perturbed by 0 .. 3x the training perturbation, clamped to the limits), scores
// them and fits the thresholds: at the goal vs the rest, then closer-or-better vs far, each
// maximising the balanced accuracy. Throws teesim::Error when a band has no samples.
GoalConfidence calibrateGoalConfidence(const CalibrationConfig& config, const GoalScoreFn& score,
                                       const std::function<void(const std::string&)>& progress = {});

} // namespace teesim::eval
