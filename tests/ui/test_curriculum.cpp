// Curriculum sessions in the trainer window, headless: a practice task with guidance that ends
// on reaching the goal, an assessment that hides the guidance, the errors and the 3D goal and
// is scored against hand-computed metrics of a scripted input sequence (a test clock times it),
// a time limit, the progress kept in the database across closing and reopening the window, and
// the database's failures (damaged, newer, unwritable) leaving practice working; replay of the
// stored attempts, their video, and the instructor's report. Saves the README's picture of the
// curriculum panel and the report it writes.

#include "anatomy/cohort.h"
#include "progress/progress_db.h"
#include "ui/anatomy_view.h"
#include "ui/curriculum_panel.h"
#include "ui/trainer_window.h"
#include "video/navigation_video.h"
#include "test_util.h"
#include "probe/probe_state.h"

#include <QDir>
#include <QApplication>
#include <QElapsedTimer>
#include <QProcess>
#include <QFileInfo>
#include <QMessageBox>
#include <QSqlDatabase>
#include <QSqlQuery>
#include <QStatusBar>
#include <QTabWidget>
#include <QTemporaryDir>
#include <QtTest/QtTest>

#include <fstream>
#include <iterator>

using namespace teesim;

namespace {

const char* kCourse = R"({"format": "tee-curriculum", "version": 1, "id": "test-course", "title": "Test course",
  "description": "Three tasks on the default patient.", "cohort": "default", "defaults": {"patient": "P006"},
  "tasks": [
    {"id": "practice_4ch", "goal_view": "me_4ch", "start": "neutral", "guidance": true, "time_limit_s": 300},
    {"id": "assess_2ch", "goal_view": "me_2ch", "start": "me_4ch", "time_limit_s": 60},
    {"id": "template_4ch", "goal_view": "me_4ch", "goal_source": "template", "template_patient": "P016", "start": "me_2ch",
     "time_limit_s": 30}]})";

std::string readAll(const QString& p) {
    std::ifstream in(p.toStdString(), std::ios::binary);
    return std::string((std::istreambuf_iterator<char>(in)), {});
}

} // namespace

class TestCurriculum : public QObject {
    Q_OBJECT
private:
    QTemporaryDir m_dir;
    std::shared_ptr<const env::PatientBank> m_bank;
    env::PatientContextPtr m_ctx;  // P006, as the window has it
    std::unique_ptr<ui::TrainerWindow> m_window;
    double m_now = 0;  // the test clock (seconds)
    int64_t m_practiceId = 0, m_assessmentId = 0;  // stored attempts, replayed below

    QString dbPath() const { return m_dir.filePath("progress.sqlite"); }
    QString courseDir() const { return m_dir.filePath("curricula"); }

    void openWindow() {
        m_window = std::make_unique<ui::TrainerWindow>(m_bank, "P006");
        m_window->setClockForTest([this] { return m_now; });
        m_window->setCurriculaDirs({courseDir()});
        m_window->show();
        QTRY_VERIFY_WITH_TIMEOUT(m_window->patientReady() && m_window->framesShown() > 0, testing::kAsyncWaitMs);
        m_window->curriculumPanel()->setTrainee("Ada");
    }

    void startAndWait(int task, bool assessment) {
        m_window->curriculumPanel()->setAssessment(assessment);
        m_window->startTask(task);
        QTRY_VERIFY_WITH_TIMEOUT(m_window->taskRunning(), testing::kAsyncWaitMs);
    }

    void press(double atS, Qt::Key key) {
        m_now = atS;
        QTest::keyClick(m_window.get(), key);
    }

private Q_SLOTS:
    void initTestCase() {
        QVERIFY(m_dir.isValid());
        QVERIFY(QDir().mkpath(courseDir()));
        std::ofstream(courseDir().toStdString() + "/test-course.json") << kCourse;
        qputenv("TEE_PROGRESS_DB", dbPath().toUtf8());  // the window opens this at start
        auto cohort = anatomy::Cohort::byName("default");
        m_bank = std::make_shared<const env::PatientBank>(cohort);
        m_ctx = m_bank->get("P006");
        openWindow();
        QCOMPARE(QString::fromStdString(m_window->progressDb()->path()), dbPath());
        QCOMPARE(int(m_window->curriculumPanel()->curricula().size()), 1);
    }

