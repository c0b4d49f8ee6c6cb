// The trainer's guidance pipeline (eval/trainer_guidance.h) and the fitted "unsure" rule
// (eval/goal_confidence.h): what the panel shows for a reading, and how the rule is chosen.

#include "common/error.h"
#include "common/rng.h"
#include "eval/goal_confidence.h"
#include "eval/trainer_guidance.h"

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
PolicyReading reading(double goal, double hold, double actor, std::array<double, 5> action = {0, 0, 0.8, 0, 0}) {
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
        QCOMPARE(s.action, (std::array<double, 5>{}));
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
        QCOMPARE(s.action, (std::array<double, 5>{}));
        QVERIFY(!s.moves());
    }

    void aReversingSuggestionIsUnsure() {
        TrainerGuidance p(calibration());
        ShownGuidance s;
        for (int i = 0; i < training::kReversalWindow; ++i) s = p.next(reading(5, 2, 4, {0, 0, i % 2 ? 0.9 : -0.9, 0, 0}), false);
        QVERIFY(s.kind == ShownKind::Unsure);
        QVERIFY(s.unsureReason == UnsureReason::Reversing);
        p.reset();  // a new goal forgets the history
        QVERIFY(p.next(reading(5, 2, 4), false).kind == ShownKind::Arrows);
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
