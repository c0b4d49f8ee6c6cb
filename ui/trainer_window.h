#pragma once
// The trainer's main window: the live simulated TEE image beside the goal image, probe
// controls for the five degrees of freedom (sliders and keyboard), goal views, the errors to
// the goal, and a teaching overlay that names the structures. Simulation runs on a worker
// thread; the GUI thread only paints.

#include "anatomy/segmentation_import.h"
#include "env/patient_bank.h"
#include "eval/goal_confidence.h"
#include "eval/guidance_choice.h"
#include "eval/guidance_forecast.h"
#include "eval/trainer_guidance.h"
#include "probe/probe_state.h"
#include "progress/progress_db.h"
#include "rl/policy.h"
#include "ui/trainer_controller.h"
#include "curriculum/curriculum.h"
#include "curriculum/custom_goals.h"

#include <QElapsedTimer>
#include <QPointF>
#include <QFutureWatcher>
#include <QThreadPool>
#include <QMainWindow>
#include <QTimer>

#include <array>
#include <deque>
#include <functional>
#include <memory>
#include <optional>
#include <vector>

class QCheckBox;
class QComboBox;
class QFormLayout;
class QLabel;
class QLineEdit;
class QPushButton;
class QSlider;
class QTableWidget;


class QToolButton;

namespace teesim::usim {
class BeatingHeart;
class Simulator;
} // namespace teesim::usim

namespace teesim::ui {

class AnatomyView;
class EcgStrip;
class MmodeStrip;
class CurriculumPanel;
class GuidanceView;
class ReplayBar;
class SectorView;
class TaskBar;

struct RenderedFrame {
    QImage image;
    probe::ImagePlane plane;
    probe::ProbeState state;
    double mmPerPixel = 1;
    double depthMm = 140;  // the sector's depth
    double apexYPx = 0;    // the sector apex's image row
    double phase = 0;      // the cardiac phase shown (0: end-diastole, and a still heart)
    int imagingGeneration = 0;  // the machine's knobs it was rendered with (TrainerWindow's count of their changes)
};

class TrainerWindow : public QMainWindow {
    Q_OBJECT
public:
    explicit TrainerWindow(std::shared_ptr<const env::PatientBank> bank, const std::string& patientId,
                           QWidget* parent = nullptr);
    ~TrainerWindow() override;

    bool patientReady() const { return m_c.patient() != nullptr; }
    const probe::ProbeState& state() const { return m_c.state(); }
    void setState(const probe::ProbeState& s);
    // Frames shown so far in the live view (a test hook: each finished render counts).
    int framesShown() const { return m_c.framesShown(); }
    // The live frame shown is of the probe's current state (no render in flight); true
    // without a patient. Errors and the goal check count only then.
    bool showsCurrentState() const { return m_c.showsCurrentState(); }