    void aPracticeTaskEndsOnReachingTheGoal() {
        startAndWait(0, false);
        // The neutral start: mid-oesophageal at the ME 4CH depth, everything else zero.
        const probe::ProbeState me4 = m_ctx->viewStates.at("me_4ch");
        QCOMPARE(m_window->state().advanceMm, me4.advanceMm);
        QCOMPARE(m_window->state().rotationDeg, 0.0);
        QCOMPARE(m_window->state().omniplaneDeg, 0.0);
        QVERIFY(!m_window->guidanceHidden());
        QVERIFY(!m_window->errorsHidden());
        m_window->setExactHint(true);
        QTRY_VERIFY_WITH_TIMEOUT(m_window->hasGuidance(), testing::kAsyncWaitMs);  // guidance is allowed here
        QTRY_VERIFY_WITH_TIMEOUT(m_window->anatomyView()->goalProbeVisible() || !m_window->anatomyView()->available(), testing::kAsyncWaitMs);
        m_now = 12;
        m_window->setState(me4);
        QTRY_VERIFY_WITH_TIMEOUT(!m_window->taskRunning(), testing::kAsyncWaitMs);
        m_window->setExactHint(false);
        const auto a = m_window->lastTaskAttempt();
        QVERIFY(a && a->id > 0);
        m_practiceId = a->id;
        QCOMPARE(a->score.end, curriculum::AttemptEnd::Reached);
        QVERIFY(a->score.passed);
        QCOMPARE(a->mode, std::string("practice"));
        QVERIFY(a->guidance);
        QVERIFY(a->trajectory.size() >= 2);
        QVERIFY(a->trajectory.front().state == probe::ProbeState({me4.advanceMm, 0, 0, 0, 0}));
        // Stored, and the panel moves on to the next task.
        progress::ProgressDb db(dbPath().toStdString());
        const auto rows = db.attempts(*db.findTrainee("Ada"));
        QCOMPARE(int(rows.size()), 1);
        QCOMPARE(rows[0].taskId, std::string("practice_4ch"));
        QVERIFY(rows[0].score.passed);
        QCOMPARE(rows[0].imaging.at("depth_mm").get<double>(), m_window->imaging().sector.depthMm);  // the machine's knobs go with it
        QCOMPARE(rows[0].imaging.at("frequency_mhz").get<double>(), m_window->imaging().sector.frequencyMhz);
        QCOMPARE(m_window->curriculumPanel()->nextTask(), 1);
        QVERIFY(m_window->curriculumPanel()->taskText(0).startsWith("✓"));
        QVERIFY(m_window->taskBarText().contains("Passed"));
    }

