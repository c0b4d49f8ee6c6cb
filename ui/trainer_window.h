#pragma once
// The trainer's main window: the live simulated TEE image beside the goal image, probe
// controls for the five degrees of freedom (sliders and keyboard), goal views, the errors to
// the goal, and a teaching overlay that names the structures. Simulation runs on a worker
// thread; the GUI thread only paints.

#include "anatomy/segmentation_import.h"
#include "env/patient_bank.h"
#include "probe/probe_state.h"

#include <QElapsedTimer>
#include <QFutureWatcher>
#include <QThreadPool>
#include <QMainWindow>
#include <QTimer>

#include <array>
#include <memory>
#include <optional>

class QCheckBox;
class QComboBox;
class QLabel;
class QLineEdit;
class QPushButton;
class QSlider;
class QTableWidget;

namespace teesim::rl {
class CrlAgent;
}

class QToolButton;

namespace teesim::ui {

class AnatomyView;
class GuidanceView;
class SectorView;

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

struct RenderedFrame {
    QImage image;
    probe::ImagePlane plane;
    probe::ProbeState state;
    double mmPerPixel = 1;
    double depthMm = 140;  // the sector's depth
    double apexYPx = 0;    // the sector apex's image row
};

class TrainerWindow : public QMainWindow {
    Q_OBJECT
public:
    explicit TrainerWindow(std::shared_ptr<const env::PatientBank> bank, const std::string& patientId,
                           QWidget* parent = nullptr);
    ~TrainerWindow() override;

    bool patientReady() const { return m_ctx != nullptr; }
    const probe::ProbeState& state() const { return m_state; }
    void setState(const probe::ProbeState& s);
    // Frames shown so far in the live view (a test hook: each finished render counts).
    int framesShown() const { return m_framesShown; }
    const QImage& liveImage() const;
    const QImage& goalImage() const;
    QString errorText() const;
    void selectGoal(const QString& viewId);  // "" = no goal
    // Template goals: the goal image shows the view in another (template) patient; the errors
    // are measured against this patient's own pose for the view. "" = this patient's images.
    // The template is generated on a worker thread; its image follows when it is ready.
    void setTemplatePatient(const QString& id);
    QString templatePatient() const { return QString::fromStdString(m_templateId); }
    void setTeachingOverlay(bool on);

    // Loads the guidance policy (a tee-cli train model file). On failure returns false with
    // the reason and keeps working without guidance (manual training).
    bool loadPolicy(const QString& path, QString* error = nullptr);
    // The shipped policy (models/crl-ba.teemodel); without it the window says so and runs
    // manual training. Returns whether a policy was loaded.
    bool loadShippedPolicy();
    bool hasPolicy() const { return m_agent != nullptr; }
    // "Exact hint": guidance computed from the known goal pose (a teaching aid, not the policy).
    void setExactHint(bool on);
    // How the model guides: by default the move its critic scores best among holding still
    // and single-DOF moves (one instruction at a time; measured closer to the goals for the
    // shipped model, see models/README.md), or the actor's 5-DOF action.
    void setCriticSearch(bool on);
    bool criticSearch() const { return m_criticSearch; }
    void setAutopilot(bool on);
    // The autopilot stops at the goal or after this many steps (default 300).
    void setAutopilotStepLimit(int steps) { m_autoLimit = steps; }
    bool autopilotRunning() const { return m_autoTimer.isActive(); }
    bool hasGuidance() const;
    std::array<double, 5> guidance() const;
    // Guidance results computed so far (a test hook).
    int guidanceUpdates() const { return m_guidanceUpdates; }
    double positionErrorMm() const { return m_lastError.positionMm; }
    double angleErrorDeg() const { return m_lastError.angleDeg; }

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
    QString patientName() const { return QString::fromStdString(m_patientId); }
    QString lastError() const { return m_lastError2; }
    // The loaded guidance model's warning (trained on another anatomy version), or "".
    QString policyWarning() const { return m_policyWarning; }

    // The session's attempts, and their export as .csv or .json (atomic write).
    const std::vector<Attempt>& attempts() const { return m_attempts; }
    void exportSession(const QString& path) const;

    // The 3D anatomy view (a test and benchmark hook).
    AnatomyView* anatomyView() const { return m_anatomy; }