    // The beating heart (trainer_cine.cpp). Once the patient's keyframes are built (in the
    // background, after the patient shows) the live image plays the loop at the heart rate with
    // the ECG strip under it. Space freezes it; frozen, Left / Right step through the frames of
    // the last seconds; Space, or moving the probe, returns to live.
    bool heartBeating() const;            // the loop plays (or is frozen)
    void setHeartBeats(bool on);          // the "Beating heart" box: off shows end-diastole
    bool frozen() const { return m_frozen; }
    void setFrozen(bool frozen);
    void stepCine(int frames);            // frozen: that many kept frames later (+) or earlier (-)
    int cineFrameCount() const { return int(m_cine.size()); }
    int cineIndex() const { return m_cineIndex; }
    qint64 cineSpanMs() const { return m_cine.empty() ? 0 : m_cine.back().shownMs - m_cine.front().shownMs; }
    double heartCycleS() const;           // the beating heart's cycle length; 0 before it is built
    // Stores the last heart cycle of the loop (frozen: up to the frame shown) as an animated PNG
    // in clipsDir(), at the frames' own timing (key P); its path, or empty (the status bar says why).
    QString storeLoop();
    struct Clip {
        QString path;
        int frames = 0, frameMs = 0;
    };
    const Clip& lastClip() const { return m_lastClip; }
    static QString clipsDir();  // <user data>/clips
    double cardiacPhase() const;          // the phase of the live image on screen
    double ecgMarkerPhase() const;
    QString heartStillReason() const;  // what the ECG strip says while the heart does not beat
    // The echo machine's knobs (trainer_imaging.cpp): the live image's depth, sector width,
    // transmit frequency, gain, dynamic range and TGC pots, over the bank's simulator settings
    // (the Imaging tab; keys PageUp/PageDown depth, Up/Down gain, comma/period sector width,
    // [ / ] dynamic range, T transmit frequency; K the distance calipers on the live image; M
    // the M-mode display, its cursor through the point clicked on the live image). The
    // guidance's observations keep the model's settings.
    // A task's attempt stores them. Throws teesim::Error for knobs outside the machine's ranges.
    const usim::SimulatorConfig& imaging() const { return m_imaging; }
    void setImaging(const usim::SimulatorConfig& config);
    QString imagingHeader() const;  // as the live image's header shows them
    // The live image on screen was rendered with the knobs as they are now.
    bool showsCurrentImaging() const { return m_shownImagingGeneration == m_imagingGeneration; }
    void setMmode(bool on);
    bool mmodeOn() const;
    // The goal image as a loop (the goal pose at the live image's phase, on the shown patient's
    // beating heart) or frozen at end-diastole; a Template goal's image stays frozen (its
    // patient's heart is not built).
    void setGoalLoops(bool on);
    bool goalLoops() const;                      // the box
    int goalLoopFrames() const { return int(m_goalLoop.frames.size()); }  // 0: the goal image is frozen
    // The biplane EF (trainer_measure.cpp): the LV traced (L, the Trace box) on ME 4CH and ME 2CH,
    // each at end-diastole and end-systole, each trace stored in its slot; with all four the
    // volumes by the method of discs and the EF; with the 4CH pair only, the single-plane ones.
    enum class EfSlot { FourChamberEd, FourChamberEs, TwoChamberEd, TwoChamberEs };
    static constexpr int kEfSlots = 4;
    bool storeEfTrace(EfSlot slot);  // the live image's finished trace; false without one
    void clearEfTraces();
    struct EfResult {
        double endDiastolicMl = 0, endSystolicMl = 0, ejectionFractionPercent = 0;
        bool biplane = false;  // false: the 4CH pair alone
    };
    std::optional<EfResult> efResult() const;
    const QImage& liveImage() const;
    const QImage& goalImage() const;
    QString errorText() const;
    void selectGoal(const QString& viewId);  // "" = no goal; "goal:NAME" = a saved goal (customGoalId)

    // Goals of one's own (curriculum::CustomGoals in progress::defaultGoalsPath(), JSON with PNGs
    // beside it), listed in the goal menu under "Saved goals": pose goals of this patient and
    // every image-only goal.
    // "Save as goal": the current pose and image on this patient, named. Refused (false, with
    // the reason) for an empty or taken name, or when the goals file could not be read (it is
    // never overwritten then).
    bool saveCurrentAsGoal(const QString& name, QString* error = nullptr);
    // "Goal image from file…": any image (another patient's frame, a screenshot) as an
    // image-only goal, stored and selected: guidance and the confidence meter work, errors are
    // hidden ("no ground-truth pose"). An unreadable, too small or blank file is refused with
    // the reason (a dialog in the window) and the current goal stays.
    bool openGoalImage(const QString& path, QString* error = nullptr);
    // A saved goal's entry in the goal menu: its name behind kCustomGoalPrefix.
    static constexpr const char* kCustomGoalPrefix = ui::kCustomGoalPrefix;
    static QString customGoalId(const QString& name) { return QString::fromLatin1(kCustomGoalPrefix) + name; }
    static bool isCustomGoalId(const QString& id) { return ui::isCustomGoalId(id.toStdString()); }
    static QString customGoalName(const QString& id) { return id.mid(int(std::char_traits<char>::length(kCustomGoalPrefix))); }
    QStringList customGoalNames() const;  // in the goal menu now
    bool goalIsImageOnly() const { return m_c.goalIsImageOnly(); }
    // Template goals: the goal image shows the view in another (template) patient; the errors
    // are measured against this patient's own pose for the view. "" = this patient's images.
    // The template is generated on a worker thread; its image follows when it is ready.
    void setTemplatePatient(const QString& id);
    QString templatePatient() const { return QString::fromStdString(m_c.templateId()); }
    void setTeachingOverlay(bool on);

