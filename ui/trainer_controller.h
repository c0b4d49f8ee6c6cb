#pragma once
// The trainer without its widgets (docs/ARCHITECTURE.md §5): the patient shown and its template,
// the probe's state, the goal, the free attempt and the session's attempts, the guidance (what
// the panel shows, its gating and stability, the autopilot's next step), a curriculum task from
// its start to its stored score, and the replay of a stored attempt. It is synchronous and needs
// no display: the window loads patients, renders and reads the policy on workers and hands the
// results here, then paints what this says; the tests drive it directly.

#include "curriculum/curriculum.h"
#include "env/patient_bank.h"
#include "eval/goal_confidence.h"
#include "eval/guidance_choice.h"
#include "eval/guidance_forecast.h"
#include "eval/trainer_guidance.h"
#include "probe/probe_state.h"
#include "progress/progress_db.h"
#include "rl/policy.h"

#include <QString>

#include <array>
#include <functional>
#include <memory>
#include <optional>
#include <string>
#include <vector>

namespace teesim::ui {

// One attempt of a training session: from picking a goal to reaching it (or giving up).
struct Attempt {
    QString patient, goal;
    double seconds = 0;        // time to goal (or until abandoned)
    double pathMm = 0;         // distance travelled by the transducer
    int moves = 0;             // probe moves (keys, sliders, autopilot steps)
    double finalPositionMm = 0, finalAngleDeg = 0;
    bool reached = false;
    bool autopilot = false;    // the autopilot moved the probe during the attempt
};

// A session's attempts as .csv (one row each) or .json ("tee-training-session"), written
// atomically: a kill mid-write leaves the previous file.
void writeSessionFile(const QString& path, const std::vector<Attempt>& attempts);

// A saved goal's id: its name behind kCustomGoalPrefix (its image is this patient's own).
inline constexpr const char* kCustomGoalPrefix = "goal:";
inline bool isCustomGoalId(const std::string& id) { return id.rfind(kCustomGoalPrefix, 0) == 0; }

// A curriculum task's standing for the panel's trainee.
struct TaskStanding {
    int attempts = 0;
    bool passedPractice = false;
    bool passedAssessment = false;
    double bestPositionMm = 0, bestAngleDeg = 0;  // of the best attempt (curriculum::betterScore; when attempts > 0)
};

// What the guidance panel shows.
struct PanelGuidance {
    enum class Kind { Message, Arrows, HoldStill, Unsure };
    Kind kind = Kind::Message;
    std::array<double, probe::kDof> action{};  // the arrows (Arrows only)
    std::string text;                          // Arrows: their source ("policy", "exact hint"); else the message
    std::optional<eval::GoalBand> band;        // the goal-confidence meter; a Message leaves the meter as it was
};

// A policy reading asked for in one guidance epoch, of one probe state.
struct GuidanceReading {
    rl::GuidancePolicy::Guidance reading;
    int epoch = 0;
    probe::ProbeState state;
    std::shared_ptr<const eval::GuidanceForecast> forecast;  // the forecast the reading's score comes from, if any
};

// The autopilot's next step: a move along the guidance, a wait for the next reading, or a stop
// with the reason.
struct AutopilotStep {
    enum class Kind { Move, Wait, Stop };
    Kind kind = Kind::Stop;
    probe::ProbeState next;
    std::string why;
};

// A finished curriculum task: the stored record (id 0 when not saved), its error to the expert
// pose, the line the task bar shows and, when the database refused it, why.
struct TaskOutcome {
    progress::AttemptRecord record;
    probe::PoseError error;
    std::string text;
    std::string saveFailure;
};

// A replay's moment: the probe then, the guidance as it was shown, and the timeline's caption.
struct ReplayMoment {
    probe::ProbeState state;
    PanelGuidance guidance;
    std::string caption;
};

class TrainerController {
public:
    using Clock = std::function<double()>;  // seconds
    TrainerController();                    // timed by a steady clock
    void setClock(Clock secondsNow) { m_clock = std::move(secondsNow); }
    double now() const { return m_clock(); }

