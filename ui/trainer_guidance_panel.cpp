// The trainer window's guidance (docs/ARCHITECTURE.md §7): the guidance model (loaded, checked
// against this window's images and its calibration), the guidance mode and the exact hint,
// each reading asked for on a worker and shown through the trainer's guidance pipeline (arrows,
// hold still, unsure, the goal-confidence meter), and the autopilot that follows it.

#include "ui/trainer_window.h"

#include "ui/anatomy_view.h"
#include "ui/guidance_view.h"
#include "ui/trainer_window_internal.h"

#include "common/resources.h"
#include "probe/expert.h"
#include "eval/guidance_choice.h"
#include "eval/guidance_forecast.h"

#include <QCheckBox>
#include <QComboBox>
#include <QFileInfo>
#include <QLabel>
#include <QPushButton>
#include <QStandardItemModel>
#include <QStatusBar>
#include <QtConcurrent/QtConcurrent>

namespace teesim::ui {

using namespace trainer_detail;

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
    m_c.clearPolicy();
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
        m_c.setPolicy(policy.policy, confidence);
        QString label = QStringLiteral("%1 policy from %2").arg(QString::fromStdString(policy.policy->config().preset), path);
        // The images this window renders come from the patient bank's simulator; a model
        // trained on other images guides worse: say so.
        const usim::SimulatorConfig& trained = policy.info.simulator;
        if (trained.toJson() != m_bank->simulatorConfig().toJson())
            label += QStringLiteral(" — warning: trained on another simulator configuration (polar grid \"%1\", this window "
                                    "renders \"%2\"); start tee-trainer with --model for matching images")
                         .arg(QString::fromStdString(trained.sector.polarGrid),
                              QString::fromStdString(m_bank->simulatorConfig().sector.polarGrid));
        if (!confidence) label += QStringLiteral(" — no confidence meter (calibrate it: tee-cli calibrate --model)");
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
        if (!confidence) shown += QStringLiteral(" — no confidence meter");
        if (!m_policyWarning.isEmpty()) shown += QStringLiteral(" — warning: ") + m_policyWarning;
        if (trained.toJson() != m_bank->simulatorConfig().toJson()) shown += QStringLiteral(" — warning: trained on other images");
        m_policyLabel->setText(shown);
        m_policyLabel->setToolTip(label);
        // The guidance the calibration found best for this model (the critic search without one).
        setGuidanceMode(eval::defaultGuidanceMode(choice));
        return true;
    } catch (const std::exception& e) {
        return policyUnusable(e.what(), error);
    }
}

bool TrainerWindow::loadShippedPolicy(const rl::ModelFile* preread) {
    const QString path = QString::fromStdString(shippedModelPath(m_bank->cohort().config().name));
    if (!QFileInfo::exists(path)) {
        m_c.clearPolicy();
        m_policyLabel->setText(QStringLiteral("No shipped guidance model (%1): manual training.").arg(path));
        return false;
    }
    m_policyIsShipped = preread && preread->info.path == path.toStdString() ? usePolicy(*preread) : loadPolicy(path);
    return m_policyIsShipped;
}

void TrainerWindow::setExactHint(bool on) {
    m_c.setExactHint(on);
    setCheckedQuietly(m_exactHintBox, m_c.exactHint());
    invalidateGuidance();
}

void TrainerWindow::setGuidanceMode(eval::GuidanceMode mode) {
    // The hybrid needs the model's calibration (its "at the goal" threshold).
    const bool hybridUsable = m_c.calibration().has_value();
    if (auto* items = qobject_cast<QStandardItemModel*>(m_guideModeBox->model()))
        if (QStandardItem* item = items->item(m_guideModeBox->findData(int(eval::GuidanceMode::Hybrid))))
            item->setEnabled(hybridUsable);
    mode = m_c.setGuidanceMode(mode);
    const int index = m_guideModeBox->findData(int(mode));
    if (index >= 0 && index != m_guideModeBox->currentIndex()) {
        const QSignalBlocker block(m_guideModeBox);
        m_guideModeBox->setCurrentIndex(index);
    }
    invalidateGuidance();
}

