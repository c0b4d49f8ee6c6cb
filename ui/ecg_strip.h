#pragma once
// The ECG strip under the live image, as an echo machine shows it: one cardiac cycle of a
// lead-II-like trace from the R wave (P before the atria contract, QRS at the R wave, T as
// ejection ends), its timing the patient's heart's, and a marker at the phase on screen.

#include "anatomy/cardiac_cycle.h"

#include <QWidget>

#include <optional>

namespace teesim::ui {

class EcgStrip : public QWidget {
    Q_OBJECT
public:
    explicit EcgStrip(QWidget* parent = nullptr);
    // The heart whose trace is drawn; none: the strip says the heart is still, and why.
    void setCycle(std::optional<anatomy::CardiacCycle> cycle, const QString& stillReason = {});
    void setPhase(double phase);
    double phase() const { return m_phase; }
    bool beating() const { return m_cycle.has_value(); }
    const QString& stillReason() const { return m_stillReason; }
    // The trace's height at a phase, in [-0.3, 1] (1 at the R wave's peak).
    double traceAt(double phase) const;
    // The marker's x in widget pixels.
    int markerX() const;
    QSize sizeHint() const override { return {400, 56}; }

protected:
    void paintEvent(QPaintEvent* event) override;

private:
    std::optional<anatomy::CardiacCycle> m_cycle;
    QString m_stillReason;
    double m_phase = 0;
};

} // namespace teesim::ui
