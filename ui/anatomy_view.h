#pragma once
// The 3D view of the patient: translucent chambers, valves, great vessels and the oesophagus
// (meshes decimated for display), the probe shaft and tip with its scan sector at the current
// pose and at the goal pose in another colour, and the guidance arrows on the probe.
//
// VTK renders offscreen into an image that paintEvent draws (Debian's VTK Qt module is built
// against Qt 5; see docs/ARCHITECTURE.md §5). Renders happen on the GUI thread, only on demand:
// when the probe, goal, guidance, patient, size or camera changes, coalesced to one render per
// event-loop pass. Mouse: left drag rotates, the wheel zooms, right or middle drag pans.
// VTK needs an X display (Xvfb headless); without one the view says so and stays empty.

#include "env/patient_bank.h"
#include "probe/probe_state.h"

#include <QFutureWatcher>
#include <QImage>
#include <QTimer>
#include <QWidget>

#include <array>
#include <memory>
#include <optional>

class QToolButton;

namespace teesim::ui {

class AnatomyView : public QWidget {
    Q_OBJECT
public:
    explicit AnatomyView(QWidget* parent = nullptr);
    ~AnatomyView() override;

    // The patient (meshes, kinematics, sector geometry). Display meshes are prepared on a worker
    // thread; the probe is drawn as soon as the patient is set. Null clears the view.
    void setPatient(env::PatientContextPtr ctx);
    void setProbe(const probe::ProbeState& s);
    void setGoal(const std::optional<probe::ProbeState>& goal);
    // Guidance per DOF (action components in [-1, 1]) drawn as arrows on the probe; nullopt hides.
    void setGuidance(const std::optional<probe::DofVector>& action);
    void resetCamera();

    // False when VTK cannot render here (no X display).
    bool available() const { return m_available; }
    // Display meshes of the current patient are in the scene.
    bool anatomyReady() const { return m_anatomyReady; }
    // Test and benchmark hooks.
    void renderNow();  // renders synchronously at the widget's size
    const QImage& renderedImage() const { return m_image; }
    int renderCount() const { return m_renders; }
    bool renderPending() const { return m_renderTimer.isActive(); }
    double lastRenderMs() const { return m_lastRenderMs; }
    bool goalProbeVisible() const;
    int guidanceArrowCount() const;
    int displayTriangles() const;
    // Rotates the camera about the focal point (degrees), as a left drag does.
    void orbitCamera(double azimuthDeg, double elevationDeg);

    QSize sizeHint() const override { return {460, 420}; }
    QSize minimumSizeHint() const override { return {240, 220}; }

Q_SIGNALS:
    void rendered();

protected:
    void paintEvent(QPaintEvent*) override;
    void resizeEvent(QResizeEvent*) override;
    void showEvent(QShowEvent*) override;
    void mousePressEvent(QMouseEvent*) override;
    void mouseMoveEvent(QMouseEvent*) override;
    void mouseReleaseEvent(QMouseEvent*) override;
    void wheelEvent(QWheelEvent*) override;

private:
    struct Impl;
    struct Prepared;
    void scheduleRender();
    void onMeshesPrepared();
    void rebuildProbe();
    void rebuildGoal();
    void rebuildGuidance();

    std::unique_ptr<Impl> d;
    bool m_available = false;
    QString m_unavailableReason;
    bool m_anatomyReady = false;
    bool m_cameraSet = false;
    env::PatientContextPtr m_ctx;
    std::optional<probe::ProbeState> m_probe, m_goal;
    std::optional<probe::DofVector> m_action;
    QImage m_image;
    int m_renders = 0;
    double m_lastRenderMs = 0;
    QTimer m_renderTimer;
    QPoint m_lastMouse;
    Qt::MouseButton m_dragButton = Qt::NoButton;
    QToolButton* m_resetButton = nullptr;
    std::unique_ptr<QFutureWatcher<std::shared_ptr<Prepared>>> m_prepareWatcher;
    int m_prepareGeneration = 0;
};

} // namespace teesim::ui
