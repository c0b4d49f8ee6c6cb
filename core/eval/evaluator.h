#pragma once
// The seed paper's evaluation protocol (Amadou et al. 2024): on the test split, for each
// patient and goal, `runs` episodes from random starts (the goal view's pose perturbed as
// training starts are); final position (mm) and angle (deg)
// errors as mean +- std, per goal type and per view, for the trained policy and two trivial
// policies (stay still, uniformly random) on the same episodes.

#include "common/error.h"
#include "common/json_util.h"
#include "common/settings.h"
#include "env/navigation_env.h"
#include "eval/goal_confidence.h"
#include "probe/probe_state.h"

#include <array>
#include <functional>
#include <memory>
#include <optional>
#include <string>
#include <vector>

namespace teesim::eval {

// A policy: (observation, goal image) -> action in [-1, 1]^5.
using PolicyFn = std::function<probe::DofVector(const cv::Mat& observation, const cv::Mat& goal)>;
// A stateless policy acting for several episodes at once: their goal views, observations and
// goal images -> their actions, in order (one batched forward pass of a model).
using BatchPolicyFn = std::function<std::vector<probe::DofVector>(
    const std::vector<std::string>& goalViews, const std::vector<cv::Mat>& observations, const std::vector<cv::Mat>& goals)>;

// Episodes a batched policy steps in lockstep (consecutive episodes of the list).
constexpr int kLockstepEpisodes = 32;

// What the trainer's goal-confidence meter shows for an observation and its goal: the
// calibrated band of the critic's goal score (eval/goal_confidence.h), or that the policy is
// unsure (a score below the calibration's lowest kUnsureQuantile), in which case the guidance
// panel shows no arrows. (The trainer also calls the policy unsure when its suggestion keeps
// reversing; that needs the trainee's steps, not measured here.)
enum class MeterReading { None = -1, Far = 0, Closer = 1, AtGoal = 2, Unsure = 3 };
const char* meterName(MeterReading m);  // "", "far", "closer", "at the goal", "unsure"
using MeterFn = std::function<MeterReading(const cv::Mat& observation, const cv::Mat& goal)>;

struct NamedPolicy {
    std::string name;
    // Makes an independent instance for one episode towards `goalView`; an empty PolicyFn
    // means the policy has no model for that view (per-view baselines), and the episode is
    // left out of its rows.
    std::function<PolicyFn(uint64_t seed, const std::string& goalView)> make;
    // Acts without looking at the images (stay still, random): its episodes are stepped
    // without rendering, with the same poses and errors.
    bool blind = false;
    // Optional, for policies without per-episode state (the trained models): the same
    // actions as make()'s for many episodes at once. The evaluator then steps up to
    // kLockstepEpisodes episodes in lockstep, the environments on its worker threads and one
    // call per step for all of them (make() still says which views the policy covers).
    BatchPolicyFn batch;
    // Optional, for a calibrated model: its meter, read at every episode's first and last
    // observation (EpisodeRecord::startMeter / endMeter).
    MeterFn meter;
    // Optional, for a CRL model: what it reads at each episode's first observation
    // (EpisodeRecord::startReading; the data the trainer's unsure rule is fitted on). It sees
    // the episode's patient and probe state, for a forecast (eval/guidance_forecast.h).
    std::function<PolicyReading(const env::PatientContext& patient, const probe::ProbeState& state, const probe::ImagePlane& goalPlane,
                                const cv::Mat& observation, const cv::Mat& goal)>
        read;
    // Optional, in place of make()'s policy: one that also sees the episode's patient and probe
    // state (the trainer's pipeline renders as the window does and forecasts its guidance).
    // make() still says which views the policy covers.
    using StatePolicyFn = std::function<probe::DofVector(const env::PatientContext& patient, const probe::ProbeState& state,
                                                         const probe::ImagePlane& goalPlane, const cv::Mat& observation,
                                                         const cv::Mat& goal)>;
    std::function<StatePolicyFn(uint64_t seed, const std::string& goalView)> makeWithState;
    // The trainer's autopilot: the episode ends where it first reaches the goal (the probe
    // stops there), instead of running to the step limit.
    bool stopAtGoal = false;
    // Optional, in place of make()'s policy: one that knows the probe's state and the goal's pose
    // (the simulator's expert; it reads no image, so it is blind). make() still says which views
    // it covers.
    std::function<std::array<double, probe::kDof>(const probe::ProbeState& state, const probe::ProbeState& goalPose)> withPose;
};

struct EvalConfig {
    std::string cohort = "default";
    std::string split = "test";
    int maxPatients = 0;              // first N patients of the split (0 = all 140)
    int runs = 10;                    // episodes per patient and goal
    // Goal types: "patient" (ME 4CH, 2CH, LAX, AV SAX of the same patient), "5ch" (ME 5CH,
    // unseen as a training start), "template" (ME 2CH / 4CH images of a template patient),
    // "laa" (ME LAA; use with the LAA cohort), "cross" (view to view: start at one of
    // crossViews, slightly perturbed, the goal another one's image of the same patient; tabled
    // apart when the two views are of different groups, with kBetweenGroupsHorizon times the
    // expert's moves), "bookmarks" (every library view the patient has, starts around it),
    // "random" (a start around a cross view, the goal a random reachable pose, as long as
    // between groups).
    std::vector<std::string> goalTypes = {"patient", "5ch", "template"};
    std::vector<std::string> crossViews = {"me_4ch", "me_2ch", "me_lax", "me_av_sax"};  // "cross" starts and goals
    std::vector<std::string> crossGoalOnly = {"me_5ch"};  // "cross" goals never used as starts (unseen in training)
    int crossSteps = 64;              // episode length of "cross" episodes
    env::Perturbation crossStartPerturbation = {2, 3, 3, 3, 3};  // advance mm, then deg: uniform around the start view
    std::string templatePatient;      // template for "template" goals ("" = first validation patient)
    // "custom": the goals file's goals with a pose (curriculum::CustomGoals, saved in the
    // trainer), each on its own patient, `runs` episodes from starts around it; image-only
    // goals have no ground truth to measure and are left out (listed in `skippedGoals`).
    std::string goalFile;
    env::EnvConfig env;               // episode length, start perturbation, observation size
    usim::SimulatorConfig sim;        // renders the observations: the evaluated models' (rl::simulatorOfModel)
    int threads = 2;                  // episodes evaluated in parallel
    uint64_t seed = 2024;             // the same episodes for every policy
    void validate() const;
    // The fields but the per-DOF perturbation, the environment and the simulator, declared once
    // (common/settings.h); their keys are the evaluation journal's (a resumed evaluation must
    // match all but the resumable ones).
    static const settings::Table<EvalConfig>& fields();
};

struct EpisodeRecord {
    std::string policy, goalType, view, patient, startView;
    int run = 0;
    double positionMm = 0, angleDeg = 0;           // final errors
    double startPositionMm = 0, startAngleDeg = 0; // errors at the start
    bool reached = false;
    MeterReading startMeter = MeterReading::None, endMeter = MeterReading::None;  // the policy's meter, if it has one
    std::optional<PolicyReading> startReading;  // NamedPolicy::read at the first observation, if it has one
    // The step at which the episode first came within the success thresholds (0: at the start;
    // -1: never): where the trainer's autopilot would have stopped.
    int firstReachedStep = -1;
    bool everReached() const { return firstReachedStep >= 0; }
    // Whether the final probe state holds the goal's hand position: its omniplane within
    // kTaughtOmniplaneDeg and both flexions within kTaughtFlexDeg of the goal pose's (the same
    // image plane can be reached with odd hand positions). Unknown in journals of earlier builds.
    std::optional<bool> taughtWay;
    // The episode ended farther from the goal than it started, in position or in angle.
    bool harmed() const { return positionMm > startPositionMm || angleDeg > startAngleDeg; }
};
// View-to-view episodes between the view groups last this many times the expert's moves.
inline constexpr double kBetweenGroupsHorizon = 1.5;
bool betweenGroups(const std::string& startView, const std::string& goalView);
inline constexpr double kTaughtOmniplaneDeg = 15.0;
inline constexpr double kTaughtFlexDeg = 10.0;
bool heldTheTaughtWay(const probe::ProbeState& final, const probe::ProbeState& goal);

struct EvalResult {
    std::vector<EpisodeRecord> episodes;
    std::vector<std::string> skippedGoals;  // "custom" goals without a pose (not measurable)
    // Markdown tables: per goal type (rows = policies) and per view; for policies with a
    // meter, what it showed at the start and the end of the episodes, per goal type and view.
    std::string markdown() const;
    std::string csv() const;
    // Histograms of final position / angle errors per policy, for one goal type.
    void writePlots(const std::string& pathPrefix) const;
};

// The goal types evaluate() knows, and them as refusals list them ("patient, 5ch, ... or custom").
const std::vector<std::string>& goalTypeNames();
std::string goalTypeList();

// A goal type that cannot be evaluated on the chosen patients (none shows the views it needs).
struct GoalTypeError : Error {
    using Error::Error;
};

// Resumable evaluations. evaluate() appends every finished chunk of episodes (kLockstepEpisodes
// consecutive episodes, every policy) to the journal, a JSON-lines file; resumed, it takes the
// chunks already there instead of running them again and ends with the results of an
// evaluation that was never stopped. A journal torn by a kill loses only its last line.
struct EvalJournal {
    std::string path;
    Json identity;        // the caller's part of what must match to resume (e.g. the model files' checksums)
    bool resume = false;  // continue the journal at `path` (none there: start one)
};

// The journal's format: a header line {"format": kJournalFormat, "version", "identity"}, then
// one line per finished chunk.
inline constexpr const char* kJournalFormat = "tee-eval-journal";
inline constexpr int kJournalVersion = 1;

// A journal to resume that is another evaluation's (the message names the fields that differ).
struct JournalMismatchError : Error {
    using Error::Error;
};

// Throws JournalMismatchError when `journal` is resumed from another evaluation's journal,
// teesim::Error when the file is no journal.
EvalResult evaluate(const EvalConfig& config, const std::vector<NamedPolicy>& policies,
                    const std::function<void(const std::string&)>& progress = {}, const EvalJournal* journal = nullptr);

// The two trivial policies.
NamedPolicy stayStillPolicy();
NamedPolicy randomPolicy();
// The simulator's expert (probe::expertAction, the trainer's exact hint) on the episodes:
// the reference a policy that sees only images is measured against.
NamedPolicy expertPolicy(const probe::ActionScale& step);

} // namespace teesim::eval
