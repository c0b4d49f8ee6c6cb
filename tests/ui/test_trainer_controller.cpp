// The trainer's controller without a display: a free attempt from the goal's choice to its
// score (moves, path, time on a test clock, reached only on a frame of the current state), the
// guidance's epochs (a reading for an earlier goal or mode is dropped), the exact hint and the
// autopilot's steps, a curriculum task from its request to its stored score (what an assessment
// hides, the time limit), and the replay of the stored attempt.

#include "ui/trainer_controller.h"

#include "anatomy/cohort.h"
#include "common/json_util.h"
#include "probe/expert.h"
#include "test_util.h"

#include <QCoreApplication>
#include <QTemporaryDir>
#include <QtTest/QtTest>

using namespace teesim;

namespace {

// A policy that always suggests the same move (and counts its readings): the controller's
// gating and epochs are what is tested, not a network.
class FixedPolicy : public rl::GuidancePolicy {
public:
    explicit FixedPolicy(std::array<double, probe::kDof> action) : m_action(action) {}
    const rl::AgentConfig& config() const override { return m_config; }
    std::array<float, probe::kDof> act(const uint8_t*, const uint8_t*, bool) override { return floats(); }
    bool goalConditioned() const override { return true; }
    std::array<float, probe::kDof> actBySearch(const uint8_t*, const uint8_t*) override { return floats(); }
    std::vector<std::array<float, probe::kDof>> actBySearchBatch(const std::vector<const uint8_t*>& o, const std::vector<const uint8_t*>&) override {
        return std::vector<std::array<float, probe::kDof>>(o.size(), floats());
    }
    Guidance guide(const uint8_t* o, const uint8_t* g, bool) override { return guideHybrid(o, g, 0); }
    Guidance guideHybrid(const uint8_t*, const uint8_t*, double) override {
        ++readings;
        Guidance r;
        r.action = m_action;
        r.actorAction = m_action;
        return r;
    }
    std::vector<std::array<float, probe::kDof>> actHybridBatch(const std::vector<const uint8_t*>& o, const std::vector<const uint8_t*>&, double) override {
        return std::vector<std::array<float, probe::kDof>>(o.size(), floats());
    }
    double score(const uint8_t*, const std::array<float, probe::kDof>&, const uint8_t*) override { return 0; }
    int readings = 0;

private:
    std::array<float, probe::kDof> floats() const {
        std::array<float, probe::kDof> f{};
        for (int i = 0; i < probe::kDof; ++i) f[size_t(i)] = float(m_action[size_t(i)]);
        return f;
    }
    std::array<double, probe::kDof> m_action;
    rl::AgentConfig m_config;
};

const char* kCourse = R"({"format": "tee-curriculum", "version": 1, "id": "controller-course", "title": "Controller course",
  "cohort": "default", "defaults": {"patient": "P006"},
  "tasks": [{"id": "assess_2ch", "goal_view": "me_2ch", "start": "me_4ch", "time_limit_s": 60}]})";

} // namespace

class TestTrainerController : public QObject {
    Q_OBJECT
private:
    std::shared_ptr<const env::PatientBank> m_bank;
    env::PatientContextPtr m_ctx;
    double m_now = 100;  // the test clock (seconds)
    QTemporaryDir m_dir;
    int64_t m_storedAttempt = 0;

    void makeController(ui::TrainerController& c) {
        c.setClock([this] { return m_now; });
        c.setPatient(m_ctx, "P006");
    }
    // A frame of the controller's state shown (what the window's render hands back).
    void showFrame(ui::TrainerController& c) { c.frameShown(c.state(), m_ctx->kinematics->forward(c.state()).plane); }

private Q_SLOTS:
    void initTestCase() {
        m_bank = std::make_shared<env::PatientBank>(anatomy::Cohort::byName("default"));
        m_ctx = m_bank->get("P006");
        QVERIFY(m_ctx->viewStates.count("me_4ch") && m_ctx->viewStates.count("me_2ch"));
        QVERIFY(m_dir.isValid());
    }

