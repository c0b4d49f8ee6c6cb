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
#include "probe/expert.h"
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
    m_dbPath = path;
    try {
        m_c.openProgressDb(path.toStdString());
        const progress::ProgressDb& db = *m_c.progressDb();
        if (db.readOnly()) {
            m_curriculumPanel->setDatabaseStatus(QString::fromStdString(db.readOnlyReason()) + QStringLiteral("; new attempts are not saved."), true);
            statusBar()->showMessage(QString::fromStdString(db.readOnlyReason()), 30000);
        } else {
            m_curriculumPanel->setDatabaseStatus(QStringLiteral("Saved in %1").arg(path), false);
        }
        QStringList names;
        for (const auto& t : db.trainees()) names << QString::fromStdString(t.name);
        m_curriculumPanel->setKnownTrainees(names);
    } catch (const progress::ProgressDbError& e) {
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

void TrainerWindow::endSession() { m_c.endSession(); }

void TrainerWindow::refreshStandings() {
    const curriculum::Curriculum* c = m_curriculumPanel->curriculum();
    if (!c) return;
    std::string error;
    m_curriculumPanel->setStandings(m_c.standings(*c, m_curriculumPanel->trainee().toStdString(), &error));
    if (!error.empty()) m_curriculumPanel->setDatabaseStatus(QString::fromStdString(error), true);
}

void TrainerWindow::useCohort(const std::string& name) {
    if (m_bank->cohort().config().name == name) return;
    m_bank = std::make_shared<const env::PatientBank>(anatomy::Cohort::byName(name), m_bank->simulatorConfig());
    fillTemplateChoices();
    if (m_policyIsShipped) loadShippedPolicy();
}

void TrainerWindow::startTask(int index) {
    const curriculum::Curriculum* c = m_curriculumPanel->curriculum();
    if (!c || index < 0 || index >= int(c->tasks.size()) || m_c.taskPending() || m_c.replayRecord()) return;
    if (m_curriculumPanel->trainee().isEmpty() && m_c.progressDb()) {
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
    if (const std::string refused = m_c.requestTask(*c, index, m_curriculumPanel->assessment(), m_curriculumPanel->trainee().toStdString());
        !refused.empty())
        return showError(QStringLiteral("Cannot start the task"), QString::fromStdString(refused));
    m_curriculumPanel->setRunning(true);
    setSessionControlsEnabled(false);
    m_taskBar->showTask(QString::fromStdString(curriculum::taskTitle(t)), QStringLiteral("loading patient %1…").arg(QString::fromStdString(t.patient)), t.timeLimitS);
    showPatientAndTemplate(t.patient, t.templatePatient);
    tryBeginTask();
}

void TrainerWindow::tryBeginTask() {
    if (!m_c.taskPending() || m_c.taskRunning()) return;
    const curriculum::CurriculumTask t = *m_c.task();
    if (!shownPatientAndTemplate(t.patient, t.templatePatient)) return;
    std::string refused;
    const std::optional<probe::ProbeState> start = m_c.taskStart(&refused);
    if (!start) {
        showError(QStringLiteral("Cannot start the task"), QString::fromStdString(refused));
        restoreAfterTask();
        m_taskBar->hide();
        return;
    }
    applyTaskRestrictions();
    setState(*start);
    selectGoal(QString::fromStdString(t.goalView));
    if (m_c.errorsHidden()) m_anatomy->setGoal(std::nullopt);  // the 3D view would show where the goal is
    m_c.beginTask();
    m_taskBar->showTask(QString::fromStdString(curriculum::taskTitle(t)),
                        m_c.taskIsAssessment() ? QStringLiteral("assessment: no guidance, errors hidden")
                        : t.guidance           ? QStringLiteral("practice")
                                               : QStringLiteral("practice without guidance"),
                        t.timeLimitS);
    m_taskTimer.start(kTaskTickMs);
    requestGuidance();
    updateErrors();
    Q_EMIT taskStarted();
}

void TrainerWindow::showPatientAndTemplate(const std::string& patient, const std::string& templatePatient) {
    if (m_c.patientId() != patient || !m_c.patient() || m_loadWatcher.isRunning()) openCohortPatient(QString::fromStdString(patient));
    if (m_c.templateId() != templatePatient || m_templateWatcher.isRunning()) setTemplatePatient(QString::fromStdString(templatePatient));
}

bool TrainerWindow::shownPatientAndTemplate(const std::string& patient, const std::string& templatePatient) const {
    const bool patientShown = m_c.patient() && m_c.patientId() == patient && !m_loadWatcher.isRunning() && !m_pendingLoad;
    return patientShown && m_c.templateId() == templatePatient && !m_templateWatcher.isRunning() && !m_pendingTemplate;
}

void TrainerWindow::applyTaskRestrictions() {
    const bool noGuidance = m_c.guidanceHidden(), noErrors = m_c.errorsHidden();
    if (noGuidance) {
        setExactHint(false);
        setAutopilot(false);
    }
    if (noErrors) setTeachingOverlay(false);
    m_exactHintBox->setEnabled(!noGuidance);
    m_autopilotButton->setEnabled(!noGuidance);
    m_guideModeBox->setEnabled(!noGuidance);
    m_recordButton->setEnabled(!noGuidance);
    m_overlayBox->setEnabled(!noErrors);
}

void TrainerWindow::setSessionControlsEnabled(bool on) {
    for (QWidget* w : {static_cast<QWidget*>(m_patientRow), static_cast<QWidget*>(m_goalBox), static_cast<QWidget*>(m_templateBox)})
        w->setEnabled(on);
}

void TrainerWindow::restoreAfterTask() {
    m_taskTimer.stop();
    m_c.restoreAfterTask();
    applyTaskRestrictions();
    setSessionControlsEnabled(true);
    m_curriculumPanel->setRunning(false);
    if (m_c.goalPose()) m_anatomy->setGoal(*m_c.goalPose());
    requestGuidance();
    updateErrors();
}

bool TrainerWindow::taskRunning() const { return m_c.taskRunning(); }
bool TrainerWindow::taskPending() const { return m_c.taskPending(); }
QString TrainerWindow::taskBarText() const { return m_taskBar->text(); }

void TrainerWindow::submitView() {
    if (taskRunning()) endTask(curriculum::AttemptEnd::Submitted);
}

void TrainerWindow::giveUpTask() {
    if (taskRunning()) endTask(curriculum::AttemptEnd::Abandoned);
    else if (m_c.taskPending()) {  // still loading
        m_c.dropTask();
        restoreAfterTask();
        m_taskBar->hide();
    }
}

void TrainerWindow::tickTask() {
    if (!taskRunning()) return;
    const double left = m_c.taskSecondsLeft();
    if (left <= 0) return endTask(curriculum::AttemptEnd::TimedOut);
    m_taskBar->setRemaining(left);
}

void TrainerWindow::endTask(curriculum::AttemptEnd end) {
    const TaskOutcome out = m_c.endTask(end);
    if (!out.saveFailure.empty())
        statusBar()->showMessage(QStringLiteral("The attempt was not saved: ") + QString::fromStdString(out.saveFailure), 30000);
    refreshSessionTable();
    restoreAfterTask();
    refreshStandings();
    const bool hasNext = m_curriculumPanel->nextTask() >= 0;
    m_taskBar->showResult(QString::fromStdString(out.text), out.record.score.passed, hasNext);
    Q_EMIT taskFinished();
}

std::optional<progress::AttemptRecord> TrainerWindow::lastTaskAttempt() const { return m_c.lastTaskAttempt(); }

void TrainerWindow::setClockForTest(std::function<double()> secondsNow) { m_c.setClock(std::move(secondsNow)); }

std::string TrainerWindow::cohortOfCurriculum(const std::string& curriculum, const std::string& patient) const {
    for (const auto& c : m_curriculumPanel->curricula())
        if (c.id == curriculum) return c.cohort;
    return patient.rfind("LAA", 0) == 0 ? "laa" : "default";
}

bool TrainerWindow::replayAttempt(int64_t attemptId) {
    if (m_c.taskPending()) return false;
    if (!m_c.progressDb()) {
        showError(QStringLiteral("Nothing to replay"), QStringLiteral("No progress database is open."));
        return false;
    }
    progress::AttemptRecord record;
    try {
        record = m_c.progressDb()->attempt(attemptId);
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
    m_c.requestReplay(std::move(record));
    m_curriculumPanel->setRunning(true);
    setSessionControlsEnabled(false);
    m_taskBar->hide();
    const progress::AttemptRecord& r = *m_c.replayRecord();
    showPatientAndTemplate(r.patient, r.templatePatient);
    tryBeginReplay();
    return true;
}

void TrainerWindow::tryBeginReplay() {
    if (!m_c.replayRecord() || m_c.replaying()) return;
    const progress::AttemptRecord& r = *m_c.replayRecord();
    if (!shownPatientAndTemplate(r.patient, r.templatePatient)) return;
    m_c.beginReplay();
    setExactHint(false);
    setTeachingOverlay(false);
    selectGoal(QString::fromStdString(r.goalView));
    m_c.useRecordedGoal();  // the errors are measured against the pose stored with the attempt
    m_anatomy->setGoal(r.goalState);
    m_replayBar->start(QStringLiteral("Replay: %1, %2 on %3 (%4, %5)")
                           .arg(QString::fromStdString(r.started), QString::fromStdString(r.goalView), QString::fromStdString(r.patient),
                                QString::fromStdString(r.mode), QString::fromStdString(r.score.passed ? "passed" : r.score.verdict)),
                       int(r.trajectory.size()));
    setReplayMoment(0);
}

bool TrainerWindow::replaying() const { return m_c.replaying(); }
int TrainerWindow::replayMoments() const { return m_c.replayMoments(); }
int TrainerWindow::replayMoment() const { return m_c.replayIndex(); }

void TrainerWindow::setReplayMoment(int index) {
    if (!replaying()) return;
    const ReplayMoment m = m_c.setReplayMoment(index);
    syncSliders();
    requestRender();
    paintGuidance(m.guidance);
    m_replayBar->setMoment(replayMoment(), QString::fromStdString(m.caption));
}

void TrainerWindow::replayTick() {
    if (!replaying()) return m_replayTimer.stop();
    const int i = m_c.replayMomentAt(m_replayPlayFromS + double(m_replayClock.elapsed()) / 1000.0);
    if (i != replayMoment()) setReplayMoment(i);
    if (i + 1 >= replayMoments()) {
        m_replayTimer.stop();
        m_replayBar->setPlaying(false);
    }
}

void TrainerWindow::stopReplay() {
    if (!m_c.replayRecord()) return;
    m_replayTimer.stop();
    m_c.stopReplay();
    m_replayBar->hide();
    m_curriculumPanel->setRunning(false);
    setSessionControlsEnabled(true);
    requestGuidance();
}

void TrainerWindow::chooseReplayAttempt() {
    const progress::ProgressDb* db = m_c.progressDb();
    if (!db) return showError(QStringLiteral("Nothing to replay"), QStringLiteral("No progress database is open."));
    const auto trainee = db->findTrainee(m_curriculumPanel->trainee().toStdString());
    std::vector<progress::AttemptRecord> attempts;
    if (trainee) attempts = db->attempts(*trainee);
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
    if (!m_c.progressDb()) return QStringLiteral("No progress database is open.");
    report::ReportOptions o;
    o.trainee = m_curriculumPanel->trainee().toStdString();
    o.outPath = path.toStdString();
    o.curricula = m_curriculumPanel->curricula();
    try {
        QGuiApplication::setOverrideCursor(Qt::WaitCursor);
        const report::ReportResult r = report::writeInstructorReport(*m_c.progressDb(), o);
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

namespace {

// The frames of a replayed attempt: one per 1/fps s of the attempt, to its end, the probe as it was then.
std::vector<video::VideoFrame> replayFrames(const progress::AttemptRecord& r, double fps) {
    std::vector<video::VideoFrame> frames;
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
    return frames;
}

// The frames of an autopilot run from the probe's state to the goal pose, along the shown
// guidance's source: the policy, or the exact hint.
std::vector<video::VideoFrame> autopilotFrames(const TrainerController& c, const probe::ProbeState& goalPose) {
    const env::PatientContextPtr ctx = c.patient();
    const probe::ActionScale step = c.step();
    probe::Guide guide = [step, goalPose](const probe::ProbeState& s) { return probe::expertAction(s, goalPose, step); };
    const bool byPolicy = c.policy() && !c.exactHint();
    if (byPolicy) {
        const int side = c.policy()->config().observationSize;
        const cv::Mat goalObs = c.goalObservation(side);
        const double searchFrom = eval::searchFromScore(c.guidanceMode(), c.calibration() ? &*c.calibration() : nullptr);
        guide = [ctx, side, goalObs, agent = c.policy(), searchFrom](const probe::ProbeState& s) {
            const cv::Mat obs = ctx->simulator->renderBmode(ctx->kinematics->forward(s).plane, side, side, 0);
            return agent->guideHybrid(obs.data, goalObs.data, searchFrom).action;
        };
    }
    const probe::ExpertPath run =
        probe::autopilotPath(*ctx->kinematics, ctx->limits, c.state(), goalPose, guide, step, c.autopilotStepLimit());
    const probe::ImagePlane goalPlane = ctx->kinematics->forward(goalPose).plane;
    std::vector<video::VideoFrame> frames;
    for (size_t i = 0; i < run.states.size(); ++i) {
        const probe::PoseError e = probe::poseError(ctx->kinematics->forward(run.states[i]).plane, goalPlane);
        char b[160];
        std::snprintf(b, sizeof b, "autopilot (%s) to %s  step %zu  %.1f mm / %.1f deg%s", byPolicy ? "policy" : "exact hint",
                      c.goalId().c_str(), i, e.positionMm, e.angleDeg, probe::reached(e) ? "  reached" : "");
        frames.push_back({run.states[i], b});
    }
    return frames;
}

} // namespace

QString TrainerWindow::recordVideo(const QString& path, QString* written) {
    if (!m_c.patient()) return QStringLiteral("No patient is loaded.");
    if (m_c.taskPending()) return QStringLiteral("A task is running: record its attempt by replaying it afterwards.");
    const double fps = video::kDefaultFps;
    const progress::AttemptRecord* replayed = replaying() ? m_c.replayRecord() : nullptr;
    if (!replayed) {
        if (goalIsImageOnly()) return QStringLiteral("Recording needs a goal with a pose: this goal is an image only.");
        if (!m_c.goalPose()) return QStringLiteral("Pick a goal view, or replay an attempt, to record.");
        if (m_c.guidanceHidden()) return QStringLiteral("This task allows no guidance.");
    }
    const std::string view = replayed ? replayed->goalView : m_c.goalId();
    const probe::ProbeState goalPose = replayed ? replayed->goalState : *m_c.goalPose();
    const env::PatientContextPtr goalCtx = m_c.goalImageContext(view);
    const probe::ProbeState goalImage = m_c.goalImageState(view, goalPose);
    try {
        QGuiApplication::setOverrideCursor(Qt::WaitCursor);
        const std::vector<video::VideoFrame> frames = replayed ? replayFrames(*replayed, fps) : autopilotFrames(m_c, goalPose);
        const video::VideoResult v = video::writeNavigationVideo(path.toStdString(), *m_c.patient(), *goalCtx, goalImage, goalPose, frames, fps);
        QGuiApplication::restoreOverrideCursor();
        if (written) *written = QString::fromStdString(v.path);
        return {};
    } catch (const std::exception& e) {
        QGuiApplication::restoreOverrideCursor();
        return QString::fromUtf8(e.what());
    }
}

} // namespace teesim::ui
