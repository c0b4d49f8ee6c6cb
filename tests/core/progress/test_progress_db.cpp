// The trainee progress database: rows written and read back, the schema version (a newer file
// opens read-only), a corrupt file reported and moved aside without loss, an unwritable place
// refused, two connections sharing the file, and processes killed mid-session (SIGKILL, two
// writers at once) leaving a consistent database with every stored attempt complete.
// TEE_KILL_SEED replays a sequence of kills.

#include "common/time_stamp.h"
#include "common/rng.h"
#include "progress/progress_db.h"
#include "test_util.h"
#include "probe/probe_state.h"

#include <QCoreApplication>
#include <QProcess>
#include <QSqlDatabase>
#include <QSqlError>
#include <QSqlQuery>
#include <QtTest/QtTest>

#include <chrono>
#include <filesystem>
#include <fstream>
#include <iterator>

using namespace teesim;
using namespace teesim::progress;
namespace fs = std::filesystem;

namespace {

constexpr int kChildSamples = 400;  // trajectory length of the killed writers' attempts

fs::path freshDir(const std::string& name) {
    const fs::path dir = testing::processTempDir() / name;
    fs::remove_all(dir);
    fs::create_directories(dir);
    return dir;
}

AttemptRecord anAttempt(int64_t session, int samples, double seed) {
    AttemptRecord a;
    a.sessionId = session;
    a.curriculum = "basic-perioperative";
    a.taskId = "me_2ch";
    a.patient = "P006";
    a.goalView = "me_2ch";
    a.templatePatient = "P0700";
    a.mode = "assessment";
    a.guidance = false;
    a.autopilot = true;
    a.started = utcTimestamp();
    a.timeLimitS = 120;
    a.imaging = Json{{"depth_mm", 100.0}, {"frequency_mhz", 7.0}, {"tgc_bands_db", {0, 0, 0, 0, 0, 0, 5, 10}}};
    a.pass = {4.5, 9.5};
    a.startState = probe::ProbeState{100 + seed, 1, 2, 3, 4};
    a.goalState = probe::ProbeState{101, -5, 60, 1.5, -2};
    a.score.metrics = {33.5, 120.25, 7, 4, 3.5};
    a.score.finalError = {2.5, 6.75};
    a.score.end = curriculum::AttemptEnd::Submitted;
    a.score.passed = true;
    a.score.verdict = "passed";
    for (int i = 0; i < samples; ++i) {
        curriculum::TrajectorySample s;
        s.tS = 0.1 * i;
        s.state = probe::ProbeState{100 + 0.5 * i, double(i % 7), 40.0 + i % 3, 0, -1};
        s.tipMm = Vec3(seed + i, 2.0 * i, -0.5 * i);
        s.inputDof = i % 6 - 1;
        s.autopilot = i % 2;
        if (i % 3) s.guidance = probe::DofVector{0.1 * i, -1, 0, 1, 0.5};
        a.trajectory.push_back(s);
    }
    return a;
}

std::string readAll(const fs::path& p) {
    std::ifstream in(p, std::ios::binary);
    return std::string((std::istreambuf_iterator<char>(in)), {});
}

void setUserVersion(const std::string& path, int version) {
    {
        QSqlDatabase db = QSqlDatabase::addDatabase("QSQLITE", "raw");
        db.setDatabaseName(QString::fromStdString(path));
        QVERIFY(db.open());
        QSqlQuery q(db);
        QVERIFY(q.exec(QStringLiteral("PRAGMA user_version = %1").arg(version)));
        db.close();
    }
    QSqlDatabase::removeDatabase("raw");
}

// A child process: one trainer window's session writing attempts until it is killed.
int childWriter(const std::string& path, const std::string& trainee) {
    ProgressDb db(path);
    const int64_t session = db.beginSession(db.addTrainee(trainee), "basic-perioperative", "practice");
    for (int k = 0;; ++k) db.addAttempt(anAttempt(session, kChildSamples, k));
}

} // namespace