    void anAssessmentHidesTheAidsAndScoresTheScriptedInputs() {
        m_now = 100;
        startAndWait(1, true);
        const double t0 = 100;
        const probe::ProbeState start = m_window->state();
        QVERIFY(start == m_ctx->viewStates.at("me_4ch"));
        QVERIFY(m_window->guidanceHidden());
        QVERIFY(m_window->errorsHidden());
        m_window->setExactHint(true);  // refused: no arrows in an assessment
        m_window->setAutopilot(true);
        QTest::qWait(300);
        QVERIFY(!m_window->hasGuidance());
        QVERIFY(!m_window->autopilotRunning());
        QCOMPARE(m_window->errorText(), QString("Hidden during the assessment."));
        QVERIFY(!m_window->anatomyView()->goalProbeVisible());
        QTRY_VERIFY_WITH_TIMEOUT(!m_window->goalImage().isNull(), testing::kAsyncWaitMs);  // the goal image is shown

        // Advance twice 0.2 s apart (one movement), a 1.3 s pause, the omniplane back twice (a
        // second movement), then "this is my view" at 6 s.
        press(t0 + 1.5, Qt::Key_W);
        press(t0 + 1.7, Qt::Key_W);
        press(t0 + 3.0, Qt::Key_Q);
        press(t0 + 3.2, Qt::Key_Q);
        m_now = t0 + 6.0;
        QTest::keyClick(m_window.get(), Qt::Key_Return);
        QVERIFY(!m_window->taskRunning());

        // The same inputs by hand.
        const probe::ActionScale step;
        std::vector<probe::ProbeState> states = {start};
        for (const auto& a : {probe::DofVector{1, 0, 0, 0, 0}, probe::DofVector{1, 0, 0, 0, 0},
                              probe::DofVector{0, 0, -1, 0, 0}, probe::DofVector{0, 0, -1, 0, 0}})
            states.push_back(probe::applyAction(states.back(), a, step, m_ctx->limits));
        double path = 0;
        int fast = 0;
        for (size_t i = 1; i < states.size(); ++i) {
            const double d = (m_ctx->kinematics->forward(states[i]).plane.originMm - m_ctx->kinematics->forward(states[i - 1]).plane.originMm).norm();
            path += d;
            fast += d / 0.1 > curriculum::kPeakSpeedMmPerS;  // each input alone in its 0.1 s interval
        }
        const probe::PoseError error =
            probe::poseError(m_ctx->kinematics->forward(states.back()).plane, m_ctx->kinematics->forward(m_ctx->viewStates.at("me_2ch")).plane);

        const auto a = m_window->lastTaskAttempt();
        QVERIFY(a && a->id > 0);
        m_assessmentId = a->id;
        QCOMPARE(a->mode, std::string("assessment"));
        QVERIFY(!a->guidance);
        QCOMPARE(a->score.end, curriculum::AttemptEnd::Submitted);
        QVERIFY(std::abs(a->score.metrics.seconds - 6.0) < 1e-9);
        QCOMPARE(a->score.metrics.movements, 2);
        QCOMPARE(a->score.metrics.peakMovements, fast);
        QVERIFY(fast >= 2);  // the advance steps move the tip 2 mm in one interval
        QVERIFY(std::abs(a->score.metrics.pathMm - path) < 1e-6);
        QVERIFY(std::abs(a->score.metrics.idleS - (1.5 + 1.3 + 2.8)) < 1e-6);
        QVERIFY(std::abs(a->score.finalError.positionMm - error.positionMm) < 1e-9);
        QVERIFY(std::abs(a->score.finalError.angleDeg - error.angleDeg) < 1e-9);
        QCOMPARE(a->score.passed, error.positionMm <= 5 && error.angleDeg <= 10);
        QVERIFY(m_window->state() == states.back());

        // The database row and its trajectory: the start and the four inputs, on their DOFs.
        progress::ProgressDb db(dbPath().toStdString());
        const progress::AttemptRecord row = db.attempt(a->id);
        QCOMPARE(row.taskId, std::string("assess_2ch"));
        QCOMPARE(row.score.metrics.movements, 2);
        QVERIFY(row.startState == start);
        QVERIFY(row.goalState == m_ctx->viewStates.at("me_2ch"));
        std::vector<int> dofs;
        for (const auto& s : row.trajectory) dofs.push_back(s.inputDof);
        QCOMPARE(dofs, (std::vector<int>{-1, 0, 0, 2, 2}));
        for (size_t i = 0; i < states.size(); ++i) QVERIFY(row.trajectory[i].state == states[i]);
        for (const auto& s : row.trajectory) QVERIFY(!s.guidance);  // none was shown
        const auto sessions = db.sessions(*db.findTrainee("Ada"));
        QCOMPARE(int(sessions.size()), 2);  // practice, then assessment
        QCOMPARE(sessions[1].mode, std::string("assessment"));
        // The aids are back after the assessment.
        QVERIFY(!m_window->guidanceHidden());
        QVERIFY(m_window->errorText() != QString("Hidden during the assessment."));
    }