    // Loads the guidance policy (a tee-cli train model file). On failure returns false with
    // the reason and keeps working without guidance (manual training).
    bool loadPolicy(const QString& path, QString* error = nullptr);
    // The same from a model file already read (tee-trainer reads it once, for its simulator too).
    bool usePolicy(const rl::ModelFile& file, QString* error = nullptr);
    // The shipped policy (models/crl-ba.teemodel); without it the window says so and runs
    // manual training. Returns whether a policy was loaded. `preread`: that file, already read.
    bool loadShippedPolicy(const rl::ModelFile* preread = nullptr);
    bool hasPolicy() const { return m_c.policy() != nullptr; }
    // "Exact hint": guidance computed from the known goal pose (a teaching aid, not the policy).
    void setExactHint(bool on);
    // How the model guides: the move its critic scores best among holding still and
    // single-DOF moves (critic search, one instruction at a time), the actor's 5-DOF action,
    // or their hybrid (the search where the calibrated goal score says "at the goal", the
    // actor elsewhere; needs a calibrated model, else the search). A loaded model starts with
    // the guidance its calibration chose (models/README.md), else the critic search.
    void setGuidanceMode(eval::GuidanceMode mode);
    eval::GuidanceMode guidanceMode() const { return m_c.guidanceMode(); }
    void setAutopilot(bool on);
    // The autopilot stops at the goal or after this many steps (default 300).
    void setAutopilotStepLimit(int steps) { m_c.setAutopilotStepLimit(steps); }
    bool autopilotRunning() const { return m_autoTimer.isActive(); }
    bool hasGuidance() const;
    std::array<double, probe::kDof> guidance() const;
    // Guidance results computed so far, and whether one is being computed or asked for (test hooks).
    int guidanceUpdates() const { return m_c.guidanceUpdates(); }
    bool guidanceBusy() const { return m_guidanceInFlight || m_guidancePending; }
    // The goal-confidence meter: the band it shows (none without a calibrated policy, or
    // when no policy guidance is shown), whether the policy is called unsure (its calibrated
    // score below the calibration's lowest, or its suggestions reversing), and the panel's
    // message in place of the arrows.
    std::optional<eval::GoalBand> goalConfidence() const;
    bool guidanceUnsure() const;
    // "Hold still": at the goal, no move clearly better than holding still (eval/trainer_guidance.h).
    bool guidanceHoldStill() const;
    // The policy's last reading shown (its suggestion before the panel's gating), if any.
    const std::optional<env::PolicyReading>& lastPolicyReading() const { return m_c.lastReading(); }
    QString guidanceMessage() const;
    bool policyCalibrated() const { return m_c.calibration().has_value(); }
    double positionErrorMm() const { return m_c.lastError().positionMm; }
    double angleErrorDeg() const { return m_c.lastError().angleDeg; }

    // Patients: a cohort patient by ID, or a patient of one's own from disk (a label map,
    // TotalSegmentator's mask folders or a multilabel map with its class map, and optionally
    // the CT). Errors (unknown ID, bad or foreign file) are shown in a dialog and the current
    // patient stays; import warnings go to the status bar.
    void openCohortPatient(const QString& id);
    void openNifti(const QString& path);
    void openSegmentation(const anatomy::ImportOptions& options);
    QString importNotes() const { return m_importNotes; }