    static constexpr int kMinImageSize = 256;  // displayed images render at their screen size, within these
    static constexpr int kMaxImageSize = 512;
    // One live frame: the simulated image of a state (the label overlay in teaching mode) as
    // shown in the window. Thread-safe; what a probe move costs before painting.
    static RenderedFrame renderFrame(const env::PatientContext& ctx, const probe::ProbeState& s, bool overlay, int side = kMinImageSize);
    // Keys: W/S advance/withdraw, A/D rotate counter-clockwise/clockwise, Q/E omniplane -/+,
    // R/F anteflex/retroflex, Z/C lateral flex left/right; F1 help.
    static QString shortcutHelp();

Q_SIGNALS:
    void frameShown();

protected:
    void keyPressEvent(QKeyEvent* event) override;
    void resizeEvent(QResizeEvent* event) override;  // the live image renders at its new size

private:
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
    void finishAttempt(bool reached);
    void refreshGoalAvailability();
    void refreshSessionTable();
    void requestRender();
    void onRenderFinished();
    void updateErrors();
    void syncSliders();
    void showGuidance(const std::array<double, 5>& action, const QString& source);
    void clearGuidance(const QString& message);
    void requestGuidance();
    void onGuidanceFinished();
    void autopilotStep();

    std::shared_ptr<const env::PatientBank> m_bank;
    std::string m_patientId;
    env::PatientContextPtr m_ctx;
    probe::ProbeState m_state;
    probe::ActionScale m_step;
    bool m_overlay = false;
    bool m_renderPending = false;
    int m_framesShown = 0;
    std::optional<probe::ImagePlane> m_goalPlane;
    probe::ImagePlane m_livePlane;

    SectorView* m_live = nullptr;
    SectorView* m_goal = nullptr;
    std::array<QSlider*, 5> m_sliders{};
    std::array<QLabel*, 5> m_values{};
    QComboBox* m_goalBox = nullptr;
    QCheckBox* m_overlayBox = nullptr;
    QLabel* m_errors = nullptr;
    // Patients and templates are built on their own thread at idle priority: on a 2-core
    // machine a build would otherwise starve the window's thread and the image renders.
    QThreadPool m_loadPool;
    QFutureWatcher<Loaded> m_loadWatcher;
    QFutureWatcher<RenderedFrame> m_renderWatcher;
    QFutureWatcher<RenderedFrame> m_goalWatcher;

    std::shared_ptr<rl::CrlAgent> m_agent;
    std::optional<probe::ProbeState> m_goalState;
    bool m_exactHint = false;
    bool m_criticSearch = true;
    QComboBox* m_guideModeBox = nullptr;
    bool m_guidancePending = false;
    int m_guidanceUpdates = 0;
    probe::PoseError m_lastError;
    GuidanceView* m_guidance = nullptr;
    AnatomyView* m_anatomy = nullptr;
    QCheckBox* m_exactHintBox = nullptr;
    QPushButton* m_autopilotButton = nullptr;
    QLabel* m_policyLabel = nullptr;
    QString m_policyWarning;
    QString m_importNotes;
    QWidget* m_panel = nullptr;
    QToolButton* m_panelButton = nullptr;  // the loaded model's anatomy-version warning ("" when it matches)
    QTimer m_autoTimer;
    int m_autoSteps = 0;
    int m_autoLimit = 300;
    QFutureWatcher<std::array<double, 5>> m_guideWatcher;

    QString m_lastError2;
    std::string m_templateId;
    env::PatientContextPtr m_templateCtx;
    QFutureWatcher<Loaded> m_templateWatcher;
    std::string m_templateLoading;              // the template patient being generated
    std::optional<QString> m_pendingTemplate;   // chosen while another was loading
    QComboBox* m_templateBox = nullptr;
    std::optional<std::pair<std::string, LoadFunction>> m_pendingLoad;
    QLineEdit* m_patientEdit = nullptr;
    QTableWidget* m_sessionTable = nullptr;
    std::vector<Attempt> m_attempts;
    std::optional<Attempt> m_attempt;
    QElapsedTimer m_attemptClock;
    std::optional<Vec3> m_lastOrigin;
};

} // namespace teesim::ui