    void aStoredAttemptReplaysAsItWas() {
        // The practice attempt showed the exact hint's arrows; the assessment none.
        progress::ProgressDb db(dbPath().toStdString());
        for (const int64_t id : {m_practiceId, m_assessmentId}) {
            const progress::AttemptRecord row = db.attempt(id);
            QVERIFY(m_window->replayAttempt(id));
            QTRY_VERIFY_WITH_TIMEOUT(m_window->replaying(), testing::kAsyncWaitMs);
            QCOMPARE(m_window->replayMoments(), int(row.trajectory.size()));
            int withArrows = 0;
            for (int i = int(row.trajectory.size()) - 1; i >= 0; --i) {  // backwards, as an instructor stepping back
                m_window->setReplayMoment(i);
                const auto& s = row.trajectory[size_t(i)];
                QVERIFY(m_window->state() == s.state);
                QCOMPARE(m_window->hasGuidance(), s.guidance.has_value());
                if (s.guidance) {
                    QVERIFY(m_window->guidance() == *s.guidance);
                    ++withArrows;
                }
            }
            if (id == m_practiceId) QVERIFY(withArrows > 0);
            // The images follow the recorded probe.
            const int frames = m_window->framesShown();
            m_window->setReplayMoment(int(row.trajectory.size()) - 1);
            QTRY_VERIFY_WITH_TIMEOUT(m_window->framesShown() > frames, testing::kAsyncWaitMs);
            if (id == m_assessmentId) {  // "Record…" of the replay: one frame per 1/8 s of the attempt
                const QString video = m_dir.filePath("replay.png");
                QString written;
                QCOMPARE(m_window->recordVideo(video, &written), QString());
                QCOMPARE(written, video);
                QCOMPARE(video::apngFrameCount(video.toStdString()), int(std::floor(row.score.metrics.seconds * video::kDefaultFps + 1e-9)) + 1);
            }
            QTest::keyClick(m_window.get(), Qt::Key_Left);  // keys step through the recording
            QCOMPARE(m_window->replayMoment(), int(row.trajectory.size()) - 2);
            QVERIFY(m_window->state() == row.trajectory[row.trajectory.size() - 2].state);
            m_window->stopReplay();
            QVERIFY(!m_window->replaying());
        }
        QVERIFY(!m_window->replayAttempt(987654));  // unknown: a dialog, nothing replayed
        QVERIFY(!m_window->replaying());
        for (auto* box : m_window->findChildren<QMessageBox*>()) delete box;
    }

    void theTimeLimitEndsTheAttempt() {
        m_now = 200;
        startAndWait(2, false);  // its goal image comes from a template patient
        QCOMPARE(m_window->templatePatient(), QString("P016"));
        QVERIFY(m_window->state() == m_ctx->viewStates.at("me_2ch"));
        m_now = 215;
        m_window->tickTask();
        QVERIFY(m_window->taskRunning());
        QVERIFY(m_window->taskBarText().contains("0:15 left"));
        m_now = 230.5;
        m_window->tickTask();
        QVERIFY(!m_window->taskRunning());
        const auto a = m_window->lastTaskAttempt();
        QCOMPARE(a->score.end, curriculum::AttemptEnd::TimedOut);
        QVERIFY(!a->score.passed);
        QVERIFY(a->score.verdict.find("time limit of 30 s reached") != std::string::npos);
        QCOMPARE(a->score.metrics.seconds, 30.0);
        QCOMPARE(a->templatePatient, std::string("P016"));
    }

    void theProgressIsKeptWhenTheTrainerReopens() {
        const QString before = m_window->curriculumPanel()->taskText(0);
        m_window.reset();
        openWindow();
        ui::CurriculumPanel* panel = m_window->curriculumPanel();
        panel->setAssessment(false);
        QCOMPARE(panel->taskText(0), before);
        QVERIFY(panel->taskText(0).startsWith("✓"));
        QVERIFY(panel->taskText(2).startsWith("✗"));  // timed out
        QVERIFY(panel->progressText().startsWith("1 of 3 tasks passed"));
        // The README's picture of the curriculum panel.
        auto* tabs = m_window->findChild<QTabWidget*>("side_tabs");
        QVERIFY(tabs);
        tabs->setCurrentWidget(panel);
        QTest::qWait(100);
        QVERIFY(panel->grab().save(QDir::currentPath() + "/curriculum_panel.png"));
        tabs->setCurrentIndex(0);
    }