    // The side panel (patient, probe, goal, guidance, session) can be hidden for larger images
    // (F9 or the ◀/▶ button).
    void setPanelVisible(bool visible);
    bool panelVisible() const;
    const SectorView* liveView() const { return m_live; }
    const SectorView* goalView() const { return m_goal; }
    QString patientName() const { return QString::fromStdString(m_c.patientId()); }
    QString lastError() const { return m_lastError2; }
    // The loaded guidance model's warning (trained on another anatomy version), or "".
    QString policyWarning() const { return m_policyWarning; }

    // The session's attempts, and their export as .csv or .json (atomic write).
    const std::vector<Attempt>& attempts() const { return m_c.attempts(); }
    void exportSession(const QString& path) const;

    // The 3D anatomy view (a test and benchmark hook).
    AnatomyView* anatomyView() const { return m_anatomy; }

    // Curricula (the side panel's "Curriculum" tab): the shipped ones and the user's own
    // (~/.local/share/tee-trainer/curricula), reloaded from these folders; files that do not load are listed.
    void setCurriculaDirs(const QStringList& dirs);
    CurriculumPanel* curriculumPanel() const { return m_curriculumPanel; }
    // The progress database (ProgressDb::defaultPath() at start). A database that cannot be
    // opened leaves practice working without saving; a damaged one is offered a fresh start.
    void openProgressDb(const QString& path);
    // Moves the damaged database aside (kept, renamed) and opens a fresh one; returns the kept
    // file's name ("" on failure).
    QString startFreshProgressDb();
    const progress::ProgressDb* progressDb() const { return m_c.progressDb(); }
    // Runs task `index` of the panel's curriculum in the panel's mode: loads its patient (and
    // template), sets the start pose and the goal, and hides what the mode hides. The attempt
    // ends with "this is my view" (Enter), at the time limit, by giving up, or in practice on
    // reaching the goal; it is then scored and stored.
    void startTask(int index);
    void submitView();
    void giveUpTask();
    bool taskPending() const;   // asked for, its patient still loading
    bool taskRunning() const;
    bool guidanceHidden() const { return m_c.guidanceHidden(); }
    bool errorsHidden() const { return m_c.errorsHidden(); }
    QString taskBarText() const;
    // The last finished task attempt, as stored (id 0 when it could not be saved).
    std::optional<progress::AttemptRecord> lastTaskAttempt() const;
    // Replay of a stored attempt: its patient, goal and each recorded moment (probe, live image,
    // 3D view and the guidance as shown), stepped with the replay bar's timeline. Returns false
    // (with a dialog) for an attempt the database does not have.
    bool replayAttempt(int64_t attemptId);
    bool replaying() const;        // the replay is shown (its patient loaded)
    int replayMoments() const;     // recorded moments of the attempt replayed
    int replayMoment() const;
    void setReplayMoment(int index);
    void stopReplay();
    // "Record…": the attempt being replayed, or else an autopilot run (the current guidance: the
    // policy, or the exact hint) from the probe's state to the goal, as a video (.mp4, or an
    // animated .png); returns "" or the error. `written`: the file written.
    QString recordVideo(const QString& path, QString* written = nullptr);
    // The instructor's report of the panel's trainee (a PDF); returns "" or the error.
    QString writeReport(const QString& path);
    // Test hooks: the clock attempts are timed with (seconds), and the time-limit check.
    void setClockForTest(std::function<double()> secondsNow);
    void tickTask();

    // The window's state without its widgets (a test hook: it is what the panels show).
    const TrainerController& controller() const { return m_c; }

