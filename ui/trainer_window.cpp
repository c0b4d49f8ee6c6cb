#include "ui/trainer_window.h"

#include "ui/import_dialog.h"

#include "common/error.h"
#include "common/resources.h"

#include "eval/guidance_choice.h"
#include "eval/guidance_forecast.h"
#include "ui/anatomy_view.h"
#include "ui/curriculum_panel.h"
#include "ui/guidance_view.h"
#include "ui/image_convert.h"
#include "ui/sector_view.h"
#include "usim/image_io.h"
#include "curriculum/expert_path.h"
#include "views/view_catalogue.h"

#include "anatomy/nifti_io.h"
#include "common/atomic_file.h"

#include <sys/resource.h>
#include <sys/syscall.h>
#include <unistd.h>

#include <QAbstractButton>
#include <QCheckBox>
#include <QFileDialog>
#include <QFileInfo>
#include <QHeaderView>
#include <QLineEdit>
#include <QTableWidget>
#include <QComboBox>
#include <QFormLayout>
#include <QHBoxLayout>
#include <QKeyEvent>
#include <QLabel>
#include <QMessageBox>
#include <QStatusBar>
#include <QPushButton>
#include <QSlider>
#include <QSplitter>
#include <QTabWidget>
#include <QStandardItemModel>
#include <QVBoxLayout>
#include <QTimer>
#include <QShortcut>
#include <QToolButton>
#include <QtConcurrent/QtConcurrent>

