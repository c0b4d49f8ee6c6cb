#pragma once
// The goal-conditioned TEE navigation environment (docs/ARCHITECTURE.md §6).
//
// reset() picks a patient (from the configured list) and a start view, perturbs the view's
// probe state randomly, and perturbs it again for the goal pose. step(action) applies a
// 5-DOF action in [-1, 1]^5 and returns the new observation, the pose and the errors to the
// goal. Observations are square B-mode images of observationSize pixels.

#include "common/rng.h"
#include "common/settings.h"
#include "env/patient_bank.h"
#include "probe/kinematics.h"

#include <opencv2/core.hpp>

#include <array>
#include <string>
#include <vector>

namespace teesim::env {

// Half-widths of a uniform perturbation per DOF.
struct Perturbation : probe::DofFields<Perturbation> {
    static constexpr probe::DofVector kDefaults = {10.0, 15.0, 20.0, 15.0, 10.0};  // mm, then deg
};

// The fewest steps from one state to another (all DOFs move at once, each by at most its
// action scale per step).
int stepsBetween(const probe::ProbeState& from, const probe::ProbeState& to, const probe::ActionScale& scale);

// A random reachable pose: uniform over the box the patient's states of `views` span, widened by
// twice `widen` per DOF, clamped to the limits (views the patient lacks are skipped).
probe::ProbeState randomReachable(const PatientContext& ctx, const std::vector<std::string>& views, const Perturbation& widen, Rng& rng);

// s + U(-p, p) per DOF, clamped to the limits.
probe::ProbeState perturb(const probe::ProbeState& s, const Perturbation& p, const probe::ProbeLimits& limits, Rng& rng);

struct EnvConfig {
    // 64x64: the CRL critic's image encoder dominates CPU training cost and scales with the
    // pixel count; 64x64 keeps the heart's chambers and valves recognisable (the sector is
    // ~3 mm/pixel) while a 2-core learner still runs several updates per second.
    int observationSize = 64;
    int episodeLength = 50;                 // steps before truncation
    std::vector<std::string> startViews = {"me_4ch", "me_2ch", "me_lax", "me_av_sax"};  // never ME 5CH in training
    Perturbation startPerturbation;         // start = view state + U(-p, p)
    Perturbation goalPerturbation;          // goal = start + U(-p, p)
    probe::ActionScale actionScale;         // step per DOF for an action of +-1
    // Per-view agents (the SAC and RL-TEE baselines): the goal is the start view's own pose
    // and the start its perturbation by startPerturbation, as in the evaluation's episodes.
    bool goalAtView = false;
    // The goal mixture (goal-conditioned agents; the rest of the episodes are the seed's near
    // goals, a perturbation of the start): the share whose goal is another start view's pose of
    // the same patient (view-to-view navigation; only views the episode can reach from its
    // start, stepsBetween <= episodeLength, as start views from every station may be far apart),
    // and the share whose goal is a random
    // reachable pose (uniform over the box the start views span, widened by twice the start
    // perturbation). Random goals near the held-out ME 5CH are redrawn.
    double crossViewGoalShare = 0.0;
    double randomGoalShare = 0.0;
    // The share of episodes that start at a random reachable pose instead of near a start view.
    double randomStartShare = 0.0;
    // Starts at more stations without diluting the core ones: the share of the view-started
    // episodes that start around one of extraStartViews instead of one of startViews (with a
    // list, drawn every episode, so the random stream does not depend on the share: a
    // curriculum may change it during a run, NavigationEnv::setExtraStartShare). View-to-view
    // goals, random poses and twin reference views range over both lists.
    std::vector<std::string> extraStartViews;
    double extraStartShare = 0.0;
    // startViews, then extraStartViews.
    std::vector<std::string> allStartViews() const;
    // Twin images (for cross-patient goals in training): every observation also carries the
    // image of the episode's twin patient, another of the env's patients drawn per episode,
    // at the equivalent probe state: the twin's state of the episode's reference view plus
    // this state's offset from this patient's state of that view (the reference view is the
    // start view, or the start view nearest to a random start). At a library view the twin
    // image is the twin patient's own image of that view, as a Template goal shows it.
    bool twinImages = false;
    // The share of episodes whose goal is another start view (as crossViewGoalShare) shown as
    // another of the env's patients sees it (that patient's planned state of the view, rendered
    // there): a Template goal. The expert's label and the errors are still this patient's pose.
    double templateGoalShare = 0.0;
    // Episodes long enough for their manoeuvre: with a factor > 0 an episode lasts
    // max(episodeLength, ceil(horizonFactor x the simulator's expert's moves from its start to its
    // goal)) steps (NavigationEnv::neededLength; a trainer may lengthen it further to keep its
    // environments in step), and every start view is a reachable goal. 0: episodeLength steps.
    double horizonFactor = 0.0;
    // The heart's phase in the images (anatomy version 3): "still" (the static end-diastolic
    // patient, as before the heart beat), "episode" (a random phase per episode, the goal image
    // at a phase of its own), "step" (a random phase at every step, the goal's per episode), or
    // one phase for every image: "ed", "es" or a number in [0, 1) (evaluation at a set phase).
    // Random phases are uniform in time. Other than "still", the bank's patients beat
    // (PatientBank's heartKeyframes: heartKeyframes here).
    std::string cardiacPhase = "still";
    int heartKeyframes = usim::kDefaultHeartKeyframes;
    bool heartBeats() const { return cardiacPhase != "still"; }
    double successPositionMm = probe::kReachedPositionMm;  // "reached" thresholds, reported in StepResult
    double successAngleDeg = probe::kReachedAngleDeg;
    // The table's ranges and the rules between fields; errors name `context` and the JSON key (a
    // run config's "env" object).
    void validate(const std::string& context = "EnvConfig") const;
    // The fields of a run config's "env" object, declared once (common/settings.h), but the three
    // per-DOF arrays (start_perturbation, goal_perturbation, action_scale: five numbers each,
    // which rl::TrainConfig reads and writes) and observationSize (the agent's observation_size).
    static const settings::Table<EnvConfig>& fields();
};

struct Observation {
    cv::Mat image;              // CV_8UC1, observationSize^2
    cv::Mat twin;               // the twin patient's image at the equivalent state (EnvConfig::twinImages), else empty
    probe::ImagePlane twinPlane; // its plane in the twin patient (with the twin image)
    probe::ProbeState state;
    probe::ImagePlane plane;
};

struct StepResult {
    Observation observation;
    probe::PoseError error;     // to the goal pose
    int step = 0;               // steps taken in this episode
    bool reached = false;       // within the success thresholds
    bool truncated = false;     // episode length reached
    // The simulator's expert's action from this state towards the episode's goal pose
    // (probe::expertAction at the env's action scale, each DOF in [-1, 1]): the imitation label.
    probe::DofVector expertAction{};
};

struct EpisodeSpec {
    std::string patientId;
    std::string startView;
    probe::ProbeState start;
    probe::ProbeState goal;
    // Optional goal image shown instead of this patient's image at `goal` (Template goals:
    // the view as seen in another patient); errors are still measured against `goal`.
    cv::Mat goalImageOverride;
    std::string goalImagePatient;  // whose image the override is (a Template goal's patient), or ""
    // The cardiac phases of the observations (in "step" mode the first's) and of the goal image;
    // negative: the env's EnvConfig::cardiacPhase decides (reset draws random ones).
    double phase = -1, goalPhase = -1;
};

class NavigationEnv {
public:
    NavigationEnv(std::shared_ptr<const PatientBank> bank, std::vector<std::string> patientIds, EnvConfig config,
                  uint64_t seed);