    static constexpr int kMinImageSize = 256;  // displayed images render at their screen size, within these
    static constexpr int kMaxImageSize = 512;  // the simulator's largest (a zoomed live image renders finer, up to it)
    // One live frame: the simulated image of a state (the label overlay in teaching mode) as
    // shown in the window. Thread-safe; what a probe move costs before painting.
    // `heart`, when given, renders the heart at `phase`; else the patient's still heart.
    // `still`, when given, renders a still heart instead of the patient's own simulator (the
    // machine's knobs turned).
    static RenderedFrame renderFrame(const env::PatientContext& ctx, const probe::ProbeState& s, bool overlay, int side = kMinImageSize,
                                     const usim::BeatingHeart* heart = nullptr, double phase = 0, const usim::Simulator* still = nullptr);
    // Keys: W/S advance/withdraw, A/D rotate counter-clockwise/clockwise, Q/E omniplane -/+,
    // R/F anteflex/retroflex, Z/C lateral flex left/right; F1 help.
    static QString shortcutHelp();

Q_SIGNALS:
    void frameShown();
    void taskStarted();
    void taskFinished();

protected:
    void keyPressEvent(QKeyEvent* event) override;
    void showEvent(QShowEvent* event) override;      // the image area takes the keyboard focus
    bool eventFilter(QObject* watched, QEvent* event) override;  // Escape leaves a text field
    void resizeEvent(QResizeEvent* event) override;  // the live image renders at its new size

private:
    // No guidance from here on (manual training): the panel and `error` say why.
    bool policyUnusable(const std::string& why, QString* error);
    void onPatientLoaded();
    void onTemplateLoaded();
    struct Loaded {
        env::PatientContextPtr ctx;
        std::string error;                  // what went wrong, when ctx is null
        std::vector<std::string> warnings;  // an import's notes (resampling, files not used)
        std::string name;                   // the patient's name in the window
    };
    using LoadFunction = std::function<env::PatientContextPtr(std::vector<std::string>& warnings)>;
    // Loads in the background; a request made while one runs waits for it (the latest wins).
    void loadPatientAsync(std::string name, LoadFunction load);
    void showError(const QString& title, const QString& message);
    void finishAttempt(bool reached);  // the controller's, and the session table
    void refreshGoalAvailability();
    void refreshSessionTable();
    void requestRender();
    void onRenderFinished();
    // The beating heart's steps (trainer_cine.cpp).
    QWidget* buildLiveColumn(QWidget* parent);  // the live image with the ECG strip under it
    void startHeart();               // after a patient shows: the keyframes built in the background
    void onHeartBuilt();
    void playLoop();                 // the loop's clock and the ECG, from the phase now shown
    void cineTick();                 // the loop's clock: the next phase's render
    void keepCineFrame(const RenderedFrame& f);
    bool cineKey(int key);           // Space, and Left / Right when frozen; true when used
    void connectWorkers();           // the background jobs' watchers (trainer_layout.cpp)
    void refreshGoalLoop();          // after the goal, the heart or the box changed: the loop rendered, or none
    void onGoalLoopRendered();
    void showGoalLoopFrame(double phase);
    // The machine's knobs (trainer_imaging.cpp).
    QWidget* buildImagingControls(QWidget* parent);
    void buildMeasurementControls(QFormLayout* form, QWidget* page);  // trainer_measure.cpp
    void buildEfControls(QFormLayout* form, QWidget* page);
    void buildClipControls(QFormLayout* form, QWidget* page);
    void refreshEfLabel();
    void connectKnobs();
    bool imagingKey(int key);           // a knob's key; true when used
    void syncImagingControls();
    void recordImaging();               // the knobs and the zoom, for a task's attempt
    void refreshImagingSimulators();    // the shown patient's simulator and heart with the knobs
    void updateErrors();
    void syncSliders();
    // The probe set (clamped, counted, recorded), its sliders and its image following.
    void applyState(const probe::ProbeState& s, int inputDof);
    // setState for a trainee's input on one DOF (a key or a slider).
    void setStateByInput(const probe::ProbeState& s, int dof);
    // What the guidance panel and the 3D view's arrows show (the controller's shown guidance).
    void paintGuidance(const PanelGuidance& g);
    void clearGuidance(const QString& message);
    void requestGuidance();
    // A change that alters the guidance (goal, goal source, patient, model, mode, exact hint):
    // a result in flight is dropped, the panel says "computing…" and the guidance is asked anew.
    void invalidateGuidance();
    void onGuidanceFinished();
    // The autopilot stops, saying why in the status bar.
    void stopAutopilot(const QString& why);
    void focusImages();  // the keyboard focus to the image area (probe keys)
    void autopilotStep();
    // Construction steps of the side panel.
    void buildPatientControls(QFormLayout* form);
    void buildProbeControls(QFormLayout* form);
    void buildGoalControls(QFormLayout* form);
    QToolButton* buildCustomGoalButton(QWidget* parent);  // "Save as goal…", "Goal image from file…"
    void loadCustomGoalsFile();
    void refreshCustomGoalItems();                   // the goal menu's saved goals for this patient
    void selectCustomGoal(const QString& name);      // selectGoal for "goal:NAME"
    QString customGoalsRefusal() const;              // why goals cannot be stored now ("" when they can)
    void buildGuidanceControls(QFormLayout* form);
    void buildSessionControls(QFormLayout* form);
    void buildCurriculumPanel();
    void fillTemplateChoices();
    void showGoalPose(const QString& goalId, const probe::ProbeState& goal);     // a pose goal: attempt, 3D, image, errors
    // Curriculum tasks (trainer_curriculum.cpp).
    void offerFreshProgressDb(const QString& message);
    void endSession();
    void refreshStandings();
    void useCohort(const std::string& name);
    // Loads the patient and template a task or replay needs (those not already shown), and
    // whether they are shown.
    void showPatientAndTemplate(const std::string& patient, const std::string& templatePatient);
    bool shownPatientAndTemplate(const std::string& patient, const std::string& templatePatient) const;
    void tryBeginTask();
    void applyTaskRestrictions();
    void setSessionControlsEnabled(bool on);
    void restoreAfterTask();
    void endTask(curriculum::AttemptEnd end);
    void tryBeginReplay();
    void replayTick();
    void chooseReplayAttempt();
    void chooseVideoFile();
    std::string cohortOfCurriculum(const std::string& curriculum, const std::string& patient) const;

