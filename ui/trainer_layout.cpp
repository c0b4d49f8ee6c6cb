// The trainer window's construction: the image area (live, goal and 3D views), the side
// panel's tabs and their controls, and what each control does.

#include "ui/trainer_window.h"

#include "ui/anatomy_view.h"
#include "ui/ecg_strip.h"
#include "ui/curriculum_panel.h"
#include "ui/guidance_view.h"
#include "ui/import_dialog.h"
#include "ui/sector_view.h"
#include "ui/trainer_window_internal.h"

#include "progress/progress_db.h"
#include "views/view_catalogue.h"

#include <QCheckBox>
#include <QComboBox>
#include <QFileDialog>
#include <QFormLayout>
#include <QHBoxLayout>
#include <QHeaderView>
#include <QLabel>
#include <QLineEdit>
#include <QPushButton>
#include <QShortcut>
#include <QSlider>
#include <QSplitter>
#include <QStandardItemModel>
#include <QScrollArea>
#include <QTabWidget>
#include <QTableWidget>
#include <QTimer>
#include <QToolButton>
#include <QVBoxLayout>

namespace teesim::ui {

using namespace trainer_detail;

namespace {
constexpr int kPanelComboChars = 28;  // the side panel's drop-downs show at least this many characters
} // namespace

TrainerWindow::TrainerWindow(std::shared_ptr<const env::PatientBank> bank, const std::string& patientId, QWidget* parent)
    : QMainWindow(parent), m_bank(std::move(bank)) {
    m_loadPool.setMaxThreadCount(2);  // a patient and a template at once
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
    images->addWidget(buildLiveColumn(images));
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
    // The knobs and the measurements scroll where the window is short (the window fits 1280x720).
    auto* imaging = new QScrollArea(tabs);
    imaging->setWidgetResizable(true);
    imaging->setFrameShape(QFrame::NoFrame);
    imaging->setWidget(buildImagingControls(imaging));
    tabs->addTab(imaging, QStringLiteral("Imaging"));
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

    connectWorkers();
    auto b = m_bank;
    m_patientEdit->setText(QString::fromStdString(patientId));  // loading
    auto id = patientId;
    loadPatientAsync(id, [b, id](std::vector<std::string>&) { return b->get(id); });
}

// What the background work hands back: a patient, a template, the live and the goal images.
void TrainerWindow::connectWorkers() {
    connect(&m_loadWatcher, &QFutureWatcher<Loaded>::finished, this, &TrainerWindow::onPatientLoaded);
    connect(&m_templateWatcher, &QFutureWatcher<Loaded>::finished, this, &TrainerWindow::onTemplateLoaded);
    connect(&m_renderWatcher, &QFutureWatcher<RenderedFrame>::finished, this, &TrainerWindow::onRenderFinished);
    connect(&m_goalWatcher, &QFutureWatcher<RenderedFrame>::finished, this, [this] {
        if (goalIsImageOnly()) return;  // rendered for the goal before the image-only one
        const RenderedFrame f = m_goalWatcher.result();
        m_goal->setImage(f.image, f.mmPerPixel, f.depthMm, f.state.omniplaneDeg, f.apexYPx);
    });
    connect(&m_goalLoopWatcher, &QFutureWatcher<GoalLoop>::finished, this, &TrainerWindow::onGoalLoopRendered);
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
    if (const QString id = QString::fromStdString(m_c.templateId()); !id.isEmpty()) {
        if (m_templateBox->findData(id) < 0) m_templateBox->addItem(QStringLiteral("Template patient %1").arg(id), id);
        m_templateBox->setCurrentIndex(m_templateBox->findData(id));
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
        if (on && replayMoment() + 1 >= replayMoments()) setReplayMoment(0);
        m_replayPlayFromS = m_c.replayRecord()->trajectory[size_t(replayMoment())].tS;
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
        m_patientEdit = new QLineEdit(row);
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
            auto a = m_c.state().toArray();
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
    m_heartBox = new QCheckBox(QStringLiteral("Beating heart (Space: freeze, ←/→ step)"), form->parentWidget());
    m_heartBox->setObjectName("heart_beats");
    m_heartBox->setFocusPolicy(Qt::NoFocus);
    m_heartBox->setChecked(m_heartBeats);
    m_goalLoopBox = new QCheckBox(QStringLiteral("Goal loops"), form->parentWidget());
    m_goalLoopBox->setObjectName("goal_loops");
    m_goalLoopBox->setFocusPolicy(Qt::NoFocus);
    m_goalLoopBox->setToolTip(QStringLiteral("The goal image beats with the heart; off, it stays at end-diastole"));
    m_goalLoopBox->setChecked(true);
    auto* heartRow = new QHBoxLayout();
    heartRow->addWidget(m_heartBox, 1);
    heartRow->addWidget(m_goalLoopBox);
    form->addRow(heartRow);
    connect(m_heartBox, &QCheckBox::toggled, this, [this](bool on) { setHeartBeats(on); });
    connect(m_goalLoopBox, &QCheckBox::toggled, this, [this](bool) { refreshGoalLoop(); });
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
    connect(&m_guideWatcher, &QFutureWatcher<std::array<double, probe::kDof>>::finished, this, &TrainerWindow::onGuidanceFinished);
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

} // namespace teesim::ui
