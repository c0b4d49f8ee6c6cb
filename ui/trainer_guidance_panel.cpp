// The trainer window's guidance (docs/ARCHITECTURE.md §7): the guidance model (loaded, checked
// against this window's images and its calibration), the guidance mode and the exact hint,
// each reading asked for on a worker and shown through the trainer's guidance pipeline (arrows,
// hold still, unsure, the goal-confidence meter), and the autopilot that follows it.

#include "ui/trainer_window.h"

#include "ui/anatomy_view.h"
#include "ui/guidance_view.h"
#include "ui/trainer_window_internal.h"

#include "common/resources.h"
#include "curriculum/expert_path.h"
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
std::array<double, probe::kDof> TrainerWindow::guidance() const { return m_guidance->action(); }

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

void TrainerWindow::showGuidance(const std::array<double, probe::kDof>& action, const QString& source) {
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
        recordGuidance(std::array<double, probe::kDof>{});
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

} // namespace teesim::ui
