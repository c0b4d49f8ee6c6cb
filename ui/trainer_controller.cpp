// The trainer's state without widgets: the patient, the probe, the goal, the free attempts and
// the guidance with its autopilot. Tasks, replays and the session file are
// trainer_controller_task.cpp's.

#include "ui/trainer_controller.h"

#include "curriculum/custom_goals.h"
#include "probe/expert.h"

#include <chrono>
#include <cstdio>

namespace teesim::ui {

namespace {
constexpr const char* kStartView = "me_4ch";  // where the probe starts on a new patient
}

TrainerController::TrainerController() {
    const auto start = std::chrono::steady_clock::now();
    m_clock = [start] { return std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count(); };
}

void TrainerController::setPatient(env::PatientContextPtr ctx, std::string name) {
    finishAttempt(false);
    setAutopilot(false);
    ++m_guidanceEpoch;  // a reading of the old patient still to be delivered is dropped
    m_forecast.reset();
    m_ctx = std::move(ctx);
    m_patientId = std::move(name);
    m_lastOrigin.reset();
    clearGoal();
    if (!m_ctx) return;
    // ME 4CH, or the first view this patient has (a label map lacking its structures).
    const auto start = m_ctx->viewStates.count(kStartView) ? m_ctx->viewStates.find(kStartView) : m_ctx->viewStates.begin();
    const auto lo = m_ctx->limits.lower(), hi = m_ctx->limits.upper();
    setState(start != m_ctx->viewStates.end() ? start->second : probe::ProbeState{0.5 * (lo[0] + hi[0]), 0, 0, 0, 0});
}

void TrainerController::setTemplate(env::PatientContextPtr ctx, std::string id) {
    m_templateCtx = std::move(ctx);
    m_templateId = m_templateCtx ? std::move(id) : std::string();
}

const probe::ProbeState& TrainerController::setState(const probe::ProbeState& s, int inputDof) {
    if (!m_ctx) return m_state;
    const probe::ProbeState next = m_ctx->limits.clamp(s);
    if (m_attempt && !(next == m_state)) {
        ++m_attempt->moves;
        m_attempt->autopilot |= m_autopilot;
    }
    recordInput(m_state, next, inputDof);
    m_state = next;
    return m_state;
}

probe::ProbeState TrainerController::moved(const std::array<double, probe::kDof>& action) const {
    return m_ctx ? probe::applyAction(m_state, action, m_step, m_ctx->limits) : m_state;
}

void TrainerController::frameShown(const probe::ProbeState& s, const probe::ImagePlane& plane) {
    m_livePlane = plane;
    m_shownState = s;
    if (m_attempt && m_lastOrigin) m_attempt->pathMm += (plane.originMm - *m_lastOrigin).norm();
    m_lastOrigin = plane.originMm;
    ++m_framesShown;
}

std::string TrainerController::goalUnavailable(const std::string& viewId) const {
    if (!m_ctx) return "no patient is loaded";
    const bool shown = m_ctx->viewStates.count(viewId) && (!m_templateCtx || m_templateCtx->viewStates.count(viewId));
    if (shown) return {};
    const auto problem = m_ctx->viewProblems.find(viewId);
    return viewId + " cannot be shown for this patient" + (problem == m_ctx->viewProblems.end() ? "" : " (" + problem->second + ")") + ".";
}

void TrainerController::clearGoal() {
    finishAttempt(false);
    m_pipeline.reset();
    m_goalImageOnly.release();
    m_goalId.clear();
    m_goalState.reset();
    m_goalPlane.reset();
}

void TrainerController::setPoseGoal(const std::string& goalId, const probe::ProbeState& pose) {
    clearGoal();
    if (!m_ctx) return;
    m_goalId = goalId;
    m_goalState = pose;
    m_goalPlane = m_ctx->kinematics->forward(pose).plane;
    if (!m_task && !m_replay) {  // a curriculum task records its own attempt; a replay is none
        Attempt a;
        a.patient = QString::fromStdString(m_patientId);
        a.goal = QString::fromStdString(goalId);
        m_attempt = a;
        m_attemptStartS = m_clock();
    }
    invalidateGuidance();
}

void TrainerController::setImageGoal(const std::string& goalId, const cv::Mat& image) {
    clearGoal();
    m_goalId = goalId;
    m_goalImageOnly = image;
    invalidateGuidance();
}

env::PatientContextPtr TrainerController::goalImageContext(const std::string& goalId) const {
    // A saved goal is this patient's own; a library view's image may come from the template.
    return m_templateCtx && !isCustomGoalId(goalId) ? m_templateCtx : m_ctx;
}

probe::ProbeState TrainerController::goalImageState(const std::string& goalId, const probe::ProbeState& pose) const {
    return goalImageContext(goalId) != m_ctx ? m_templateCtx->viewStates.at(goalId) : pose;
}

cv::Mat TrainerController::goalObservation(int side) const {
    if (!m_goalImageOnly.empty()) return curriculum::goalObservation(m_goalImageOnly, side);
    const env::PatientContextPtr ctx = goalImageContext(m_goalId);
    const probe::ProbeState s = goalImageState(m_goalId, *m_goalState);
    // Rendered once per goal (the guidance asks for it on every frame).
    auto& c = m_goalObservationCache;
    if (c.image.empty() || c.ctx != ctx || c.state != s || c.side != side)
        c = {ctx, s, side, ctx->simulator->renderBmode(ctx->kinematics->forward(s).plane, side, side, 0)};
    return c.image;
}

TrainerController::Errors TrainerController::updateErrors() {
    if (goalIsImageOnly()) return {"No ground-truth pose for this goal image: errors hidden. Follow the guidance and the confidence meter.", false};
    if (!m_goalPlane || m_framesShown == 0) return {"Pick a goal view to see the errors.", false};
    m_lastError = probe::poseError(m_livePlane, *m_goalPlane);
    const bool reached = probe::reached(m_lastError);
    // The errors are of the frame shown; they count only when it shows the probe's state.
    const bool frameCurrent = m_shownState && *m_shownState == m_state && !m_renderPending;
    if (m_errorsHidden) return {"Hidden during the assessment.", false};
    // Practice: reaching the goal ends a curriculum task's attempt, as it does a free one.
    if (reached && taskRunning() && frameCurrent) return {{}, true};
    char line[160];
    std::snprintf(line, sizeof line, "Position %.1f mm · angle %.1f°%s", m_lastError.positionMm, m_lastError.angleDeg,
                  reached ? " — goal reached!" : "");
    if (reached && m_attempt && frameCurrent) finishAttempt(true);
    return {line, false};
}

void TrainerController::finishAttempt(bool reached) {
    if (!m_attempt) return;
    if (!reached && m_attempt->moves == 0) {  // a goal looked at and left untouched is no attempt
        m_attempt.reset();
        return;
    }
    Attempt a = *m_attempt;
    a.seconds = m_clock() - m_attemptStartS;
    a.finalPositionMm = m_lastError.positionMm;
    a.finalAngleDeg = m_lastError.angleDeg;
    a.reached = reached;
    m_attempts.push_back(a);
    m_attempt.reset();
}

void TrainerController::setPolicy(std::shared_ptr<rl::GuidancePolicy> policy, std::optional<eval::GoalConfidence> calibration) {
    m_agent = std::move(policy);
    m_confidence = std::move(calibration);
    m_pipeline = eval::TrainerGuidance(m_confidence);
    invalidateGuidance();
}

void TrainerController::clearPolicy() {
    m_agent.reset();
    m_confidence.reset();
    m_pipeline = eval::TrainerGuidance();
    invalidateGuidance();
}

eval::GuidanceMode TrainerController::setGuidanceMode(eval::GuidanceMode mode) {
    // The hybrid needs the model's calibration (its "at the goal" threshold).
    if (mode == eval::GuidanceMode::Hybrid && !m_confidence) mode = eval::GuidanceMode::Search;
    m_guideMode = mode;
    invalidateGuidance();
    return mode;
}

void TrainerController::setExactHint(bool on) {
    m_exactHint = on && !m_guidanceHidden;
    invalidateGuidance();
}

bool TrainerController::invalidateGuidance() {
    ++m_guidanceEpoch;
    m_pipeline.reset();
    m_forecast.reset();
    return m_ctx && hasGoal() && m_agent && !m_exactHint && !m_guidanceHidden && !replaying();
}

std::optional<PanelGuidance> TrainerController::hiddenOrUnusableGuidance() const {
    auto message = [](std::string text) { return PanelGuidance{PanelGuidance::Kind::Message, {}, std::move(text), {}}; };
    if (!m_ctx || !hasGoal()) return message("Pick a goal view for guidance.");
    if (m_guidanceHidden)
        return message(m_errorsHidden ? "Assessment: no guidance. Find the view, then press Enter (this is my view)."
                                      : "This task is done without guidance.");
    if (m_exactHint && !m_goalState) return message("The exact hint needs the goal's pose: this goal is an image with no ground-truth pose.");
    if (!m_exactHint && !m_agent) return message("No guidance model loaded. Tick \"Exact hint\" for a teaching hint.");
    if (!m_exactHint) {
        const std::optional<double> share = unreachedGoalShare();
        if (share) {
            char text[256];
            std::snprintf(text, sizeof text,
                          "Guidance not available for this goal: on the validation patients the policy reached it in %.0f %% of "
                          "the attempts. Tick \"Exact hint\" for a teaching hint.",
                          100 * *share);
            return message(text);
        }
    }
    return std::nullopt;
}

std::vector<std::string> TrainerController::goalReachKeys() const {
    // A library view (its image the template's, when one is shown), another image, or a saved pose.
    if (!m_goalImageOnly.empty()) return {eval::kTemplateGoalKey};
    if (isCustomGoalId(m_goalId)) return {eval::kRandomGoalKey};
    std::vector<std::string> keys = {m_goalId};
    if (goalImageContext(m_goalId) != m_ctx) keys.push_back(eval::kTemplateGoalKey);
    return keys;
}

std::optional<double> TrainerController::unreachedGoalShare() const {
    if (!m_confidence || !m_confidence->reach || !hasGoal()) return std::nullopt;
    for (const std::string& key : goalReachKeys())
        if (!m_confidence->reach->available(key)) return m_confidence->reach->share(key);
    return std::nullopt;
}

std::optional<PanelGuidance> TrainerController::immediateGuidance() {
    if (auto g = hiddenOrUnusableGuidance()) {
        show(*g);
        return g;
    }
    if (!m_exactHint) return std::nullopt;
    // Steps towards the goal state per DOF, scaled by the action step (a teaching aid); within
    // the success thresholds: hold still.
    PanelGuidance g;
    if (m_goalPlane && m_framesShown > 0 && probe::reached(probe::poseError(m_livePlane, *m_goalPlane))) {
        eval::ShownGuidance hold;
        hold.kind = eval::ShownKind::HoldStill;
        g = panelFor(hold, "exact hint", nullptr);
    } else {
        g = {PanelGuidance::Kind::Arrows, probe::expertAction(m_state, *m_goalState, m_step), "exact hint", std::nullopt};
    }
    show(g);
    ++m_guidanceUpdates;
    return g;
}

std::function<GuidanceReading()> TrainerController::readingJob() const {
    const probe::ProbeState s = m_state;
    auto ctx = m_ctx;
    auto agent = m_agent;
    const cv::Mat goal = goalObservation(agent->config().observationSize);
    const double searchFrom = eval::searchFromScore(m_guideMode, m_confidence ? &*m_confidence : nullptr);
    const int epoch = m_guidanceEpoch;
    // The forecast of the guidance from here (eval/guidance_forecast.h), checked against the
    // goal's pose where it has one: run again only where the probe has left the last one's path
    // (following the arrows stays on it).
    auto lastForecast = m_forecast;
    const probe::ActionScale step = m_step;
    const std::optional<probe::ImagePlane> goalPlane = m_goalState ? m_goalPlane : std::nullopt;
    return [ctx, goal, agent, s, searchFrom, epoch, lastForecast, step, goalPlane] {
        const int side = agent->config().observationSize;
        const eval::ReadingFn read = [agent, searchFrom](const cv::Mat& o, const cv::Mat& g) { return agent->guideHybrid(o.data, g.data, searchFrom); };
        eval::TrainerReading r = eval::readAsTrainer(*ctx, s, goal, read, step, side, goalPlane ? &*goalPlane : nullptr, lastForecast);
        return GuidanceReading{r.reading, epoch, s, std::move(r.forecast)};
    };
}

std::optional<PanelGuidance> TrainerController::acceptReading(const GuidanceReading& r, bool* current) {
    // A reading for another goal, patient, model or mode than the one now chosen is dropped.
    const bool now = r.epoch == m_guidanceEpoch;
    if (current) *current = now;
    if (!now) m_lastReading.reset();
    else m_forecast = r.forecast;
    if (!now || !m_ctx || !m_agent || m_exactHint || !hasGoal() || m_guidanceHidden || replaying()) return std::nullopt;
    const bool poseReached = m_goalPlane && probe::reached(probe::poseError(m_ctx->kinematics->forward(r.state).plane, *m_goalPlane));
    const eval::ShownGuidance shown = m_pipeline.next(r.reading, m_goalState ? std::optional<bool>(poseReached) : std::nullopt);
    m_lastReading = r.reading;
    PanelGuidance g = panelFor(shown, r.reading.searched ? "policy: critic's best move" : "policy", &r.reading);
    show(g);
    ++m_guidanceUpdates;
    return g;
}

PanelGuidance TrainerController::panelFor(const eval::ShownGuidance& shown, const std::string& source, const env::PolicyReading* reading) const {
    PanelGuidance g;
    g.band = shown.band;
    switch (shown.kind) {
    case eval::ShownKind::Arrows:
        g.kind = PanelGuidance::Kind::Arrows;
        g.action = shown.action;
        g.text = source;
        return g;
    case eval::ShownKind::HoldStill:
        g.kind = PanelGuidance::Kind::HoldStill;
        g.text = "Hold still: you are at the goal.";
        return g;
    case eval::ShownKind::Unsure: break;
    }
    g.kind = PanelGuidance::Kind::Unsure;
    if (shown.unsureReason == eval::UnsureReason::Reversing) {
        g.text = "The policy is unsure here: its suggestion keeps reversing. Hold the probe, try one small move yourself, or tick \"Exact hint\".";
    } else if (shown.unsureReason == eval::UnsureReason::ForecastMisses) {
        char line[256];
        std::snprintf(line, sizeof line,
                      "The policy is unsure here: followed from here, its guidance comes no closer than %.0f mm / %.0f° to the goal. "
                      "Move towards a standard view you know, or tick \"Exact hint\".",
                      reading ? reading->forecastClosestMm : 0.0, reading ? reading->forecastClosestDeg : 0.0);
        g.text = line;
    } else {
        g.text = "The policy is unsure here: it does not recognise this view as on a way to the goal. Move back towards a standard "
                 "view you know, or tick \"Exact hint\".";
    }
    return g;
}

void TrainerController::show(const PanelGuidance& g) {
    using Kind = PanelGuidance::Kind;
    recordGuidance(g.kind == Kind::Arrows      ? std::optional(g.action)
                   : g.kind == Kind::HoldStill ? std::optional(std::array<double, probe::kDof>{})
                                               : std::nullopt);
    m_shown = g;
    if (g.kind != Kind::Message) m_shownBand = g.band;
}

void TrainerController::setAutopilot(bool on) {
    m_autopilot = on && !m_guidanceHidden;
    m_autoSteps = 0;
}

AutopilotStep TrainerController::autopilotStep(bool busy) {
    using Kind = AutopilotStep::Kind;
    auto stop = [this](std::string why) {
        m_autopilot = false;
        return AutopilotStep{Kind::Stop, m_state, std::move(why)};
    };
    if (!m_ctx) return stop("no patient loaded yet.");
    if (!hasGoal()) return stop("pick a goal view first.");
    const bool reached = m_framesShown > 0 && (m_goalPlane ? probe::reached(probe::poseError(m_livePlane, *m_goalPlane))
                                                           : m_shownBand == eval::GoalBand::AtGoal);
    if (reached) return stop("at the goal.");
    if (++m_autoSteps > m_autoLimit) return stop("stopped after " + std::to_string(m_autoLimit) + " steps without reaching the goal.");
    if (busy) return {Kind::Wait, m_state, {}};  // the next reading is coming
    switch (m_shown.kind) {
    case PanelGuidance::Kind::Unsure: return stop("the policy is unsure here: tick Exact hint or move towards a view you know.");
    case PanelGuidance::Kind::HoldStill: return stop("the guidance says hold still: the policy sees the goal here.");
    case PanelGuidance::Kind::Message:
        if (!m_agent && !m_exactHint) return stop("no guidance model loaded: tick Exact hint for a teaching hint.");
        return stop(m_shown.text);
    case PanelGuidance::Kind::Arrows: break;
    }
    return {Kind::Move, moved(m_shown.action), {}};
}

} // namespace teesim::ui
