#include "eval/trainer_guidance.h"

namespace teesim::eval {

ShownGuidance TrainerGuidance::next(const PolicyReading& reading, std::optional<bool> poseReached) {
    ShownGuidance shown;
    if (m_calibration) shown.band = m_calibration->band(reading.goalScore);
    const bool atGoal = poseReached ? *poseReached : shown.band == GoalBand::AtGoal;
    if (atGoal && suggestionScore(reading) < reading.holdScore + kHoldStillMarginScore) {
        // Holding still is no reversal: the history only holds suggestions that were shown.
        shown.kind = ShownKind::HoldStill;
        return shown;
    }
    m_stability.add(reading.action);
    if (!atGoal && reading.forecastReachesGoal) {
        if (!*reading.forecastReachesGoal) {
            shown.kind = ShownKind::Unsure;
            shown.unsureReason = UnsureReason::ForecastMisses;
        } else {
            shown.action = reading.action;
        }
        return shown;
    }
    if (!atGoal && m_calibration && m_calibration->unsure(reading)) {
        shown.kind = ShownKind::Unsure;
        shown.unsureReason = UnsureReason::NotRecognised;
        return shown;
    }
    if (m_stability.reversing()) {
        shown.kind = ShownKind::Unsure;
        shown.unsureReason = UnsureReason::Reversing;
        return shown;
    }
    shown.action = reading.action;
    return shown;
}

} // namespace teesim::eval