    // --- The patient and the template
    // A patient shown: the free attempt ends, the goal is cleared, a reading in flight is
    // dropped, and the probe starts at ME 4CH (or the first view the patient has).
    void setPatient(env::PatientContextPtr ctx, std::string name);
    const env::PatientContextPtr& patient() const { return m_ctx; }
    const std::string& patientId() const { return m_patientId; }
    // The template patient whose images show the library goals (null and "": this patient's own).
    void setTemplate(env::PatientContextPtr ctx, std::string id);
    const env::PatientContextPtr& templatePatient() const { return m_templateCtx; }
    const std::string& templateId() const { return m_templateId; }

    // --- The probe
    const probe::ProbeState& state() const { return m_state; }
    const probe::ActionScale& step() const { return m_step; }
    // Clamped to the patient's limits; a change counts as a move of the attempt and is recorded
    // in a running task. `inputDof`: the DOF of a trainee's key or slider (-1 otherwise).
    // Returns the state set. Without a patient nothing changes.
    const probe::ProbeState& setState(const probe::ProbeState& s, int inputDof = -1);
    probe::ProbeState moved(const std::array<double, probe::kDof>& action) const;
    // A render started or coalesced (`pending`: the latest state is still to be rendered).
    void setRenderPending(bool pending) { m_renderPending = pending; }
    // A live frame shown, of state s: the attempt's path and the errors are of it.
    void frameShown(const probe::ProbeState& s, const probe::ImagePlane& plane);
    int framesShown() const { return m_framesShown; }
    // The frame shown is of the probe's state now (true without a patient).
    bool showsCurrentState() const { return !m_ctx || (m_shownState && *m_shownState == m_state && !m_renderPending); }

    // --- The goal
    // Why a library view cannot be the goal on this patient (and template); "" when it can.
    std::string goalUnavailable(const std::string& viewId) const;
    // No goal: the free attempt ends and the guidance forgets what it saw.
    void clearGoal();
    // A goal with a pose (a library view, a saved pose): outside tasks and replays a free attempt
    // starts; the guidance starts anew.
    void setPoseGoal(const std::string& goalId, const probe::ProbeState& pose);
    // An image-only goal (no ground-truth pose: the errors are hidden).
    void setImageGoal(const std::string& goalId, const cv::Mat& image);
    bool hasGoal() const { return m_goalState.has_value() || !m_goalImageOnly.empty(); }
    bool goalIsImageOnly() const { return !m_goalImageOnly.empty(); }
    const std::string& goalId() const { return m_goalId; }
    const std::optional<probe::ProbeState>& goalPose() const { return m_goalState; }
    const std::optional<probe::ImagePlane>& goalPlane() const { return m_goalPlane; }
    // Whose image shows the goal (the template's for a library view when there is one), and the
    // state it shows it from.
    env::PatientContextPtr goalImageContext(const std::string& goalId) const;
    probe::ProbeState goalImageState(const std::string& goalId, const probe::ProbeState& pose) const;
    // The goal image the policy reads (rendered once per goal and size).
    cv::Mat goalObservation(int side) const;

    // --- The errors and the attempts
    struct Errors {
        std::string text;          // the errors line
        bool taskReached = false;  // a practice task's goal is reached: the caller ends the task
    };
    // The errors of the frame shown. A goal reached on a frame of the current state ends the
    // free attempt (reached).
    Errors updateErrors();
    const probe::PoseError& lastError() const { return m_lastError; }
    // Ends the free attempt: stored unless it was left untouched without reaching the goal.
    void finishAttempt(bool reached);
    const std::optional<Attempt>& attempt() const { return m_attempt; }
    const std::vector<Attempt>& attempts() const { return m_attempts; }

