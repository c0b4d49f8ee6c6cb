// The trainer's guidance pipeline (eval/trainer_guidance.h) and the fitted "unsure" rule
// (eval/goal_confidence.h): what the panel shows for a reading, and how the rule is chosen.

#include "common/error.h"
#include "common/rng.h"
#include "eval/goal_confidence.h"
#include "eval/trainer_guidance.h"
#include "eval/guidance_forecast.h"
#include "anatomy/cohort.h"
#include "probe/kinematics.h"
#include "probe/probe_state.h"

#include <QtTest>

using namespace teesim;
using namespace teesim::eval;

namespace {
GoalConfidence calibration() {
    GoalConfidence c;
    c.closerScore = 10;
    c.atGoalScore = 15;
    c.unsureScore = -100;  // the old quantile rule: never, here
    return c;
}
PolicyReading reading(double goal, double hold, double actor, probe::DofVector action = {0, 0, 0.8, 0, 0}) {
    PolicyReading r;
    r.action = r.actorAction = action;
    r.goalScore = goal, r.holdScore = hold, r.actorScore = actor, r.meanScore = hold - 1;
    return r;
}
} // namespace

class TrainerGuidanceTest : public QObject {
    Q_OBJECT
private Q_SLOTS:
    void farFromTheGoalTheArrowsShowTheSuggestion() {
        TrainerGuidance p(calibration());
        const ShownGuidance s = p.next(reading(5, 2, 4), false);
        QVERIFY(s.kind == ShownKind::Arrows);
        QCOMPARE(s.action[2], 0.8);
        QVERIFY(s.band == GoalBand::Far);
        QVERIFY(s.moves());
    }

    void atTheGoalItHoldsStillUnlessAMoveIsClearlyBetter() {
        TrainerGuidance p(calibration());
        // An image-only goal: the meter says "at the goal" and the move is no better than holding still.
        ShownGuidance s = p.next(reading(16, 15.9, 16.0), std::nullopt);
        QVERIFY(s.kind == ShownKind::HoldStill);
        QCOMPARE(s.action, (probe::DofVector{}));
        QVERIFY(s.band == GoalBand::AtGoal);
        // A move kHoldStillMarginScore better than holding still is still shown.
        s = p.next(reading(17, 15, 15 + kHoldStillMarginScore + 0.1), std::nullopt);
        QVERIFY(s.kind == ShownKind::Arrows);
        // A goal with a pose: the errors decide, whatever the meter says.
        s = p.next(reading(5, 4.9, 5.0), true);
        QVERIFY(s.kind == ShownKind::HoldStill);
        QVERIFY(s.band == GoalBand::Far);
        QVERIFY(p.next(reading(16, 15.9, 16.0), false).kind == ShownKind::Arrows);
        // Without a calibration the pose still decides; an image-only goal gets arrows.
        TrainerGuidance uncalibrated;
        QVERIFY(uncalibrated.next(reading(5, 4.9, 5.0), true).kind == ShownKind::HoldStill);
        QVERIFY(uncalibrated.next(reading(5, 4.9, 5.0), false).kind == ShownKind::Arrows);
        QVERIFY(uncalibrated.next(reading(5, 4.9, 5.0), std::nullopt).kind == ShownKind::Arrows);
        QVERIFY(!uncalibrated.next(reading(5, 4.9, 5.0), false).band);
    }

    void theFittedRuleGatesTheArrows() {
        GoalConfidence c = calibration();
        UnsureRule rule;
        rule.feature = UnsureFeature::ActorAdvantage;
        rule.threshold = 0.5;
        c.unsureRule = rule;
        TrainerGuidance p(c);
        // A low goal score alone is no reason: the old rule would have called this unsure.
        QVERIFY(p.next(reading(-50, -52, -49), false).kind == ShownKind::Arrows);
        const ShownGuidance s = p.next(reading(5, 4.8, 5.0), false);  // advantage 0.2 < 0.5
        QVERIFY(s.kind == ShownKind::Unsure);
        QVERIFY(s.unsureReason == UnsureReason::NotRecognised);
        QCOMPARE(s.action, (probe::DofVector{}));
        QVERIFY(!s.moves());
    }

