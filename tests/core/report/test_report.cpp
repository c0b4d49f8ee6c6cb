// The instructor's report: a PDF with the expected pages (summary, learning curves, one page per
// three attempts) and text (read back with poppler's pdftotext): the trainee, each task's best
// and last attempt, the sessions, the attempts with their expert reference. An unknown trainee
// is refused naming the known ones, and an existing report is replaced only whole.

#include "common/time_stamp.h"
#include "common/error.h"
#include "env/patient_bank.h"
#include "progress/progress_db.h"
#include "report/instructor_report.h"
#include "curriculum/attempt_metrics.h"
#include "curriculum/curriculum.h"
#include "probe/expert.h"

#include <QProcess>
#include <QStandardPaths>
#include <QTemporaryDir>
#include <QtTest/QtTest>

#include <filesystem>
#include <fstream>

using namespace teesim;

namespace {

// An attempt at a task of the shipped basic curriculum: from its start view towards its goal
// by `steps` exact-hint moves, one input each 0.5 s.
progress::AttemptRecord attemptAt(const env::PatientContext& ctx, int64_t session, const std::string& mode, const std::string& start,
                                  const std::string& goal, int steps) {
    progress::AttemptRecord a;
    a.sessionId = session;
    a.curriculum = "basic-perioperative";
    a.taskId = goal;
    a.patient = "P006";
    a.goalView = goal;
    a.mode = mode;
    a.guidance = mode == "practice";
    a.started = utcTimestamp();
    a.timeLimitS = 180;
    a.startState = ctx.viewStates.at(start);
    a.goalState = ctx.viewStates.at(goal);
    probe::ProbeState s = a.startState;
    const probe::ActionScale step;
    for (int i = 0; i <= steps; ++i) {
        curriculum::TrajectorySample t;
        t.tS = 0.5 * i;
        t.state = s;
        t.tipMm = ctx.kinematics->forward(s).plane.originMm;
        t.inputDof = i == 0 ? -1 : 5;
        a.trajectory.push_back(t);
        s = probe::applyAction(s, probe::expertAction(s, a.goalState, step), step, ctx.limits);
    }
    const double end = 0.5 * steps + 1;
    const probe::PoseError e = probe::poseError(ctx.kinematics->forward(a.trajectory.back().state).plane, ctx.kinematics->forward(a.goalState).plane);
    curriculum::CurriculumTask task;
    a.score = curriculum::scoreAttempt(task, curriculum::kinematicMetrics(a.trajectory, end), e, curriculum::AttemptEnd::Submitted);
    return a;
}

QString pdfText(const QString& path) {
    QProcess p;
    p.start("pdftotext", {"-layout", path, "-"});
    if (!p.waitForFinished(60000)) return {};
    return QString::fromUtf8(p.readAllStandardOutput());
}

} // namespace

class TestReport : public QObject {
    Q_OBJECT
private Q_SLOTS:
    void aReportHasItsSectionsPagesAndText() {
        QTemporaryDir dir;
        progress::ProgressDb db(dir.filePath("progress.sqlite").toStdString());
        env::PatientBank bank(anatomy::Cohort::byName("default"));
        const auto ctx = bank.get("P006");
        const int64_t ada = db.addTrainee("Ada Lovelace");
        db.addTrainee("Ben");
        const int64_t s1 = db.beginSession(ada, "basic-perioperative", "practice");
        db.addAttempt(attemptAt(*ctx, s1, "practice", "me_4ch", "me_2ch", 2));    // stops short
        db.addAttempt(attemptAt(*ctx, s1, "practice", "me_4ch", "me_2ch", 200));  // reaches it
        db.endSession(s1);
        const int64_t s2 = db.beginSession(ada, "basic-perioperative", "assessment");
        db.addAttempt(attemptAt(*ctx, s2, "assessment", "me_2ch", "me_lax", 200));
        db.addAttempt(attemptAt(*ctx, s2, "assessment", "me_4ch", "me_2ch", 1));
        db.endSession(s2);

        std::vector<std::string> errors;
        report::ReportOptions o;
        o.trainee = "Ada Lovelace";
        o.outPath = dir.filePath("ada.pdf").toStdString();
        o.curricula = curriculum::loadCurricula({curriculum::shippedCurriculaDir()}, errors);
        std::ofstream(o.outPath) << "an older report";
        const report::ReportResult r = report::writeInstructorReport(db, o);
        QCOMPARE(r.attempts, 4);
        QCOMPARE(r.sessions, 2);
        // Summary, learning curves, and the four attempts at three per page.
        QCOMPARE(r.pages, 2 + (4 + report::kAttemptsPerPage - 1) / report::kAttemptsPerPage);
        QCOMPARE(report::pdfPageCount(o.outPath), r.pages);

        if (QStandardPaths::findExecutable("pdftotext").isEmpty()) QSKIP("pdftotext (poppler-utils) is not installed");
        // Table cells wrap words at their hyphens ("Mid-" / "oesophageal").
        const QString text = pdfText(dir.filePath("ada.pdf")).simplified().replace("- ", "-").replace(QChar(0xFB01), "fi");  // and "ﬁ" is a ligature
        for (const char* expected : {"Instructor report: Ada Lovelace", "2 sessions, 4 attempts", "1. Tasks: best and last attempt",
                                     "Basic perioperative exam", "ME 2CH — Mid-oesophageal two-chamber", "ME LAX", "2. Learning curves over 2 sessions",
                                     "3. Attempts, with the expert reference", "Attempt 4", "Expert reference (autopilot on the exact hint, same start)",
                                     "final image", "not passed (angle"})
            QVERIFY2(text.contains(QString::fromUtf8(expected)), expected);
        QVERIFY(!text.contains("Ben"));
    }

    void anUnknownTraineeIsRefused() {
        QTemporaryDir dir;
        progress::ProgressDb db(dir.filePath("progress.sqlite").toStdString());
        db.addTrainee("Cleo");
        report::ReportOptions o;
        o.trainee = "Dan";
        o.outPath = dir.filePath("dan.pdf").toStdString();
        try {
            report::writeInstructorReport(db, o);
            QFAIL("an unknown trainee's report was written");
        } catch (const Error& e) {
            QVERIFY(std::string(e.what()).find("no trainee 'Dan' (trainees: Cleo)") != std::string::npos);
        }
        QVERIFY(!std::filesystem::exists(o.outPath));
    }
};

QTEST_MAIN(TestReport)
#include "test_report.moc"
