#include "env/navigation_env.h"

#include "common/error.h"
#include "probe/expert.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <optional>
#include <set>

namespace teesim::env {

namespace {

// Held out of training goals: a random goal this close to ME 5CH is redrawn.
constexpr double kHeldOutRadiusMm = 10.0;
constexpr double kHeldOutAngleDeg = 15.0;
constexpr int kMaxGoalDraws = 32;
// Twin images get their own speckle stream (the observation's seed with these bits flipped),
// so that turning them on leaves the episode's random stream and observations as they were.
constexpr uint64_t kTwinNoiseSalt = 0x7457696e496d6731ull;
// Random cardiac phases come from their own stream (the episode's goal seed with these bits
// flipped), so that a beating heart leaves the episodes' poses as a still one draws them.
constexpr uint64_t kPhaseSalt = 0x4865617274426561ull;

} // namespace

probe::ProbeState randomReachable(const PatientContext& ctx, const std::vector<std::string>& views, const Perturbation& widen, Rng& rng) {
    auto lo = ctx.limits.upper(), hi = ctx.limits.lower();
    for (const auto& v : views) {
        const auto it = ctx.viewStates.find(v);
        if (it == ctx.viewStates.end()) continue;
        const probe::ProbeState& a = it->second;
        for (int d = 0; d < probe::kDof; ++d) lo[d] = std::min(lo[d], a[d]), hi[d] = std::max(hi[d], a[d]);
    }
    probe::ProbeState x;
    for (int d = 0; d < probe::kDof; ++d) x[d] = rng.uniform(lo[d] - 2 * widen[d], hi[d] + 2 * widen[d]);
    return ctx.limits.clamp(x);
}

probe::ProbeState NavigationEnv::randomReachable(const PatientContext& ctx) {
    // Uniform over the box the start views span, widened by twice the start perturbation.
    return env::randomReachable(ctx, m_config.allStartViews(), m_config.startPerturbation, m_rng);
}

bool NavigationEnv::withinReach(const probe::ProbeState& from, const probe::ProbeState& to) const {
    if (m_config.horizonFactor > 0) return true;  // the episode lasts as long as its manoeuvre needs
    return stepsBetween(from, to, m_config.actionScale) <= m_config.episodeLength;
}

int stepsBetween(const probe::ProbeState& from, const probe::ProbeState& to, const probe::ActionScale& scale) {
    double steps = 0;
    for (int d = 0; d < probe::kDof; ++d) steps = std::max(steps, std::abs(to[d] - from[d]) / scale[d]);
    return int(std::ceil(steps - 1e-9));
}

probe::ProbeState perturb(const probe::ProbeState& s, const Perturbation& p, const probe::ProbeLimits& limits, Rng& rng) {
    probe::ProbeState x = s;
    for (int i = 0; i < probe::kDof; ++i) x[i] += rng.uniform(-p[i], p[i]);
    return limits.clamp(x);
}

NavigationEnv::NavigationEnv(std::shared_ptr<const PatientBank> bank, std::vector<std::string> patientIds,
                             EnvConfig config, uint64_t seed)
    : m_bank(std::move(bank)), m_config(std::move(config)), m_rng(seed) {
    m_config.validate();
    setPatients(std::move(patientIds));
}

void NavigationEnv::setPatients(std::vector<std::string> patientIds) {
    if (patientIds.empty()) throw Error("NavigationEnv: no patients to train on");
    for (const auto& id : patientIds) m_bank->cohort().entry(id);  // throws for unknown IDs
    if (m_config.twinImages && std::set<std::string>(patientIds.begin(), patientIds.end()).size() < 2)
        throw Error("NavigationEnv: twin images need two patients or more");
    m_patientIds = std::move(patientIds);
}

void NavigationEnv::setExtraStartShare(double share) {
    EnvConfig c = m_config;
    c.extraStartShare = share;
    c.validate();
    m_config = std::move(c);
}

std::string NavigationEnv::pickStartView() {
    // (No draw without extra views: the seed's episodes stay as they were.)
    const bool extra = !m_config.extraStartViews.empty() && m_rng.uniform() < m_config.extraStartShare;
    const auto& views = extra ? m_config.extraStartViews : m_config.startViews;
    return views[m_rng.below(views.size())];
}

EpisodeSpec NavigationEnv::sampleEpisode() {
    EpisodeSpec spec;
    spec.patientId = m_patientIds[m_rng.below(m_patientIds.size())];
    spec.startView = pickStartView();
    const PatientContextPtr ctx = m_bank->get(spec.patientId);
    auto it = ctx->viewStates.find(spec.startView);
    if (it == ctx->viewStates.end()) throw Error("NavigationEnv: unknown start view '" + spec.startView + "'");
    if (m_config.goalAtView) {
        spec.goal = it->second;
        spec.start = perturb(spec.goal, m_config.startPerturbation, ctx->limits, m_rng);
        return spec;
    }
    if (m_config.randomStartShare > 0 && m_rng.uniform() < m_config.randomStartShare) {
        spec.startView.clear();
        spec.start = randomReachable(*ctx);
    } else {
        spec.start = perturb(it->second, m_config.startPerturbation, ctx->limits, m_rng);
    }
    // (No draw when the mixture is off: the seed's episodes stay as they were.)
    const double mixture = m_config.crossViewGoalShare + m_config.randomGoalShare + m_config.templateGoalShare;
    const double u = mixture > 0 ? m_rng.uniform() : 1.0;
    if (u >= m_config.crossViewGoalShare + m_config.randomGoalShare && u < mixture) {
        templateGoal(spec, *ctx);
    } else if (u < m_config.crossViewGoalShare) {
        // Another start view of the same patient, one the episode can reach.
        std::vector<std::string> others;
        for (const auto& v : m_config.allStartViews())
            if (v != spec.startView && ctx->viewStates.count(v) && withinReach(spec.start, ctx->viewStates.at(v))) others.push_back(v);
        spec.goal = others.empty() ? perturb(spec.start, m_config.goalPerturbation, ctx->limits, m_rng)
                                   : ctx->viewStates.at(others[m_rng.below(others.size())]);
    } else if (u < m_config.crossViewGoalShare + m_config.randomGoalShare) {
        const auto held = ctx->viewStates.find("me_5ch");
        const std::optional<probe::ImagePlane> heldPlane =
            held == ctx->viewStates.end() ? std::nullopt : std::optional(ctx->kinematics->forward(held->second).plane);
        for (int k = 0; k < kMaxGoalDraws; ++k) {
            spec.goal = randomReachable(*ctx);
            if (!heldPlane) break;
            const probe::PoseError e = probe::poseError(ctx->kinematics->forward(spec.goal).plane, *heldPlane);
            if (e.positionMm > kHeldOutRadiusMm || e.angleDeg > kHeldOutAngleDeg) break;
        }
    } else {
        spec.goal = perturb(spec.start, m_config.goalPerturbation, ctx->limits, m_rng);
    }
    return spec;
}

std::vector<std::string> NavigationEnv::otherPatients(const std::string& patientId) const {
    std::vector<std::string> others;
    for (const auto& id : m_patientIds)
        if (id != patientId && std::find(others.begin(), others.end(), id) == others.end()) others.push_back(id);
    return others;
}

void NavigationEnv::templateGoal(EpisodeSpec& spec, const PatientContext& ctx) {
    const std::vector<std::string> others = otherPatients(spec.patientId);
    const std::string other = others.empty() ? std::string() : others[m_rng.below(others.size())];
    const PatientContextPtr twin = other.empty() ? nullptr : m_bank->get(other);
    std::vector<std::string> views;
    for (const auto& v : m_config.allStartViews())
        if (v != spec.startView && ctx.viewStates.count(v) && twin && twin->viewStates.count(v)) views.push_back(v);
    const uint64_t noiseSeed = m_rng.nextU64();
    if (views.empty()) {  // one patient, or no view in common: the seed's near goal
        spec.goal = perturb(spec.start, m_config.goalPerturbation, ctx.limits, m_rng);
        return;
    }
    const std::string& view = views[m_rng.below(views.size())];
    spec.goal = ctx.viewStates.at(view);
    spec.goalImagePatient = other;
    if (m_config.heartBeats()) {  // (from the phases' own stream: the episodes' draws stay a still heart's)
        Rng phases(noiseSeed ^ kPhaseSalt);
        spec.goalPhase = setOrRandomPhase(*twin, phases);
    }
    if (!m_render) return;
    const int side = m_config.observationSize;
    spec.goalImageOverride =
        twin->simulatorAt(spec.goalPhase).renderBmode(twin->kinematics->forward(twin->viewStates.at(view)).plane, side, side, noiseSeed);
}

void NavigationEnv::setEpisodeLength(int steps) {
    if (steps < m_neededLength || steps <= m_step)
        throw Error("NavigationEnv::setEpisodeLength: " + std::to_string(steps) + " steps is shorter than the episode needs (" +
                    std::to_string(std::max(m_neededLength, m_step + 1)) + ")");
    m_episodeLength = steps;
}

StepResult NavigationEnv::reset() { return reset(sampleEpisode()); }

StepResult NavigationEnv::reset(const EpisodeSpec& spec) {
    m_ctx = m_bank->get(spec.patientId);
    m_episode = spec;
    m_episode.start = m_ctx->limits.clamp(spec.start);
    m_episode.goal = m_ctx->limits.clamp(spec.goal);
    m_step = 0;
    m_neededLength = m_config.episodeLength;
    if (m_config.horizonFactor > 0) {
        const int moves = probe::expertPath(*m_ctx->kinematics, m_ctx->limits, m_episode.start, m_episode.goal, m_config.actionScale).moves();
        m_neededLength = std::max(m_neededLength, int(std::ceil(m_config.horizonFactor * moves)));
    }
    m_episodeLength = m_neededLength;
    const uint64_t goalSeed = m_rng.nextU64();
    m_phaseRng = Rng(goalSeed ^ kPhaseSalt);
    pickPhases(spec);
    if (m_config.twinImages) pickTwin(goalSeed);
    const Observation goal = observe(m_episode.goal, goalSeed, m_goalPhase, false);
    m_goalImage = spec.goalImageOverride.empty() ? goal.image : spec.goalImageOverride;
    m_goalPlane = goal.plane;
    TEE_CHECK(!m_render || (m_goalImage.rows == m_config.observationSize && m_goalImage.cols == m_config.observationSize));
    m_state = m_episode.start;
    return result(observe(m_state, m_rng.nextU64(), m_phase));
}

void NavigationEnv::pickPhases(const EpisodeSpec& spec) {
    m_phase = m_goalPhase = -1;
    if (m_config.heartBeats()) {
        m_phase = spec.phase >= 0 ? spec.phase : setOrRandomPhase(*m_ctx, m_phaseRng);
        m_goalPhase = spec.goalPhase >= 0 ? spec.goalPhase : setOrRandomPhase(*m_ctx, m_phaseRng);
    }
    m_episode.phase = m_phase;
    m_episode.goalPhase = m_goalPhase;
}

double NavigationEnv::setOrRandomPhase(const PatientContext& ctx, Rng& rng) const {
    const std::string& mode = m_config.cardiacPhase;
    if (!ctx.heart) throw Error("NavigationEnv: cardiac phase '" + mode + "' needs patients whose hearts beat (a bank with heart keyframes)");
    if (mode == "episode" || mode == "step") return rng.uniform();
    return ctx.heart->cycle().phaseOfText(mode);
}

StepResult NavigationEnv::step(const probe::DofVector& action) {
    TEE_CHECK(m_ctx != nullptr);
    m_state = probe::applyAction(m_state, action, m_config.actionScale, m_ctx->limits);
    ++m_step;
    if (m_config.cardiacPhase == "step") m_phase = m_phaseRng.uniform();
    return result(observe(m_state, m_rng.nextU64(), m_phase));
}

void NavigationEnv::pickTwin(uint64_t episodeSeed) {
    const std::vector<std::string> others = otherPatients(m_episode.patientId);
    TEE_CHECK(!others.empty());  // setPatients() requires two patients
    // Drawn from a seed the episode already has, so that twins take nothing from the
    // episode's random stream (and a resumed run picks the same twins).
    m_twinId = others[Rng(episodeSeed ^ kTwinNoiseSalt).below(others.size())];
    m_twinCtx = m_bank->get(m_twinId);
    // The reference view: the start view, else the start view nearest to the start (each
    // DOF in units of its start perturbation), among those both patients have.
    auto both = [&](const std::string& v) { return m_ctx->viewStates.count(v) && m_twinCtx->viewStates.count(v); };
    m_twinView = both(m_episode.startView) ? m_episode.startView : std::string();
    if (m_twinView.empty()) {
        const probe::ProbeState& s = m_episode.start;
        const Perturbation& scale = m_config.startPerturbation;
        double best = std::numeric_limits<double>::infinity();
        for (const auto& v : m_config.allStartViews()) {
            if (!both(v)) continue;
            const probe::ProbeState& a = m_ctx->viewStates.at(v);
            double d2 = 0;
            for (int d = 0; d < probe::kDof; ++d) {
                const double z = (s[d] - a[d]) / std::max(scale[d], 1.0);
                d2 += z * z;
            }
            if (d2 < best) best = d2, m_twinView = v;
        }
    }
    if (m_twinView.empty())
        throw Error("NavigationEnv: patients " + m_episode.patientId + " and " + m_twinId + " share no start view for twin images");
}

probe::ProbeState NavigationEnv::twinState(const probe::ProbeState& s) const {
    probe::ProbeState x = s;
    const probe::ProbeState &own = m_ctx->viewStates.at(m_twinView), &twin = m_twinCtx->viewStates.at(m_twinView);
    for (int d = 0; d < probe::kDof; ++d) x[d] += twin[d] - own[d];
    return m_twinCtx->limits.clamp(x);
}

Observation NavigationEnv::observe(const probe::ProbeState& s, uint64_t noiseSeed, double phase, bool withTwin) const {
    Observation o;
    o.state = s;
    o.plane = m_ctx->kinematics->forward(s).plane;
    if (!m_render) return o;
    const int side = m_config.observationSize;
    o.image = m_ctx->simulatorAt(phase).renderBmode(o.plane, side, side, noiseSeed);
    if (withTwin && m_config.twinImages) {
        o.twinPlane = m_twinCtx->kinematics->forward(twinState(s)).plane;
        o.twin = m_twinCtx->simulatorAt(phase).renderBmode(o.twinPlane, side, side, noiseSeed ^ kTwinNoiseSalt);
    }
    return o;
}

StepResult NavigationEnv::result(Observation obs) const {
    StepResult r;
    r.error = probe::poseError(obs.plane, m_goalPlane);
    r.observation = std::move(obs);
    r.step = m_step;
    r.reached = r.error.positionMm <= m_config.successPositionMm && r.error.angleDeg <= m_config.successAngleDeg;
    r.truncated = m_step >= m_episodeLength;
    r.expertAction = probe::expertAction(r.observation.state, m_episode.goal, m_config.actionScale);
    return r;
}

} // namespace teesim::env
