#pragma once
// Trainee progress in an SQLite database (Qt SQL's QSQLITE driver): trainees, their training
// sessions, and every scored attempt with its probe trajectory.
//
// Consistency: each attempt is written in one transaction together with its trajectory, so a
// crash or kill loses at most the attempt in progress. The database runs in WAL mode with a busy
// timeout, so two trainer windows can share it. The schema carries its version in SQLite's
// user_version; older files are migrated on open (each step in its own transaction), a newer
// file opens read-only with a message, and a corrupt one is reported and never modified.

#include "common/error.h"
#include "probe/probe_state.h"
#include "curriculum/attempt_metrics.h"

#include <QString>

#include <cstdint>
#include <memory>
#include <optional>
#include <string>
#include <vector>

namespace teesim::progress {

inline constexpr int kSchemaVersion = 2;
inline constexpr int kBusyTimeoutMs = 5000;  // how long a writer waits for another window's transaction

class ProgressDbError : public Error {
public:
    enum class Kind {
        Corrupt,     // not an SQLite database, or it fails SQLite's integrity check
        Unwritable,  // the folder or the file cannot be written (read-only, full disk)
        Other,
    };
    ProgressDbError(Kind kind, const std::string& message) : Error(message), m_kind(kind) {}
    Kind kind() const { return m_kind; }

private:
    Kind m_kind;
};

struct Trainee {
    int64_t id = 0;
    std::string name;
    std::string created;  // ISO 8601, UTC
};

struct SessionRecord {
    int64_t id = 0;
    int64_t traineeId = 0;
    std::string curriculum;   // curriculum ID ("" = free practice)
    std::string mode;         // "practice" or "assessment"
    std::string started;      // ISO 8601, UTC
    std::string ended;        // "" while running (or after a crash)
};

struct AttemptRecord {
    int64_t id = 0;
    int64_t sessionId = 0;
    std::string curriculum;       // curriculum ID ("" = free practice)
    std::string taskId;
    std::string patient;
    std::string goalView;
    std::string templatePatient;  // the goal image's patient ("" = the task's patient)
    std::string mode;             // "practice" or "assessment"
    bool guidance = false;        // guidance was allowed
    bool autopilot = false;       // the autopilot moved the probe
    std::string started;          // ISO 8601, UTC
    double timeLimitS = 0;
    curriculum::PassThresholds pass;
    probe::ProbeState startState;
    probe::ProbeState goalState;  // the planned (expert) pose the errors are measured against
    curriculum::AttemptScore score;
    std::vector<curriculum::TrajectorySample> trajectory;
    // The echo machine's knobs when the attempt ended (usim::knobs::record: depth, sector width,
    // frequency, frame rate, gain, dynamic range, TGC); {} for attempts stored before schema 2.
    Json imaging = Json::object();
};

class ProgressDb {
public:
    // Opens (and creates or migrates) the database; throws ProgressDbError. A database of a newer
    // schema opens read-only: readOnly() is true and readOnlyReason() says why.
    explicit ProgressDb(const std::string& path);
    ~ProgressDb();
    ProgressDb(const ProgressDb&) = delete;
    ProgressDb& operator=(const ProgressDb&) = delete;

    // The trainer's database: progress.sqlite in userDataDir() ($TEE_PROGRESS_DB overrides it).
    static std::string defaultPath();
    // Renames a corrupt database out of the way (PATH.corrupt-YYYYMMDD-HHMMSS, with its -wal and
    // -shm files) so a fresh one can be created; returns the new name. Nothing is deleted.
    static std::string moveAside(const std::string& path);

    const std::string& path() const { return m_path; }
    int schemaVersion() const { return m_schemaVersion; }
    bool readOnly() const { return m_readOnly; }
    const std::string& readOnlyReason() const { return m_readOnlyReason; }

    // A trainee by name (trimmed), if known; addTrainee returns the existing one or adds them
    // (1..80 characters).
    std::optional<int64_t> findTrainee(const std::string& name) const;
    int64_t addTrainee(const std::string& name);
    std::vector<Trainee> trainees() const;

    int64_t beginSession(int64_t traineeId, const std::string& curriculum, const std::string& mode);
    void endSession(int64_t sessionId);
    std::vector<SessionRecord> sessions(int64_t traineeId) const;

    // Writes the attempt and its trajectory in one transaction; returns its ID.
    int64_t addAttempt(const AttemptRecord& a);
    // A trainee's attempts in time order, without trajectories (curriculum "" = all).
    std::vector<AttemptRecord> attempts(int64_t traineeId, const std::optional<std::string>& curriculum = std::nullopt) const;
    // One attempt with its trajectory; throws teesim::Error for an unknown ID.
    AttemptRecord attempt(int64_t attemptId) const;

    // SQLite's integrity check ("ok" when the file is sound).
    std::string integrityCheck() const;

private:
    void migrate();
    void requireWritable(const char* what) const;
    std::string m_path;
    std::string m_connection;  // this object's Qt SQL connection name
    int m_schemaVersion = 0;
    bool m_readOnly = false;
    std::string m_readOnlyReason;
};

// The trainer's folder in the user's data location (~/.local/share/tee-trainer): the progress
// database and the user's own curricula (curricula/).
QString userDataDir();
// Where curricula are read from: the shipped ones, then the user's own (userDataDir()/curricula,
// when that folder exists).
std::vector<std::string> defaultCurriculaDirs();
// The trainer's saved goals (curriculum::CustomGoals): userDataDir()/goals/goals.json, with
// their images beside it; $TEE_GOALS_FILE overrides it.
std::string defaultGoalsPath();

} // namespace teesim::progress