    // A random episode: patient, start view, start and goal perturbations.
    StepResult reset();
    // A given episode (evaluation, tests).
    StepResult reset(const EpisodeSpec& spec);
    StepResult step(const probe::DofVector& action);

    const EpisodeSpec& episode() const { return m_episode; }
    // The current episode's length in steps (EnvConfig::horizonFactor), and a longer one for it
    // (a trainer keeping its environments' episodes in step); throws teesim::Error below the
    // needed length or at or below the steps taken.
    int episodeLength() const { return m_episodeLength; }
    int neededLength() const { return m_neededLength; }
    void setEpisodeLength(int steps);
    const cv::Mat& goalImage() const { return m_goalImage; }
    // The cardiac phase of the current observation (-1 for a still heart).
    double phase() const { return m_phase; }
    const probe::ImagePlane& goalPlane() const { return m_goalPlane; }
    const EnvConfig& config() const { return m_config; }
    const PatientContext& context() const { return *m_ctx; }
    // The episode's twin patient ("" without EnvConfig::twinImages) and reference view.
    const std::string& twinPatient() const { return m_twinId; }
    const std::string& twinReferenceView() const { return m_twinView; }
    // Samples an episode without starting it (same distribution as reset()).
    EpisodeSpec sampleEpisode();
    // The patients later episodes draw from (patient rotation in long runs); the current
    // episode keeps its patient. Throws teesim::Error for an empty list or an unknown ID.
    void setPatients(std::vector<std::string> patientIds);
    const std::vector<std::string>& patients() const { return m_patientIds; }
    // The share of later episodes that start around an extra start view (a curriculum's
    // step); throws teesim::Error outside [0, 1].
    void setExtraStartShare(double share);

    // Off: observations and goal images are not rendered (left empty), for policies that do
    // not look at them (evaluation's stay-still and random rows); states, planes, errors and
    // the random stream are the same as with rendering.
    void setRendering(bool on) { m_render = on; }

    Rng::State rngState() const { return m_rng.state(); }
    void setRngState(const Rng::State& s) { m_rng.setState(s); }

private:
    std::string pickStartView();
    probe::ProbeState randomReachable(const PatientContext& ctx);
    void templateGoal(EpisodeSpec& spec, const PatientContext& ctx);
    // The env's patients but `patientId`, each once, in list order.
    std::vector<std::string> otherPatients(const std::string& patientId) const;
    bool withinReach(const probe::ProbeState& from, const probe::ProbeState& to) const;
    void pickTwin(uint64_t episodeSeed);
    probe::ProbeState twinState(const probe::ProbeState& s) const;
    Observation observe(const probe::ProbeState& s, uint64_t noiseSeed, double phase, bool withTwin = true) const;
    // The episode's phases: the spec's, else drawn or set by EnvConfig::cardiacPhase (-1: still).
    void pickPhases(const EpisodeSpec& spec);
    // A phase for an image of `ctx`: EnvConfig::cardiacPhase's set phase, or a random one from `rng`.
    double setOrRandomPhase(const PatientContext& ctx, Rng& rng) const;
    StepResult result(Observation obs) const;

    std::shared_ptr<const PatientBank> m_bank;
    std::vector<std::string> m_patientIds;
    EnvConfig m_config;
    Rng m_rng;
    PatientContextPtr m_ctx;
    PatientContextPtr m_twinCtx;  // with EnvConfig::twinImages
    std::string m_twinId, m_twinView;
    EpisodeSpec m_episode;
    probe::ProbeState m_state;
    cv::Mat m_goalImage;
    probe::ImagePlane m_goalPlane;
    int m_step = 0;
    int m_episodeLength = 0, m_neededLength = 0;
    uint64_t m_frame = 0;
    bool m_render = true;
    double m_phase = -1, m_goalPhase = -1;
    Rng m_phaseRng{0};  // the episode's random phases
};

} // namespace teesim::env