namespace teesim::ui {

namespace {
constexpr double kSliderScale = 10.0;  // slider units per mm or degree

// Reflects a state set from code in its check box / button without re-entering its handler.
void setCheckedQuietly(QAbstractButton* b, bool on) {
    if (b->isChecked() == on) return;
    const QSignalBlocker block(b);
    b->setChecked(on);
}
constexpr int kPanelComboChars = 28;  // the side panel's drop-downs show at least this many characters
constexpr const char* kProbeKeys = "Keys: W/S advance/withdraw · A/D rotate counter-clockwise/clockwise · Q/E omniplane −/+ · "
                                   "R/F anteflex/retroflex · Z/C lateral flex left/right";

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

// A view's entry in the goal picker (indented under its group's heading).
QString goalItemText(const views::ViewDefinition& v) { return QString::fromStdString("   " + v.name + " — " + v.title); }

} // namespace

TrainerWindow::TrainerWindow(std::shared_ptr<const env::PatientBank> bank, const std::string& patientId, QWidget* parent)
    : QMainWindow(parent), m_bank(std::move(bank)), m_patientId(patientId) {
    m_loadPool.setMaxThreadCount(2);  // a patient and a template at once
    m_clockBase.start();
    m_clock = [this] { return double(m_clockBase.nsecsElapsed()) * 1e-9; };
    setWindowTitle(QStringLiteral("TEE navigation trainer — %1").arg(QString::fromStdString(patientId)));
    auto* central = new QWidget(this);
    auto* outer = new QVBoxLayout(central);
    outer->setContentsMargins(0, 0, 0, 0);
    m_taskBar = new TaskBar(central);
    outer->addWidget(m_taskBar);
    m_replayBar = new ReplayBar(central);
    outer->addWidget(m_replayBar);
    auto* layout = new QHBoxLayout();
    outer->addLayout(layout, 1);
    auto* images = new QSplitter(Qt::Horizontal, central);
    m_live = new SectorView(QStringLiteral("Live"), images);
    m_goal = new SectorView(QStringLiteral("Goal"), images);
    m_live->setMessage(QStringLiteral("Loading patient %1…").arg(QString::fromStdString(patientId)));
    m_goal->setMessage(QStringLiteral("No goal selected"));
    m_anatomy = new AnatomyView(images);
    images->addWidget(m_live);
    images->addWidget(m_goal);
    images->addWidget(m_anatomy);
    images->setSizes({400, 400, 560});
    // The image area takes the keyboard focus (the probe keys) when clicked, and at start.
    m_live->setObjectName("live_view");
    m_goal->setObjectName("goal_view");
    for (QWidget* w : {static_cast<QWidget*>(m_live), static_cast<QWidget*>(m_goal), static_cast<QWidget*>(m_anatomy)})
        w->setFocusPolicy(Qt::StrongFocus);
    layout->addWidget(images, 1);

    m_panelButton = new QToolButton(central);
    m_panelButton->setObjectName("panel_toggle");
    m_panelButton->setFocusPolicy(Qt::NoFocus);
    m_panelButton->setAutoRaise(true);
    m_panelButton->setSizePolicy(QSizePolicy::Fixed, QSizePolicy::Expanding);
    layout->addWidget(m_panelButton);
    // The side panel: the probe, goal and guidance controls, and the curriculum.
    auto* tabs = new QTabWidget(central);
    tabs->setObjectName("side_tabs");
    tabs->setFocusPolicy(Qt::NoFocus);
    m_panel = tabs;
    auto* controls = new QWidget(tabs);
    auto* form = new QFormLayout(controls);
    buildPatientControls(form);
    buildProbeControls(form);
    buildGoalControls(form);
    buildGuidanceControls(form);
    auto* help = new QLabel(QString(kProbeKeys), controls);  // the whole list is under F1
    help->setWordWrap(true);
    form->addRow(help);
    tabs->addTab(controls, QStringLiteral("Probe && guidance"));
    buildCurriculumPanel();
    tabs->addTab(m_curriculumPanel, QStringLiteral("Curriculum"));
    // The session's attempts have a tab of their own: beside the probe and guidance controls
    // they would squeeze the guidance panel on a 720- or 800-pixel-high screen.
    auto* session = new QWidget(tabs);
    buildSessionControls(new QFormLayout(session));
    tabs->addTab(session, QStringLiteral("Session"));
    layout->addWidget(tabs);
    setCentralWidget(central);
    connect(m_panelButton, &QToolButton::clicked, this, [this] { setPanelVisible(!panelVisible()); });
    auto* toggle = new QShortcut(QKeySequence(Qt::Key_F9), this);
    connect(toggle, &QShortcut::activated, this, [this] { setPanelVisible(!panelVisible()); });
    setPanelVisible(true);
    resize(1680, 680);  // tee-trainer fits it to the screen
    // Escape leaves any text field of the window (the patient, the trainee's name) for the images.
    for (QLineEdit* edit : findChildren<QLineEdit*>()) edit->installEventFilter(this);

    connect(&m_loadWatcher, &QFutureWatcher<Loaded>::finished, this, &TrainerWindow::onPatientLoaded);
    connect(&m_templateWatcher, &QFutureWatcher<Loaded>::finished, this, &TrainerWindow::onTemplateLoaded);
    connect(&m_renderWatcher, &QFutureWatcher<RenderedFrame>::finished, this, &TrainerWindow::onRenderFinished);
    connect(&m_goalWatcher, &QFutureWatcher<RenderedFrame>::finished, this, [this] {
        if (goalIsImageOnly()) return;  // rendered for the goal before the image-only one
        const RenderedFrame f = m_goalWatcher.result();
        m_goal->setImage(f.image, f.mmPerPixel, f.depthMm, f.state.omniplaneDeg, f.apexYPx);
    });
    auto b = m_bank;
    auto id = m_patientId;
    loadPatientAsync(id, [b, id](std::vector<std::string>&) { return b->get(id); });
}

void TrainerWindow::fillTemplateChoices() {
    const QSignalBlocker block(m_templateBox);
    m_templateBox->clear();
    m_templateBox->addItem(QStringLiteral("This patient"), QString());
    int n = 0;
    for (const auto& e : m_bank->cohort().split(anatomy::Split::Validation)) {
        if (++n > 8) break;
        m_templateBox->addItem(QStringLiteral("Template patient %1").arg(QString::fromStdString(e.id)), QString::fromStdString(e.id));
    }
    if (!m_templateId.empty()) {
        if (m_templateBox->findData(QString::fromStdString(m_templateId)) < 0)
            m_templateBox->addItem(QStringLiteral("Template patient %1").arg(QString::fromStdString(m_templateId)), QString::fromStdString(m_templateId));
        m_templateBox->setCurrentIndex(m_templateBox->findData(QString::fromStdString(m_templateId)));
    }
}

void TrainerWindow::buildCurriculumPanel() {
    m_curriculumPanel = new CurriculumPanel(m_panel);
    m_curriculumPanel->setTrainee(qEnvironmentVariable("USER"));
    connect(m_curriculumPanel, &CurriculumPanel::startRequested, this, &TrainerWindow::startTask);
    connect(m_curriculumPanel, &CurriculumPanel::curriculumChanged, this, [this] {
        endSession();
        refreshStandings();
    });
    connect(m_curriculumPanel, &CurriculumPanel::modeChanged, this, [this] { endSession(); });
    connect(m_curriculumPanel, &CurriculumPanel::traineeChanged, this, [this] {
        endSession();
        refreshStandings();
    });
    connect(m_taskBar, &TaskBar::submitRequested, this, &TrainerWindow::submitView);
    connect(m_taskBar, &TaskBar::giveUpRequested, this, &TrainerWindow::giveUpTask);
    connect(m_taskBar, &TaskBar::closeRequested, m_taskBar, &QWidget::hide);
    connect(m_taskBar, &TaskBar::nextRequested, this, [this] {
        m_taskBar->hide();
        startTask(m_curriculumPanel->nextTask());
    });
    connect(&m_taskTimer, &QTimer::timeout, this, &TrainerWindow::tickTask);
    connect(m_curriculumPanel, &CurriculumPanel::replayRequested, this, &TrainerWindow::chooseReplayAttempt);
    connect(m_curriculumPanel, &CurriculumPanel::reportRequested, this, [this] {
        const QString path = QFileDialog::getSaveFileName(this, QStringLiteral("The instructor's report"),
                                                          QStringLiteral("report-%1.pdf").arg(m_curriculumPanel->trainee()), QStringLiteral("PDF (*.pdf)"));
        if (path.isEmpty()) return;
        if (const QString error = writeReport(path); !error.isEmpty()) showError(QStringLiteral("Cannot write the report"), error);
    });
    connect(m_replayBar, &ReplayBar::momentChosen, this, &TrainerWindow::setReplayMoment);
    connect(m_replayBar, &ReplayBar::closeRequested, this, &TrainerWindow::stopReplay);
    connect(m_replayBar, &ReplayBar::recordRequested, this, &TrainerWindow::chooseVideoFile);
    connect(m_replayBar, &ReplayBar::playToggled, this, [this](bool on) {
        if (!replaying()) return;
        if (on && m_replay->index + 1 >= replayMoments()) setReplayMoment(0);
        m_replay->playFromS = m_replay->record.trajectory[size_t(m_replay->index)].tS;
        m_replayClock.start();
        if (on) m_replayTimer.start(40);
        else m_replayTimer.stop();
    });
    connect(&m_replayTimer, &QTimer::timeout, this, &TrainerWindow::replayTick);
    QStringList curricula;  // the shipped and the user's
    for (const auto& d : progress::defaultCurriculaDirs()) curricula << QString::fromStdString(d);
    setCurriculaDirs(curricula);
    openProgressDb(QString::fromStdString(progress::ProgressDb::defaultPath()));
}

void TrainerWindow::buildPatientControls(QFormLayout* form) {
    {
        auto* row = new QWidget(form->parentWidget());
        auto* h = new QHBoxLayout(row);
        h->setContentsMargins(0, 0, 0, 0);
        m_patientEdit = new QLineEdit(QString::fromStdString(m_patientId), row);
        m_patientEdit->setObjectName("patient");
        auto* open = new QPushButton(QStringLiteral("Open"), row);
        auto* nifti = new QPushButton(QStringLiteral("Label map…"), row);
        for (auto* b : {open, nifti}) b->setFocusPolicy(Qt::NoFocus);
        h->addWidget(m_patientEdit, 1);
        h->addWidget(open);
        h->addWidget(nifti);
        m_patientRow = row;
        form->addRow(QStringLiteral("Patient"), row);
        connect(open, &QPushButton::clicked, this, [this] { openCohortPatient(m_patientEdit->text().trimmed()); });
        connect(m_patientEdit, &QLineEdit::returnPressed, this, [this] { openCohortPatient(m_patientEdit->text().trimmed()); });
        connect(nifti, &QPushButton::clicked, this, [this] {
            ImportDialog dialog(this);
            if (dialog.exec() == QDialog::Accepted) openSegmentation(dialog.options());
        });
    }
}

void TrainerWindow::buildProbeControls(QFormLayout* form) {
    const auto& names = probe::dofNames();
    const auto& units = probe::dofUnits();
    const char* labels[5] = {"Advance", "Rotation", "Omniplane", "Ante/retroflex", "Lateral flex"};
    for (int i = 0; i < 5; ++i) {
        auto* row = new QWidget(form->parentWidget());
        auto* h = new QHBoxLayout(row);
        h->setContentsMargins(0, 0, 0, 0);
        m_sliders[i] = new QSlider(Qt::Horizontal, row);
        m_sliders[i]->setObjectName(QString("slider_") + names[i]);
        // A clicked slider takes the arrow, page and home/end keys; the letter keys pass through
        // to the window (QAbstractSlider ignores them) and move the probe as ever.
        m_sliders[i]->setFocusPolicy(Qt::ClickFocus);
        m_sliders[i]->setEnabled(false);
        m_values[i] = new QLabel(QStringLiteral("—"), row);
        m_values[i]->setMinimumWidth(72);
        h->addWidget(m_sliders[i], 1);
        h->addWidget(m_values[i]);
        form->addRow(QString("%1 (%2)").arg(labels[i], units[i]), row);
        connect(m_sliders[i], &QSlider::valueChanged, this, [this, i](int v) {
            auto a = m_state.toArray();
            if (std::abs(a[i] * kSliderScale - v) < 0.5) return;  // our own sync
            a[i] = v / kSliderScale;
            setStateByInput(probe::ProbeState::fromArray(a), i);
        });
    }
}

void TrainerWindow::buildGoalControls(QFormLayout* form) {
    m_goalBox = new QComboBox(form->parentWidget());
    m_goalBox->setObjectName("goal");
    m_goalBox->addItem(QStringLiteral("No goal"), QString());
    {
        // Grouped as the exam is taught; the group headings cannot be picked.
        const auto& catalogue = views::ViewCatalogue::defaultCatalogue();
        auto* model = qobject_cast<QStandardItemModel*>(m_goalBox->model());
        for (const auto& group : catalogue.groups()) {
            QString heading = QString::fromStdString(group);
            heading[0] = heading[0].toUpper();
            m_goalBox->addItem(QStringLiteral("— %1 —").arg(heading), QString());
            if (model) model->item(m_goalBox->count() - 1)->setFlags(Qt::NoItemFlags);
            for (const auto* v : catalogue.group(group))
                m_goalBox->addItem(goalItemText(*v), QString::fromStdString(v->id));
        }
    }
    m_goalBox->setFocusPolicy(Qt::NoFocus);
    // Long entries elide: the panel stays narrow enough for a 1280-pixel-wide screen.
    m_goalBox->setSizeAdjustPolicy(QComboBox::AdjustToMinimumContentsLengthWithIcon);
    m_goalBox->setMinimumContentsLength(kPanelComboChars);
    {
        // The goal menu, and beside it the goals of one's own (saved, or an image from a file).
        auto* row = new QWidget(form->parentWidget());
        auto* h = new QHBoxLayout(row);
        h->setContentsMargins(0, 0, 0, 0);
        h->setSpacing(2);
        h->addWidget(m_goalBox, 1);
        h->addWidget(buildCustomGoalButton(row));
        form->addRow(QStringLiteral("Goal view"), row);
    }
    connect(m_goalBox, &QComboBox::currentIndexChanged, this, [this](int) { selectGoal(m_goalBox->currentData().toString()); });
    connect(m_goalBox, &QComboBox::activated, this, &TrainerWindow::focusImages);
    m_templateBox = new QComboBox(form->parentWidget());
    m_templateBox->setObjectName("goal_source");
    m_templateBox->setFocusPolicy(Qt::NoFocus);
    fillTemplateChoices();
    form->addRow(QStringLiteral("Goal image from"), m_templateBox);
    connect(m_templateBox, &QComboBox::currentIndexChanged, this,
            [this](int) { setTemplatePatient(m_templateBox->currentData().toString()); });
    connect(m_templateBox, &QComboBox::activated, this, &TrainerWindow::focusImages);
    m_overlayBox = new QCheckBox(QStringLiteral("Teaching overlay (name the structures)"), form->parentWidget());
    m_overlayBox->setObjectName("overlay");
    m_overlayBox->setFocusPolicy(Qt::NoFocus);
    form->addRow(m_overlayBox);
    connect(m_overlayBox, &QCheckBox::toggled, this, [this](bool on) { setTeachingOverlay(on); });
}

void TrainerWindow::buildGuidanceControls(QFormLayout* form) {
    m_errors = new QLabel(QStringLiteral("Pick a goal view to see the errors."), form->parentWidget());
    m_errors->setWordWrap(true);
    form->addRow(QStringLiteral("To the goal"), m_errors);
    m_policyLabel = new QLabel(QStringLiteral("No guidance model loaded: manual training."), form->parentWidget());
    m_policyLabel->setObjectName("policy_label");
    m_policyLabel->setWordWrap(true);
    form->addRow(QStringLiteral("Policy"), m_policyLabel);
    m_guideModeBox = new QComboBox(form->parentWidget());
    m_guideModeBox->setObjectName("guide_mode");
    m_guideModeBox->setFocusPolicy(Qt::NoFocus);
    m_guideModeBox->setSizeAdjustPolicy(QComboBox::AdjustToMinimumContentsLengthWithIcon);
    m_guideModeBox->setMinimumContentsLength(kPanelComboChars);
    m_guideModeBox->addItem(QStringLiteral("One move at a time (the critic's best single-DOF move)"), int(eval::GuidanceMode::Search));
    m_guideModeBox->addItem(QStringLiteral("The policy's 5-DOF action (actor)"), int(eval::GuidanceMode::Actor));
    m_guideModeBox->addItem(QStringLiteral("Hybrid: the actor far from the goal, one move at a time near it"), int(eval::GuidanceMode::Hybrid));
    form->addRow(QStringLiteral("Guidance"), m_guideModeBox);
    connect(m_guideModeBox, &QComboBox::currentIndexChanged, this,
            [this](int) { setGuidanceMode(eval::GuidanceMode(m_guideModeBox->currentData().toInt())); });
    connect(m_guideModeBox, &QComboBox::activated, this, &TrainerWindow::focusImages);
    m_exactHintBox = new QCheckBox(QStringLiteral("Exact hint (teaching aid, not the policy)"), form->parentWidget());
    m_exactHintBox->setToolTip(QStringLiteral("Arrows computed from the known goal pose: a teaching aid, not the policy's guidance"));
    m_exactHintBox->setObjectName("exact_hint");
    m_exactHintBox->setFocusPolicy(Qt::NoFocus);
    form->addRow(m_exactHintBox);
    connect(m_exactHintBox, &QCheckBox::toggled, this, [this](bool on) { setExactHint(on); });
    m_guidance = new GuidanceView(form->parentWidget());
    m_guidance->setObjectName("guidance");
    clearGuidance(QStringLiteral("Pick a goal view for guidance."));
    form->addRow(m_guidance);
    m_autopilotButton = new QPushButton(QStringLiteral("Autopilot"), form->parentWidget());
    m_autopilotButton->setObjectName("autopilot");
    m_autopilotButton->setCheckable(true);
    m_autopilotButton->setFocusPolicy(Qt::NoFocus);
    m_recordButton = new QPushButton(QStringLiteral("Record…"), form->parentWidget());
    m_recordButton->setToolTip(QStringLiteral("Write an autopilot run to the goal as a video: live image, goal image and 3D view side by side"));
    m_recordButton->setFocusPolicy(Qt::NoFocus);
    {
        auto* row = new QWidget(form->parentWidget());
        auto* h = new QHBoxLayout(row);
        h->setContentsMargins(0, 0, 0, 0);
        h->addWidget(m_autopilotButton, 1);
        h->addWidget(m_recordButton);
        form->addRow(row);
    }
    connect(m_recordButton, &QPushButton::clicked, this, &TrainerWindow::chooseVideoFile);
    connect(m_autopilotButton, &QPushButton::toggled, this, [this](bool on) { setAutopilot(on); });
    m_autoTimer.setInterval(120);
    connect(&m_autoTimer, &QTimer::timeout, this, &TrainerWindow::autopilotStep);
    connect(&m_guideWatcher, &QFutureWatcher<std::array<double, 5>>::finished, this, &TrainerWindow::onGuidanceFinished);
}

void TrainerWindow::buildSessionControls(QFormLayout* form) {
    m_sessionTable = new QTableWidget(0, 8, form->parentWidget());
    m_sessionTable->setHorizontalHeaderLabels({"Patient", "Goal", "Time s", "Path mm", "Moves", "Position mm", "Angle °", "Result"});
    m_sessionTable->horizontalHeader()->setSectionResizeMode(QHeaderView::ResizeToContents);
    m_sessionTable->setEditTriggers(QAbstractItemView::NoEditTriggers);
    m_sessionTable->setFocusPolicy(Qt::NoFocus);
    m_sessionTable->setMinimumHeight(160);
    form->addRow(m_sessionTable);
    auto* exportButton = new QPushButton(QStringLiteral("Export session…"), form->parentWidget());
    exportButton->setFocusPolicy(Qt::NoFocus);
    form->addRow(exportButton);
    connect(exportButton, &QPushButton::clicked, this, [this] {
        const QString path = QFileDialog::getSaveFileName(this, QStringLiteral("Export the session"), QStringLiteral("session.csv"),
                                                          QStringLiteral("CSV (*.csv);;JSON (*.json)"));
        if (path.isEmpty()) return;
        try {
            exportSession(path);
        } catch (const std::exception& e) {
            showError(QStringLiteral("Cannot export the session"), QString::fromUtf8(e.what()));
        }
    });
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

void TrainerWindow::finishAttempt(bool reached) {
    if (!m_attempt) return;
    if (!reached && m_attempt->moves == 0) {  // a goal looked at and left untouched is no attempt
        m_attempt.reset();
        return;
    }
    Attempt a = *m_attempt;
    a.seconds = m_attemptClock.elapsed() / 1000.0;
    a.finalPositionMm = m_lastError.positionMm;
    a.finalAngleDeg = m_lastError.angleDeg;
    a.reached = reached;
    m_attempts.push_back(a);
    m_attempt.reset();
    refreshSessionTable();
}

void TrainerWindow::refreshSessionTable() {
    m_sessionTable->setRowCount(int(m_attempts.size()));
    for (int r = 0; r < int(m_attempts.size()); ++r) {
        const Attempt& a = m_attempts[size_t(r)];
        const QStringList cells = {a.patient, a.goal, QString::number(a.seconds, 'f', 1), QString::number(a.pathMm, 'f', 1),
                                   QString::number(a.moves), QString::number(a.finalPositionMm, 'f', 1),
                                   QString::number(a.finalAngleDeg, 'f', 1),
                                   a.reached ? (a.autopilot ? QStringLiteral("reached (autopilot)") : QStringLiteral("reached"))
                                             : QStringLiteral("abandoned")};
        for (int c = 0; c < cells.size(); ++c) m_sessionTable->setItem(r, c, new QTableWidgetItem(cells[c]));
    }
}

void TrainerWindow::exportSession(const QString& path) const { writeSessionFile(path, m_attempts); }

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

TrainerWindow::~TrainerWindow() {
    endSession();  // an attempt in progress is not stored
    m_loadWatcher.waitForFinished();
    m_renderWatcher.waitForFinished();
    m_goalWatcher.waitForFinished();
    m_guideWatcher.waitForFinished();
    m_templateWatcher.waitForFinished();
}

bool TrainerWindow::loadPolicy(const QString& path, QString* error) {
    std::optional<rl::ModelFile> file;
    try {
        file = rl::ModelFile::read(path.toStdString());
    } catch (const std::exception& e) {
        return policyUnusable(e.what(), error);
    }
    return usePolicy(*file, error);
}

bool TrainerWindow::policyUnusable(const std::string& why, QString* error) {
    m_policyIsShipped = false;
    m_agent.reset();
    m_confidence.reset();
    m_policyLabel->setText(QStringLiteral("No usable guidance model (%1): manual training.").arg(QString::fromStdString(why)));
    if (error) *error = QString::fromStdString(why);
    return false;
}

bool TrainerWindow::usePolicy(const rl::ModelFile& file, QString* error) {
    m_policyIsShipped = false;
    const QString path = QString::fromStdString(file.info.path);
    try {
        const rl::LoadedPolicy policy = rl::loadGuidancePolicy(file);
        const std::optional<eval::GoalConfidence>& confidence = policy.info.calibration;
        const std::optional<eval::GuidanceChoice>& choice = policy.info.defaultGuidance;
        m_guideWatcher.waitForFinished();
        m_agent = policy.policy;
        m_confidence = confidence;
        m_pipeline = eval::TrainerGuidance(confidence);
        QString label = QStringLiteral("%1 policy from %2").arg(QString::fromStdString(policy.policy->config().preset), path);
        // The images this window renders come from the patient bank's simulator; a model
        // trained on other images guides worse: say so.
        const usim::SimulatorConfig& trained = policy.info.simulator;
        if (trained.toJson() != m_bank->simulatorConfig().toJson())
            label += QStringLiteral(" — warning: trained on another simulator configuration (polar grid \"%1\", this window "
                                    "renders \"%2\"); start tee-trainer with --model for matching images")
                         .arg(QString::fromStdString(trained.sector.polarGrid),
                              QString::fromStdString(m_bank->simulatorConfig().sector.polarGrid));
        if (!m_confidence) label += QStringLiteral(" — no confidence meter (calibrate it: tee-cli calibrate --model)");
        if (choice) label += QStringLiteral(" — default guidance: ") + QString::fromStdString(choice->summary());
        if (const std::string w = policy.info.anatomyWarning(); !w.empty()) {
            label += QStringLiteral(" — warning: ") + QString::fromStdString(w);
            m_policyWarning = QString::fromStdString(w);
        } else {
            m_policyWarning.clear();
        }
        // The line says which model and any warning; the tooltip has the whole story.
        QString shown = QStringLiteral("%1 (%2)").arg(QString::fromStdString(policy.policy->config().preset), QFileInfo(path).fileName());
        if (choice) shown += QStringLiteral(" — default guidance: ") + QString::fromLatin1(choice->modeName());
        if (!m_confidence) shown += QStringLiteral(" — no confidence meter");
        if (!m_policyWarning.isEmpty()) shown += QStringLiteral(" — warning: ") + m_policyWarning;
        if (trained.toJson() != m_bank->simulatorConfig().toJson()) shown += QStringLiteral(" — warning: trained on other images");
        m_policyLabel->setText(shown);
        m_policyLabel->setToolTip(label);
        // The guidance the calibration found best for this model (the critic search without one).
        setGuidanceMode(choice ? choice->mode : eval::GuidanceMode::Search);
        return true;
    } catch (const std::exception& e) {
        return policyUnusable(e.what(), error);
    }
}

bool TrainerWindow::loadShippedPolicy(const rl::ModelFile* preread) {
    const QString path = QString::fromStdString(shippedModelPath(m_bank->cohort().config().name));
    if (!QFileInfo::exists(path)) {
        m_agent.reset();
        m_policyLabel->setText(QStringLiteral("No shipped guidance model (%1): manual training.").arg(path));
        return false;
    }
    m_policyIsShipped = preread && preread->info.path == path.toStdString() ? usePolicy(*preread) : loadPolicy(path);
    return m_policyIsShipped;
}

void TrainerWindow::setExactHint(bool on) {
    on &= !m_guidanceHidden;
    setCheckedQuietly(m_exactHintBox, on);
    m_exactHint = on;
    invalidateGuidance();
}

void TrainerWindow::setGuidanceMode(eval::GuidanceMode mode) {
    // The hybrid needs the model's calibration (its "at the goal" threshold).
    const bool hybridUsable = m_confidence.has_value();
    if (auto* items = qobject_cast<QStandardItemModel*>(m_guideModeBox->model()))
        if (QStandardItem* item = items->item(m_guideModeBox->findData(int(eval::GuidanceMode::Hybrid))))
            item->setEnabled(hybridUsable);
    if (mode == eval::GuidanceMode::Hybrid && !hybridUsable) mode = eval::GuidanceMode::Search;
    m_guideMode = mode;
    const int index = m_guideModeBox->findData(int(mode));
    if (index >= 0 && index != m_guideModeBox->currentIndex()) {
        const QSignalBlocker block(m_guideModeBox);
        m_guideModeBox->setCurrentIndex(index);
    }
    invalidateGuidance();
}

bool TrainerWindow::hasGuidance() const { return m_guidance->hasGuidance(); }
std::array<double, 5> TrainerWindow::guidance() const { return m_guidance->action(); }

void TrainerWindow::invalidateGuidance() {
    ++m_guidanceEpoch;
    m_pipeline.reset();
    m_forecast.reset();
    // The policy's next reading takes a moment: say so rather than show the old goal's arrows.
    if (m_ctx && hasGoal() && m_agent && !m_exactHint && !m_guidanceHidden && !replaying())
        clearGuidance(QStringLiteral("Computing the guidance…"));
    requestGuidance();
}

void TrainerWindow::requestGuidance() {
    if (replaying()) return;  // the replay shows the guidance as it was
    if (!m_ctx || !hasGoal()) {
        clearGuidance(QStringLiteral("Pick a goal view for guidance."));
        return;
    }
    if (m_guidanceHidden) {
        clearGuidance(m_errorsHidden ? QStringLiteral("Assessment: no guidance. Find the view, then press Enter (this is my view).")
                                     : QStringLiteral("This task is done without guidance."));
        return;
    }
    if (m_exactHint && !m_goalState) {
        clearGuidance(QStringLiteral("The exact hint needs the goal's pose: this goal is an image with no ground-truth pose."));
        return;
    }
    if (m_exactHint) {
        // Steps towards the goal state per DOF, scaled by the action step (a teaching aid);
        // within the success thresholds: hold still.
        if (m_goalPlane && m_framesShown > 0 && probe::reached(probe::poseError(m_livePlane, *m_goalPlane))) {
            eval::ShownGuidance hold;
            hold.kind = eval::ShownKind::HoldStill;
            showPipelineGuidance(hold, QStringLiteral("exact hint"));
        } else {
            showGuidance(curriculum::exactHintAction(m_state, *m_goalState, m_step), QStringLiteral("exact hint"));
        }
        ++m_guidanceUpdates;
        return;
    }
    if (!m_agent) {
        clearGuidance(QStringLiteral("No guidance model loaded. Tick \"Exact hint\" for a teaching hint."));
        return;
    }
    if (m_guideWatcher.isRunning()) {
        m_guidancePending = true;
        return;
    }
    m_guidancePending = false;
    const probe::ProbeState s = m_state;
    auto ctx = m_ctx;
    auto agent = m_agent;
    const cv::Mat goal = goalObservation(agent->config().observationSize);
    const double searchFrom = eval::searchFromScore(m_guideMode, m_confidence ? &*m_confidence : nullptr);
    const int epoch = m_guidanceEpoch;
    // The forecast of the guidance from here (eval/guidance_forecast.h), checked against the
    // goal's pose where it has one: run again only where the probe has left the last one's
    // path (following the arrows stays on it).
    auto lastForecast = m_forecast;
    const probe::ActionScale step = m_step;
    const std::optional<probe::ImagePlane> goalPlane = m_goalState ? m_goalPlane : std::nullopt;
    m_guideWatcher.setFuture(QtConcurrent::run([ctx, goal, agent, s, searchFrom, epoch, lastForecast, step, goalPlane] {
        const int side = agent->config().observationSize;
        const eval::ReadingFn read = [agent, searchFrom](const cv::Mat& o, const cv::Mat& g) { return agent->guideHybrid(o.data, g.data, searchFrom); };
        eval::TrainerReading r = eval::readAsTrainer(*ctx, s, goal, read, step, side, goalPlane ? &*goalPlane : nullptr, lastForecast);
        return EpochGuidance{r.reading, epoch, s, std::move(r.forecast)};
    }));
}

void TrainerWindow::showGuidance(const std::array<double, 5>& action, const QString& source) {
    recordGuidance(action);
    m_guidance->setGuidance(action, source);
    m_guidance->setConfidence(-1);  // the policy's own guidance sets it after this
    m_anatomy->setGuidance(action);
}

void TrainerWindow::clearGuidance(const QString& message) {
    recordGuidance(std::nullopt);
    m_guidance->clear(message);
    m_anatomy->setGuidance(std::nullopt);
}

void TrainerWindow::onGuidanceFinished() {
    const EpochGuidance result = m_guideWatcher.result();
    // A reading for another goal, patient, model or mode than the one now chosen is dropped.
    const bool current = result.epoch == m_guidanceEpoch;
    if (!current) m_lastReading.reset();
    else m_forecast = result.forecast;
    if (current && m_ctx && m_agent && !m_exactHint && hasGoal() && !m_guidanceHidden && !replaying()) {
        const bool poseReached = m_goalPlane && probe::reached(probe::poseError(m_ctx->kinematics->forward(result.state).plane, *m_goalPlane));
        const eval::ShownGuidance shown =
            m_pipeline.next(result.reading, m_goalState ? std::optional<bool>(poseReached) : std::nullopt);
        m_lastReading = result.reading;
        showPipelineGuidance(shown, result.reading.searched ? QStringLiteral("policy: critic's best move") : QStringLiteral("policy"),
                             &result.reading);
        ++m_guidanceUpdates;
    }
    if (m_guidancePending || !current) requestGuidance();
}

void TrainerWindow::showPipelineGuidance(const eval::ShownGuidance& shown, const QString& source, const env::PolicyReading* reading) {
    switch (shown.kind) {
    case eval::ShownKind::Arrows: showGuidance(shown.action, source); break;
    case eval::ShownKind::HoldStill:
        recordGuidance(std::array<double, 5>{});
        m_anatomy->setGuidance(std::nullopt);
        m_guidance->setHoldStill(QStringLiteral("Hold still: you are at the goal."));
        break;
    case eval::ShownKind::Unsure:
        recordGuidance(std::nullopt);
        m_anatomy->setGuidance(std::nullopt);
        switch (shown.unsureReason) {
        case eval::UnsureReason::Reversing:
            m_guidance->setUnsure(QStringLiteral("The policy is unsure here: its suggestion keeps reversing. Hold the probe, "
                                                 "try one small move yourself, or tick \"Exact hint\"."));
            break;
        case eval::UnsureReason::ForecastMisses: {
            const double mm = reading ? reading->forecastClosestMm : 0, deg = reading ? reading->forecastClosestDeg : 0;
            m_guidance->setUnsure(QStringLiteral("The policy is unsure here: followed from here, its guidance comes no closer than "
                                                 "%1 mm / %2° to the goal. Move towards a standard view you know, or tick \"Exact hint\".")
                                      .arg(mm, 0, 'f', 0)
                                      .arg(deg, 0, 'f', 0));
            break;
        }
        default:
            m_guidance->setUnsure(QStringLiteral("The policy is unsure here: it does not recognise this view as on a way to "
                                                 "the goal. Move back towards a standard view you know, or tick \"Exact hint\"."));
        }
        break;
    }
    m_guidance->setConfidence(shown.band ? int(*shown.band) : -1);
}

std::optional<eval::GoalBand> TrainerWindow::goalConfidence() const {
    const int band = m_guidance->confidence();
    return band < 0 ? std::nullopt : std::optional(eval::GoalBand(band));
}
bool TrainerWindow::guidanceUnsure() const { return m_guidance->unsure(); }
bool TrainerWindow::guidanceHoldStill() const { return m_guidance->holdStill(); }
QString TrainerWindow::guidanceMessage() const { return m_guidance->message(); }

void TrainerWindow::setAutopilot(bool on) {
    on &= !m_guidanceHidden;
    setCheckedQuietly(m_autopilotButton, on);
    m_autoSteps = 0;
    if (on) m_autoTimer.start();
    else m_autoTimer.stop();
    if (on) autopilotStep();  // says at once why it cannot run
}

void TrainerWindow::stopAutopilot(const QString& why) {
    setAutopilot(false);
    statusBar()->showMessage(QStringLiteral("Autopilot: ") + why, 15000);
}

void TrainerWindow::autopilotStep() {
    // One animated step per tick along the current guidance; stops at the goal, after the
    // step limit, when the trainee moves the probe, or when the guidance gives it no move,
    // always saying why. An image-only goal has no pose to measure: the autopilot stops where
    // the calibrated meter says "at the goal".
    if (!m_ctx) return stopAutopilot(QStringLiteral("no patient loaded yet."));
    if (!hasGoal()) return stopAutopilot(QStringLiteral("pick a goal view first."));
    const bool reached = m_framesShown > 0 && (m_goalState ? probe::reached(m_lastError) : goalConfidence() == eval::GoalBand::AtGoal);
    if (reached) return stopAutopilot(QStringLiteral("at the goal."));
    if (++m_autoSteps > m_autoLimit) return stopAutopilot(QStringLiteral("stopped after %1 steps without reaching the goal.").arg(m_autoLimit));
    if (m_renderWatcher.isRunning() || guidanceBusy()) return;  // the next reading is coming
    if (m_guidance->unsure())
        return stopAutopilot(QStringLiteral("the policy is unsure here: tick Exact hint or move towards a view you know."));
    if (m_guidance->holdStill()) return stopAutopilot(QStringLiteral("the guidance says hold still: the policy sees the goal here."));
    if (!m_guidance->hasGuidance()) {
        if (!m_agent && !m_exactHint) return stopAutopilot(QStringLiteral("no guidance model loaded: tick Exact hint for a teaching hint."));
        return stopAutopilot(m_guidance->message());
    }
    setState(probe::applyAction(m_state, m_guidance->action(), m_step, m_ctx->limits));
}

QString TrainerWindow::shortcutHelp() {
    return QString(kProbeKeys) + QStringLiteral(" · Enter: this is my view (curriculum task) · F9: hide/show the side panel");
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
        if (!m_ctx) m_live->setMessage(QString::fromStdString(loaded.error));
        if (m_task && !m_task->started) giveUpTask();
        return;
    }
    const env::PatientContextPtr ctx = loaded.ctx;
    m_importNotes.clear();
    for (const auto& w : loaded.warnings) m_importNotes += (m_importNotes.isEmpty() ? "" : "; ") + QString::fromStdString(w);
    if (!m_importNotes.isEmpty()) statusBar()->showMessage(m_importNotes, 30000);
    finishAttempt(false);
    setAutopilot(false);
    m_renderWatcher.waitForFinished();
    m_goalWatcher.waitForFinished();
    m_guideWatcher.waitForFinished();
    ++m_guidanceEpoch;  // a reading of the old patient still to be delivered is dropped
    m_forecast.reset();
    m_ctx = ctx;
    m_patientId = loaded.name;
    m_patientEdit->setText(QString::fromStdString(m_patientId));
    setWindowTitle(QStringLiteral("TEE navigation trainer — %1").arg(QString::fromStdString(m_patientId)));
    m_lastOrigin.reset();
    m_anatomy->setPatient(m_ctx);
    selectGoal(QString());
    const auto lo = m_ctx->limits.lower(), hi = m_ctx->limits.upper();
    for (int i = 0; i < 5; ++i) {
        m_sliders[i]->setRange(int(std::ceil(lo[i] * kSliderScale)), int(std::floor(hi[i] * kSliderScale)));
        m_sliders[i]->setEnabled(true);
    }
    refreshGoalAvailability();
    refreshCustomGoalItems();
    // Start at ME 4CH (or the first view this patient has, for a label map lacking its structures).
    const auto start = m_ctx->viewStates.count("me_4ch") ? m_ctx->viewStates.find("me_4ch") : m_ctx->viewStates.begin();
    if (start != m_ctx->viewStates.end()) setState(start->second);
    else setState(probe::ProbeState{0.5 * (lo[0] + hi[0]), 0, 0, 0, 0});
    tryBeginTask();
    tryBeginReplay();
}

void TrainerWindow::refreshGoalAvailability() {
    // Views this patient (and the template patient, when goals come from one) cannot show are
    // greyed out with the reason; views it shows only approximately say so.
    auto* model = qobject_cast<QStandardItemModel*>(m_goalBox->model());
    if (!model || !m_ctx) return;
    const auto& catalogue = views::ViewCatalogue::defaultCatalogue();
    for (int i = 0; i < m_goalBox->count(); ++i) {
        const std::string id = m_goalBox->itemData(i).toString().toStdString();
        if (id.empty() || isCustomGoalId(QString::fromStdString(id))) continue;  // headings; saved goals are this patient's own
        const views::ViewDefinition& v = catalogue.find(id);
        QString text = goalItemText(v), tip;
        bool usable = true;
        for (const auto& ctx : {m_ctx, m_templateCtx}) {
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

void TrainerWindow::setState(const probe::ProbeState& s) {
    if (!m_ctx) return;
    const probe::ProbeState next = m_ctx->limits.clamp(s);
    if (m_attempt && !(next == m_state)) {
        ++m_attempt->moves;
        m_attempt->autopilot |= m_autoTimer.isActive();
    }
    recordInput(m_state, next);
    m_state = next;
    syncSliders();
    requestRender();
}

void TrainerWindow::setStateByInput(const probe::ProbeState& s, int dof) {
    m_inputDof = dof;
    setState(s);
    m_inputDof = -1;
}

void TrainerWindow::syncSliders() {
    const auto a = m_state.toArray();
    const auto& units = probe::dofUnits();
    for (int i = 0; i < 5; ++i) {
        const QSignalBlocker block(m_sliders[i]);
        m_sliders[i]->setValue(int(std::lround(a[i] * kSliderScale)));
        m_values[i]->setText(QString("%1 %2").arg(a[i], 0, 'f', 1).arg(units[i]));
    }
}

RenderedFrame TrainerWindow::renderFrame(const env::PatientContext& ctx, const probe::ProbeState& s, bool overlay, int side) {
    RenderedFrame f;
    f.state = s;
    f.plane = ctx.kinematics->forward(s).plane;
    const usim::UltrasoundImage img = ctx.simulator->render(f.plane, side, side, 0);
    f.image = toQImage(overlay ? usim::labelOverlay(img.bmode, img.labels, anatomy::TissueTable::defaultTable()) : img.bmode);
    const usim::SectorLayout layout = usim::SectorLayout::make(ctx.simulator->config().sector, side, side);
    f.mmPerPixel = layout.mmPerPixel;
    f.apexYPx = layout.apexYPx;
    f.depthMm = ctx.simulator->config().sector.depthMm;
    return f;
}

void TrainerWindow::setPanelVisible(bool visible) {
    m_panel->setVisible(visible);
    m_panelButton->setText(visible ? QStringLiteral("▶") : QStringLiteral("◀"));
    m_panelButton->setToolTip(visible ? QStringLiteral("Hide the side panel for larger images (F9)") : QStringLiteral("Show the side panel (F9)"));
    // Re-render at the new size once the layout has settled.
    QTimer::singleShot(0, this, [this] {
        if (m_ctx) requestRender();
    });
}

bool TrainerWindow::panelVisible() const { return !m_panel->isHidden(); }

void TrainerWindow::resizeEvent(QResizeEvent* event) {
    QMainWindow::resizeEvent(event);
    if (m_ctx) requestRender();
}

void TrainerWindow::requestRender() {
    if (m_renderWatcher.isRunning()) {
        m_renderPending = true;  // coalesce: render the latest state when this one is done
        return;
    }
    m_renderPending = false;
    const probe::ProbeState s = m_state;
    const bool overlay = m_overlay;
    auto ctx = m_ctx;
    const int side = m_live->renderSide(kMinImageSize, kMaxImageSize);
    m_renderWatcher.setFuture(QtConcurrent::run([ctx, s, overlay, side] { return renderFrame(*ctx, s, overlay, side); }));
}

void TrainerWindow::onRenderFinished() {
    const RenderedFrame f = m_renderWatcher.result();
    m_livePlane = f.plane;
    m_shownState = f.state;
    if (m_attempt && m_lastOrigin) m_attempt->pathMm += (f.plane.originMm - *m_lastOrigin).norm();
    m_lastOrigin = f.plane.originMm;
    m_live->setImage(f.image, f.mmPerPixel, f.depthMm, f.state.omniplaneDeg, f.apexYPx);
    // The 3D probe follows the shown image: both show the same state, and the live image of a
    // move reaches the screen before the 3D view's render takes the GUI thread.
    m_anatomy->setProbe(f.state);
    ++m_framesShown;
    updateErrors();
    requestGuidance();
    Q_EMIT frameShown();
    if (m_renderPending) requestRender();
}

void TrainerWindow::selectGoal(const QString& viewId) {
    if (m_goalBox->currentData().toString() != viewId) {
        const QSignalBlocker block(m_goalBox);
        m_goalBox->setCurrentIndex(std::max(0, m_goalBox->findData(viewId)));
    }
    finishAttempt(false);
    m_pipeline.reset();
    m_goalImageOnly.release();
    if (isCustomGoalId(viewId) && m_ctx) return selectCustomGoal(customGoalName(viewId));
    if (viewId.isEmpty() || !m_ctx) {
        m_goalPlane.reset();
        m_goalState.reset();
        m_anatomy->setGoal(std::nullopt);
        setAutopilot(false);
        requestGuidance();
        m_goal->setImage({}, 1, 140, 0);
        m_goal->setMessage(QStringLiteral("No goal selected"));
        updateErrors();
        return;
    }
    const auto planned = m_ctx->viewStates.find(viewId.toStdString());
    if (planned == m_ctx->viewStates.end() || (m_templateCtx && !m_templateCtx->viewStates.count(viewId.toStdString()))) {
        const auto problem = m_ctx->viewProblems.find(viewId.toStdString());
        showError(QStringLiteral("View not available"),
                  QStringLiteral("%1 cannot be shown for this patient%2.")
                      .arg(viewId, problem == m_ctx->viewProblems.end() ? QString() : QStringLiteral(" (%1)").arg(QString::fromStdString(problem->second))));
        selectGoal(QString());
        return;
    }
    showGoalPose(viewId, planned->second);
}

void TrainerWindow::showGoalPose(const QString& viewId, const probe::ProbeState& goal) {
    m_goalState = goal;
    m_anatomy->setGoal(goal);
    if (!m_task && !m_replay) {  // a curriculum task records its own attempt; a replay is none
        Attempt a;
        a.patient = QString::fromStdString(m_patientId);
        a.goal = viewId;
        m_attempt = a;
        m_attemptClock.start();
    }
    m_goalPlane = m_ctx->kinematics->forward(goal).plane;
    m_goalWatcher.waitForFinished();
    // The goal image: this patient's view, or the template patient's own pose for the view.
    auto imageCtx = goalImageContext(viewId.toStdString());
    const probe::ProbeState imageState = goalImageState(viewId.toStdString(), goal);
    const int side = m_goal->renderSide(kMinImageSize, kMaxImageSize);
    m_goalWatcher.setFuture(QtConcurrent::run([imageCtx, imageState, side] { return renderFrame(*imageCtx, imageState, false, side); }));
    updateErrors();
    invalidateGuidance();  // the guidance to the new goal, now, not at the probe's next move
}

probe::ProbeState TrainerWindow::goalImageState(const std::string& viewId, const probe::ProbeState& goalPose) const {
    return goalImageContext(viewId) != m_ctx ? m_templateCtx->viewStates.at(viewId) : goalPose;
}

env::PatientContextPtr TrainerWindow::goalImageContext(const std::string& viewId) const {
    // A saved goal is this patient's own; a library view's image may come from the template.
    return m_templateCtx && !isCustomGoalId(QString::fromStdString(viewId)) ? m_templateCtx : m_ctx;
}

cv::Mat TrainerWindow::goalObservation(int side) const {
    if (!m_goalImageOnly.empty()) return curriculum::goalObservation(m_goalImageOnly, side);
    const std::string id = m_goalBox->currentData().toString().toStdString();
    const env::PatientContextPtr ctx = goalImageContext(id);
    const probe::ProbeState s = goalImageState(id, *m_goalState);
    // Rendered once per goal (guidance asks for it on every frame).
    auto& c = m_goalObservationCache;
    if (c.image.empty() || c.ctx != ctx || c.state != s || c.side != side)
        c = {ctx, s, side, ctx->simulator->renderBmode(ctx->kinematics->forward(s).plane, side, side, 0)};
    return c.image;
}

void TrainerWindow::setTemplatePatient(const QString& id) {
    if (m_templateBox->currentData().toString() != id) {
        const QSignalBlocker block(m_templateBox);
        const int i = m_templateBox->findData(id);
        if (i < 0) m_templateBox->addItem(QStringLiteral("Template patient %1").arg(id), id);
        m_templateBox->setCurrentIndex(m_templateBox->findData(id));
    }
    auto useOwnImages = [this] {
        m_templateId.clear();
        m_templateCtx.reset();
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
        if (m_task && !m_task->started) giveUpTask();
        return;
    }
    m_templateCtx = loaded.ctx;
    m_templateId = m_templateLoading;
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
    if (goalIsImageOnly()) {
        m_errors->setText(QStringLiteral("No ground-truth pose for this goal image: errors hidden. Follow the guidance and the confidence meter."));
        return;
    }
    if (!m_goalPlane || m_framesShown == 0) {
        m_errors->setText(QStringLiteral("Pick a goal view to see the errors."));
        return;
    }
    const probe::PoseError e = probe::poseError(m_livePlane, *m_goalPlane);
    m_lastError = e;
    const bool reached = probe::reached(e);
    // The errors are of the frame shown; they count only when it shows the probe's state.
    const bool frameCurrent = m_shownState && *m_shownState == m_state && !m_renderPending;
    if (m_errorsHidden) {
        m_errors->setText(QStringLiteral("Hidden during the assessment."));
        return;
    }
    // Practice: reaching the goal ends a curriculum task's attempt, as it does a free one.
    if (reached && taskRunning() && frameCurrent) return endTask(curriculum::AttemptEnd::Reached);
    m_errors->setText(QStringLiteral("Position %1 mm · angle %2°%3")
                          .arg(e.positionMm, 0, 'f', 1)
                          .arg(e.angleDeg, 0, 'f', 1)
                          .arg(reached ? QStringLiteral(" — goal reached!") : QString()));
    if (reached && m_attempt && frameCurrent) finishAttempt(true);
}

QString TrainerWindow::errorText() const { return m_errors->text(); }
const QImage& TrainerWindow::liveImage() const { return m_live->image(); }
const QImage& TrainerWindow::goalImage() const { return m_goal->image(); }

void TrainerWindow::keyPressEvent(QKeyEvent* event) {
    if (!m_ctx) return QMainWindow::keyPressEvent(event);
    if (replaying()) {  // the probe is the recording's: keys step through it
        if (event->key() == Qt::Key_Right) setReplayMoment(replayMoment() + 1);
        else if (event->key() == Qt::Key_Left) setReplayMoment(replayMoment() - 1);
        else if (event->key() == Qt::Key_Escape) stopReplay();
        return;
    }
    if (event->key() == Qt::Key_Escape) return focusImages();
    setAutopilot(false);  // the trainee takes over
    std::array<double, 5> a{};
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
    setStateByInput(probe::applyAction(m_state, a, m_step, m_ctx->limits), dof);
}

void TrainerWindow::focusImages() { m_live->setFocus(Qt::OtherFocusReason); }

void TrainerWindow::showEvent(QShowEvent* event) {
    QMainWindow::showEvent(event);
    if (!focusWidget() || !focusWidget()->isVisible()) focusImages();
}

bool TrainerWindow::eventFilter(QObject* watched, QEvent* event) {
    if (event->type() == QEvent::KeyPress && static_cast<QKeyEvent*>(event)->key() == Qt::Key_Escape && qobject_cast<QLineEdit*>(watched)) {
        if (watched == m_patientEdit) m_patientEdit->setText(QString::fromStdString(m_patientId));  // the edit is dropped
        focusImages();
        return true;
    }
    return QMainWindow::eventFilter(watched, event);
}

} // namespace teesim::ui