    void patientStartsAtMe4ch() {
        ui::TrainerController c;
        makeController(c);
        QCOMPARE(c.patientId(), std::string("P006"));
        QVERIFY(c.state() == m_ctx->viewStates.at("me_4ch"));
        QVERIFY(!c.hasGoal());
        QCOMPARE(c.updateErrors().text, std::string("Pick a goal view to see the errors."));
        QVERIFY(c.goalUnavailable("me_2ch").empty());
        QVERIFY(!c.goalUnavailable("no_such_view").empty());
    }

    void attemptFromGoalChoiceToScore() {
        ui::TrainerController c;
        makeController(c);
        showFrame(c);
        const probe::ProbeState goal = m_ctx->viewStates.at("me_2ch");
        c.setPoseGoal("me_2ch", goal);
        QVERIFY(c.attempt().has_value());
        // A goal looked at and left untouched is no attempt.
        c.clearGoal();
        QVERIFY(c.attempts().empty() && !c.attempt());

        c.setPoseGoal("me_2ch", goal);
        const double startS = m_now;
        const Vec3 tip0 = m_ctx->kinematics->forward(c.state()).plane.originMm;
        probe::ProbeState half = c.state();
        half.omniplaneDeg = 0.5 * (half.omniplaneDeg + goal.omniplaneDeg);
        c.setState(half, 2);
        showFrame(c);
        const Vec3 tip1 = m_ctx->kinematics->forward(c.state()).plane.originMm;
        const ui::TrainerController::Errors far = c.updateErrors();
        QVERIFY2(far.text.rfind("Position ", 0) == 0, far.text.c_str());
        QVERIFY(c.attempts().empty());
        m_now += 7.5;
        // The goal pose reached, but its frame still rendering: not yet the goal.
        c.setState(goal, -1);
        c.setRenderPending(true);
        c.updateErrors();
        QVERIFY(c.attempts().empty());
        c.setRenderPending(false);
        showFrame(c);
        const Vec3 tip2 = m_ctx->kinematics->forward(c.state()).plane.originMm;
        const ui::TrainerController::Errors at = c.updateErrors();
        QVERIFY2(at.text.find("goal reached") != std::string::npos, at.text.c_str());
        QVERIFY(!at.taskReached);
        QCOMPARE(int(c.attempts().size()), 1);
        const ui::Attempt& a = c.attempts().front();
        QCOMPARE(a.goal, QStringLiteral("me_2ch"));
        QVERIFY(a.reached && !a.autopilot);
        QCOMPARE(a.moves, 2);
        QCOMPARE(a.seconds, m_now - startS);
        QVERIFY(std::abs(a.pathMm - ((tip1 - tip0).norm() + (tip2 - tip1).norm())) < 1e-9);
        QVERIFY(a.finalPositionMm < 1e-6 && a.finalAngleDeg < 1e-6);
        // The session file holds it.
        const QString path = m_dir.filePath("session.json");
        ui::writeSessionFile(path, c.attempts());
        QFile f(path);
        QVERIFY(f.open(QIODevice::ReadOnly));
        const Json j = Json::parse(f.readAll().toStdString());
        QCOMPARE(j.at("attempts").size(), size_t(1));
        QCOMPARE(j["attempts"][0]["moves"].get<int>(), 2);
    }

