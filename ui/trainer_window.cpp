// The trainer's main window (docs/ARCHITECTURE.md §5): patients loaded in the background, the
// probe's state and its live image, the goal image and the errors to the goal, templates, and
// the keyboard. Its construction is trainer_layout.cpp's; the guidance panel and the autopilot
// trainer_guidance_panel.cpp's; the session's attempts trainer_session.cpp's; goals of one's own
// trainer_goals.cpp's; curriculum tasks and replays trainer_curriculum.cpp's.

#include "ui/trainer_window.h"

#include "usim/beating_heart.h"

#include "ui/anatomy_view.h"
#include "ui/image_convert.h"
#include "ui/mmode_strip.h"
#include "ui/sector_view.h"
#include "ui/trainer_window_internal.h"

#include "curriculum/custom_goals.h"
#include "usim/image_io.h"
#include "views/view_catalogue.h"

#include <sys/resource.h>
#include <sys/syscall.h>
#include <unistd.h>

#include <QCheckBox>
#include <QComboBox>
#include <QFileInfo>
#include <QKeyEvent>
#include <QLabel>
#include <QLineEdit>
#include <QMessageBox>
#include <QSlider>
#include <QTableWidget>
#include <QStandardItemModel>
#include <QStatusBar>
#include <QTimer>
#include <QToolButton>
#include <QtConcurrent/QtConcurrent>