    // --- The guidance
    void setPolicy(std::shared_ptr<rl::GuidancePolicy> policy, std::optional<eval::GoalConfidence> calibration);
    void clearPolicy();
    const std::shared_ptr<rl::GuidancePolicy>& policy() const { return m_agent; }
    const std::optional<eval::GoalConfidence>& calibration() const { return m_confidence; }
    // The hybrid needs a calibration; without one the critic search is used. Returns the mode set.
    eval::GuidanceMode setGuidanceMode(eval::GuidanceMode mode);
    eval::GuidanceMode guidanceMode() const { return m_guideMode; }
    void setExactHint(bool on);  // refused while the task hides the guidance
    bool exactHint() const { return m_exactHint; }
    // A change that alters the guidance: a reading in flight is dropped, the stability and the
    // forecast are forgotten. Returns whether a policy reading follows (the panel says "computing").
    bool invalidateGuidance();
    // What the panel shows now without a policy reading (no goal, hidden, the exact hint, no
    // model), already shown; none: a policy reading is needed (readingJob).
    std::optional<PanelGuidance> immediateGuidance();
    // The reading of the probe's state now, to run on a worker (thread-safe: it holds copies).
    std::function<GuidanceReading()> readingJob() const;
    // A reading delivered: none when it is of an earlier epoch (dropped) or no longer wanted;
    // else what the panel shows, already shown. `current`: whether it was of this epoch.
    std::optional<PanelGuidance> acceptReading(const GuidanceReading& r, bool* current = nullptr);
    // What the panel shows from now on (recorded in a running task).
    void show(const PanelGuidance& g);
    const PanelGuidance& shown() const { return m_shown; }
    const std::optional<eval::GoalBand>& shownBand() const { return m_shownBand; }
    int guidanceUpdates() const { return m_guidanceUpdates; }
    const std::optional<env::PolicyReading>& lastReading() const { return m_lastReading; }
    bool guidanceHidden() const { return m_guidanceHidden; }
    // The validation reached share of the goal when the model's calibration says its guidance
    // is not available for it (under eval::kGuidanceAvailableShare); none otherwise.
    std::optional<double> unreachedGoalShare() const;
    bool errorsHidden() const { return m_errorsHidden; }

    // --- The autopilot: one step along the shown guidance per tick; it stops at the goal (an
    // image-only goal: where the meter says "at the goal"), after the step limit, or when the
    // guidance gives it no move, saying why.
    void setAutopilot(bool on);  // refused while the task hides the guidance
    bool autopilot() const { return m_autopilot; }
    void setAutopilotStepLimit(int steps) { m_autoLimit = steps; }
    int autopilotStepLimit() const { return m_autoLimit; }
    // `busy`: a render or a reading is in flight.
    AutopilotStep autopilotStep(bool busy);

    // --- The progress database (none: practice works, attempts stay in this session)
    // Opens it; throws progress::ProgressDbError (the caller offers a fresh one for a damaged file).
    void openProgressDb(const std::string& path);
    void closeProgressDb();
    progress::ProgressDb* progressDb() const { return m_db.get(); }
    void endSession();  // the database session of the tasks (a new one with the next task)
    // The echo machine's knobs now (usim::knobs::record): a task's attempt stores those it ended with.
    void setImagingRecord(Json record) { m_imagingRecord = std::move(record); }
    const Json& imagingRecord() const { return m_imagingRecord; }
    // The panel's standings: each task's attempts and best score for the trainee (from the
    // database, else this session's unsaved attempts). `error`: the database's failure.
    std::vector<TaskStanding> standings(const curriculum::Curriculum& c, const std::string& trainee, std::string* error) const;

    // --- A curriculum task: asked for (its patient and template still to be shown), begun,
    // ended (submitted, reached in practice, timed out or abandoned), scored and stored.
    // Refuses ("" when it starts) a bad index, a second task, a task during a replay, or no
    // trainee when there is a database.
    std::string requestTask(const curriculum::Curriculum& c, int index, bool assessment, const std::string& trainee);
    const curriculum::CurriculumTask* task() const;
    bool taskPending() const { return m_task.has_value(); }
    bool taskRunning() const { return m_task && m_task->started; }
    bool taskIsAssessment() const { return m_task && m_task->assessment; }
    // The start pose once the task's patient and template are shown; sets what the mode hides.
    // None, with the reason, when the patient cannot show the goal or the start view (the task
    // is dropped).
    std::optional<probe::ProbeState> taskStart(std::string* error);
    // Begins the attempt's record (after the start pose and the goal are set).
    void beginTask();
    void dropTask();            // a task asked for and not begun
    void restoreAfterTask();    // the guidance and the errors shown again
    // Seconds left of a running task's time limit.
    double taskSecondsLeft() const;
    TaskOutcome endTask(curriculum::AttemptEnd end);
    const std::optional<progress::AttemptRecord>& lastTaskAttempt() const { return m_lastTaskAttempt; }

