#pragma once
// The trainer's main window: the live simulated TEE image beside the goal image, probe
// controls for the five degrees of freedom (sliders and keyboard), goal views, the errors to
// the goal, and a teaching overlay that names the structures. Simulation runs on a worker
// thread; the GUI thread only paints.

#include "env/patient_bank.h"
#include "probe/probe_state.h"

#include <QFutureWatcher>
#include <QMainWindow>
#include <QTimer>

#include <array>
#include <memory>

class QCheckBox;
class QComboBox;
class QLabel;
class QPushButton;
class QSlider;

namespace teesim::rl {
class CrlAgent;
}

namespace teesim::ui {

class GuidanceView;
class SectorView;

struct RenderedFrame {
    QImage image;
    probe::ImagePlane plane;
    probe::ProbeState state;
    double mmPerPixel = 1;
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
    void setTeachingOverlay(bool on);

    // Loads the guidance policy (a tee-cli train model file). On failure returns false with
    // the reason and keeps working without guidance (manual training).
    bool loadPolicy(const QString& path, QString* error = nullptr);
    bool hasPolicy() const { return m_agent != nullptr; }
    // "Exact hint": guidance computed from the known goal pose (a teaching aid, not the policy).
    void setExactHint(bool on);
    void setAutopilot(bool on);
    bool autopilotRunning() const { return m_autoTimer.isActive(); }
    bool hasGuidance() const;
    std::array<double, 5> guidance() const;
    // Guidance results computed so far (a test hook).
    int guidanceUpdates() const { return m_guidanceUpdates; }
    double positionErrorMm() const { return m_lastError.positionMm; }
    double angleErrorDeg() const { return m_lastError.angleDeg; }

    static constexpr int kImageSize = 256;
    // Keys: W/S advance/withdraw, A/D rotate counter-clockwise/clockwise, Q/E omniplane -/+,
    // R/F anteflex/retroflex, Z/C lateral flex left/right; F1 help.
    static QString shortcutHelp();

Q_SIGNALS:
    void frameShown();

protected:
    void keyPressEvent(QKeyEvent* event) override;

private:
    void onPatientLoaded();
    void requestRender();
    void onRenderFinished();
    void updateErrors();
    void syncSliders();
    RenderedFrame renderNow(const probe::ProbeState& s, bool overlay) const;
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
    QFutureWatcher<env::PatientContextPtr> m_loadWatcher;
    QFutureWatcher<RenderedFrame> m_renderWatcher;
    QFutureWatcher<RenderedFrame> m_goalWatcher;

    std::shared_ptr<rl::CrlAgent> m_agent;
    std::optional<probe::ProbeState> m_goalState;
    bool m_exactHint = false;
    bool m_guidancePending = false;
    int m_guidanceUpdates = 0;
    probe::PoseError m_lastError;
    GuidanceView* m_guidance = nullptr;
    QCheckBox* m_exactHintBox = nullptr;
    QPushButton* m_autopilotButton = nullptr;
    QLabel* m_policyLabel = nullptr;
    QTimer m_autoTimer;
    int m_autoSteps = 0;
    QFutureWatcher<std::array<double, 5>> m_guideWatcher;
};

} // namespace teesim::ui
