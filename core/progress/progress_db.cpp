#include "progress/progress_db.h"

#include "common/time_stamp.h"

#include "common/json_util.h"
#include "probe/probe_state.h"

#include <QDateTime>
#include <QDir>
#include <QFileInfo>
#include <QSqlDatabase>
#include <QSqlError>
#include <QSqlQuery>
#include <QStandardPaths>
#include <QVariant>

#include <atomic>
#include <cstdlib>

namespace teesim::progress {

namespace {

using Kind = ProgressDbError::Kind;
constexpr int kMaxTraineeNameChars = 80;

// Schema steps: kMigrations[v] takes a database of version v to v + 1.
const std::vector<std::vector<const char*>> kMigrations = {
    {
        "CREATE TABLE trainees(id INTEGER PRIMARY KEY, name TEXT NOT NULL UNIQUE, created TEXT NOT NULL)",
        "CREATE TABLE sessions(id INTEGER PRIMARY KEY, trainee_id INTEGER NOT NULL REFERENCES trainees(id),"
        " curriculum TEXT NOT NULL, mode TEXT NOT NULL CHECK(mode IN ('practice', 'assessment')),"
        " started TEXT NOT NULL, ended TEXT)",
        "CREATE INDEX sessions_by_trainee ON sessions(trainee_id)",
        "CREATE TABLE attempts(id INTEGER PRIMARY KEY, session_id INTEGER NOT NULL REFERENCES sessions(id),"
        " curriculum TEXT NOT NULL, task_id TEXT NOT NULL, patient TEXT NOT NULL, goal_view TEXT NOT NULL,"
        " template_patient TEXT NOT NULL, mode TEXT NOT NULL, guidance INTEGER NOT NULL, autopilot INTEGER NOT NULL,"
        " started TEXT NOT NULL, time_limit_s REAL NOT NULL, pass_position_mm REAL NOT NULL, pass_angle_deg REAL NOT NULL,"
        " start_state TEXT NOT NULL, goal_state TEXT NOT NULL, seconds REAL NOT NULL, path_mm REAL NOT NULL,"
        " movements INTEGER NOT NULL, peak_movements INTEGER NOT NULL, idle_s REAL NOT NULL,"
        " final_position_mm REAL NOT NULL, final_angle_deg REAL NOT NULL, ended_by TEXT NOT NULL,"
        " passed INTEGER NOT NULL, verdict TEXT NOT NULL, sample_count INTEGER NOT NULL)",
        "CREATE INDEX attempts_by_session ON attempts(session_id)",
        "CREATE TABLE samples(attempt_id INTEGER NOT NULL REFERENCES attempts(id), idx INTEGER NOT NULL,"
        " t_s REAL NOT NULL, advance_mm REAL NOT NULL, rotation_deg REAL NOT NULL, omniplane_deg REAL NOT NULL,"
        " anteflex_deg REAL NOT NULL, lateral_flex_deg REAL NOT NULL, tip_x_mm REAL NOT NULL, tip_y_mm REAL NOT NULL,"
        " tip_z_mm REAL NOT NULL, input_dof INTEGER NOT NULL, autopilot INTEGER NOT NULL, guidance TEXT,"
        " PRIMARY KEY(attempt_id, idx)) WITHOUT ROWID",
    },
    {
        // 2: the echo machine's knobs of each attempt (JSON).
        "ALTER TABLE attempts ADD COLUMN imaging TEXT NOT NULL DEFAULT '{}'",
    },
};
static_assert(kSchemaVersion == 2, "add the migration step for the new schema version to kMigrations");

QString q(const std::string& s) { return QString::fromStdString(s); }
std::string s(const QVariant& v) { return v.toString().toStdString(); }
// SQLite's reports can span lines (an integrity check lists each damaged page): messages are one line.
std::string oneLine(QString text) { return text.replace('\n', QStringLiteral("; ")).toStdString(); }

// SQLite's result codes as Qt reports them (QSqlError::nativeErrorCode).
Kind kindOf(const QSqlError& e) {
    const int code = e.nativeErrorCode().toInt();
    switch (code & 0xff) {
    case 11:  // SQLITE_CORRUPT
    case 26:  // SQLITE_NOTADB
        return Kind::Corrupt;
    case 8:   // SQLITE_READONLY
    case 10:  // SQLITE_IOERR
    case 13:  // SQLITE_FULL
    case 14:  // SQLITE_CANTOPEN
        return Kind::Unwritable;
    default: return Kind::Other;
    }
}

[[noreturn]] void fail(const std::string& path, const std::string& what, const QSqlError& e) {
    const Kind kind = kindOf(e);
    std::string hint;
    if (kind == Kind::Corrupt) hint = " (the file is damaged or not a progress database)";
    if (kind == Kind::Unwritable) hint = " (the disk is full or the folder is read-only)";
    throw ProgressDbError(kind, path + ": " + what + ": " + oneLine(e.text()) + hint);
}

Json stateJson(const probe::ProbeState& p) {
    const auto a = p.toArray();
    return Json(std::vector<double>(a.begin(), a.end()));
}

probe::ProbeState stateFrom(const std::string& text, const std::string& context) {
    try {
        const auto v = Json::parse(text).get<std::vector<double>>();
        if (v.size() != size_t(probe::ProbeState::kDof)) throw Error("expected 5 values");
        return probe::ProbeState::fromArray({v[0], v[1], v[2], v[3], v[4]});
    } catch (const std::exception& e) {
        throw ProgressDbError(Kind::Corrupt, context + ": a probe state that cannot be read (" + e.what() + ")");
    }
}

std::string newConnectionName() {
    static std::atomic<int> counter{0};
    return "tee-progress-" + std::to_string(counter++);
}

} // namespace

QString userDataDir() {
    // The same folder for the trainer and tee-cli (AppDataLocation would follow each program's name).
    QString dir = QStandardPaths::writableLocation(QStandardPaths::GenericDataLocation);
    if (dir.isEmpty()) dir = QDir::homePath() + "/.local/share";
    return dir + "/tee-trainer";
}

std::vector<std::string> defaultCurriculaDirs() {
    std::vector<std::string> dirs = {curriculum::shippedCurriculaDir()};
    const QString user = userDataDir() + "/curricula";
    if (QDir(user).exists()) dirs.push_back(user.toStdString());
    return dirs;
}

std::string defaultGoalsPath() {
    if (const char* env = std::getenv("TEE_GOALS_FILE"); env && *env) return env;
    return (userDataDir() + "/goals/goals.json").toStdString();
}

std::string ProgressDb::defaultPath() {
    if (const char* env = std::getenv("TEE_PROGRESS_DB"); env && *env) return env;
    return (userDataDir() + "/progress.sqlite").toStdString();
}

std::string ProgressDb::moveAside(const std::string& path) {
    const QString stamp = QDateTime::currentDateTimeUtc().toString("yyyyMMdd-HHmmss");
    QString target = q(path) + ".corrupt-" + stamp;
    for (int n = 2; QFileInfo::exists(target); ++n) target = q(path) + ".corrupt-" + stamp + "-" + QString::number(n);
    if (!QFile::rename(q(path), target))
        throw ProgressDbError(Kind::Unwritable, path + ": cannot be renamed to " + target.toStdString() + " (is the folder writable?)");
    for (const char* suffix : {"-wal", "-shm"})
        if (QFileInfo::exists(q(path) + suffix)) QFile::rename(q(path) + suffix, target + suffix);
    return target.toStdString();
}

ProgressDb::ProgressDb(const std::string& path) : m_path(path), m_connection(newConnectionName()) {
    if (!QSqlDatabase::isDriverAvailable("QSQLITE"))
        throw ProgressDbError(Kind::Other, "Qt's SQLite driver is missing (install libqt6sql6-sqlite)");
    const QFileInfo info(q(path));
    if (!info.exists()) {
        if (!QDir().mkpath(info.absolutePath()))
            throw ProgressDbError(Kind::Unwritable, path + ": cannot create the folder " + info.absolutePath().toStdString());
        if (!QFileInfo(info.absolutePath()).isWritable())
            throw ProgressDbError(Kind::Unwritable, path + ": the folder is read-only");
    } else if (!info.isWritable() || !QFileInfo(info.absolutePath()).isWritable()) {
        // SQLite's WAL needs its -wal and -shm files beside the database.
        throw ProgressDbError(Kind::Unwritable, path + ": the database or its folder is read-only");
    }
    auto open = [&](bool readOnly) {
        QSqlDatabase db = QSqlDatabase::addDatabase("QSQLITE", q(m_connection));
        db.setDatabaseName(q(path));
        db.setConnectOptions(QStringLiteral("QSQLITE_BUSY_TIMEOUT=%1%2").arg(kBusyTimeoutMs).arg(readOnly ? ";QSQLITE_OPEN_READONLY" : ""));
        if (!db.open()) {
            const QSqlError e = db.lastError();
            db = QSqlDatabase();
            QSqlDatabase::removeDatabase(q(m_connection));
            fail(path, "cannot open", e);
        }
    };
    open(false);
    try {
        QSqlDatabase db = QSqlDatabase::database(q(m_connection), false);
        QSqlQuery check(db);
        if (!check.exec("PRAGMA quick_check")) fail(path, "cannot read", check.lastError());
        if (!check.next() || check.value(0).toString() != "ok")
            throw ProgressDbError(Kind::Corrupt, path + ": SQLite's integrity check fails (" + oneLine(check.value(0).toString()) + ")");
        QSqlQuery version(db);
        if (!version.exec("PRAGMA user_version") || !version.next()) fail(path, "cannot read the schema version", version.lastError());
        m_schemaVersion = version.value(0).toInt();
        check.finish();  // a statement still reading would keep a transaction open
        version.finish();
        if (m_schemaVersion > kSchemaVersion) {
            m_readOnly = true;
            m_readOnlyReason = path + " has schema version " + std::to_string(m_schemaVersion) + ", newer than this trainer's " +
                               std::to_string(kSchemaVersion) + ": opened read-only (a newer trainer wrote it)";
            db.close();
            db = QSqlDatabase();
            QSqlDatabase::removeDatabase(q(m_connection));
            open(true);
            return;
        }
        QSqlQuery pragma(db);
        if (!pragma.exec("PRAGMA journal_mode=WAL")) fail(path, "cannot switch to WAL", pragma.lastError());
        if (!pragma.exec("PRAGMA foreign_keys=ON")) fail(path, "cannot enable foreign keys", pragma.lastError());
        migrate();
    } catch (...) {
        QSqlDatabase::database(q(m_connection), false).close();
        QSqlDatabase::removeDatabase(q(m_connection));
        throw;
    }
}

ProgressDb::~ProgressDb() {
    {
        QSqlDatabase db = QSqlDatabase::database(q(m_connection), false);
        db.close();
    }
    QSqlDatabase::removeDatabase(q(m_connection));
}

void ProgressDb::migrate() {
    QSqlDatabase db = QSqlDatabase::database(q(m_connection), false);
    QSqlQuery query(db);
    // BEGIN IMMEDIATE: a second window opening the same old file waits, then finds it migrated.
    if (!query.exec("BEGIN IMMEDIATE")) fail(m_path, "cannot start the schema migration", query.lastError());
    try {
        if (!query.exec("PRAGMA user_version") || !query.next()) fail(m_path, "cannot read the schema version", query.lastError());
        int version = query.value(0).toInt();
        query.finish();
        for (; version < kSchemaVersion; ++version)
            for (const char* step : kMigrations[size_t(version)])
                if (!query.exec(step)) fail(m_path, "schema migration to version " + std::to_string(version + 1), query.lastError());
        if (!query.exec(QStringLiteral("PRAGMA user_version = %1").arg(kSchemaVersion))) fail(m_path, "cannot set the schema version", query.lastError());
        if (!query.exec("COMMIT")) fail(m_path, "cannot commit the schema migration", query.lastError());
        m_schemaVersion = kSchemaVersion;
    } catch (...) {
        query.exec("ROLLBACK");
        throw;
    }
}

void ProgressDb::requireWritable(const char* what) const {
    if (m_readOnly) throw ProgressDbError(Kind::Unwritable, "cannot " + std::string(what) + ": " + m_readOnlyReason);
}

std::optional<int64_t> ProgressDb::findTrainee(const std::string& name) const {
    QSqlQuery query(QSqlDatabase::database(q(m_connection), false));
    query.prepare("SELECT id FROM trainees WHERE name = ?");
    query.addBindValue(q(name).trimmed());
    if (!query.exec()) fail(m_path, "cannot read the trainees", query.lastError());
    if (!query.next()) return std::nullopt;
    return query.value(0).toLongLong();
}

int64_t ProgressDb::addTrainee(const std::string& name) {
    requireWritable("add a trainee");
    const QString trimmed = q(name).trimmed();
    if (trimmed.isEmpty() || trimmed.size() > kMaxTraineeNameChars)
        throw Error("a trainee's name must have 1 to " + std::to_string(kMaxTraineeNameChars) + " characters");
    if (auto id = findTrainee(name)) return *id;
    QSqlQuery query(QSqlDatabase::database(q(m_connection), false));
    query.prepare("INSERT INTO trainees(name, created) VALUES(?, ?)");
    query.addBindValue(trimmed);
    query.addBindValue(q(utcTimestamp()));
    if (!query.exec()) {
        if (auto id = findTrainee(name)) return *id;  // another window added them meanwhile
        fail(m_path, "cannot add the trainee", query.lastError());
    }
    return query.lastInsertId().toLongLong();
}

std::vector<Trainee> ProgressDb::trainees() const {
    QSqlQuery query(QSqlDatabase::database(q(m_connection), false));
    if (!query.exec("SELECT id, name, created FROM trainees ORDER BY name")) fail(m_path, "cannot read the trainees", query.lastError());
    std::vector<Trainee> out;
    while (query.next()) out.push_back({query.value(0).toLongLong(), s(query.value(1)), s(query.value(2))});
    return out;
}

int64_t ProgressDb::beginSession(int64_t traineeId, const std::string& curriculum, const std::string& mode) {
    requireWritable("start a session");
    if (mode != "practice" && mode != "assessment") throw Error("a session's mode is practice or assessment, not '" + mode + "'");
    QSqlQuery query(QSqlDatabase::database(q(m_connection), false));
    query.prepare("INSERT INTO sessions(trainee_id, curriculum, mode, started) VALUES(?, ?, ?, ?)");
    query.addBindValue(qlonglong(traineeId));
    query.addBindValue(q(curriculum));
    query.addBindValue(q(mode));
    query.addBindValue(q(utcTimestamp()));
    if (!query.exec()) fail(m_path, "cannot start the session", query.lastError());
    return query.lastInsertId().toLongLong();
}

void ProgressDb::endSession(int64_t sessionId) {
    requireWritable("end a session");
    QSqlQuery query(QSqlDatabase::database(q(m_connection), false));
    query.prepare("UPDATE sessions SET ended = ? WHERE id = ?");
    query.addBindValue(q(utcTimestamp()));
    query.addBindValue(qlonglong(sessionId));
    if (!query.exec()) fail(m_path, "cannot end the session", query.lastError());
}

std::vector<SessionRecord> ProgressDb::sessions(int64_t traineeId) const {
    QSqlQuery query(QSqlDatabase::database(q(m_connection), false));
    query.prepare("SELECT id, trainee_id, curriculum, mode, started, COALESCE(ended, '') FROM sessions WHERE trainee_id = ? ORDER BY id");
    query.addBindValue(qlonglong(traineeId));
    if (!query.exec()) fail(m_path, "cannot read the sessions", query.lastError());
    std::vector<SessionRecord> out;
    while (query.next())
        out.push_back({query.value(0).toLongLong(), query.value(1).toLongLong(), s(query.value(2)), s(query.value(3)), s(query.value(4)),
                       s(query.value(5))});
    return out;
}

int64_t ProgressDb::addAttempt(const AttemptRecord& a) {
    requireWritable("store the attempt");
    QSqlDatabase db = QSqlDatabase::database(q(m_connection), false);
    if (!db.transaction()) fail(m_path, "cannot start a transaction", db.lastError());
    try {
        QSqlQuery query(db);
        query.prepare(
            "INSERT INTO attempts(session_id, curriculum, task_id, patient, goal_view, template_patient, mode, guidance, autopilot,"
            " started, time_limit_s, pass_position_mm, pass_angle_deg, start_state, goal_state, seconds, path_mm, movements,"
            " peak_movements, idle_s, final_position_mm, final_angle_deg, ended_by, passed, verdict, sample_count, imaging)"
            " VALUES(?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?)");
        const auto& m = a.score.metrics;
        for (const QVariant& v : {QVariant(qlonglong(a.sessionId)), QVariant(q(a.curriculum)), QVariant(q(a.taskId)), QVariant(q(a.patient)),
                                  QVariant(q(a.goalView)), QVariant(q(a.templatePatient)), QVariant(q(a.mode)), QVariant(int(a.guidance)),
                                  QVariant(int(a.autopilot)), QVariant(q(a.started)), QVariant(a.timeLimitS), QVariant(a.pass.positionMm),
                                  QVariant(a.pass.angleDeg), QVariant(q(stateJson(a.startState).dump())),
                                  QVariant(q(stateJson(a.goalState).dump())), QVariant(m.seconds), QVariant(m.pathMm),
                                  QVariant(m.movements), QVariant(m.peakMovements), QVariant(m.idleS),
                                  QVariant(a.score.finalError.positionMm), QVariant(a.score.finalError.angleDeg),
                                  QVariant(QString(curriculum::toString(a.score.end))), QVariant(int(a.score.passed)),
                                  QVariant(q(a.score.verdict)), QVariant(qlonglong(a.trajectory.size())),
                                  QVariant(q((a.imaging.is_object() ? a.imaging : Json::object()).dump()))})
            query.addBindValue(v);
        if (!query.exec()) fail(m_path, "cannot store the attempt", query.lastError());
        const int64_t id = query.lastInsertId().toLongLong();
        if (!a.trajectory.empty()) {
            QVariantList cols[14];
            for (size_t i = 0; i < a.trajectory.size(); ++i) {
                const auto& p = a.trajectory[i];
                cols[0] << qlonglong(id);
                cols[1] << qlonglong(i);
                cols[2] << p.tS;
                for (int k = 0; k < probe::kDof; ++k) cols[3 + k] << p.state[k];
                for (int k = 0; k < 3; ++k) cols[8 + k] << p.tipMm[k];
                cols[11] << p.inputDof;
                cols[12] << int(p.autopilot);
                cols[13] << (p.guidance ? QVariant(q(Json(std::vector<double>(p.guidance->begin(), p.guidance->end())).dump())) : QVariant());
            }
            QSqlQuery samples(db);
            samples.prepare("INSERT INTO samples VALUES(?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?)");
            for (auto& c : cols) samples.addBindValue(c);
            if (!samples.execBatch()) fail(m_path, "cannot store the attempt's trajectory", samples.lastError());
        }
        if (!db.commit()) fail(m_path, "cannot commit the attempt", db.lastError());
        return id;
    } catch (...) {
        db.rollback();
        throw;
    }
}

namespace {
const char* kAttemptColumns =
    "a.id, a.session_id, a.curriculum, a.task_id, a.patient, a.goal_view, a.template_patient, a.mode, a.guidance, a.autopilot,"
    " a.started, a.time_limit_s, a.pass_position_mm, a.pass_angle_deg, a.start_state, a.goal_state, a.seconds, a.path_mm,"
    " a.movements, a.peak_movements, a.idle_s, a.final_position_mm, a.final_angle_deg, a.ended_by, a.passed, a.verdict, a.imaging";

AttemptRecord attemptFrom(const QSqlQuery& r, const std::string& path) {
    AttemptRecord a;
    int c = 0;
    a.id = r.value(c++).toLongLong();
    a.sessionId = r.value(c++).toLongLong();
    a.curriculum = s(r.value(c++));
    a.taskId = s(r.value(c++));
    a.patient = s(r.value(c++));
    a.goalView = s(r.value(c++));
    a.templatePatient = s(r.value(c++));
    a.mode = s(r.value(c++));
    a.guidance = r.value(c++).toBool();
    a.autopilot = r.value(c++).toBool();
    a.started = s(r.value(c++));
    a.timeLimitS = r.value(c++).toDouble();
    a.pass.positionMm = r.value(c++).toDouble();
    a.pass.angleDeg = r.value(c++).toDouble();
    const std::string context = path + ": attempt " + std::to_string(a.id);
    a.startState = stateFrom(s(r.value(c++)), context);
    a.goalState = stateFrom(s(r.value(c++)), context);
    auto& m = a.score.metrics;
    m.seconds = r.value(c++).toDouble();
    m.pathMm = r.value(c++).toDouble();
    m.movements = r.value(c++).toInt();
    m.peakMovements = r.value(c++).toInt();
    m.idleS = r.value(c++).toDouble();
    a.score.finalError.positionMm = r.value(c++).toDouble();
    a.score.finalError.angleDeg = r.value(c++).toDouble();
    try {
        a.score.end = curriculum::parseAttemptEnd(s(r.value(c++)));
    } catch (const Error& e) {
        throw ProgressDbError(Kind::Corrupt, context + ": " + e.what());
    }
    a.score.passed = r.value(c++).toBool();
    a.score.verdict = s(r.value(c++));
    try {
        a.imaging = Json::parse(s(r.value(c++)));
    } catch (const std::exception& e) {
        throw ProgressDbError(Kind::Corrupt, context + ": its imaging settings are not JSON (" + e.what() + ")");
    }
    if (!a.imaging.is_object()) throw ProgressDbError(Kind::Corrupt, context + ": its imaging settings are not a JSON object");
    return a;
}
} // namespace

std::vector<AttemptRecord> ProgressDb::attempts(int64_t traineeId, const std::optional<std::string>& curriculum) const {
    QSqlQuery query(QSqlDatabase::database(q(m_connection), false));
    query.prepare(QStringLiteral("SELECT %1 FROM attempts a JOIN sessions s ON a.session_id = s.id WHERE s.trainee_id = ?%2 ORDER BY a.id")
                      .arg(kAttemptColumns, curriculum ? " AND a.curriculum = ?" : ""));
    query.addBindValue(qlonglong(traineeId));
    if (curriculum) query.addBindValue(q(*curriculum));
    if (!query.exec()) fail(m_path, "cannot read the attempts", query.lastError());
    std::vector<AttemptRecord> out;
    while (query.next()) out.push_back(attemptFrom(query, m_path));
    return out;
}

AttemptRecord ProgressDb::attempt(int64_t attemptId) const {
    QSqlDatabase db = QSqlDatabase::database(q(m_connection), false);
    QSqlQuery query(db);
    query.prepare(QStringLiteral("SELECT %1, a.sample_count FROM attempts a WHERE a.id = ?").arg(kAttemptColumns));
    query.addBindValue(qlonglong(attemptId));
    if (!query.exec()) fail(m_path, "cannot read the attempt", query.lastError());
    if (!query.next()) throw Error(m_path + ": no attempt " + std::to_string(attemptId));
    AttemptRecord a = attemptFrom(query, m_path);
    const qlonglong expected = query.value(27).toLongLong();  // after kAttemptColumns
    QSqlQuery samples(db);
    samples.prepare("SELECT t_s, advance_mm, rotation_deg, omniplane_deg, anteflex_deg, lateral_flex_deg, tip_x_mm, tip_y_mm, tip_z_mm,"
                    " input_dof, autopilot, guidance FROM samples WHERE attempt_id = ? ORDER BY idx");
    samples.addBindValue(qlonglong(attemptId));
    if (!samples.exec()) fail(m_path, "cannot read the attempt's trajectory", samples.lastError());
    while (samples.next()) {
        curriculum::TrajectorySample p;
        p.tS = samples.value(0).toDouble();
        for (int k = 0; k < probe::kDof; ++k) p.state[k] = samples.value(1 + k).toDouble();
        p.tipMm = Vec3(samples.value(6).toDouble(), samples.value(7).toDouble(), samples.value(8).toDouble());
        p.inputDof = samples.value(9).toInt();
        p.autopilot = samples.value(10).toBool();
        if (!samples.value(11).isNull()) {
            try {
                const auto g = Json::parse(s(samples.value(11))).get<std::vector<double>>();
                if (g.size() != size_t(probe::kDof)) throw Error("expected 5 values");
                p.guidance = probe::DofVector{g[0], g[1], g[2], g[3], g[4]};
            } catch (const std::exception& e) {
                throw ProgressDbError(Kind::Corrupt, m_path + ": attempt " + std::to_string(attemptId) + ": guidance that cannot be read");
            }
        }
        a.trajectory.push_back(p);
    }
    if (qlonglong(a.trajectory.size()) != expected)
        throw ProgressDbError(Kind::Corrupt, m_path + ": attempt " + std::to_string(attemptId) + " has " +
                                                 std::to_string(a.trajectory.size()) + " of its " + std::to_string(expected) + " samples");
    return a;
}

std::string ProgressDb::integrityCheck() const {
    QSqlQuery query(QSqlDatabase::database(q(m_connection), false));
    if (!query.exec("PRAGMA integrity_check")) return query.lastError().text().toStdString();
    std::string out;
    while (query.next()) out += (out.empty() ? "" : "; ") + s(query.value(0));
    return out;
}

} // namespace teesim::progress