class TestProgressDb : public QObject {
    Q_OBJECT
private Q_SLOTS:
    void storesAndReadsBackEveryField() {
        const fs::path dir = freshDir("tee_test_progress_rows");
        const std::string path = (dir / "sub" / "progress.sqlite").string();  // the folder is created
        ProgressDb db(path);
        QCOMPARE(db.schemaVersion(), kSchemaVersion);
        QVERIFY(!db.readOnly());
        QVERIFY(!db.findTrainee("Ada"));
        const int64_t ada = db.addTrainee("  Ada ");
        QCOMPARE(db.addTrainee("Ada"), ada);
        QCOMPARE(*db.findTrainee("Ada"), ada);
        QVERIFY_THROWS_EXCEPTION(Error, db.addTrainee("   "));
        const int64_t session = db.beginSession(ada, "basic-perioperative", "assessment");
        QVERIFY_THROWS_EXCEPTION(Error, db.beginSession(ada, "x", "exam"));
        const AttemptRecord in = anAttempt(session, 25, 3);
        const int64_t id = db.addAttempt(in);
        db.addAttempt(anAttempt(session, 0, 4));
        db.endSession(session);

        const AttemptRecord out = db.attempt(id);
        QCOMPARE(out.id, id);
        QCOMPARE(out.sessionId, session);
        QCOMPARE(out.curriculum, in.curriculum);
        QCOMPARE(out.taskId, in.taskId);
        QCOMPARE(out.patient, in.patient);
        QCOMPARE(out.goalView, in.goalView);
        QCOMPARE(out.templatePatient, in.templatePatient);
        QCOMPARE(out.mode, in.mode);
        QCOMPARE(out.guidance, in.guidance);
        QCOMPARE(out.autopilot, in.autopilot);
        QCOMPARE(out.started, in.started);
        QCOMPARE(out.timeLimitS, in.timeLimitS);
        QCOMPARE(out.pass.positionMm, in.pass.positionMm);
        QCOMPARE(out.pass.angleDeg, in.pass.angleDeg);
        QVERIFY(out.startState == in.startState);
        QVERIFY(out.goalState == in.goalState);
        QCOMPARE(out.score.metrics.seconds, 33.5);
        QCOMPARE(out.score.metrics.pathMm, 120.25);
        QCOMPARE(out.score.metrics.movements, 7);
        QCOMPARE(out.score.metrics.peakMovements, 4);
        QCOMPARE(out.score.metrics.idleS, 3.5);
        QCOMPARE(out.score.finalError.positionMm, 2.5);
        QCOMPARE(out.score.finalError.angleDeg, 6.75);
        QCOMPARE(out.score.end, curriculum::AttemptEnd::Submitted);
        QVERIFY(out.score.passed);
        QCOMPARE(out.score.verdict, std::string("passed"));
        QVERIFY(out.imaging == in.imaging);
        QCOMPARE(out.trajectory.size(), in.trajectory.size());
        for (size_t i = 0; i < in.trajectory.size(); ++i) {
            const auto &a = in.trajectory[i], &b = out.trajectory[i];
            QCOMPARE(b.tS, a.tS);
            QVERIFY(b.state == a.state);
            QVERIFY(b.tipMm == a.tipMm);
            QCOMPARE(b.inputDof, a.inputDof);
            QCOMPARE(b.autopilot, a.autopilot);
            QCOMPARE(b.guidance.has_value(), a.guidance.has_value());
            if (a.guidance) QVERIFY(*a.guidance == *b.guidance);
        }
        const auto list = db.attempts(ada);
        QCOMPARE(int(list.size()), 2);
        QVERIFY(list[0].trajectory.empty());  // listed without trajectories
        QCOMPARE(int(db.attempts(ada, std::string("other")).size()), 0);
        const auto sessions = db.sessions(ada);
        QCOMPARE(int(sessions.size()), 1);
        QCOMPARE(sessions[0].mode, std::string("assessment"));
        QVERIFY(!sessions[0].ended.empty());
        QVERIFY_THROWS_EXCEPTION(Error, db.attempt(id + 100));
        QCOMPARE(db.integrityCheck(), std::string("ok"));
    }