    void aDamagedDatabaseIsOfferedAFreshOneAndKept() {
        const QString bad = m_dir.filePath("damaged.sqlite");
        const std::string garbage(4096, 'z');
        std::ofstream(bad.toStdString(), std::ios::binary) << garbage;
        m_window->openProgressDb(bad);
        QVERIFY(!m_window->progressDb());
        QVERIFY(m_window->curriculumPanel()->databaseStatus().startsWith("Not saved"));
        QTRY_VERIFY_WITH_TIMEOUT(m_window->findChild<QMessageBox*>("corrupt_database"), testing::kAsyncWaitMs);
        const QString kept = m_window->startFreshProgressDb();
        QVERIFY(!kept.isEmpty());
        QCOMPARE(readAll(kept), garbage);  // nothing lost
        QVERIFY(m_window->progressDb() && !m_window->progressDb()->readOnly());
        delete m_window->findChild<QMessageBox*>("corrupt_database");
    }

    void withoutAWritableDatabasePracticeStillWorks() {
        // A newer trainer's database: read-only, attempts are scored but not saved.
        const QString newer = m_dir.filePath("newer.sqlite");
        { progress::ProgressDb create(newer.toStdString()); }
        {
            QSqlDatabase raw = QSqlDatabase::addDatabase("QSQLITE", "raw");
            raw.setDatabaseName(newer);
            QVERIFY(raw.open());
            QSqlQuery(raw).exec("PRAGMA user_version = 99");
            raw.close();
        }
        QSqlDatabase::removeDatabase("raw");
        const std::string bytes = readAll(newer);
        m_window->openProgressDb(newer);
        QVERIFY(m_window->progressDb() && m_window->progressDb()->readOnly());
        QVERIFY(m_window->curriculumPanel()->databaseStatus().contains("newer than this trainer's"));
        m_now = 300;
        startAndWait(0, false);
        m_now = 301;
        m_window->submitView();
        QCOMPARE(m_window->lastTaskAttempt()->id, int64_t(0));
        QVERIFY(m_window->taskBarText().contains("not saved"));
        QCOMPARE(readAll(newer), bytes);

        // No place to write at all (the folder is a file): practice goes on, kept in the window.
        std::ofstream(m_dir.filePath("a-file").toStdString()) << "x";
        m_window->openProgressDb(m_dir.filePath("a-file/progress.sqlite"));
        QVERIFY(!m_window->progressDb());
        QVERIFY(m_window->curriculumPanel()->databaseStatus().startsWith("Not saved"));
        m_now = 400;
        startAndWait(1, false);
        m_now = 401;
        m_window->setState(m_ctx->viewStates.at("me_2ch"));
        QTRY_VERIFY_WITH_TIMEOUT(!m_window->taskRunning(), testing::kAsyncWaitMs);
        QVERIFY(m_window->lastTaskAttempt()->score.passed);
        QVERIFY(m_window->curriculumPanel()->taskText(1).startsWith("✓"));  // this window's attempts
        m_window->openProgressDb(dbPath());
    }

    void aBadCurriculumIsRefusedAndTheTrainerStaysUsable() {
        const QString dir = m_dir.filePath("bad-curricula");
        QVERIFY(QDir().mkpath(dir));
        std::string text = kCourse;
        text.replace(text.find("\"me_2ch\", \"start\""), 8, "\"me_9ch\"");
        std::ofstream(dir.toStdString() + "/broken.json") << text;
        m_window->setCurriculaDirs({courseDir(), dir});
        QCOMPARE(int(m_window->curriculumPanel()->curricula().size()), 1);
        const QString status = m_window->statusBar()->currentMessage();
        QVERIFY2(status.contains("broken.json: task 2 'assess_2ch': field 'goal_view' names an unknown view 'me_9ch'"), qPrintable(status));
        const int frames = m_window->framesShown();
        QTest::keyClick(m_window.get(), Qt::Key_W);
        QTRY_VERIFY_WITH_TIMEOUT(m_window->framesShown() > frames, testing::kAsyncWaitMs);
    }

    void theInstructorsReportIsWritten() {
        const QString path = m_dir.filePath("report-Ada.pdf");
        QCOMPARE(m_window->writeReport(path), QString());
        QVERIFY(QFileInfo(path).size() > 1000);
        QVERIFY(readAll(path).rfind("%PDF", 0) == 0);
        QFile::remove(QDir::currentPath() + "/instructor_report.pdf");  // for the README's pictures of the report
        QVERIFY(QFile::copy(path, QDir::currentPath() + "/instructor_report.pdf"));
    }
};