    void guidanceDropsReadingsOfAnEarlierEpoch() {
        ui::TrainerController c;
        makeController(c);
        showFrame(c);
        auto policy = std::make_shared<FixedPolicy>(std::array<double, probe::kDof>{0, 0, 1, 0, 0});
        c.setPolicy(policy, std::nullopt);
        const std::optional<ui::PanelGuidance> noGoal = c.immediateGuidance();
        QVERIFY(noGoal && noGoal->kind == ui::PanelGuidance::Kind::Message);
        QCOMPARE(noGoal->text, std::string("Pick a goal view for guidance."));

        c.setPoseGoal("me_2ch", m_ctx->viewStates.at("me_2ch"));
        QVERIFY(!c.immediateGuidance());  // the policy must read
        const ui::GuidanceReading early = c.readingJob()();
        QVERIFY(policy->readings > 0);
        c.setGuidanceMode(eval::GuidanceMode::Actor);  // a new epoch: the reading in flight is stale
        bool current = true;
        QVERIFY(!c.acceptReading(early, &current));
        QVERIFY(!current);
        QCOMPARE(c.guidanceUpdates(), 0);

        const std::optional<ui::PanelGuidance> shown = c.acceptReading(c.readingJob()(), &current);
        QVERIFY(current && shown);
        QCOMPARE(int(shown->kind), int(ui::PanelGuidance::Kind::Arrows));
        QCOMPARE(shown->action[2], 1.0);
        QCOMPARE(c.shown().action[2], 1.0);
        QCOMPARE(c.guidanceUpdates(), 1);
        QVERIFY(c.lastReading().has_value());

        // The autopilot follows the shown arrows; it waits while a reading is in flight and stops
        // after its step limit, saying why.
        c.setAutopilot(true);
        QCOMPARE(int(c.autopilotStep(true).kind), int(ui::AutopilotStep::Kind::Wait));
        const ui::AutopilotStep move = c.autopilotStep(false);
        QCOMPARE(int(move.kind), int(ui::AutopilotStep::Kind::Move));
        QVERIFY(move.next == c.moved({0, 0, 1, 0, 0}));
        QVERIFY(!(move.next == c.state()));
        c.setAutopilotStepLimit(2);
        const ui::AutopilotStep stop = c.autopilotStep(false);
        QCOMPARE(int(stop.kind), int(ui::AutopilotStep::Kind::Stop));
        QVERIFY2(stop.why.find("after 2 steps") != std::string::npos, stop.why.c_str());
        QVERIFY(!c.autopilot());

        // The hybrid needs a calibration: without one the controller falls back to the search.
        QCOMPARE(int(c.setGuidanceMode(eval::GuidanceMode::Hybrid)), int(eval::GuidanceMode::Search));
    }

    void noArrowsForGoalsTheValidationSaysItCannotReach() {
        // A model whose calibration records where its guidance reaches the goal on the
        // validation split: a goal under half shows "guidance not available" in place of arrows
        // (the exact hint still works); the others get the policy's arrows.
        ui::TrainerController c;
        makeController(c);
        showFrame(c);
        eval::GoalConfidence calibration;
        calibration.atGoalScore = 2;
        calibration.closerScore = 1;
        eval::GoalReach reach;
        reach.guidance = "actor";
        reach.goals["me_2ch"] = {20, 0.85};
        reach.goals["tg_mid_sax"] = {20, 0.10};
        reach.goals[eval::kTemplateGoalKey] = {20, 0.30};
        calibration.reach = reach;
        c.setPolicy(std::make_shared<FixedPolicy>(std::array<double, probe::kDof>{0, 0, 1, 0, 0}), calibration);

        c.setPoseGoal("tg_mid_sax", m_ctx->viewStates.at("tg_mid_sax"));
        const std::optional<ui::PanelGuidance> none = c.immediateGuidance();
        QVERIFY(none && none->kind == ui::PanelGuidance::Kind::Message);
        QVERIFY2(none->text.find("Guidance not available for this goal") != std::string::npos && none->text.find("10 %") != std::string::npos,
                 none->text.c_str());
        QCOMPARE(*c.unreachedGoalShare(), 0.10);
        c.setExactHint(true);
        const std::optional<ui::PanelGuidance> hint = c.immediateGuidance();
        QVERIFY(hint && hint->kind == ui::PanelGuidance::Kind::Arrows && hint->text == "exact hint");
        c.setExactHint(false);

        c.setPoseGoal("me_2ch", m_ctx->viewStates.at("me_2ch"));
        QVERIFY(!c.unreachedGoalShare());
        QVERIFY(!c.immediateGuidance());  // the policy reads
        const std::optional<ui::PanelGuidance> arrows = c.acceptReading(c.readingJob()());
        QVERIFY(arrows && arrows->kind == ui::PanelGuidance::Kind::Arrows);
        // Not measured: offered. Another patient's image of a view: the template share counts.
        c.setPoseGoal("me_lax", m_ctx->viewStates.at("me_lax"));
        QVERIFY(!c.unreachedGoalShare());
        c.setImageGoal("an image", cv::Mat(64, 64, CV_8UC1, cv::Scalar(40)));
        QCOMPARE(*c.unreachedGoalShare(), 0.30);
        // A model without the table offers guidance everywhere.
        calibration.reach.reset();
        c.setPolicy(std::make_shared<FixedPolicy>(std::array<double, probe::kDof>{0, 0, 1, 0, 0}), calibration);
        c.setPoseGoal("tg_mid_sax", m_ctx->viewStates.at("tg_mid_sax"));
        QVERIFY(!c.unreachedGoalShare());
    }