    void theDataSurvivesReopening() {
        const fs::path dir = freshDir("tee_test_progress_reopen");
        const std::string path = (dir / "progress.sqlite").string();
        int64_t id;
        {
            ProgressDb db(path);
            id = db.addAttempt(anAttempt(db.beginSession(db.addTrainee("Ben"), "", "practice"), 10, 0));
        }
        ProgressDb again(path);
        QCOMPARE(again.schemaVersion(), kSchemaVersion);
        QCOMPARE(int(again.attempt(id).trajectory.size()), 10);
        QCOMPARE(int(again.trainees().size()), 1);
    }

    void aSchemaOneDatabaseIsMigratedAndKeepsItsAttempts() {
        // A trainer before the imaging record wrote this file: reopened, its attempts read with
        // no imaging settings, and new ones store theirs.
        const fs::path dir = freshDir("tee_test_progress_v1");
        const std::string path = (dir / "progress.sqlite").string();
        int64_t trainee, old;
        {
            ProgressDb db(path);
            trainee = db.addTrainee("Eve");
            old = db.addAttempt(anAttempt(db.beginSession(trainee, "", "practice"), 3, 0));
        }
        {
            QSqlDatabase raw = QSqlDatabase::addDatabase("QSQLITE", "v1");
            raw.setDatabaseName(QString::fromStdString(path));
            QVERIFY(raw.open());
            QSqlQuery q(raw);
            QVERIFY2(q.exec("ALTER TABLE attempts DROP COLUMN imaging"), qPrintable(q.lastError().text()));
            QVERIFY(q.exec("PRAGMA user_version = 1"));
            raw.close();
        }
        QSqlDatabase::removeDatabase("v1");
        ProgressDb db(path);
        QCOMPARE(db.schemaVersion(), kSchemaVersion);
        QVERIFY(!db.readOnly());
        QVERIFY(db.attempt(old).imaging == Json::object());
        QCOMPARE(int(db.attempt(old).trajectory.size()), 3);
        const int64_t fresh = db.addAttempt(anAttempt(db.beginSession(trainee, "", "practice"), 2, 1));
        QCOMPARE(db.attempt(fresh).imaging.at("depth_mm").get<double>(), 100.0);
    }

    void aNewerSchemaOpensReadOnly() {
        const fs::path dir = freshDir("tee_test_progress_newer");
        const std::string path = (dir / "progress.sqlite").string();
        int64_t trainee;
        {
            ProgressDb db(path);
            trainee = db.addTrainee("Cleo");
            db.addAttempt(anAttempt(db.beginSession(trainee, "", "practice"), 3, 0));
        }
        setUserVersion(path, kSchemaVersion + 1);
        const std::string before = readAll(path);
        ProgressDb db(path);
        QVERIFY(db.readOnly());
        QVERIFY(db.readOnlyReason().find("newer than this trainer's") != std::string::npos);
        QCOMPARE(int(db.attempts(trainee).size()), 1);  // still readable
        try {
            db.addTrainee("Dan");
            QFAIL("a read-only database took a write");
        } catch (const ProgressDbError& e) {
            QCOMPARE(e.kind(), ProgressDbError::Kind::Unwritable);
        }
        QCOMPARE(readAll(path), before);
    }

    void aCorruptFileIsReportedAndMovedAsideWithoutLoss() {
        const fs::path dir = freshDir("tee_test_progress_corrupt");
        const std::string path = (dir / "progress.sqlite").string();
        const std::string garbage(8192, 'x');
        std::ofstream(path, std::ios::binary) << garbage;
        try {
            ProgressDb db(path);
            QFAIL("a corrupt file opened");
        } catch (const ProgressDbError& e) {
            QCOMPARE(e.kind(), ProgressDbError::Kind::Corrupt);
            QVERIFY(std::string(e.what()).find(path) != std::string::npos);
        }
        QCOMPARE(readAll(path), garbage);  // untouched
        const std::string aside = ProgressDb::moveAside(path);
        QVERIFY(!fs::exists(path));
        QCOMPARE(readAll(aside), garbage);
        ProgressDb fresh(path);
        QCOMPARE(int(fresh.trainees().size()), 0);

        // A real database with a damaged page is caught too.
        const std::string damaged = (dir / "damaged.sqlite").string();
        {
            ProgressDb db(damaged);
            const int64_t s = db.beginSession(db.addTrainee("Eve"), "", "practice");
            for (int i = 0; i < 20; ++i) db.addAttempt(anAttempt(s, 200, i));
        }
        std::string bytes = readAll(damaged);
        QVERIFY(bytes.size() > 40000);
        for (size_t i = 20000; i < 36000; ++i) bytes[i] = char(0xA5);
        std::ofstream(damaged, std::ios::binary | std::ios::trunc) << bytes;
        try {
            ProgressDb db(damaged);
            QFAIL("a damaged database opened");
        } catch (const ProgressDbError& e) {
            QCOMPARE(e.kind(), ProgressDbError::Kind::Corrupt);
        }
    }

