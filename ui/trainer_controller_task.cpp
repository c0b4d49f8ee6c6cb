// The trainer's curriculum tasks (from the start pose to the stored score), the progress
// database's sessions and standings, the replay of a stored attempt, and the free-practice
// session file ("tee-training-session", docs/ARCHITECTURE.md §8).

#include "ui/trainer_controller.h"

#include "common/atomic_file.h"
#include "common/json_util.h"
#include "common/time_stamp.h"
#include "curriculum/attempt_metrics.h"

#include <algorithm>
#include <cstdio>

namespace teesim::ui {

namespace {
const char* modeName(bool assessment) { return assessment ? "assessment" : "practice"; }
constexpr const char* kStartViewOfNeutral = "me_4ch";  // whose advance a neutral start takes
constexpr int kSeveralDof = probe::kDof;  // a trajectory sample's inputDof when several DOF changed at once
} // namespace

void TrainerController::openProgressDb(const std::string& path) {
    closeProgressDb();
    m_db = std::make_unique<progress::ProgressDb>(path);
}

void TrainerController::closeProgressDb() {
    endSession();
    m_db.reset();
}

void TrainerController::endSession() {
    if (m_db && m_sessionId && !m_db->readOnly()) {
        try {
            m_db->endSession(m_sessionId);
        } catch (const progress::ProgressDbError&) {
            // The session keeps no end time; its attempts are stored.
        }
    }
    m_sessionId = 0;
    m_sessionKey.clear();
}

// The database session for the trainee, curriculum and mode (a new one when they change).
int64_t TrainerController::sessionFor(const curriculum::Curriculum& c, bool assessment, const std::string& trainee) {
    if (!m_db || m_db->readOnly()) return 0;
    const std::string key = trainee + "\n" + c.id + "\n" + modeName(assessment);
    if (m_sessionId && key == m_sessionKey) return m_sessionId;
    endSession();
    m_sessionId = m_db->beginSession(m_db->addTrainee(trainee), c.id, modeName(assessment));
    m_sessionKey = key;
    return m_sessionId;
}

std::vector<TaskStanding> TrainerController::standings(const curriculum::Curriculum& c, const std::string& trainee, std::string* error) const {
    std::vector<progress::AttemptRecord> history;
    if (m_db) {
        try {
            if (auto id = m_db->findTrainee(trainee)) history = m_db->attempts(*id, c.id);
        } catch (const progress::ProgressDbError& e) {
            if (error) *error = e.what();
        }
    } else {
        for (const auto& a : m_unsavedAttempts)
            if (a.first == trainee && a.second.curriculum == c.id) history.push_back(a.second);
    }
    std::vector<TaskStanding> out(c.tasks.size());
    std::vector<const progress::AttemptRecord*> best(c.tasks.size(), nullptr);
    for (const auto& a : history) {
        const int i = c.taskIndex(a.taskId);
        if (i < 0) continue;  // a task since removed from the curriculum
        TaskStanding& s = out[size_t(i)];
        if (!best[size_t(i)] || curriculum::betterScore(a.score, best[size_t(i)]->score)) {
            best[size_t(i)] = &a;
            s.bestPositionMm = a.score.finalError.positionMm;
            s.bestAngleDeg = a.score.finalError.angleDeg;
        }
        ++s.attempts;
        if (a.score.passed) (a.mode == "assessment" ? s.passedAssessment : s.passedPractice) = true;
    }
    return out;
}

std::string TrainerController::requestTask(const curriculum::Curriculum& c, int index, bool assessment, const std::string& trainee) {
    if (index < 0 || index >= int(c.tasks.size())) return "The curriculum has no task " + std::to_string(index + 1) + ".";
    if (m_task) return "A task is running.";
    if (m_replay) return "An attempt is being replayed.";
    if (trainee.empty() && m_db) return "Enter your name in the curriculum panel: your progress is kept under it.";
    setAutopilot(false);
    finishAttempt(false);
    m_task.emplace();
    m_task->curriculum = c;
    m_task->index = index;
    m_task->assessment = assessment;
    m_task->trainee = trainee;
    return {};
}

const curriculum::CurriculumTask* TrainerController::task() const {
    return m_task ? &m_task->curriculum.tasks[size_t(m_task->index)] : nullptr;
}

std::optional<probe::ProbeState> TrainerController::taskStart(std::string* error) {
    const curriculum::CurriculumTask& t = *task();
    auto refuse = [&](const std::string& why) {
        if (error) *error = why;
        dropTask();
        return std::nullopt;
    };
    if (!m_ctx->viewStates.count(t.goalView) || (m_templateCtx && !m_templateCtx->viewStates.count(t.goalView)))
        return refuse(t.goalView + " cannot be shown for patient " + t.patient);
    probe::ProbeState start;
    if (t.start == curriculum::kNeutralStart) {
        const auto lo = m_ctx->limits.lower(), hi = m_ctx->limits.upper();
        const auto me4 = m_ctx->viewStates.find(kStartViewOfNeutral);
        start = probe::ProbeState{me4 != m_ctx->viewStates.end() ? me4->second.advanceMm : 0.5 * (lo[0] + hi[0]), 0, 0, 0, 0};
    } else {
        const auto s = m_ctx->viewStates.find(t.start);
        if (s == m_ctx->viewStates.end()) return refuse("the start view " + t.start + " cannot be shown for patient " + t.patient);
        start = s->second;
    }
    m_guidanceHidden = m_task->assessment || !t.guidance;
    m_errorsHidden = m_task->assessment;
    if (m_guidanceHidden) {
        m_exactHint = false;
        setAutopilot(false);
    }
    return m_ctx->limits.clamp(start);
}

void TrainerController::beginTask() {
    const curriculum::CurriculumTask& t = *task();
    progress::AttemptRecord& r = m_task->record;
    r.curriculum = m_task->curriculum.id;
    r.taskId = t.id;
    r.patient = t.patient;
    r.goalView = t.goalView;
    r.templatePatient = t.templatePatient;
    r.mode = modeName(m_task->assessment);
    r.guidance = !m_guidanceHidden;
    r.started = utcTimestamp();
    r.timeLimitS = t.timeLimitS;
    r.pass = t.pass;
    r.startState = m_state;
    r.goalState = m_ctx->viewStates.at(t.goalView);
    m_task->started = true;
    m_task->startS = m_clock();
    curriculum::TrajectorySample first;
    first.state = m_state;
    first.tipMm = m_ctx->kinematics->forward(m_state).plane.originMm;
    r.trajectory.push_back(first);
}

void TrainerController::dropTask() {
    m_task.reset();
    restoreAfterTask();
}

void TrainerController::restoreAfterTask() {
    m_guidanceHidden = false;
    m_errorsHidden = false;
}

double TrainerController::taskSecondsLeft() const {
    return taskRunning() ? task()->timeLimitS - (m_clock() - m_task->startS) : 0;
}

void TrainerController::recordInput(const probe::ProbeState& before, const probe::ProbeState& after, int inputDof) {
    if (!taskRunning()) return;
    const auto a = before.toArray(), b = after.toArray();
    int changed = 0, dof = -1;
    for (int i = 0; i < probe::kDof; ++i)
        if (a[size_t(i)] != b[size_t(i)]) ++changed, dof = i;
    curriculum::TrajectorySample s;
    s.tS = m_clock() - m_task->startS;
    s.state = after;
    s.tipMm = m_ctx->kinematics->forward(after).plane.originMm;
    // The DOF the trainee moved (a key or slider; its move may clamp others), else what changed.
    s.inputDof = inputDof >= 0 ? inputDof : changed == 1 ? dof : kSeveralDof;
    s.autopilot = m_autopilot;
    s.guidance = m_task->lastGuidance;
    m_task->record.autopilot |= s.autopilot;
    m_task->record.trajectory.push_back(s);
}

void TrainerController::recordGuidance(const std::optional<std::array<double, probe::kDof>>& g) {
    if (!taskRunning() || g == m_task->lastGuidance) return;
    m_task->lastGuidance = g;
    curriculum::TrajectorySample s = m_task->record.trajectory.back();
    s.tS = m_clock() - m_task->startS;
    s.inputDof = -1;
    s.autopilot = false;
    s.guidance = g;
    m_task->record.trajectory.push_back(s);
}

TaskOutcome TrainerController::endTask(curriculum::AttemptEnd end) {
    const curriculum::CurriculumTask t = *task();
    TaskOutcome out;
    progress::AttemptRecord& r = out.record;
    r = std::move(m_task->record);
    const double seconds = end == curriculum::AttemptEnd::TimedOut ? t.timeLimitS : std::min(m_clock() - m_task->startS, t.timeLimitS);
    // Against the planned (expert) pose, from the probe's state now (not the last frame shown).
    out.error = probe::poseError(m_ctx->kinematics->forward(m_state).plane, m_ctx->kinematics->forward(r.goalState).plane);
    r.score = curriculum::scoreAttempt(t, curriculum::kinematicMetrics(r.trajectory, seconds), out.error, end);
    const curriculum::Curriculum c = m_task->curriculum;
    const bool assessment = m_task->assessment;
    const std::string trainee = m_task->trainee;
    m_task.reset();
    storeTaskAttempt(out, c, assessment, trainee);
    if (!r.id) m_unsavedAttempts.emplace_back(trainee, r);
    m_lastTaskAttempt = r;

    Attempt row;  // the session's table
    row.patient = QString::fromStdString(r.patient);
    row.goal = QString::fromStdString(r.goalView);
    row.seconds = r.score.metrics.seconds;
    row.pathMm = r.score.metrics.pathMm;
    row.moves = int(std::count_if(r.trajectory.begin(), r.trajectory.end(), [](const auto& s) { return s.inputDof >= 0; }));
    row.finalPositionMm = out.error.positionMm;
    row.finalAngleDeg = out.error.angleDeg;
    row.reached = r.score.passed;
    row.autopilot = r.autopilot;
    m_attempts.push_back(row);
    restoreAfterTask();
    return out;
}

void TrainerController::storeTaskAttempt(TaskOutcome& out, const curriculum::Curriculum& c, bool assessment, const std::string& trainee) {
    progress::AttemptRecord& r = out.record;
    r.imaging = m_imagingRecord;
    std::string saved;
    try {
        r.sessionId = sessionFor(c, assessment, trainee);
        if (r.sessionId) r.id = m_db->addAttempt(r);
        else saved = " (not saved: " + (m_db ? m_db->readOnlyReason() : std::string("no progress database")) + ")";
    } catch (const std::exception& e) {
        saved = std::string(" (not saved: ") + e.what() + ")";
        out.saveFailure = e.what();
    }
    const auto& m = r.score.metrics;
    char line[512];
    std::snprintf(line, sizeof line, "%s — %.1f mm / %.1f° from the expert pose, %.0f s, path %.0f mm, %d movements (%d peaks), idle %.0f s%s",
                  r.score.passed ? "Passed" : ("Not passed: " + r.score.verdict).c_str(), out.error.positionMm, out.error.angleDeg,
                  m.seconds, m.pathMm, m.movements, m.peakMovements, m.idleS, saved.c_str());
    out.text = line;
}

void TrainerController::requestReplay(progress::AttemptRecord record) {
    stopReplay();
    setAutopilot(false);
    finishAttempt(false);
    m_replay.emplace();
    m_replay->record = std::move(record);
}

void TrainerController::beginReplay() {
    m_replay->started = true;
    m_exactHint = false;
}

void TrainerController::useRecordedGoal() {
    m_goalState = m_replay->record.goalState;
    m_goalPlane = m_ctx->kinematics->forward(m_replay->record.goalState).plane;
}

ReplayMoment TrainerController::setReplayMoment(int index) {
    const auto& t = m_replay->record.trajectory;
    index = std::clamp(index, 0, int(t.size()) - 1);
    m_replay->index = index;
    const curriculum::TrajectorySample& s = t[size_t(index)];
    ReplayMoment m;
    m.state = setState(s.state);
    if (s.guidance) m.guidance = {PanelGuidance::Kind::Arrows, *s.guidance, "recorded guidance", std::nullopt};
    else m.guidance.text = m_replay->record.guidance ? "No guidance was shown at this moment." : "The attempt was made without guidance.";
    show(m.guidance);
    static const char* kInputs[] = {"advance", "rotation", "omniplane", "ante/retroflex", "lateral flex", "several DOF"};
    static_assert(std::size(kInputs) == size_t(kSeveralDof) + 1);
    const std::string input = s.inputDof >= 0 && s.inputDof <= kSeveralDof ? std::string(kInputs[s.inputDof]) + (s.autopilot ? " (autopilot)" : "")
                              : index == 0                                 ? "start"
                                                                           : "guidance changed";
    char caption[160];
    std::snprintf(caption, sizeof caption, "%d of %zu · %.1f s · %s", index + 1, t.size(), s.tS, input.c_str());
    m.caption = caption;
    return m;
}

int TrainerController::replayMomentAt(double seconds) const {
    const auto& t = m_replay->record.trajectory;
    int i = m_replay->index;
    while (i + 1 < int(t.size()) && t[size_t(i + 1)].tS <= seconds) ++i;
    return i;
}

void TrainerController::stopReplay() { m_replay.reset(); }

void writeSessionFile(const QString& path, const std::vector<Attempt>& attempts) {
    std::string out;
    if (path.endsWith(".json", Qt::CaseInsensitive)) {
        Json rows = Json::array();
        for (const auto& a : attempts)
            rows.push_back({{"patient", a.patient.toStdString()}, {"goal", a.goal.toStdString()}, {"seconds", a.seconds},
                            {"path_mm", a.pathMm}, {"moves", a.moves}, {"final_position_mm", a.finalPositionMm},
                            {"final_angle_deg", a.finalAngleDeg}, {"reached", a.reached}, {"autopilot", a.autopilot}});
        out = Json{{"format", "tee-training-session"}, {"version", 1}, {"attempts", rows}}.dump(2) + "\n";
    } else {
        out = "patient,goal,seconds,path_mm,moves,final_position_mm,final_angle_deg,reached,autopilot\n";
        for (const auto& a : attempts)
            out += QString("%1,%2,%3,%4,%5,%6,%7,%8,%9\n")
                       .arg(a.patient, a.goal)
                       .arg(a.seconds, 0, 'f', 3)
                       .arg(a.pathMm, 0, 'f', 3)
                       .arg(a.moves)
                       .arg(a.finalPositionMm, 0, 'f', 3)
                       .arg(a.finalAngleDeg, 0, 'f', 3)
                       .arg(int(a.reached))
                       .arg(int(a.autopilot))
                       .toStdString();
    }
    writeFileAtomic(path.toStdString(), out);
}

} // namespace teesim::ui
