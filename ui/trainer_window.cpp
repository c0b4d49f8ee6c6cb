#include "ui/trainer_window.h"

#include "rl/crl_agent.h"
#include "ui/guidance_view.h"
#include "ui/image_convert.h"
#include "ui/sector_view.h"
#include "usim/image_io.h"
#include "views/view_catalogue.h"

#include <QCheckBox>
#include <QComboBox>
#include <QFormLayout>
#include <QHBoxLayout>
#include <QKeyEvent>
#include <QLabel>
#include <QMessageBox>
#include <QPushButton>
#include <QSlider>
#include <QSplitter>
#include <QVBoxLayout>
#include <QtConcurrent/QtConcurrent>

namespace teesim::ui {

namespace {
constexpr double kSliderScale = 10.0;  // slider units per mm or degree
}

TrainerWindow::TrainerWindow(std::shared_ptr<const env::PatientBank> bank, const std::string& patientId, QWidget* parent)
    : QMainWindow(parent), m_bank(std::move(bank)), m_patientId(patientId) {
    setWindowTitle(QStringLiteral("TEE navigation trainer — %1").arg(QString::fromStdString(patientId)));
    auto* central = new QWidget(this);
    auto* layout = new QHBoxLayout(central);
    auto* images = new QSplitter(Qt::Horizontal, central);
    m_live = new SectorView(QStringLiteral("Live"), images);
    m_goal = new SectorView(QStringLiteral("Goal"), images);
    m_live->setMessage(QStringLiteral("Loading patient %1…").arg(QString::fromStdString(patientId)));
    m_goal->setMessage(QStringLiteral("No goal selected"));
    images->addWidget(m_live);
    images->addWidget(m_goal);
    layout->addWidget(images, 1);

    auto* panel = new QWidget(central);
    auto* form = new QFormLayout(panel);
    const auto& names = probe::dofNames();
    const auto& units = probe::dofUnits();
    const char* labels[5] = {"Advance", "Rotation", "Omniplane", "Ante/retroflex", "Lateral flex"};
    for (int i = 0; i < 5; ++i) {
        auto* row = new QWidget(panel);
        auto* h = new QHBoxLayout(row);
        h->setContentsMargins(0, 0, 0, 0);
        m_sliders[i] = new QSlider(Qt::Horizontal, row);
        m_sliders[i]->setObjectName(QString("slider_") + names[i]);
        m_sliders[i]->setFocusPolicy(Qt::NoFocus);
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
            setState(probe::ProbeState::fromArray(a));
        });
    }
    m_goalBox = new QComboBox(panel);
    m_goalBox->setObjectName("goal");
    m_goalBox->addItem(QStringLiteral("No goal"), QString());
    for (const auto& v : views::ViewCatalogue::defaultCatalogue().views())
        m_goalBox->addItem(QString::fromStdString(v.name + " — " + v.title), QString::fromStdString(v.id));
    m_goalBox->setFocusPolicy(Qt::NoFocus);
    form->addRow(QStringLiteral("Goal view"), m_goalBox);
    connect(m_goalBox, &QComboBox::currentIndexChanged, this, [this](int) { selectGoal(m_goalBox->currentData().toString()); });
    m_overlayBox = new QCheckBox(QStringLiteral("Teaching overlay (name the structures)"), panel);
    m_overlayBox->setFocusPolicy(Qt::NoFocus);
    form->addRow(m_overlayBox);
    connect(m_overlayBox, &QCheckBox::toggled, this, [this](bool on) { setTeachingOverlay(on); });
    m_errors = new QLabel(QStringLiteral("Pick a goal view to see the errors."), panel);
    m_errors->setWordWrap(true);
    form->addRow(QStringLiteral("To the goal"), m_errors);
    m_policyLabel = new QLabel(QStringLiteral("No guidance model loaded: manual training."), panel);
    m_policyLabel->setWordWrap(true);
    form->addRow(QStringLiteral("Policy"), m_policyLabel);
    m_exactHintBox = new QCheckBox(QStringLiteral("Exact hint (from the known goal pose — teaching aid, not the policy)"), panel);
    m_exactHintBox->setFocusPolicy(Qt::NoFocus);
    form->addRow(m_exactHintBox);
    connect(m_exactHintBox, &QCheckBox::toggled, this, [this](bool on) { setExactHint(on); });
    m_guidance = new GuidanceView(panel);
    m_guidance->clear(QStringLiteral("Pick a goal view for guidance."));
    form->addRow(m_guidance);
    m_autopilotButton = new QPushButton(QStringLiteral("Autopilot"), panel);
    m_autopilotButton->setCheckable(true);
    m_autopilotButton->setFocusPolicy(Qt::NoFocus);
    form->addRow(m_autopilotButton);
    connect(m_autopilotButton, &QPushButton::toggled, this, [this](bool on) { setAutopilot(on); });
    m_autoTimer.setInterval(120);
    connect(&m_autoTimer, &QTimer::timeout, this, &TrainerWindow::autopilotStep);
    connect(&m_guideWatcher, &QFutureWatcher<std::array<double, 5>>::finished, this, &TrainerWindow::onGuidanceFinished);
    auto* help = new QLabel(shortcutHelp(), panel);
    help->setWordWrap(true);
    form->addRow(help);
    layout->addWidget(panel);
    setCentralWidget(central);
    resize(1240, 640);

    connect(&m_loadWatcher, &QFutureWatcher<env::PatientContextPtr>::finished, this, &TrainerWindow::onPatientLoaded);
    connect(&m_renderWatcher, &QFutureWatcher<RenderedFrame>::finished, this, &TrainerWindow::onRenderFinished);
    connect(&m_goalWatcher, &QFutureWatcher<RenderedFrame>::finished, this, [this] {
        const RenderedFrame f = m_goalWatcher.result();
        m_goal->setImage(f.image, f.mmPerPixel, 140.0, f.state.omniplaneDeg);
    });
    auto b = m_bank;
    auto id = m_patientId;
    m_loadWatcher.setFuture(QtConcurrent::run([b, id] { return b->get(id); }));
}