    void anUnwritablePlaceIsRefused() {
        const fs::path dir = freshDir("tee_test_progress_unwritable");
        std::ofstream(dir / "a-file") << "x";
        try {
            ProgressDb db((dir / "a-file" / "progress.sqlite").string());
            QFAIL("a database under a file opened");
        } catch (const ProgressDbError& e) {
            QCOMPARE(e.kind(), ProgressDbError::Kind::Unwritable);
        }
    }

    void twoConnectionsShareTheFile() {
        const fs::path dir = freshDir("tee_test_progress_two");
        const std::string path = (dir / "progress.sqlite").string();
        ProgressDb a(path), b(path);
        const int64_t ta = a.addTrainee("Fay"), tb = b.addTrainee("Gus");
        const int64_t sa = a.beginSession(ta, "", "practice"), sb = b.beginSession(tb, "", "assessment");
        for (int i = 0; i < 30; ++i) {
            a.addAttempt(anAttempt(sa, 20, i));
            b.addAttempt(anAttempt(sb, 20, i));
        }
        QCOMPARE(int(a.attempts(tb).size()), 30);  // each sees the other's rows
        QCOMPARE(int(b.attempts(ta).size()), 30);
        QCOMPARE(a.integrityCheck(), std::string("ok"));
    }

    void killedWritersLeaveAConsistentDatabase() {
        const fs::path dir = freshDir("tee_test_progress_kill");
        const std::string path = (dir / "progress.sqlite").string();
        { ProgressDb create(path); }
        const char* s = std::getenv("TEE_KILL_SEED");
        const uint64_t seed = s ? std::strtoull(s, nullptr, 10) : uint64_t(std::chrono::system_clock::now().time_since_epoch().count());
        std::printf("kill sequence seed %llu\n", (unsigned long long)seed);
        Rng rng(seed);
        size_t stored = 0;
        for (int cycle = 0; cycle < 8; ++cycle) {
            // Two trainer windows write at once; both are killed at random times.
            QProcess first, second;
            for (QProcess* p : {&first, &second}) {
                p->start(QCoreApplication::applicationFilePath(),
                         {"--child-writer", QString::fromStdString(path), p == &first ? "Hal" : "Ivy"});
                QVERIFY(p->waitForStarted(10000));
            }
            first.waitForFinished(int(200 + rng.nextU64() % 800));
            first.kill();  // SIGKILL
            second.waitForFinished(int(rng.nextU64() % 300));
            second.kill();
            QVERIFY(first.waitForFinished(30000) && second.waitForFinished(30000));
            QCOMPARE(first.exitStatus(), QProcess::CrashExit);  // killed while writing, not failed
            QCOMPARE(second.exitStatus(), QProcess::CrashExit);

            ProgressDb db(path);
            QCOMPARE(db.integrityCheck(), std::string("ok"));
            size_t now = 0;
            for (const auto& t : db.trainees())
                for (const auto& a : db.attempts(t.id)) {
                    QCOMPARE(int(db.attempt(a.id).trajectory.size()), kChildSamples);  // every stored attempt is whole
                    ++now;
                }
            QVERIFY2(now >= stored, "stored attempts were lost");
            stored = now;
        }
        QVERIFY2(stored > 0, "the writers stored nothing before they were killed");
        fs::remove_all(dir);
    }
};

int main(int argc, char** argv) {
    QCoreApplication app(argc, argv);
    if (argc >= 4 && std::string(argv[1]) == "--child-writer") return childWriter(argv[2], argv[3]);
    TestProgressDb t;
    return QTest::qExec(&t, argc, argv);
}

#include "test_progress_db.moc"