    void aReversingSuggestionIsUnsure() {
        TrainerGuidance p(calibration());
        ShownGuidance s;
        for (int i = 0; i < curriculum::kReversalWindow; ++i) s = p.next(reading(5, 2, 4, {0, 0, i % 2 ? 0.9 : -0.9, 0, 0}), false);
        QVERIFY(s.kind == ShownKind::Unsure);
        QVERIFY(s.unsureReason == UnsureReason::Reversing);
        p.reset();  // a new goal forgets the history
        QVERIFY(p.next(reading(5, 2, 4), false).kind == ShownKind::Arrows);
    }

    void aGoalWithAPoseIsCheckedAgainstTheForecast() {
        // The legacy rule would call every reading unsure, the fitted one none: for a goal with a
        // pose the forecast decides.
        GoalConfidence c = calibration();
        c.unsureScore = 1e9;
        TrainerGuidance p(c);
        PolicyReading r = reading(5, 2, 4);
        r.forecastReachesGoal = true;
        QVERIFY(p.next(r, false).kind == ShownKind::Arrows);
        r.forecastReachesGoal = false;
        const ShownGuidance s = p.next(r, false);
        QVERIFY(s.kind == ShownKind::Unsure);
        QVERIFY(s.unsureReason == UnsureReason::ForecastMisses);
        // At the goal it holds still whatever the forecast says (no move clearly better here).
        PolicyReading there = reading(5, 4.9, 5.0);
        there.forecastReachesGoal = false;
        QVERIFY(p.next(there, true).kind == ShownKind::HoldStill);
        // Without a pose check the calibration's rule speaks (here: the legacy quantile, unsure).
        r.forecastReachesGoal.reset();
        QVERIFY(p.next(r, std::nullopt).unsureReason == UnsureReason::NotRecognised);
    }

    void theForecastFollowsTheSuggestionsThroughThePatient() {
        auto cohort = anatomy::Cohort::byName("default");
        const env::PatientBank bank(cohort, {}, 1, {"me_4ch"});
        const env::PatientContextPtr ctx = bank.get(cohort->defaultPatientId());
        const probe::ProbeState start = ctx->viewStates.at("me_4ch");
        probe::ProbeState goalState = start;
        goalState.omniplaneDeg += 40;
        const probe::ImagePlane goalPlane = ctx->kinematics->forward(goalState).plane;
        const int side = 64;
        const cv::Mat goal = trainerObservation(*ctx, goalState, side);
        auto constant = [](probe::DofVector action) {
            return ReadingFn([action](const cv::Mat& o, const cv::Mat& g) {
                PolicyReading r;
                r.action = action;
                r.goalScore = imageMatch(o, g);
                return r;
            });
        };
        const probe::ActionScale step;
        // Towards the goal (5 degrees of omniplane a step): it reaches it and ends there.
        const GuidanceForecast towards = forecastGuidance(*ctx, start, goal, constant({0, 0, 1, 0, 0}), step, side, &goalPlane);
        QVERIFY(towards.reachesGoal.value_or(false));
        QVERIFY(probe::reached(probe::poseError(ctx->kinematics->forward(towards.path.back()).plane, goalPlane)));
        QVERIFY2(towards.path.size() >= 6 && towards.path.size() <= 8, qPrintable(QString::number(towards.path.size())));
        QVERIFY(towards.covers(towards.path[2]) && !towards.covers(goalState));
        QVERIFY(towards.endImageMatch > 0.5);
        QCOMPARE(towards.endScore, towards.endImageMatch);  // the reading at the path's end
        // Away from it: it never reaches, and came closest at the start.
        const GuidanceForecast away = forecastGuidance(*ctx, start, goal, constant({0, 0, -1, 0, 0}), step, side, &goalPlane);
        QVERIFY(away.reachesGoal.has_value() && !*away.reachesGoal);
        QCOMPARE(away.closest.angleDeg, probe::poseError(ctx->kinematics->forward(start).plane, goalPlane).angleDeg);
        QVERIFY(away.endImageMatch < towards.endImageMatch);
        // A suggestion that holds still ends it at once; without a goal pose it makes no claim.
        const GuidanceForecast still = forecastGuidance(*ctx, start, goal, constant({0, 0, 0, 0, 0}), step, side);
        QCOMPARE(int(still.path.size()), 1);
        QVERIFY(!still.reachesGoal.has_value());
        QCOMPARE(still.endMotion, 0.0);
        const GuidanceForecast far = forecastGuidance(*ctx, start, goal, constant({1, 0, 0, 0, 0}), step, side, nullptr, 10);
        QCOMPARE(int(far.path.size()), 11);  // the start and ten steps
        QCOMPARE(far.endMotion, 1.0);
    }

