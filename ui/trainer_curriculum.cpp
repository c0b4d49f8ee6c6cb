// The trainer window's curriculum sessions: running a task (its patient, start pose and goal;
// what the mode hides), recording the attempt's trajectory, scoring it, and storing it in the
// progress database.

#include "common/time_stamp.h"
#include "ui/trainer_window.h"

#include "ui/anatomy_view.h"
#include "ui/curriculum_panel.h"
#include "ui/guidance_view.h"

#include "anatomy/cohort.h"
#include "common/error.h"
#include "progress/progress_db.h"
#include "report/instructor_report.h"
#include "curriculum/expert_path.h"
#include "video/navigation_video.h"

#include <QCheckBox>
#include <QComboBox>
#include <QDialog>
#include <QDialogButtonBox>
#include <QFileDialog>
#include <QGuiApplication>
#include <QListWidget>
#include <QVBoxLayout>
#include <QLabel>
#include <QMessageBox>
#include <QPushButton>
#include <QStatusBar>

namespace teesim::ui {

namespace {
constexpr int kTaskTickMs = 200;  // how often the time left is refreshed and the limit checked

QString modeName(bool assessment) { return assessment ? QStringLiteral("assessment") : QStringLiteral("practice"); }
} // namespace

void TrainerWindow::setCurriculaDirs(const QStringList& dirs) {
    std::vector<std::string> paths, messages;
    for (const QString& dir : dirs) paths.push_back(dir.toStdString());
    const std::vector<curriculum::Curriculum> all = curriculum::loadCurricula(paths, messages);
    QStringList errors;
    for (const auto& m : messages) errors << QString::fromStdString(m);
    m_curriculumPanel->setCurricula(all, errors);
    if (!errors.isEmpty()) statusBar()->showMessage(QStringLiteral("Curricula not loaded: ") + errors.join("; "), 30000);
    refreshStandings();
}

void TrainerWindow::openProgressDb(const QString& path) {
    endSession();
    m_db.reset();
    m_dbPath = path;
    try {
        m_db = std::make_unique<progress::ProgressDb>(path.toStdString());
        if (m_db->readOnly()) {
            m_curriculumPanel->setDatabaseStatus(QString::fromStdString(m_db->readOnlyReason()) + QStringLiteral("; new attempts are not saved."), true);
            statusBar()->showMessage(QString::fromStdString(m_db->readOnlyReason()), 30000);
        } else {
            m_curriculumPanel->setDatabaseStatus(QStringLiteral("Saved in %1").arg(path), false);
        }
        QStringList names;
        for (const auto& t : m_db->trainees()) names << QString::fromStdString(t.name);
        m_curriculumPanel->setKnownTrainees(names);
    } catch (const progress::ProgressDbError& e) {
        m_db.reset();
        const QString message = QString::fromUtf8(e.what());
        m_curriculumPanel->setDatabaseStatus(QStringLiteral("Not saved: %1. Practice works; attempts are kept in this window only.").arg(message), true);
        statusBar()->showMessage(QStringLiteral("Progress is not saved: ") + message, 30000);
        if (e.kind() == progress::ProgressDbError::Kind::Corrupt) offerFreshProgressDb(message);
        else showError(QStringLiteral("Progress is not saved"), message + QStringLiteral("\n\nPractice still works; attempts stay in this window."));
    }
    refreshStandings();
}

void TrainerWindow::offerFreshProgressDb(const QString& message) {
    m_lastError2 = message;
    auto* box = new QMessageBox(QMessageBox::Warning, QStringLiteral("The progress database is damaged"),
                                message + QStringLiteral("\n\nStart a fresh database? The damaged file is kept beside it (renamed, not deleted)."),
                                QMessageBox::NoButton, this);
    box->setObjectName("corrupt_database");
    auto* fresh = box->addButton(QStringLiteral("Start a fresh database"), QMessageBox::AcceptRole);
    box->addButton(QStringLiteral("Continue without saving"), QMessageBox::RejectRole);
    box->setAttribute(Qt::WA_DeleteOnClose);
    connect(box, &QMessageBox::buttonClicked, this, [this, fresh](QAbstractButton* b) {
        if (b == fresh) startFreshProgressDb();
    });
    box->open();
}

QString TrainerWindow::startFreshProgressDb() {
    try {
        const std::string aside = progress::ProgressDb::moveAside(m_dbPath.toStdString());
        openProgressDb(m_dbPath);
        statusBar()->showMessage(QStringLiteral("A fresh progress database; the damaged one is kept as %1").arg(QString::fromStdString(aside)), 30000);
        return QString::fromStdString(aside);
    } catch (const progress::ProgressDbError& e) {
        showError(QStringLiteral("Cannot start a fresh database"), QString::fromUtf8(e.what()));
        return {};
    }
}

void TrainerWindow::endSession() {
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

// The database session for the panel's trainee, curriculum and mode (a new one when they change).
int64_t TrainerWindow::sessionFor(const curriculum::Curriculum& c, bool assessment) {
    if (!m_db || m_db->readOnly()) return 0;
    const std::string key = m_curriculumPanel->trainee().toStdString() + "\n" + c.id + "\n" + modeName(assessment).toStdString();
    if (m_sessionId && key == m_sessionKey) return m_sessionId;
    endSession();
    const int64_t trainee = m_db->addTrainee(m_curriculumPanel->trainee().toStdString());
    m_sessionId = m_db->beginSession(trainee, c.id, modeName(assessment).toStdString());
    m_sessionKey = key;
    return m_sessionId;
}

void TrainerWindow::refreshStandings() {
    const curriculum::Curriculum* c = m_curriculumPanel->curriculum();
    if (!c) return;
    std::vector<progress::AttemptRecord> history;
    const std::string trainee = m_curriculumPanel->trainee().toStdString();
    if (m_db) {
        try {
            if (auto id = m_db->findTrainee(trainee)) history = m_db->attempts(*id, c->id);
        } catch (const progress::ProgressDbError& e) {
            m_curriculumPanel->setDatabaseStatus(QString::fromUtf8(e.what()), true);
        }
    } else {
        for (const auto& a : m_unsavedAttempts)
            if (a.first == trainee && a.second.curriculum == c->id) history.push_back(a.second);
    }
    std::vector<TaskStanding> standings(c->tasks.size());
    std::vector<const progress::AttemptRecord*> best(c->tasks.size(), nullptr);
    for (const auto& a : history) {
        const int i = c->taskIndex(a.taskId);
        if (i < 0) continue;  // a task since removed from the curriculum
        TaskStanding& s = standings[size_t(i)];
        if (!best[size_t(i)] || curriculum::betterScore(a.score, best[size_t(i)]->score)) {
            best[size_t(i)] = &a;
            s.bestPositionMm = a.score.finalError.positionMm;
            s.bestAngleDeg = a.score.finalError.angleDeg;
        }
        ++s.attempts;
        if (a.score.passed) (a.mode == "assessment" ? s.passedAssessment : s.passedPractice) = true;
    }
    m_curriculumPanel->setStandings(standings);
}

void TrainerWindow::useCohort(const std::string& name) {
    if (m_bank->cohort().config().name == name) return;
    m_bank = std::make_shared<const env::PatientBank>(anatomy::Cohort::byName(name), m_bank->simulatorConfig());
    fillTemplateChoices();
    if (m_policyIsShipped) loadShippedPolicy();
}

void TrainerWindow::startTask(int index) {
    const curriculum::Curriculum* c = m_curriculumPanel->curriculum();
    if (!c || index < 0 || index >= int(c->tasks.size()) || m_task || m_replay) return;
    if (m_curriculumPanel->trainee().isEmpty() && m_db) {
        showError(QStringLiteral("Who is training?"), QStringLiteral("Enter your name in the curriculum panel: your progress is kept under it."));
        return;
    }
    const curriculum::CurriculumTask& t = c->tasks[size_t(index)];
    try {
        useCohort(c->cohort);
    } catch (const std::exception& e) {
        showError(QStringLiteral("Cannot open the curriculum's cohort"), QString::fromUtf8(e.what()));
        return;
    }
    setAutopilot(false);
    finishAttempt(false);
    m_task.emplace();
    m_task->curriculum = *c;
    m_task->index = index;
    m_task->assessment = m_curriculumPanel->assessment();
    m_curriculumPanel->setRunning(true);
    setSessionControlsEnabled(false);
    m_taskBar->showTask(QString::fromStdString(curriculum::taskTitle(t)), QStringLiteral("loading patient %1…").arg(QString::fromStdString(t.patient)), t.timeLimitS);
    showPatientAndTemplate(t.patient, t.templatePatient);
    tryBeginTask();
}

void TrainerWindow::tryBeginTask() {
    if (!m_task || m_task->started) return;
    const curriculum::CurriculumTask& t = m_task->curriculum.tasks[size_t(m_task->index)];
    if (!shownPatientAndTemplate(t.patient, t.templatePatient)) return;
    auto refuse = [&](const QString& why) {
        showError(QStringLiteral("Cannot start the task"), why);
        m_task.reset();
        restoreAfterTask();
        m_taskBar->hide();
    };
    const auto goal = m_ctx->viewStates.find(t.goalView);
    if (goal == m_ctx->viewStates.end() || (m_templateCtx && !m_templateCtx->viewStates.count(t.goalView)))
        return refuse(QString::fromStdString(t.goalView + " cannot be shown for patient " + t.patient));
    probe::ProbeState start;
    if (t.start == curriculum::kNeutralStart) {
        const auto lo = m_ctx->limits.lower(), hi = m_ctx->limits.upper();
        const auto me4 = m_ctx->viewStates.find("me_4ch");
        start = probe::ProbeState{me4 != m_ctx->viewStates.end() ? me4->second.advanceMm : 0.5 * (lo[0] + hi[0]), 0, 0, 0, 0};
    } else {
        const auto s = m_ctx->viewStates.find(t.start);
        if (s == m_ctx->viewStates.end()) return refuse(QString::fromStdString("the start view " + t.start + " cannot be shown for patient " + t.patient));
        start = s->second;
    }
    start = m_ctx->limits.clamp(start);
    m_guidanceHidden = m_task->assessment || !t.guidance;
    m_errorsHidden = m_task->assessment;
    applyTaskRestrictions();
    setState(start);
    selectGoal(QString::fromStdString(t.goalView));
    if (m_errorsHidden) m_anatomy->setGoal(std::nullopt);  // the 3D view would show where the goal is

    progress::AttemptRecord& r = m_task->record;
    r.curriculum = m_task->curriculum.id;
    r.taskId = t.id;
    r.patient = t.patient;
    r.goalView = t.goalView;
    r.templatePatient = t.templatePatient;
    r.mode = modeName(m_task->assessment).toStdString();
    r.guidance = !m_guidanceHidden;
    r.started = utcTimestamp();
    r.timeLimitS = t.timeLimitS;
    r.pass = t.pass;
    r.startState = m_state;
    r.goalState = goal->second;
    m_task->started = true;
    m_task->startS = m_clock();
    curriculum::TrajectorySample first;
    first.state = m_state;
    first.tipMm = m_ctx->kinematics->forward(m_state).plane.originMm;
    r.trajectory.push_back(first);
    m_taskBar->showTask(QString::fromStdString(curriculum::taskTitle(t)),
                        m_task->assessment ? QStringLiteral("assessment: no guidance, errors hidden")
                        : t.guidance       ? QStringLiteral("practice")
                                           : QStringLiteral("practice without guidance"),
                        t.timeLimitS);
    m_taskTimer.start(kTaskTickMs);
    requestGuidance();
    updateErrors();
    Q_EMIT taskStarted();
}

void TrainerWindow::showPatientAndTemplate(const std::string& patient, const std::string& templatePatient) {
    if (m_patientId != patient || !m_ctx || m_loadWatcher.isRunning()) openCohortPatient(QString::fromStdString(patient));
    if (m_templateId != templatePatient || m_templateWatcher.isRunning()) setTemplatePatient(QString::fromStdString(templatePatient));
}

bool TrainerWindow::shownPatientAndTemplate(const std::string& patient, const std::string& templatePatient) const {
    const bool patientShown = m_ctx && m_patientId == patient && !m_loadWatcher.isRunning() && !m_pendingLoad;
    return patientShown && m_templateId == templatePatient && !m_templateWatcher.isRunning() && !m_pendingTemplate;
}

void TrainerWindow::applyTaskRestrictions() {
    if (m_guidanceHidden) {
        setExactHint(false);
        setAutopilot(false);
    }
    if (m_errorsHidden) setTeachingOverlay(false);
    m_exactHintBox->setEnabled(!m_guidanceHidden);
    m_autopilotButton->setEnabled(!m_guidanceHidden);
    m_guideModeBox->setEnabled(!m_guidanceHidden);
    m_recordButton->setEnabled(!m_guidanceHidden);
    m_overlayBox->setEnabled(!m_errorsHidden);
}

void TrainerWindow::setSessionControlsEnabled(bool on) {
    for (QWidget* w : {static_cast<QWidget*>(m_patientRow), static_cast<QWidget*>(m_goalBox), static_cast<QWidget*>(m_templateBox)})
        w->setEnabled(on);
}

void TrainerWindow::restoreAfterTask() {
    m_taskTimer.stop();
    m_guidanceHidden = false;
    m_errorsHidden = false;
    applyTaskRestrictions();
    setSessionControlsEnabled(true);
    m_curriculumPanel->setRunning(false);
    if (m_goalState) m_anatomy->setGoal(*m_goalState);
    requestGuidance();
    updateErrors();
}

bool TrainerWindow::taskRunning() const { return m_task && m_task->started; }
bool TrainerWindow::taskPending() const { return m_task.has_value(); }
QString TrainerWindow::taskBarText() const { return m_taskBar->text(); }

void TrainerWindow::recordInput(const probe::ProbeState& before, const probe::ProbeState& after) {
    if (!taskRunning()) return;
    const auto a = before.toArray(), b = after.toArray();
    int changed = 0, dof = -1;
    for (int i = 0; i < probe::ProbeState::kDof; ++i)
        if (a[size_t(i)] != b[size_t(i)]) ++changed, dof = i;
    curriculum::TrajectorySample s;
    s.tS = m_clock() - m_task->startS;
    s.state = after;
    s.tipMm = m_ctx->kinematics->forward(after).plane.originMm;
    // The DOF the trainee moved (a key or slider; its move may clamp others), else what changed.
    s.inputDof = m_inputDof >= 0 ? m_inputDof : changed == 1 ? dof : 5;
    s.autopilot = m_autoTimer.isActive();
    s.guidance = m_task->lastGuidance;
    m_task->record.autopilot |= s.autopilot;
    m_task->record.trajectory.push_back(s);
}

void TrainerWindow::recordGuidance(const std::optional<std::array<double, probe::kDof>>& g) {
    if (!taskRunning() || g == m_task->lastGuidance) return;
    m_task->lastGuidance = g;
    curriculum::TrajectorySample s = m_task->record.trajectory.back();
    s.tS = m_clock() - m_task->startS;
    s.inputDof = -1;
    s.autopilot = false;
    s.guidance = g;
    m_task->record.trajectory.push_back(s);
}

void TrainerWindow::submitView() {
    if (taskRunning()) endTask(curriculum::AttemptEnd::Submitted);
}

void TrainerWindow::giveUpTask() {
    if (taskRunning()) endTask(curriculum::AttemptEnd::Abandoned);
    else if (m_task) {  // still loading
        m_task.reset();
        restoreAfterTask();
        m_taskBar->hide();
    }
}

void TrainerWindow::tickTask() {
    if (!taskRunning()) return;
    const curriculum::CurriculumTask& t = m_task->curriculum.tasks[size_t(m_task->index)];
    const double elapsed = m_clock() - m_task->startS;
    if (elapsed >= t.timeLimitS) return endTask(curriculum::AttemptEnd::TimedOut);
    m_taskBar->setRemaining(t.timeLimitS - elapsed);
}

void TrainerWindow::endTask(curriculum::AttemptEnd end) {
    const curriculum::CurriculumTask t = m_task->curriculum.tasks[size_t(m_task->index)];
    progress::AttemptRecord r = std::move(m_task->record);
    const double seconds = end == curriculum::AttemptEnd::TimedOut ? t.timeLimitS : std::min(m_clock() - m_task->startS, t.timeLimitS);
    // Against the planned (expert) pose, from the probe's state now (not the last frame shown).
    const probe::PoseError error =
        probe::poseError(m_ctx->kinematics->forward(m_state).plane, m_ctx->kinematics->forward(r.goalState).plane);
    r.score = curriculum::scoreAttempt(t, curriculum::kinematicMetrics(r.trajectory, seconds), error, end);
    const curriculum::Curriculum curriculum = m_task->curriculum;
    const bool assessment = m_task->assessment;
    m_task.reset();
    QString saved;
    try {
        r.sessionId = sessionFor(curriculum, assessment);
        if (r.sessionId) r.id = m_db->addAttempt(r);
        else saved = QStringLiteral(" (not saved: %1)").arg(m_db ? QString::fromStdString(m_db->readOnlyReason()) : QStringLiteral("no progress database"));
    } catch (const std::exception& e) {
        saved = QStringLiteral(" (not saved: %1)").arg(QString::fromUtf8(e.what()));
        statusBar()->showMessage(QStringLiteral("The attempt was not saved: ") + QString::fromUtf8(e.what()), 30000);
    }
    if (!r.id) m_unsavedAttempts.emplace_back(m_curriculumPanel->trainee().toStdString(), r);
    m_lastTaskAttempt = r;

    Attempt row;  // the window's session table
    row.patient = QString::fromStdString(r.patient);
    row.goal = QString::fromStdString(r.goalView);
    row.seconds = r.score.metrics.seconds;
    row.pathMm = r.score.metrics.pathMm;
    row.moves = int(std::count_if(r.trajectory.begin(), r.trajectory.end(), [](const auto& s) { return s.inputDof >= 0; }));
    row.finalPositionMm = error.positionMm;
    row.finalAngleDeg = error.angleDeg;
    row.reached = r.score.passed;
    row.autopilot = r.autopilot;
    m_attempts.push_back(row);
    refreshSessionTable();

    restoreAfterTask();
    refreshStandings();
    const auto& m = r.score.metrics;
    const QString text = QStringLiteral("%1 — %2 mm / %3° from the expert pose, %4 s, path %5 mm, %6 movements (%7 peaks), idle %8 s%9")
                             .arg(r.score.passed ? QStringLiteral("Passed") : QStringLiteral("Not passed: ") + QString::fromStdString(r.score.verdict))
                             .arg(error.positionMm, 0, 'f', 1)
                             .arg(error.angleDeg, 0, 'f', 1)
                             .arg(m.seconds, 0, 'f', 0)
                             .arg(m.pathMm, 0, 'f', 0)
                             .arg(m.movements)
                             .arg(m.peakMovements)
                             .arg(m.idleS, 0, 'f', 0)
                             .arg(saved);
    const bool hasNext = m_curriculumPanel->nextTask() >= 0;
    m_taskBar->showResult(text, r.score.passed, hasNext);
    Q_EMIT taskFinished();
}

std::optional<progress::AttemptRecord> TrainerWindow::lastTaskAttempt() const { return m_lastTaskAttempt; }

void TrainerWindow::setClockForTest(std::function<double()> secondsNow) { m_clock = std::move(secondsNow); }

std::string TrainerWindow::cohortOfCurriculum(const std::string& curriculum, const std::string& patient) const {
    for (const auto& c : m_curriculumPanel->curricula())
        if (c.id == curriculum) return c.cohort;
    return patient.rfind("LAA", 0) == 0 ? "laa" : "default";
}

bool TrainerWindow::replayAttempt(int64_t attemptId) {
    if (m_task) return false;
    if (!m_db) {
        showError(QStringLiteral("Nothing to replay"), QStringLiteral("No progress database is open."));
        return false;
    }
    progress::AttemptRecord record;
    try {
        record = m_db->attempt(attemptId);
        useCohort(cohortOfCurriculum(record.curriculum, record.patient));
        m_bank->cohort().entry(record.patient);
    } catch (const std::exception& e) {
        showError(QStringLiteral("Cannot replay the attempt"), QString::fromUtf8(e.what()));
        return false;
    }
    if (record.trajectory.empty()) {
        showError(QStringLiteral("Cannot replay the attempt"), QStringLiteral("Attempt %1 has no recorded trajectory.").arg(attemptId));
        return false;
    }
    stopReplay();
    setAutopilot(false);
    finishAttempt(false);
    m_replay.emplace();
    m_replay->record = std::move(record);
    m_curriculumPanel->setRunning(true);
    setSessionControlsEnabled(false);
    m_taskBar->hide();
    const auto& r = m_replay->record;
    showPatientAndTemplate(r.patient, r.templatePatient);
    tryBeginReplay();
    return true;
}

void TrainerWindow::tryBeginReplay() {
    if (!m_replay || m_replay->started) return;
    const auto& r = m_replay->record;
    if (!shownPatientAndTemplate(r.patient, r.templatePatient)) return;
    m_replay->started = true;
    setExactHint(false);
    setTeachingOverlay(false);
    selectGoal(QString::fromStdString(r.goalView));
    // The errors are measured against the pose stored with the attempt.
    m_goalState = r.goalState;
    m_goalPlane = m_ctx->kinematics->forward(r.goalState).plane;
    m_anatomy->setGoal(r.goalState);
    m_replayBar->start(QStringLiteral("Replay: %1, %2 on %3 (%4, %5)")
                           .arg(QString::fromStdString(r.started), QString::fromStdString(r.goalView), QString::fromStdString(r.patient),
                                QString::fromStdString(r.mode), QString::fromStdString(r.score.passed ? "passed" : r.score.verdict)),
                       int(r.trajectory.size()));
    setReplayMoment(0);
}

bool TrainerWindow::replaying() const { return m_replay && m_replay->started; }
int TrainerWindow::replayMoments() const { return m_replay ? int(m_replay->record.trajectory.size()) : 0; }
int TrainerWindow::replayMoment() const { return m_replay ? m_replay->index : -1; }

void TrainerWindow::setReplayMoment(int index) {
    if (!replaying()) return;
    const auto& t = m_replay->record.trajectory;
    index = std::clamp(index, 0, int(t.size()) - 1);
    m_replay->index = index;
    const curriculum::TrajectorySample& s = t[size_t(index)];
    setState(s.state);
    if (s.guidance) showGuidance(*s.guidance, QStringLiteral("recorded guidance"));
    else clearGuidance(m_replay->record.guidance ? QStringLiteral("No guidance was shown at this moment.") : QStringLiteral("The attempt was made without guidance."));
    static const char* kInputs[] = {"advance", "rotation", "omniplane", "ante/retroflex", "lateral flex", "several DOF"};
    const QString input = s.inputDof >= 0 && s.inputDof <= 5 ? QString(kInputs[s.inputDof]) + (s.autopilot ? " (autopilot)" : "")
                          : index == 0 ? QStringLiteral("start") : QStringLiteral("guidance changed");
    m_replayBar->setMoment(index, QStringLiteral("%1 of %2 · %3 s · %4").arg(index + 1).arg(t.size()).arg(s.tS, 0, 'f', 1).arg(input));
}

void TrainerWindow::replayTick() {
    if (!replaying()) return m_replayTimer.stop();
    const auto& t = m_replay->record.trajectory;
    const double now = m_replay->playFromS + double(m_replayClock.elapsed()) / 1000.0;
    int i = m_replay->index;
    while (i + 1 < int(t.size()) && t[size_t(i + 1)].tS <= now) ++i;
    if (i != m_replay->index) setReplayMoment(i);
    if (i + 1 >= int(t.size())) {
        m_replayTimer.stop();
        m_replayBar->setPlaying(false);
    }
}

void TrainerWindow::stopReplay() {
    if (!m_replay) return;
    m_replayTimer.stop();
    m_replay.reset();
    m_replayBar->hide();
    m_curriculumPanel->setRunning(false);
    setSessionControlsEnabled(true);
    requestGuidance();
}

void TrainerWindow::chooseReplayAttempt() {
    if (!m_db) return showError(QStringLiteral("Nothing to replay"), QStringLiteral("No progress database is open."));
    const auto trainee = m_db->findTrainee(m_curriculumPanel->trainee().toStdString());
    std::vector<progress::AttemptRecord> attempts;
    if (trainee) attempts = m_db->attempts(*trainee);
    if (attempts.empty())
        return showError(QStringLiteral("Nothing to replay"), QStringLiteral("%1 has no stored attempts.").arg(m_curriculumPanel->trainee()));
    QDialog dialog(this);
    dialog.setWindowTitle(QStringLiteral("Replay an attempt of %1").arg(m_curriculumPanel->trainee()));
    auto* layout = new QVBoxLayout(&dialog);
    auto* list = new QListWidget(&dialog);
    for (auto it = attempts.rbegin(); it != attempts.rend(); ++it) {  // newest first
        auto* item = new QListWidgetItem(QStringLiteral("%1 · %2 · %3 on %4 · %5 · %6 mm / %7°")
                                             .arg(QString::fromStdString(it->started), QString::fromStdString(it->curriculum),
                                                  QString::fromStdString(it->taskId), QString::fromStdString(it->patient),
                                                  QString::fromStdString(it->mode + (it->score.passed ? ", passed" : ", not passed")))
                                             .arg(it->score.finalError.positionMm, 0, 'f', 1)
                                             .arg(it->score.finalError.angleDeg, 0, 'f', 1),
                                         list);
        item->setData(Qt::UserRole, qlonglong(it->id));
    }
    list->setCurrentRow(0);
    list->setMinimumWidth(640);
    layout->addWidget(list);
    auto* buttons = new QDialogButtonBox(QDialogButtonBox::Ok | QDialogButtonBox::Cancel, &dialog);
    layout->addWidget(buttons);
    connect(buttons, &QDialogButtonBox::accepted, &dialog, &QDialog::accept);
    connect(buttons, &QDialogButtonBox::rejected, &dialog, &QDialog::reject);
    connect(list, &QListWidget::itemDoubleClicked, &dialog, &QDialog::accept);
    if (dialog.exec() == QDialog::Accepted && list->currentItem()) replayAttempt(list->currentItem()->data(Qt::UserRole).toLongLong());
}

QString TrainerWindow::writeReport(const QString& path) {
    if (!m_db) return QStringLiteral("No progress database is open.");
    report::ReportOptions o;
    o.trainee = m_curriculumPanel->trainee().toStdString();
    o.outPath = path.toStdString();
    o.curricula = m_curriculumPanel->curricula();
    try {
        QGuiApplication::setOverrideCursor(Qt::WaitCursor);
        const report::ReportResult r = report::writeInstructorReport(*m_db, o);
        QGuiApplication::restoreOverrideCursor();
        statusBar()->showMessage(QStringLiteral("Report of %1: %2 attempts, %3 pages -> %4").arg(m_curriculumPanel->trainee()).arg(r.attempts).arg(r.pages).arg(path), 30000);
        return {};
    } catch (const std::exception& e) {
        QGuiApplication::restoreOverrideCursor();
        return QString::fromUtf8(e.what());
    }
}

void TrainerWindow::chooseVideoFile() {
    const QString path = QFileDialog::getSaveFileName(this, QStringLiteral("Record a video"), replaying() ? QStringLiteral("replay.mp4") : QStringLiteral("autopilot.mp4"),
                                                      QStringLiteral("MP4 video (*.mp4);;Animated PNG (*.png)"));
    if (path.isEmpty()) return;
    QString written;
    if (const QString error = recordVideo(path, &written); !error.isEmpty()) showError(QStringLiteral("Cannot record the video"), error);
    else statusBar()->showMessage(QStringLiteral("Video written: %1").arg(written), 30000);
}

QString TrainerWindow::recordVideo(const QString& path, QString* written) {
    if (!m_ctx) return QStringLiteral("No patient is loaded.");
    if (m_task) return QStringLiteral("A task is running: record its attempt by replaying it afterwards.");
    std::vector<video::VideoFrame> frames;
    env::PatientContextPtr goalCtx;
    probe::ProbeState goalImage, goalPose;
    const double fps = video::kDefaultFps;
    if (replaying()) {
        const auto& r = m_replay->record;
        goalPose = r.goalState;
        goalCtx = goalImageContext(r.goalView);
        goalImage = goalImageState(r.goalView, r.goalState);
        // One frame per 1/fps s of the attempt, to its end: the probe as it was then.
        const auto& t = r.trajectory;
        const double end = std::max(r.score.metrics.seconds, t.back().tS);
        size_t i = 0;
        for (int k = 0; k / fps <= end + 1e-9; ++k) {
            const double at = k / fps;
            while (i + 1 < t.size() && t[i + 1].tS <= at) ++i;
            char b[160];
            std::snprintf(b, sizeof b, "%s  %s on %s  %s  t = %.1f s", r.mode.c_str(), r.goalView.c_str(), r.patient.c_str(),
                          r.started.substr(0, 10).c_str(), at);
            frames.push_back({t[i].state, b});
        }
    } else {
        if (goalIsImageOnly()) return QStringLiteral("Recording needs a goal with a pose: this goal is an image only.");
        if (!m_goalState) return QStringLiteral("Pick a goal view, or replay an attempt, to record.");
        if (m_guidanceHidden) return QStringLiteral("This task allows no guidance.");
        goalPose = *m_goalState;
        const std::string view = m_goalBox->currentData().toString().toStdString();
        goalCtx = goalImageContext(view);
        goalImage = goalImageState(view, *m_goalState);
        curriculum::Guide guide = [this, goal = *m_goalState](const probe::ProbeState& s) { return curriculum::exactHintAction(s, goal, m_step); };
        if (m_agent && !m_exactHint) {
            const int side = m_agent->config().observationSize;
            const cv::Mat goalObs = goalObservation(side);
            const double searchFrom = eval::searchFromScore(m_guideMode, m_confidence ? &*m_confidence : nullptr);
            guide = [this, side, goalObs, agent = m_agent, searchFrom](const probe::ProbeState& s) {
                const cv::Mat obs = m_ctx->simulator->renderBmode(m_ctx->kinematics->forward(s).plane, side, side, 0);
                return agent->guideHybrid(obs.data, goalObs.data, searchFrom).action;
            };
        }
        QGuiApplication::setOverrideCursor(Qt::WaitCursor);
        const curriculum::ExpertPath run = curriculum::autopilotPath(*m_ctx->kinematics, m_ctx->limits, m_state, goalPose, guide, m_step, m_autoLimit);
        QGuiApplication::restoreOverrideCursor();
        const probe::ImagePlane goalPlane = m_ctx->kinematics->forward(goalPose).plane;
        for (size_t i = 0; i < run.states.size(); ++i) {
            const probe::PoseError e = probe::poseError(m_ctx->kinematics->forward(run.states[i]).plane, goalPlane);
            char b[160];
            std::snprintf(b, sizeof b, "autopilot (%s) to %s  step %zu  %.1f mm / %.1f deg%s", m_agent && !m_exactHint ? "policy" : "exact hint",
                          view.c_str(), i, e.positionMm, e.angleDeg, probe::reached(e) ? "  reached" : "");
            frames.push_back({run.states[i], b});
        }
    }
    try {
        QGuiApplication::setOverrideCursor(Qt::WaitCursor);
        const video::VideoResult v = video::writeNavigationVideo(path.toStdString(), *m_ctx, *goalCtx, goalImage, goalPose, frames, fps);
        QGuiApplication::restoreOverrideCursor();
        if (written) *written = QString::fromStdString(v.path);
        return {};
    } catch (const std::exception& e) {
        QGuiApplication::restoreOverrideCursor();
        return QString::fromUtf8(e.what());
    }
}

} // namespace teesim::ui