    void exactHintPointsToTheGoalAndHoldsStillThere() {
        ui::TrainerController c;
        makeController(c);
        showFrame(c);
        const probe::ProbeState goal = m_ctx->viewStates.at("me_2ch");
        c.setPoseGoal("me_2ch", goal);
        c.setExactHint(true);
        const std::optional<ui::PanelGuidance> hint = c.immediateGuidance();
        QVERIFY(hint && hint->kind == ui::PanelGuidance::Kind::Arrows);
        const auto expected = probe::expertAction(c.state(), goal, c.step());
        QVERIFY(hint->action == expected);
        c.setState(goal);
        showFrame(c);
        const std::optional<ui::PanelGuidance> hold = c.immediateGuidance();
        QVERIFY(hold && hold->kind == ui::PanelGuidance::Kind::HoldStill);
        // An image-only goal has no pose for the hint.
        c.setImageGoal("goal:image", cv::Mat(64, 64, CV_8UC1, cv::Scalar(90)));
        const std::optional<ui::PanelGuidance> none = c.immediateGuidance();
        QVERIFY(none && none->kind == ui::PanelGuidance::Kind::Message);
        QVERIFY(c.updateErrors().text.find("No ground-truth pose") == 0);
    }

    void assessmentTaskFromRequestToStoredScore() {
        ui::TrainerController c;
        makeController(c);
        showFrame(c);
        c.openProgressDb(m_dir.filePath("progress.sqlite").toStdString());
        const curriculum::Curriculum course = curriculum::parseCurriculum(Json::parse(kCourse), "test");
        QVERIFY(!c.requestTask(course, 0, true, "").empty());  // a database keeps progress under a name
        QVERIFY(!c.requestTask(course, 5, true, "Ada").empty());
        QVERIFY(c.requestTask(course, 0, true, "Ada").empty());
        QVERIFY(c.taskPending() && !c.taskRunning());
        std::string refused;
        const std::optional<probe::ProbeState> start = c.taskStart(&refused);
        QVERIFY2(start, refused.c_str());
        QVERIFY(*start == m_ctx->limits.clamp(m_ctx->viewStates.at("me_4ch")));
        QVERIFY(c.guidanceHidden() && c.errorsHidden());
        c.setState(*start);
        c.setPoseGoal("me_2ch", m_ctx->viewStates.at("me_2ch"));
        QVERIFY(!c.attempt());  // the task records its own attempt
        c.beginTask();
        QVERIFY(c.taskRunning());
        // The assessment hides the guidance, the exact hint, the autopilot and the errors.
        c.setPolicy(std::make_shared<FixedPolicy>(std::array<double, probe::kDof>{1, 0, 0, 0, 0}), std::nullopt);
        const std::optional<ui::PanelGuidance> hidden = c.immediateGuidance();
        QVERIFY(hidden && hidden->text.find("Assessment: no guidance") == 0);
        c.setExactHint(true);
        c.setAutopilot(true);
        QVERIFY(!c.exactHint() && !c.autopilot());
        showFrame(c);
        QCOMPARE(c.updateErrors().text, std::string("Hidden during the assessment."));

        const double startS = m_now;
        m_now += 4;
        c.setState(c.moved({0, 0, 1, 0, 0}), 2);
        m_now += 3;
        c.setState(c.moved({0, 1, 0, 0, 0}), 1);
        QCOMPARE(c.taskSecondsLeft(), 60.0 - 7.0);
        m_now += 2;
        const ui::TaskOutcome out = c.endTask(curriculum::AttemptEnd::Submitted);
        QVERIFY(!c.taskPending() && !c.guidanceHidden() && !c.errorsHidden());
        QVERIFY2(out.record.id > 0, out.text.c_str());
        QVERIFY(out.saveFailure.empty());
        QCOMPARE(out.record.mode, std::string("assessment"));
        QCOMPARE(int(out.record.trajectory.size()), 3);  // the start and two inputs
        QCOMPARE(out.record.trajectory[1].inputDof, 2);
        QCOMPARE(out.record.trajectory[2].tS, 7.0);
        QCOMPARE(out.record.score.metrics.seconds, m_now - startS);
        const probe::PoseError e = probe::poseError(m_ctx->kinematics->forward(c.state()).plane,
                                                    m_ctx->kinematics->forward(m_ctx->viewStates.at("me_2ch")).plane);
        QCOMPARE(out.error.positionMm, e.positionMm);
        QVERIFY(out.text.find("from the expert pose") != std::string::npos);
        QCOMPARE(int(c.attempts().size()), 1);  // the session's table has it too
        QCOMPARE(c.attempts().back().moves, 2);
        // Stored: the database has it and the standings count it.
        const progress::AttemptRecord stored = c.progressDb()->attempt(out.record.id);
        QCOMPARE(int(stored.trajectory.size()), 3);
        std::string error;
        const std::vector<ui::TaskStanding> standings = c.standings(course, "Ada", &error);
        QVERIFY(error.empty());
        QCOMPARE(standings.at(0).attempts, 1);
        QCOMPARE(standings.at(0).bestPositionMm, out.record.score.finalError.positionMm);
        m_storedAttempt = out.record.id;
    }