namespace teesim::ui {

using namespace trainer_detail;

namespace {


// Patients and templates build at the lowest normal priority (nice kLoadNice): on a 2-core
// machine a build would otherwise starve the window's thread and the image renders. Not
// SCHED_IDLE (QThread::IdlePriority): that runs only when nothing else wants the CPU, so any
// busy process beside the trainer (a training run, a video) would hold a patient back forever.
constexpr int kLoadNice = 19;
void lowerLoadThreadPriority() {
    thread_local bool lowered = false;
    if (lowered) return;
    lowered = true;
    setpriority(PRIO_PROCESS, id_t(syscall(SYS_gettid)), kLoadNice);  // this thread only (Linux)
}

} // namespace

TrainerWindow::~TrainerWindow() {
    endSession();  // an attempt in progress is not stored
    m_loadWatcher.waitForFinished();
    m_renderWatcher.waitForFinished();
    m_goalWatcher.waitForFinished();
    m_guideWatcher.waitForFinished();
    m_templateWatcher.waitForFinished();
    m_heartWatcher.waitForFinished();
    m_goalLoopWatcher.waitForFinished();
}

void TrainerWindow::loadPatientAsync(std::string name, LoadFunction load) {
    if (m_loadWatcher.isRunning()) {
        m_pendingLoad.emplace(std::move(name), std::move(load));
        return;
    }
    // Errors travel back as text: QtConcurrent would wrap a foreign exception and lose it.
    m_loadWatcher.setFuture(QtConcurrent::run(&m_loadPool, [load = std::move(load), name = std::move(name)]() -> Loaded {
        lowerLoadThreadPriority();
        std::vector<std::string> warnings;
        try {
            auto ctx = load(warnings);
            return {ctx, {}, warnings, name};
        } catch (const std::exception& e) {
            return {nullptr, e.what(), {}, name};
        }
    }));
}

void TrainerWindow::showError(const QString& title, const QString& message) {
    m_lastError2 = message;
    // Window-modal and non-blocking: the trainer keeps running behind it.
    auto* box = new QMessageBox(QMessageBox::Warning, title, message, QMessageBox::Ok, this);
    box->setAttribute(Qt::WA_DeleteOnClose);
    box->open();
}

void TrainerWindow::openCohortPatient(const QString& id) {
    try {
        m_bank->cohort().entry(id.toStdString());
    } catch (const std::exception& e) {
        showError(QStringLiteral("Unknown patient"), QString::fromUtf8(e.what()));
        return;
    }
    auto b = m_bank;
    const std::string pid = id.toStdString();
    loadPatientAsync(pid, [b, pid](std::vector<std::string>&) { return b->get(pid); });
}

void TrainerWindow::openNifti(const QString& path) {
    anatomy::ImportOptions o;
    o.paths = {path.toStdString()};
    openSegmentation(o);
}

void TrainerWindow::openSegmentation(const anatomy::ImportOptions& options) {
    if (options.paths.empty() && options.ctPath.empty()) return;
    const std::string name = options.paths.empty() ? QFileInfo(QString::fromStdString(options.ctPath)).fileName().toStdString()
                                                   : QFileInfo(QString::fromStdString(options.paths.front())).fileName().toStdString();
    loadPatientAsync(name, [options, name](std::vector<std::string>& warnings) {
        anatomy::ImportedSegmentation s = anatomy::importSegmentation(options);
        warnings = s.warnings;
        return env::buildContext(anatomy::Patient::fromLabelVolume(name, std::move(s.volume), s.landmarks, {}, std::move(s.huVoxels)));
    });
}

void TrainerWindow::onPatientLoaded() {
    const Loaded loaded = m_loadWatcher.result();
    if (taskRunning() && loaded.ctx) endTask(curriculum::AttemptEnd::Abandoned);  // another patient replaces the task's
    if (replaying() && loaded.ctx) stopReplay();
    // A load asked for meanwhile starts after this one is shown (a timer event comes after the
    // repaint this one posts, so two patient switches never run back to back unpainted).
    if (m_pendingLoad)
        QTimer::singleShot(0, this, [this] {
            if (!m_pendingLoad || m_loadWatcher.isRunning()) return;
            auto next = std::move(*m_pendingLoad);
            m_pendingLoad.reset();
            loadPatientAsync(std::move(next.first), std::move(next.second));
        });
    if (!loaded.ctx) {
        showError(QStringLiteral("Cannot load the patient"), QString::fromStdString(loaded.error));
        if (!m_c.patient()) m_live->setMessage(QString::fromStdString(loaded.error));
        if (m_c.taskPending() && !m_c.taskRunning()) giveUpTask();
        return;
    }
    m_importNotes.clear();
    for (const auto& w : loaded.warnings) m_importNotes += (m_importNotes.isEmpty() ? "" : "; ") + QString::fromStdString(w);
    if (!m_importNotes.isEmpty()) statusBar()->showMessage(m_importNotes, 30000);
    setAutopilot(false);
    m_renderWatcher.waitForFinished();
    m_goalWatcher.waitForFinished();
    m_guideWatcher.waitForFinished();
    m_c.setPatient(loaded.ctx, loaded.name);  // the attempt ends, the goal clears, the probe starts at ME 4CH
    m_heart.reset();             // the last patient's (startHeart builds this one's)
    refreshImagingSimulators();  // this patient's simulator with the knobs
    refreshSessionTable();
    const QString name = QString::fromStdString(m_c.patientId());
    m_patientEdit->setText(name);
    setWindowTitle(QStringLiteral("TEE navigation trainer — %1").arg(name));
    m_anatomy->setPatient(m_c.patient());
    selectGoal(QString());
    const auto lo = m_c.patient()->limits.lower(), hi = m_c.patient()->limits.upper();
    for (int i = 0; i < probe::kDof; ++i) {
        m_sliders[i]->setRange(int(std::ceil(lo[i] * kSliderScale)), int(std::floor(hi[i] * kSliderScale)));
        m_sliders[i]->setEnabled(true);
    }
    refreshGoalAvailability();
    refreshCustomGoalItems();
    applyState(m_c.state(), -1);
    startHeart();
    tryBeginTask();
    tryBeginReplay();
}

void TrainerWindow::refreshGoalAvailability() {
    // Views this patient (and the template patient, when goals come from one) cannot show are
    // greyed out with the reason; views it shows only approximately say so.
    auto* model = qobject_cast<QStandardItemModel*>(m_goalBox->model());
    if (!model || !m_c.patient()) return;
    const auto& catalogue = views::ViewCatalogue::defaultCatalogue();
    for (int i = 0; i < m_goalBox->count(); ++i) {
        const std::string id = m_goalBox->itemData(i).toString().toStdString();
        if (id.empty() || isCustomGoalId(QString::fromStdString(id))) continue;  // headings; saved goals are this patient's own
        const views::ViewDefinition& v = catalogue.find(id);
        QString text = goalItemText(v), tip;
        bool usable = true;
        for (const auto& ctx : {m_c.patient(), m_c.templatePatient()}) {
            if (!ctx) continue;
            const auto problem = ctx->viewProblems.find(id);
            if (problem != ctx->viewProblems.end()) tip += QString::fromStdString(ctx->patient->id() + ": " + problem->second + "\n");
            usable &= ctx->viewStates.count(id) > 0;
        }
        if (!usable) text += QStringLiteral(" (unavailable)");
        else if (!tip.isEmpty()) text += QStringLiteral(" (closest pose)");
        QStandardItem* item = model->item(i);
        item->setText(text);
        item->setToolTip(tip.trimmed());
        item->setFlags(usable ? Qt::ItemIsSelectable | Qt::ItemIsEnabled : Qt::NoItemFlags);
    }
}

void TrainerWindow::setState(const probe::ProbeState& s) { applyState(s, -1); }

void TrainerWindow::applyState(const probe::ProbeState& s, int inputDof) {
    if (!m_c.patient()) return;
    m_c.setState(s, inputDof);
    syncSliders();
    requestRender();
}

void TrainerWindow::setStateByInput(const probe::ProbeState& s, int dof) {
    setFrozen(false);  // moving the probe returns to live
    applyState(s, dof);
}

void TrainerWindow::syncSliders() {
    const auto a = m_c.state().toArray();
    const auto& units = probe::dofUnits();
    for (int i = 0; i < probe::kDof; ++i) {
        const QSignalBlocker block(m_sliders[i]);
        m_sliders[i]->setValue(int(std::lround(a[i] * kSliderScale)));
        m_values[i]->setText(QString("%1 %2").arg(a[i], 0, 'f', 1).arg(units[i]));
    }
}

RenderedFrame TrainerWindow::renderFrame(const env::PatientContext& ctx, const probe::ProbeState& s, bool overlay, int side,
                                         const usim::BeatingHeart* heart, double phase, const usim::Simulator* still) {
    RenderedFrame f;
    f.state = s;
    f.plane = ctx.kinematics->forward(s).plane;
    f.phase = heart ? phase : 0.0;
    const usim::Simulator& sim = heart ? heart->at(phase) : still ? *still : *ctx.simulator;
    const usim::UltrasoundImage img = sim.render(f.plane, side, side, 0);
    f.image = toQImage(overlay ? usim::labelOverlay(img.bmode, img.labels, anatomy::TissueTable::defaultTable()) : img.bmode);
    const usim::SectorLayout layout = usim::SectorLayout::make(sim.config().sector, side, side);
    f.mmPerPixel = layout.mmPerPixel;
    f.apexYPx = layout.apexYPx;
    f.depthMm = sim.config().sector.depthMm;
    return f;
}

void TrainerWindow::setPanelVisible(bool visible) {
    m_panel->setVisible(visible);
    m_panelButton->setText(visible ? QStringLiteral("▶") : QStringLiteral("◀"));
    m_panelButton->setToolTip(visible ? QStringLiteral("Hide the side panel for larger images (F9)") : QStringLiteral("Show the side panel (F9)"));
    // Re-render at the new size once the layout has settled.
    QTimer::singleShot(0, this, [this] {
        if (m_c.patient()) requestRender();
    });
}

bool TrainerWindow::panelVisible() const { return !m_panel->isHidden(); }

void TrainerWindow::resizeEvent(QResizeEvent* event) {
    QMainWindow::resizeEvent(event);
    if (m_c.patient()) requestRender();
}

void TrainerWindow::requestRender() {
    if (m_renderWatcher.isRunning()) {
        m_renderPending = true;  // coalesce: render the latest state when this one is done
        m_c.setRenderPending(true);
        return;
    }
    m_renderPending = false;
    m_c.setRenderPending(false);
    const probe::ProbeState s = m_c.state();
    const bool overlay = m_overlay;
    auto ctx = m_c.patient();
    const int side = m_live->renderSide(kMinImageSize, kMaxImageSize);
    auto heart = heartBeating() ? (m_imagingHeart ? m_imagingHeart : m_heart) : nullptr;
    auto still = m_imagingSim;
    const double phase = m_phase;
    const int generation = m_imagingGeneration;
    m_renderWatcher.setFuture(QtConcurrent::run([ctx, s, overlay, side, heart, phase, still, generation] {
        RenderedFrame f = renderFrame(*ctx, s, overlay, side, heart.get(), phase, still.get());
        f.imagingGeneration = generation;
        return f;
    }));
}

void TrainerWindow::onRenderFinished() {
    const RenderedFrame f = m_renderWatcher.result();
    // A frame of the loop at the same probe state changes neither the 3D view nor the guidance.
    const bool moved = !m_lastFrameState || !(*m_lastFrameState == f.state);
    // Frozen, a frame of another phase (asked for before the freeze) is not shown.
    if (m_frozen && !moved && f.phase != m_phase) {
        if (m_renderPending) requestRender();
        return;
    }
    m_lastFrameState = f.state;
    m_shownImagingGeneration = f.imagingGeneration;
    m_c.frameShown(f.state, f.plane);
    m_live->setImage(f.image, f.mmPerPixel, f.depthMm, f.state.omniplaneDeg, f.apexYPx);
    if (mmodeOn()) m_mmode->addFrame(f.image, f.mmPerPixel, f.apexYPx, f.depthMm, m_mmodeClock.elapsed() / 1000.0);
    keepCineFrame(f);
    // The 3D probe follows the shown image: both show the same state, and the live image of a
    // move reaches the screen before the 3D view's render takes the GUI thread.
    if (moved) m_anatomy->setProbe(f.state);
    updateErrors();
    if (moved || !heartBeating()) requestGuidance();
    Q_EMIT frameShown();
    if (m_renderPending) requestRender();
}

void TrainerWindow::selectGoal(const QString& viewId) {
    if (m_goalBox->currentData().toString() != viewId) {
        const QSignalBlocker block(m_goalBox);
        m_goalBox->setCurrentIndex(std::max(0, m_goalBox->findData(viewId)));
    }
    finishAttempt(false);
    m_c.clearGoal();
    refreshGoalLoop();  // none until the new goal's
    if (isCustomGoalId(viewId) && m_c.patient()) return selectCustomGoal(customGoalName(viewId));
    if (viewId.isEmpty() || !m_c.patient()) {
        m_anatomy->setGoal(std::nullopt);
        setAutopilot(false);
        requestGuidance();
        m_goal->setImage({}, 1, 140, 0);
        m_goal->setMessage(QStringLiteral("No goal selected"));
        updateErrors();
        return;
    }
    if (const std::string why = m_c.goalUnavailable(viewId.toStdString()); !why.empty()) {
        showError(QStringLiteral("View not available"), QString::fromStdString(why));
        selectGoal(QString());
        return;
    }
    showGoalPose(viewId, m_c.patient()->viewStates.at(viewId.toStdString()));
}

void TrainerWindow::showGoalPose(const QString& viewId, const probe::ProbeState& goal) {
    m_c.setPoseGoal(viewId.toStdString(), goal);
    m_anatomy->setGoal(goal);
    m_goalWatcher.waitForFinished();
    // The goal image: this patient's view, or the template patient's own pose for the view.
    auto imageCtx = m_c.goalImageContext(viewId.toStdString());
    const probe::ProbeState imageState = m_c.goalImageState(viewId.toStdString(), goal);
    const int side = m_goal->renderSide(kMinImageSize, kMaxImageSize);
    m_goalWatcher.setFuture(QtConcurrent::run([imageCtx, imageState, side] { return renderFrame(*imageCtx, imageState, false, side); }));
    refreshGoalLoop();
    updateErrors();
    invalidateGuidance();  // the guidance to the new goal, now, not at the probe's next move
}

void TrainerWindow::setTemplatePatient(const QString& id) {
    if (m_templateBox->currentData().toString() != id) {
        const QSignalBlocker block(m_templateBox);
        const int i = m_templateBox->findData(id);
        if (i < 0) m_templateBox->addItem(QStringLiteral("Template patient %1").arg(id), id);
        m_templateBox->setCurrentIndex(m_templateBox->findData(id));
    }
    auto useOwnImages = [this] {
        m_c.setTemplate(nullptr, {});
        refreshGoalAvailability();
        selectGoal(m_goalBox->currentData().toString());
    };
    // One template loads at a time; the latest choice made meanwhile follows it.
    if (m_templateWatcher.isRunning()) {
        m_pendingTemplate = id;
        if (id.isEmpty()) useOwnImages();
        return;
    }
    if (id.isEmpty()) return useOwnImages();
    try {
        m_bank->cohort().entry(id.toStdString());
    } catch (const std::exception& e) {
        showError(QStringLiteral("Unknown template patient"), QString::fromUtf8(e.what()));
        return;
    }
    // Generated on a worker (a second or two for a patient not yet cached): the window
    // keeps running meanwhile.
    m_templateLoading = id.toStdString();
    auto b = m_bank;
    m_templateWatcher.setFuture(QtConcurrent::run(&m_loadPool, [b, sid = m_templateLoading]() -> Loaded {
        lowerLoadThreadPriority();
        try {
            return {b->get(sid), {}, {}, sid};
        } catch (const std::exception& e) {
            return {nullptr, e.what(), {}, sid};
        }
    }));
}

void TrainerWindow::onTemplateLoaded() {
    const Loaded loaded = m_templateWatcher.result();
    if (m_pendingTemplate) {
        const QString next = *m_pendingTemplate;
        m_pendingTemplate.reset();
        if (next.toStdString() != m_templateLoading) return setTemplatePatient(next);
    }
    if (!loaded.ctx) {
        showError(QStringLiteral("Cannot load the template patient"), QString::fromStdString(loaded.error));
        if (m_c.taskPending() && !m_c.taskRunning()) giveUpTask();
        return;
    }
    m_c.setTemplate(loaded.ctx, m_templateLoading);
    refreshGoalAvailability();
    selectGoal(m_goalBox->currentData().toString());
    tryBeginTask();
    tryBeginReplay();
}

void TrainerWindow::setTeachingOverlay(bool on) {
    setCheckedQuietly(m_overlayBox, on);
    m_overlay = on;
    requestRender();
}

void TrainerWindow::updateErrors() {
    const TrainerController::Errors e = m_c.updateErrors();
    if (int(m_c.attempts().size()) != m_sessionTable->rowCount()) refreshSessionTable();  // a reached goal ended the attempt
    if (e.taskReached) return endTask(curriculum::AttemptEnd::Reached);
    m_errors->setText(QString::fromStdString(e.text));
}

QString TrainerWindow::errorText() const { return m_errors->text(); }
const QImage& TrainerWindow::liveImage() const { return m_live->image(); }
const QImage& TrainerWindow::goalImage() const { return m_goal->image(); }

QString TrainerWindow::shortcutHelp() {
    return QString(kProbeKeys) + QStringLiteral(" · Enter: this is my view (curriculum task) · F9: hide/show the side panel\n") +
           QStringLiteral("The machine's knobs: ") + QString(kImagingKeys).mid(6);
}

void TrainerWindow::keyPressEvent(QKeyEvent* event) {
    if (!m_c.patient()) return QMainWindow::keyPressEvent(event);
    if (replaying()) {  // the probe is the recording's: keys step through it
        if (event->key() == Qt::Key_Right) setReplayMoment(replayMoment() + 1);
        else if (event->key() == Qt::Key_Left) setReplayMoment(replayMoment() - 1);
        else if (event->key() == Qt::Key_Escape) stopReplay();
        return;
    }
    if (event->key() == Qt::Key_Escape) return focusImages();
    if (cineKey(event->key())) return;
    if (imagingKey(event->key())) return;
    setAutopilot(false);  // the trainee takes over
    std::array<double, probe::kDof> a{};
    switch (event->key()) {
    case Qt::Key_W: a[0] = 1; break;
    case Qt::Key_S: a[0] = -1; break;
    case Qt::Key_D: a[1] = 1; break;
    case Qt::Key_A: a[1] = -1; break;
    case Qt::Key_E: a[2] = 1; break;
    case Qt::Key_Q: a[2] = -1; break;
    case Qt::Key_R: a[3] = 1; break;
    case Qt::Key_F: a[3] = -1; break;
    case Qt::Key_C: a[4] = 1; break;
    case Qt::Key_Z: a[4] = -1; break;
    case Qt::Key_Return:
    case Qt::Key_Enter: submitView(); return;
    case Qt::Key_F1: {
        // Non-blocking, like the error dialogs: the simulation keeps running behind it.
        auto* box = new QMessageBox(QMessageBox::Information, QStringLiteral("Probe controls"), shortcutHelp(), QMessageBox::Ok, this);
        box->setAttribute(Qt::WA_DeleteOnClose);
        box->open();
        return;
    }
    default: return QMainWindow::keyPressEvent(event);
    }
    int dof = 0;
    while (a[size_t(dof)] == 0) ++dof;
    setStateByInput(m_c.moved(a), dof);
}

void TrainerWindow::focusImages() { m_live->setFocus(Qt::OtherFocusReason); }

void TrainerWindow::showEvent(QShowEvent* event) {
    QMainWindow::showEvent(event);
    if (!focusWidget() || !focusWidget()->isVisible()) focusImages();
}

bool TrainerWindow::eventFilter(QObject* watched, QEvent* event) {
    if (event->type() == QEvent::KeyPress && static_cast<QKeyEvent*>(event)->key() == Qt::Key_Escape && qobject_cast<QLineEdit*>(watched)) {
        if (watched == m_patientEdit) m_patientEdit->setText(QString::fromStdString(m_c.patientId()));  // the edit is dropped
        focusImages();
        return true;
    }
    return QMainWindow::eventFilter(watched, event);
}

} // namespace teesim::ui
