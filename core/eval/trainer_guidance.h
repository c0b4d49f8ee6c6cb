#pragma once
// What the trainer's guidance panel shows for each reading of the policy, and what its
// autopilot does with it: arrows, "hold still" at the goal, or "unsure" in place of the arrows.
// The window and `tee-cli eval --as-trainer` run this one pipeline, so the evaluation's
// figures are of the guidance a trainee sees, gating included.
//
// - Unsure: for a goal with a pose, the trainer checks the guidance against it: its forecast
//   (eval/guidance_forecast.h, the suggestions followed through the simulated patient) does
//   not reach the goal. A forecast that reaches it is shown whatever else the readings say.
//   For an image-only goal: the calibration's rule (GoalConfidence::unsure: the fitted
//   UnsureRule, or the old quantile of the goal score), or the suggestion keeps reversing
//   (curriculum::GuidanceStability). No arrows; the autopilot does not move.
// - Hold still: at the goal the arrows give way to "hold still" unless the suggested move is
//   clearly better than holding still (its critic score at least kHoldStillMarginScore above
//   holding still's). "At the goal" is the pose's word where the goal has one (within the
//   success thresholds: the window measures the errors, and the meter's "at the goal" comes a
//   few millimetres early on some approaches), the calibrated meter's for an image-only goal.
// - Otherwise the suggestion's arrows.

#include "eval/goal_confidence.h"
#include "curriculum/guidance_stability.h"
#include "probe/probe_state.h"

#include <array>
#include <optional>

namespace teesim::eval {

// A move is "clearly better" than holding still at the goal when the critic scores it this
// much higher (the scores are logits: e times as likely to lead to the goal).
constexpr double kHoldStillMarginScore = 1.0;

enum class ShownKind { Arrows, HoldStill, Unsure };
enum class UnsureReason { None, NotRecognised, Reversing, ForecastMisses };

struct ShownGuidance {
    ShownKind kind = ShownKind::Arrows;
    probe::DofVector action{};        // what the autopilot applies: the arrows, else zero
    std::optional<GoalBand> band;     // the meter (a calibrated policy only)
    UnsureReason unsureReason = UnsureReason::None;
    bool moves() const { return kind == ShownKind::Arrows; }
};

class TrainerGuidance {
public:
    // `calibration`: the model's, when it has one (no meter, no unsure rule without it).
    explicit TrainerGuidance(std::optional<GoalConfidence> calibration = std::nullopt) : m_calibration(std::move(calibration)) {}
    // Forgets the suggestions seen (a new goal, patient, model or guidance source).
    void reset() { m_stability.reset(); }
    // The panel for a new reading. `poseReached`: for a goal with a pose, whether the probe is
    // within the success thresholds of it; none for an image-only goal (the meter decides).
    ShownGuidance next(const PolicyReading& reading, std::optional<bool> poseReached);
    const std::optional<GoalConfidence>& calibration() const { return m_calibration; }

private:
    std::optional<GoalConfidence> m_calibration;
    curriculum::GuidanceStability m_stability;
};

// The suggestion's critic score: the search's move scores goalScore, the actor's actorScore.
inline double suggestionScore(const PolicyReading& r) { return r.searched ? r.goalScore : r.actorScore; }

} // namespace teesim::eval