    // --- The replay of a stored attempt
    void requestReplay(progress::AttemptRecord record);
    const progress::AttemptRecord* replayRecord() const { return m_replay ? &m_replay->record : nullptr; }
    // Once its patient and template are shown (no exact hint in a replay); then, after the goal
    // view is chosen, the errors are measured against the pose stored with the attempt.
    void beginReplay();
    void useRecordedGoal();
    bool replaying() const { return m_replay && m_replay->started; }
    int replayMoments() const { return m_replay ? int(m_replay->record.trajectory.size()) : 0; }
    int replayIndex() const { return m_replay ? m_replay->index : -1; }
    // Moment `index` (clamped): the probe set to it, its guidance shown (already shown here).
    ReplayMoment setReplayMoment(int index);
    // The moment at `seconds` into the attempt, from the current one on.
    int replayMomentAt(double seconds) const;
    void stopReplay();

private:
    void recordInput(const probe::ProbeState& before, const probe::ProbeState& after, int inputDof);
    void recordGuidance(const std::optional<std::array<double, probe::kDof>>& g);
    PanelGuidance panelFor(const eval::ShownGuidance& shown, const std::string& source, const env::PolicyReading* reading) const;
    std::optional<PanelGuidance> hiddenOrUnusableGuidance() const;
    // The goal's keys in the model's validation reach table (eval/goal_reach.h), and the reached
    // share of the first one below eval::kGuidanceAvailableShare (none: guidance is offered).
    std::vector<std::string> goalReachKeys() const;
    int64_t sessionFor(const curriculum::Curriculum& c, bool assessment, const std::string& trainee);
    void storeTaskAttempt(TaskOutcome& out, const curriculum::Curriculum& c, bool assessment, const std::string& trainee);

    Clock m_clock;
    env::PatientContextPtr m_ctx, m_templateCtx;
    std::string m_patientId, m_templateId;
    probe::ProbeState m_state;
    probe::ActionScale m_step;
    bool m_renderPending = false;
    int m_framesShown = 0;
    probe::ImagePlane m_livePlane;
    std::optional<probe::ProbeState> m_shownState;  // the state of the live frame shown
    std::optional<Vec3> m_lastOrigin;               // the transducer's position in the last frame shown

    std::string m_goalId;
    std::optional<probe::ProbeState> m_goalState;
    std::optional<probe::ImagePlane> m_goalPlane;
    cv::Mat m_goalImageOnly;  // an image-only goal's image (grey, its own size); empty otherwise
    struct GoalObservationCache {
        env::PatientContextPtr ctx;
        probe::ProbeState state;
        int side = 0;
        cv::Mat image;
    };
    mutable GoalObservationCache m_goalObservationCache;
    probe::PoseError m_lastError;
    std::optional<Attempt> m_attempt;
    double m_attemptStartS = 0;
    std::vector<Attempt> m_attempts;

    std::shared_ptr<rl::GuidancePolicy> m_agent;
    std::optional<eval::GoalConfidence> m_confidence;
    eval::TrainerGuidance m_pipeline;
    eval::GuidanceMode m_guideMode = eval::GuidanceMode::Search;
    bool m_exactHint = false;
    int m_guidanceEpoch = 0;  // bumped by every change that alters the guidance
    int m_guidanceUpdates = 0;
    std::shared_ptr<const eval::GuidanceForecast> m_forecast;  // this epoch's last forecast
    std::optional<env::PolicyReading> m_lastReading;           // the policy's last reading shown
    PanelGuidance m_shown;
    std::optional<eval::GoalBand> m_shownBand;
    bool m_guidanceHidden = false, m_errorsHidden = false;
    bool m_autopilot = false;
    int m_autoSteps = 0, m_autoLimit = 300;

    std::unique_ptr<progress::ProgressDb> m_db;
    Json m_imagingRecord = Json::object();
    int64_t m_sessionId = 0;
    std::string m_sessionKey;  // trainee, curriculum and mode of m_sessionId
    struct RunningTask {
        curriculum::Curriculum curriculum;
        int index = 0;
        bool assessment = false;
        std::string trainee;
        bool started = false;  // its patient and template are shown
        double startS = 0;
        progress::AttemptRecord record;
        std::optional<std::array<double, probe::kDof>> lastGuidance;
    };
    std::optional<RunningTask> m_task;
    std::optional<progress::AttemptRecord> m_lastTaskAttempt;
    std::vector<std::pair<std::string, progress::AttemptRecord>> m_unsavedAttempts;  // (trainee, attempt) not stored
    struct Replay {
        progress::AttemptRecord record;
        bool started = false;
        int index = 0;
    };
    std::optional<Replay> m_replay;
};

} // namespace teesim::ui