TrainerWindow::~TrainerWindow() {
    m_loadWatcher.waitForFinished();
    m_renderWatcher.waitForFinished();
    m_goalWatcher.waitForFinished();
    m_guideWatcher.waitForFinished();
}

bool TrainerWindow::loadPolicy(const QString& path, QString* error) {
    try {
        const Json header = rl::CrlAgent::readHeader(path.toStdString());
        const rl::CrlConfig cfg = rl::CrlConfig::fromJson(header.value("config", Json::object()), path.toStdString() + ": config");
        auto agent = std::make_shared<rl::CrlAgent>(cfg, "cpu", 0);
        agent->load(path.toStdString(), true);
        m_guideWatcher.waitForFinished();
        m_agent = agent;
        m_policyLabel->setText(QStringLiteral("%1 policy from %2").arg(QString::fromStdString(cfg.preset), path));
        requestGuidance();
        return true;
    } catch (const std::exception& e) {
        m_agent.reset();
        m_policyLabel->setText(QStringLiteral("No usable guidance model (%1): manual training.").arg(QString::fromUtf8(e.what())));
        if (error) *error = QString::fromUtf8(e.what());
        return false;
    }
}

void TrainerWindow::setExactHint(bool on) {
    if (m_exactHintBox->isChecked() != on) {
        const QSignalBlocker block(m_exactHintBox);
        m_exactHintBox->setChecked(on);
    }
    m_exactHint = on;
    requestGuidance();
}

bool TrainerWindow::hasGuidance() const { return m_guidance->hasGuidance(); }
std::array<double, 5> TrainerWindow::guidance() const { return m_guidance->action(); }