namespace {
// The child of the kill test: a trainer window running assessment attempts one after another
// until it is killed.
int childSession(const QString& dbPath, const QString& curricula) {
    qputenv("TEE_PROGRESS_DB", dbPath.toUtf8());
    auto bank = std::make_shared<const env::PatientBank>(anatomy::Cohort::byName("default"));
    ui::TrainerWindow window(bank, "P006");
    window.setCurriculaDirs({curricula});
    window.show();
    auto waitFor = [](auto done) {
        QElapsedTimer clock;
        clock.start();
        while (!done()) {
            if (clock.elapsed() > testing::kAsyncWaitMs) std::exit(3);
            QApplication::processEvents(QEventLoop::AllEvents, 50);
        }
    };
    waitFor([&] { return window.patientReady() && window.framesShown() > 0; });
    window.curriculumPanel()->setTrainee("Kim");
    window.curriculumPanel()->setAssessment(true);
    for (;;) {
        window.startTask(1);
        waitFor([&] { return window.taskRunning(); });
        for (const Qt::Key k : {Qt::Key_W, Qt::Key_W, Qt::Key_E}) QTest::keyClick(&window, k);
        window.submitView();
    }
}
} // namespace

class TestCurriculumKill : public QObject {
    Q_OBJECT
private Q_SLOTS:
    void aTrainerKilledMidSessionKeepsItsStoredAttempts() {
        // The trainer process is killed (SIGKILL) in the middle of a session, three times; each
        // time the database reopens consistent with every stored attempt whole, and the attempts
        // of earlier runs are all still there.
        QTemporaryDir dir;
        QVERIFY(QDir().mkpath(dir.filePath("curricula")));
        std::ofstream(dir.filePath("curricula/test-course.json").toStdString()) << kCourse;
        const QString db = dir.filePath("progress.sqlite");
        size_t stored = 0;
        for (int run = 0; run < 3; ++run) {
            QProcess child;
            child.setProcessChannelMode(QProcess::ForwardedErrorChannel);
            child.start(QCoreApplication::applicationFilePath(), {"--child-session", db, dir.filePath("curricula")});
            QVERIFY(child.waitForStarted(10000));
            // Until this run has stored two more attempts, then a little longer: mid-attempt.
            QElapsedTimer clock;
            clock.start();
            size_t now = stored;
            while (now < stored + 2) {
                QVERIFY2(clock.elapsed() < testing::kAsyncWaitMs && child.state() == QProcess::Running, "the trainer stored no attempts");
                QTest::qWait(200);
                if (!QFileInfo::exists(db)) continue;
                progress::ProgressDb peek(db.toStdString());
                now = 0;
                for (const auto& t : peek.trainees()) now += peek.attempts(t.id).size();
            }
            QTest::qWait(50 + 97 * run);
            child.kill();
            QVERIFY(child.waitForFinished(30000));
            QCOMPARE(child.exitStatus(), QProcess::CrashExit);

            progress::ProgressDb reopened(db.toStdString());
            QCOMPARE(reopened.integrityCheck(), std::string("ok"));
            const auto kim = reopened.findTrainee("Kim");
            QVERIFY(kim);
            const auto attempts = reopened.attempts(*kim);
            QVERIFY(attempts.size() >= stored + 2);
            for (const auto& a : attempts) {
                const auto whole = reopened.attempt(a.id);  // throws on a partial trajectory
                QCOMPARE(whole.trajectory.front().inputDof, -1);
                QCOMPARE(int(whole.trajectory.size()), 4);  // the start and three keys
            }
            const auto sessions = reopened.sessions(*kim);
            QCOMPARE(int(sessions.size()), run + 1);
            QVERIFY(sessions.back().ended.empty());  // killed mid-session: no end time
            stored = attempts.size();
        }
    }
};

int main(int argc, char** argv) {
    QApplication app(argc, argv);
    if (argc >= 4 && std::string(argv[1]) == "--child-session") return childSession(argv[2], argv[3]);
    TestCurriculum sessions;
    TestCurriculumKill kill;
    const int a = QTest::qExec(&sessions, argc, argv);
    return a | QTest::qExec(&kill, argc, argv);
}
#include "test_curriculum.moc"
