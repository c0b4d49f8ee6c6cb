#pragma once
// How sure the guidance policy is of reaching the goal from here: the critic's goal score
// (rl::CrlAgent::Guidance::goalScore), calibrated on the validation split into the three
// bands of a commercial guidance's quality meter: far / closer / at the goal. The bands'
// truth is the pose error to the goal; the calibration picks the two score thresholds that
// separate them best on sampled (observation, goal) pairs and records how well they do.

#include "common/json_util.h"
#include "probe/kinematics.h"
#include "usim/simulator.h"

#include <opencv2/core.hpp>

#include <array>
#include <functional>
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
    bool unsure(double score) const { return score < unsureScore; }
    // A Markdown table of the confusion matrix with per-band recall.
    std::string markdown() const;
    Json toJson() const;
    // Throws teesim::Error naming `context` and the field for a malformed record.
    static GoalConfidence fromJson(const Json& j, const std::string& context);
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
    int observationSize = 64;
    usim::SimulatorConfig sim;       // the model's (rl::simulatorOfModel)
    uint64_t seed = 7;
    void validate() const;
};

// Samples, for every patient and goal view, observations from the goal itself to far from it
// (the goal pose perturbed by 0 .. 3x the training perturbation, clamped to the limits), scores
// them and fits the thresholds: at the goal vs the rest, then closer-or-better vs far, each
// maximising the balanced accuracy. Throws teesim::Error when a band has no samples.
GoalConfidence calibrateGoalConfidence(const CalibrationConfig& config, const GoalScoreFn& score,
                                       const std::function<void(const std::string&)>& progress = {});

} // namespace teesim::eval