void TrainerWindow::requestGuidance() {
    if (!m_ctx || !m_goalState) {
        m_guidance->clear(QStringLiteral("Pick a goal view for guidance."));
        return;
    }
    if (m_exactHint) {
        // Steps towards the goal state per DOF, scaled by the action step (a teaching aid).
        const auto cur = m_state.toArray(), goal = m_goalState->toArray(), step = m_step.toArray();
        std::array<double, 5> a;
        for (int i = 0; i < 5; ++i) a[i] = std::clamp((goal[i] - cur[i]) / step[i], -1.0, 1.0);
        m_guidance->setGuidance(a, QStringLiteral("exact hint"));
        ++m_guidanceUpdates;
        return;
    }
    if (!m_agent) {
        m_guidance->clear(QStringLiteral("No guidance model loaded. Tick \"Exact hint\" for a teaching hint."));
        return;
    }
    if (m_guideWatcher.isRunning()) {
        m_guidancePending = true;
        return;
    }
    m_guidancePending = false;
    const probe::ProbeState s = m_state, g = *m_goalState;
    auto ctx = m_ctx;
    auto agent = m_agent;
    m_guideWatcher.setFuture(QtConcurrent::run([ctx, agent, s, g] {
        const int side = agent->config().observationSize;
        auto obs = ctx->simulator->render(ctx->kinematics->forward(s).plane, side, side, 0).bmode;
        auto goal = ctx->simulator->render(ctx->kinematics->forward(g).plane, side, side, 0).bmode;
        const auto a = agent->act(obs.data, goal.data, true);
        return std::array<double, 5>{a[0], a[1], a[2], a[3], a[4]};
    }));
}

void TrainerWindow::onGuidanceFinished() {
    if (m_agent && !m_exactHint && m_goalState) {
        m_guidance->setGuidance(m_guideWatcher.result(), QStringLiteral("policy"));
        ++m_guidanceUpdates;
    }
    if (m_guidancePending) requestGuidance();
}

void TrainerWindow::setAutopilot(bool on) {
    if (m_autopilotButton->isChecked() != on) {
        const QSignalBlocker block(m_autopilotButton);
        m_autopilotButton->setChecked(on);
    }
    m_autoSteps = 0;
    if (on) m_autoTimer.start();
    else m_autoTimer.stop();
}

void TrainerWindow::autopilotStep() {
    // One animated step per tick along the current guidance; stops at the goal, after 300
    // steps, or when the trainee moves the probe.
    const bool reached = m_goalState && m_lastError.positionMm <= 5.0 && m_lastError.angleDeg <= 10.0 && m_framesShown > 0;
    if (!m_ctx || !m_goalState || reached || ++m_autoSteps > 300) {
        setAutopilot(false);
        return;
    }
    if (!m_guidance->hasGuidance() || m_renderWatcher.isRunning() || m_guideWatcher.isRunning()) return;
    setState(probe::applyAction(m_state, m_guidance->action(), m_step, m_ctx->limits));
}

QString TrainerWindow::shortcutHelp() {
    return QStringLiteral("Keys: W/S advance/withdraw · A/D rotate counter-clockwise/clockwise · Q/E omniplane −/+ · "
                          "R/F anteflex/retroflex · Z/C lateral flex left/right");
}

void TrainerWindow::onPatientLoaded() {
    try {
        m_ctx = m_loadWatcher.result();
    } catch (const std::exception& e) {
        QMessageBox::critical(this, QStringLiteral("Cannot load patient"), QString::fromUtf8(e.what()));
        m_live->setMessage(QString::fromUtf8(e.what()));
        return;
    }
    const auto lo = m_ctx->limits.lower(), hi = m_ctx->limits.upper();
    for (int i = 0; i < 5; ++i) {
        m_sliders[i]->setRange(int(std::ceil(lo[i] * kSliderScale)), int(std::floor(hi[i] * kSliderScale)));
        m_sliders[i]->setEnabled(true);
    }
    setState(m_ctx->viewStates.at("me_4ch"));  // start at ME 4CH
}

