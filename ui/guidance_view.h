#pragma once
// Guidance arrows: one row per degree of freedom, an arrow whose direction and length show the
// suggested motion (an action component in [-1, 1]), labelled the way a sonographer says it;
// above them the goal-confidence meter (far / closer / at the goal) when the policy has one.
// When the policy is unsure, a message takes the arrows' place and the meter stays.

#include "probe/probe_state.h"

#include <QWidget>

class QFontMetrics;
class QPainter;

#include <array>

namespace teesim::ui {

class GuidanceView : public QWidget {
    Q_OBJECT
public:
    explicit GuidanceView(QWidget* parent = nullptr);
    void setGuidance(const probe::DofVector& action, const QString& source);
    void clear(const QString& message);
    // The meter's lit band: 0 far, 1 closer, 2 at the goal; -1 hides the meter.
    void setConfidence(int band);
    int confidence() const { return m_band; }
    // The policy is unsure: `message` instead of arrows (hasGuidance() is false).
    void setUnsure(const QString& message);
    bool unsure() const { return m_unsure; }
    // At the goal: `message` ("hold still") in green instead of arrows (hasGuidance() is false).
    void setHoldStill(const QString& message);
    bool holdStill() const { return m_holdStill; }
    QString message() const { return m_valid ? QString() : m_message; }
    bool hasGuidance() const { return m_valid; }
    const probe::DofVector& action() const { return m_action; }
    QSize sizeHint() const override { return {360, 150}; }

protected:
    void paintEvent(QPaintEvent*) override;

private:
    probe::DofVector m_action{};
    bool m_valid = false, m_unsure = false, m_holdStill = false;
    int m_band = -1;
    QString m_message, m_source;
    void paintMeter(QPainter& p) const;
    static int meterSegmentWidth(const QFontMetrics& fm);  // fits the longest band name
};

} // namespace teesim::ui