    TrainerController m_c;  // the patient, probe, goal, attempts, guidance, task and replay
    std::shared_ptr<const env::PatientBank> m_bank;
    bool m_overlay = false;
    bool m_renderPending = false;

    SectorView* m_live = nullptr;
    SectorView* m_goal = nullptr;
    std::array<QSlider*, probe::kDof> m_sliders{};
    std::array<QLabel*, probe::kDof> m_values{};
    QComboBox* m_goalBox = nullptr;
    QCheckBox* m_overlayBox = nullptr;
    QLabel* m_errors = nullptr;
    // Patients and templates are built on their own thread at the lowest normal priority (nice 19): on a 2-core
    // machine a build would otherwise starve the window's thread and the image renders.
    QThreadPool m_loadPool;
    QFutureWatcher<Loaded> m_loadWatcher;
    QFutureWatcher<RenderedFrame> m_renderWatcher;
    QFutureWatcher<RenderedFrame> m_goalWatcher;

    QComboBox* m_guideModeBox = nullptr;
    bool m_guidancePending = false;
    // A reading is in flight from its start until its result is handled: the worker finishing
    // comes before the window hears of it, and a new reading started in between would drop it.
    bool m_guidanceInFlight = false;
    GuidanceView* m_guidance = nullptr;
    AnatomyView* m_anatomy = nullptr;
    QCheckBox* m_exactHintBox = nullptr;
    QPushButton* m_autopilotButton = nullptr;
    QPushButton* m_recordButton = nullptr;
    QLabel* m_policyLabel = nullptr;
    QString m_policyWarning;  // the loaded model's anatomy-version warning ("" when it matches)
    QString m_importNotes;
    QWidget* m_panel = nullptr;
    QToolButton* m_panelButton = nullptr;
    QTimer m_autoTimer;
    QFutureWatcher<GuidanceReading> m_guideWatcher;

    QString m_lastError2;
    QFutureWatcher<Loaded> m_templateWatcher;
    std::string m_templateLoading;              // the template patient being generated
    std::optional<QString> m_pendingTemplate;   // chosen while another was loading
    QComboBox* m_templateBox = nullptr;
    std::optional<std::pair<std::string, LoadFunction>> m_pendingLoad;
    QLineEdit* m_patientEdit = nullptr;
    QTableWidget* m_sessionTable = nullptr;

