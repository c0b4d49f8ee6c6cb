#pragma once
// The policy's own forecast: where following its guidance leads from here, in this patient,
// and whether its critic recognises the goal at the end. A one-step reading cannot tell a goal
// the policy knows the way to from one it does not (every score is low a whole view away);
// following its suggestions through the simulated patient for as long as a view-to-view
// episode lasts can. The trainer's "unsure" rule reads the forecast's end score
// (UnsureFeature::ForecastScore), the window and `tee-cli eval --as-trainer` alike.

#include "env/patient_bank.h"
#include "env/policy_reading.h"
#include "probe/kinematics.h"
#include "probe/probe_state.h"

#include <opencv2/core.hpp>

#include <functional>
#include <limits>
#include <memory>
#include <optional>
#include <vector>

namespace teesim::eval {

// Steps forecast: the length of a view-to-view episode (EvalConfig::crossSteps).
constexpr int kForecastSteps = 64;

// The policy's reading of an observation and a goal image (observation-sized CV_8UC1 each).
using ReadingFn = std::function<env::PolicyReading(const cv::Mat& observation, const cv::Mat& goal)>;

// The observation the trainer's policy sees at a state: the B-mode image at noise seed 0,
// `side` pixels square (the window renders the same).
cv::Mat trainerObservation(const env::PatientContext& ctx, const probe::ProbeState& s, int side);

// The forecast's last suggestions that say whether it settled.
constexpr int kForecastSettleSteps = 8;

struct GuidanceForecast {
    std::vector<probe::ProbeState> path;  // the start, then each state the suggestions lead to
    double endScore = 0;                  // the goal score read at the path's end
    double endImageMatch = 0;             // the end observation against the goal image (normalised cross-correlation)
    double endMotion = 0;                 // the mean largest component of the last kForecastSettleSteps suggestions
    // With a goal pose: whether the path reaches it (it then ends there, as the autopilot
    // stops), and its closest approach (by the larger of the errors over their thresholds).
    std::optional<bool> reachesGoal;
    probe::PoseError closest{std::numeric_limits<double>::infinity(), std::numeric_limits<double>::infinity()};
    // The forecast's figures into a reading (PolicyReading::forecast*): those of its end, and
    // those of the check against the goal's pose.
    void fill(env::PolicyReading& r) const {
        fillEnd(r);
        fillPoseCheck(r);
    }
    void fillEnd(env::PolicyReading& r) const {
        r.forecastScore = endScore;
        r.forecastImageMatch = endImageMatch;
        r.forecastEndMotion = endMotion;
    }
    void fillPoseCheck(env::PolicyReading& r) const {
        r.forecastReachesGoal = reachesGoal;
        if (reachesGoal) r.forecastClosestMm = closest.positionMm, r.forecastClosestDeg = closest.angleDeg;
    }
    // `s` is on the path: the forecast from it ends where this one does (the trainee or the
    // autopilot followed the guidance), so it need not be run again.
    bool covers(const probe::ProbeState& s) const;
};

// Normalised cross-correlation of two images of the same size (0 for a constant one).
double imageMatch(const cv::Mat& a, const cv::Mat& b);

// Follows `read`'s suggestions from `start` for up to `steps` steps (stopping early where a
// suggestion no longer moves the probe, or where it reaches `goalPlane` when given: a goal
// with a pose, which the trainer checks its guidance against), rendering as the trainer does.
GuidanceForecast forecastGuidance(const env::PatientContext& ctx, const probe::ProbeState& start, const cv::Mat& goal,
                                  const ReadingFn& read, const probe::ActionScale& step, int side,
                                  const probe::ImagePlane* goalPlane = nullptr, int steps = kForecastSteps);

// What the trainer's guidance reads at a probe state: the policy's reading of the trainer's
// observation there, with the forecast from there (`last`, when the state is on its path, else
// a new one, checked against `goalPlane` when the goal has a pose) filled in.
struct TrainerReading {
    env::PolicyReading reading;
    std::shared_ptr<const GuidanceForecast> forecast;
};
TrainerReading readAsTrainer(const env::PatientContext& ctx, const probe::ProbeState& s, const cv::Mat& goal, const ReadingFn& read,
                             const probe::ActionScale& step, int side, const probe::ImagePlane* goalPlane,
                             std::shared_ptr<const GuidanceForecast> last);

} // namespace teesim::eval