    void theRuleIsFittedToMissAtMostFivePercentOfTheReachedStarts() {
        // Reached starts have a clear actor advantage; missed ones mostly none. The goal score
        // tells them apart worse (it is spread over both).
        Rng rng(3);
        std::vector<UnsureSample> samples;
        for (int i = 0; i < 400; ++i) {
            const bool reached = i % 4 != 0;
            const double goal = rng.uniform(-20, 20);
            const double advantage = reached ? rng.uniform(1, 4) : (i % 8 == 0 ? rng.uniform(-2, 0.5) : rng.uniform(0.5, 4));
            PolicyReading x = reading(goal + rng.uniform(0, 3), goal - advantage, goal);
            x.meanScore = goal - rng.uniform(0, 6);
            samples.push_back({x, reached});
        }
        const UnsureRule r = fitUnsureRule(samples);
        QVERIFY2(r.feature == UnsureFeature::ActorAdvantage, unsureFeatureKey(r.feature));
        QVERIFY(r.reachedUnsureShare <= kUnsureMaxReachedShare);
        QVERIFY2(r.missedUnsureShare >= 0.45, qPrintable(QString::number(r.missedUnsureShare)));
        QCOMPARE(r.reachedStarts, 300);
        QCOMPARE(r.missedStarts, 100);
        // The figures are what the rule does on the samples.
        int flaggedReached = 0;
        for (const auto& s : samples) flaggedReached += s.reached && r.unsure(s.reading);
        QCOMPARE(r.reachedUnsureShare, flaggedReached / 300.0);
        // Without missed (or reached) starts there is nothing to fit.
        std::vector<UnsureSample> onlyReached;
        for (const auto& s : samples)
            if (s.reached) onlyReached.push_back(s);
        QVERIFY_THROWS_EXCEPTION(Error, fitUnsureRule(onlyReached));
    }

    void theRuleTravelsInTheModelFile() {
        GoalConfidence c = calibration();
        UnsureRule rule;
        rule.feature = UnsureFeature::SearchMargin;
        rule.threshold = 1.25;
        rule.reachedStarts = 90, rule.missedStarts = 30, rule.reachedUnsureShare = 0.04, rule.missedUnsureShare = 0.6;
        c.unsureRule = rule;
        const GoalConfidence back = GoalConfidence::fromJson(c.toJson(), "model");
        QVERIFY(back.unsureRule);
        QVERIFY(back.unsureRule->feature == UnsureFeature::SearchMargin);
        QCOMPARE(back.unsureRule->threshold, 1.25);
        QCOMPARE(back.unsureRule->missedUnsureShare, 0.6);
        // A model calibrated before the rule keeps the quantile rule.
        Json old = c.toJson();
        old.erase("unsure_rule");
        QVERIFY(!GoalConfidence::fromJson(old, "model").unsureRule);
        // A malformed rule is refused, naming the field.
        Json bad = c.toJson();
        bad["unsure_rule"]["feature"] = "luck";
        try {
            GoalConfidence::fromJson(bad, "model.teemodel");
            QFAIL("a malformed rule loaded");
        } catch (const Error& e) {
            QVERIFY2(QString(e.what()).contains("luck") && QString(e.what()).contains("unsure_rule"), e.what());
        }
        bad = c.toJson();
        bad["unsure_rule"].erase("threshold");
        QVERIFY_THROWS_EXCEPTION(Error, GoalConfidence::fromJson(bad, "model"));
    }
};

QTEST_GUILESS_MAIN(TrainerGuidanceTest)
#include "test_trainer_guidance.moc"