    QWidget* m_patientRow = nullptr;
    bool m_policyIsShipped = false;
    CurriculumPanel* m_curriculumPanel = nullptr;
    TaskBar* m_taskBar = nullptr;
    QString m_dbPath;
    curriculum::CustomGoals m_customGoals;
    QString m_customGoalsError;  // why the goals file could not be read ("" when it was)
    QTimer m_taskTimer;
    ReplayBar* m_replayBar = nullptr;
    QTimer m_replayTimer;
    QElapsedTimer m_replayClock;
    double m_replayPlayFromS = 0;  // the replayed moment's time when play started

    // The beating heart (trainer_cine.cpp).
    struct HeartBuild {
        env::PatientContextPtr ctx;  // the patient it was built for
        std::shared_ptr<const usim::BeatingHeart> heart;
        std::string error;           // why this heart cannot beat
    };
    struct CineFrame {
        RenderedFrame frame;
        qint64 shownMs = 0;  // on the loop's clock
    };
    std::vector<const CineFrame*> lastCycleFrames() const;
    QFutureWatcher<HeartBuild> m_heartWatcher;
    bool m_heartPending = false;     // a patient showed while another's heart was being built
    std::shared_ptr<const usim::BeatingHeart> m_heart;  // the shown patient's, once built
    bool m_heartBeats = true;
    QCheckBox* m_heartBox = nullptr;
    QCheckBox* m_goalLoopBox = nullptr;
    // The goal image's loop: the goal pose at each keyframe of the shown patient's heart (the
    // goal image frozen at end-diastole when empty).
    struct GoalLoop {
        env::PatientContextPtr ctx;
        probe::ProbeState state;
        std::shared_ptr<const usim::BeatingHeart> heart;
        std::vector<RenderedFrame> frames;  // one per keyframe
    };
    QFutureWatcher<GoalLoop> m_goalLoopWatcher;
    GoalLoop m_goalLoop;
    bool m_goalLoopPending = false;
    EcgStrip* m_ecg = nullptr;
    QTimer m_cineTimer;
    QElapsedTimer m_cineClock;
    double m_phaseAtClock = 0;       // the phase when the clock started
    double m_phase = 0;              // the phase the next render shows
    double m_shownPhase = 0;         // the phase on screen
    bool m_frozen = false;
    std::deque<CineFrame> m_cine;    // the last seconds' frames, oldest first
    int m_cineIndex = -1;            // frozen: the kept frame on screen
    Clip m_lastClip;                 // the last loop stored (key P)
    std::optional<probe::ProbeState> m_lastFrameState;  // the state of the last live frame

    // The machine's knobs (trainer_imaging.cpp).
    struct ImagingControls {
        QSlider *depth = nullptr, *sector = nullptr, *gain = nullptr, *dynamicRange = nullptr;
        QComboBox* frequency = nullptr;
        QCheckBox *calipers = nullptr, *trace = nullptr, *mmode = nullptr;
        QLabel *zoomValue = nullptr, *ef = nullptr;
        std::array<QSlider*, usim::kTgcBands> tgc{};
        QLabel *depthValue = nullptr, *sectorValue = nullptr, *gainValue = nullptr, *dynamicRangeValue = nullptr, *frameRate = nullptr;
    };
    ImagingControls m_knobs;
    MmodeStrip* m_mmode = nullptr;
    std::array<std::vector<QPointF>, kEfSlots> m_efTraces;  // plane mm; empty: not stored
    QElapsedTimer m_mmodeClock;  // the M-mode sweep's time
    usim::SimulatorConfig m_imaging;
    int m_imagingGeneration = 0, m_shownImagingGeneration = 0;  // changes of the knobs: now, and the shown frame's
    std::shared_ptr<const usim::Simulator> m_imagingSim;       // null: the patient's own (the bank's settings)
    std::shared_ptr<const usim::BeatingHeart> m_imagingHeart;  // null: m_heart
};

} // namespace teesim::ui