bool TrainerWindow::hasGuidance() const { return m_guidance->hasGuidance(); }
std::array<double, probe::kDof> TrainerWindow::guidance() const { return m_guidance->action(); }

void TrainerWindow::invalidateGuidance() {
    // The policy's next reading takes a moment: say so rather than show the old goal's arrows.
    if (m_c.invalidateGuidance()) clearGuidance(QStringLiteral("Computing the guidance…"));
    requestGuidance();
}

void TrainerWindow::requestGuidance() {
    if (replaying()) return;  // the replay shows the guidance as it was
    if (const std::optional<PanelGuidance> now = m_c.immediateGuidance()) return paintGuidance(*now);
    if (m_guidanceInFlight) {
        m_guidancePending = true;
        return;
    }
    m_guidancePending = false;
    m_guidanceInFlight = true;
    m_guideWatcher.setFuture(QtConcurrent::run(m_c.readingJob()));
}

void TrainerWindow::paintGuidance(const PanelGuidance& g) {
    const QString text = QString::fromStdString(g.text);
    switch (g.kind) {
    case PanelGuidance::Kind::Message: m_guidance->clear(text); break;
    case PanelGuidance::Kind::Arrows: m_guidance->setGuidance(g.action, text); break;
    case PanelGuidance::Kind::HoldStill: m_guidance->setHoldStill(text); break;
    case PanelGuidance::Kind::Unsure: m_guidance->setUnsure(text); break;
    }
    if (g.kind != PanelGuidance::Kind::Message) m_guidance->setConfidence(g.band ? int(*g.band) : -1);
    if (g.kind == PanelGuidance::Kind::Arrows) m_anatomy->setGuidance(g.action);
    else m_anatomy->setGuidance(std::nullopt);
}

void TrainerWindow::clearGuidance(const QString& message) {
    const PanelGuidance g{PanelGuidance::Kind::Message, {}, message.toStdString(), std::nullopt};
    m_c.show(g);
    paintGuidance(g);
}

void TrainerWindow::onGuidanceFinished() {
    m_guidanceInFlight = false;
    bool current = false;
    if (const std::optional<PanelGuidance> shown = m_c.acceptReading(m_guideWatcher.result(), &current)) paintGuidance(*shown);
    if (m_guidancePending || !current) requestGuidance();
}

std::optional<eval::GoalBand> TrainerWindow::goalConfidence() const {
    const int band = m_guidance->confidence();
    return band < 0 ? std::nullopt : std::optional(eval::GoalBand(band));
}
bool TrainerWindow::guidanceUnsure() const { return m_guidance->unsure(); }
bool TrainerWindow::guidanceHoldStill() const { return m_guidance->holdStill(); }
QString TrainerWindow::guidanceMessage() const { return m_guidance->message(); }

void TrainerWindow::setAutopilot(bool on) {
    m_c.setAutopilot(on);
    setCheckedQuietly(m_autopilotButton, m_c.autopilot());
    if (m_c.autopilot()) m_autoTimer.start();
    else m_autoTimer.stop();
    if (m_c.autopilot()) autopilotStep();  // says at once why it cannot run
}

void TrainerWindow::stopAutopilot(const QString& why) {
    setAutopilot(false);
    statusBar()->showMessage(QStringLiteral("Autopilot: ") + why, 15000);
}

void TrainerWindow::autopilotStep() {
    const AutopilotStep step = m_c.autopilotStep(m_renderWatcher.isRunning() || guidanceBusy());
    switch (step.kind) {
    case AutopilotStep::Kind::Stop: return stopAutopilot(QString::fromStdString(step.why));
    case AutopilotStep::Kind::Wait: return;
    case AutopilotStep::Kind::Move: return setState(step.next);
    }
}

} // namespace teesim::ui