void TrainerWindow::setState(const probe::ProbeState& s) {
    if (!m_ctx) return;
    m_state = m_ctx->limits.clamp(s);
    syncSliders();
    requestRender();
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

RenderedFrame TrainerWindow::renderNow(const probe::ProbeState& s, bool overlay) const {
    RenderedFrame f;
    f.state = s;
    f.plane = m_ctx->kinematics->forward(s).plane;
    const usim::UltrasoundImage img = m_ctx->simulator->render(f.plane, kImageSize, kImageSize, 0);
    f.image = toQImage(overlay ? usim::labelOverlay(img.bmode, img.labels, anatomy::TissueTable::defaultTable()) : img.bmode);
    f.mmPerPixel = usim::SectorLayout::make(m_ctx->simulator->config().sector, kImageSize, kImageSize).mmPerPixel;
    return f;
}

void TrainerWindow::requestRender() {
    if (m_renderWatcher.isRunning()) {
        m_renderPending = true;  // coalesce: render the latest state when this one is done
        return;
    }
    m_renderPending = false;
    const probe::ProbeState s = m_state;
    const bool overlay = m_overlay;
    m_renderWatcher.setFuture(QtConcurrent::run([this, s, overlay] { return renderNow(s, overlay); }));
}

void TrainerWindow::onRenderFinished() {
    const RenderedFrame f = m_renderWatcher.result();
    m_livePlane = f.plane;
    m_live->setImage(f.image, f.mmPerPixel, m_ctx->simulator->config().sector.depthMm, f.state.omniplaneDeg);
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
    if (viewId.isEmpty() || !m_ctx) {
        m_goalPlane.reset();
        m_goalState.reset();
        setAutopilot(false);
        requestGuidance();
        m_goal->setImage({}, 1, 140, 0);
        m_goal->setMessage(QStringLiteral("No goal selected"));
        updateErrors();
        return;
    }
    const probe::ProbeState goal = m_ctx->viewStates.at(viewId.toStdString());
    m_goalState = goal;
    m_goalPlane = m_ctx->kinematics->forward(goal).plane;
    m_goalWatcher.waitForFinished();
    m_goalWatcher.setFuture(QtConcurrent::run([this, goal] { return renderNow(goal, false); }));
    updateErrors();
}

void TrainerWindow::setTeachingOverlay(bool on) {
    if (m_overlayBox->isChecked() != on) {
        const QSignalBlocker block(m_overlayBox);
        m_overlayBox->setChecked(on);
    }
    m_overlay = on;
    requestRender();
}

void TrainerWindow::updateErrors() {
    if (!m_goalPlane || m_framesShown == 0) {
        m_errors->setText(QStringLiteral("Pick a goal view to see the errors."));
        return;
    }
    const probe::PoseError e = probe::poseError(m_livePlane, *m_goalPlane);
    m_lastError = e;
    const bool reached = e.positionMm <= 5.0 && e.angleDeg <= 10.0;
    m_errors->setText(QStringLiteral("Position %1 mm · angle %2°%3")
                          .arg(e.positionMm, 0, 'f', 1)
                          .arg(e.angleDeg, 0, 'f', 1)
                          .arg(reached ? QStringLiteral(" — goal reached!") : QString()));
}

QString TrainerWindow::errorText() const { return m_errors->text(); }
const QImage& TrainerWindow::liveImage() const { return m_live->image(); }
const QImage& TrainerWindow::goalImage() const { return m_goal->image(); }

void TrainerWindow::keyPressEvent(QKeyEvent* event) {
    if (!m_ctx) return QMainWindow::keyPressEvent(event);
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
    case Qt::Key_F1: QMessageBox::information(this, QStringLiteral("Probe controls"), shortcutHelp()); return;
    default: return QMainWindow::keyPressEvent(event);
    }
    setState(probe::applyAction(m_state, a, m_step, m_ctx->limits));
}

} // namespace teesim::ui