    void taskTimesOutAtItsLimit() {
        ui::TrainerController c;
        makeController(c);
        const curriculum::Curriculum course = curriculum::parseCurriculum(Json::parse(kCourse), "test");
        QVERIFY(c.requestTask(course, 0, false, "Bea").empty());  // no database: any name, kept unsaved
        QVERIFY(c.taskStart(nullptr));
        QVERIFY(!c.guidanceHidden() && !c.errorsHidden());  // practice with guidance
        c.beginTask();
        m_now += 75;
        QVERIFY(c.taskSecondsLeft() <= 0);
        const ui::TaskOutcome out = c.endTask(curriculum::AttemptEnd::TimedOut);
        QCOMPARE(out.record.id, int64_t(0));
        QVERIFY(out.text.find("not saved: no progress database") != std::string::npos);
        QCOMPARE(out.record.score.metrics.seconds, 60.0);
        QVERIFY(!out.record.score.passed);
        std::string error;
        QCOMPARE(c.standings(course, "Bea", &error).at(0).attempts, 1);  // the unsaved attempt counts in this session
    }

    void replayStepsThroughTheStoredAttempt() {
        QVERIFY(m_storedAttempt > 0);
        ui::TrainerController c;
        makeController(c);
        c.openProgressDb(m_dir.filePath("progress.sqlite").toStdString());
        c.requestReplay(c.progressDb()->attempt(m_storedAttempt));
        QVERIFY(!c.replaying() && c.replayRecord());
        c.beginReplay();
        c.setPoseGoal("me_2ch", m_ctx->viewStates.at("me_2ch"));
        QVERIFY(!c.attempt());  // a replay is no attempt
        c.useRecordedGoal();
        QVERIFY(c.replaying());
        QVERIFY(c.goalPose() && *c.goalPose() == c.replayRecord()->goalState);
        QCOMPARE(c.replayMoments(), 3);
        const ui::ReplayMoment m = c.setReplayMoment(1);
        const progress::AttemptRecord& r = *c.replayRecord();
        QVERIFY(c.state() == r.trajectory[1].state && m.state == c.state());
        QCOMPARE(m.guidance.text, std::string("The attempt was made without guidance."));
        QVERIFY2(m.caption.rfind("2 of 3", 0) == 0 && m.caption.find("omniplane") != std::string::npos, m.caption.c_str());
        QVERIFY(c.setReplayMoment(99).state == r.trajectory[2].state);  // clamped to the last
        c.setReplayMoment(0);
        QCOMPARE(c.replayMomentAt(3.9), 0);
        QCOMPARE(c.replayMomentAt(4.0), 1);
        QCOMPARE(c.replayMomentAt(1e9), 2);
        c.stopReplay();
        QVERIFY(!c.replaying() && !c.replayRecord());
    }
};

QTEST_GUILESS_MAIN(TestTrainerController)
#include "test_trainer_controller.moc"
