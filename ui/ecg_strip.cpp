#include "ui/ecg_strip.h"

#include <QPainter>
#include <QPainterPath>

#include <cmath>

namespace teesim::ui {

namespace {
// The waves (amplitude relative to R, centre and width in seconds from the R wave or from a
// stage of the cycle): a textbook lead II.
constexpr double kPAmplitude = 0.15, kPLeadS = 0.06, kPWidthS = 0.03;   // P: before the atrial contraction starts
constexpr double kQAmplitude = -0.10, kQOffsetS = -0.025, kQWidthS = 0.008;
constexpr double kRAmplitude = 1.0, kRWidthS = 0.011;
constexpr double kSAmplitude = -0.25, kSOffsetS = 0.028, kSWidthS = 0.010;
constexpr double kTAmplitude = 0.30, kTLeadS = 0.07, kTWidthS = 0.045;  // T: peaks before ejection ends
constexpr int kMarginPx = 6;

double wave(double t, double centre, double width, double cycle) {
    // Periodic in the cycle: the nearest of centre, centre ± cycle.
    double d = std::fmod(t - centre, cycle);
    if (d > cycle / 2) d -= cycle;
    if (d < -cycle / 2) d += cycle;
    return std::exp(-0.5 * d * d / (width * width));
}
} // namespace

EcgStrip::EcgStrip(QWidget* parent) : QWidget(parent) {
    setObjectName("ecg_strip");
    setMinimumHeight(40);
    setSizePolicy(QSizePolicy::Preferred, QSizePolicy::Fixed);
}

void EcgStrip::setCycle(std::optional<anatomy::CardiacCycle> cycle, const QString& stillReason) {
    m_cycle = std::move(cycle);
    m_stillReason = stillReason;
    update();
}

void EcgStrip::setPhase(double phase) {
    m_phase = phase - std::floor(phase);
    update();
}

double EcgStrip::traceAt(double phase) const {
    if (!m_cycle) return 0;
    const anatomy::CardiacTiming& t = m_cycle->timing();
    const double c = t.cycleS, s = (phase - std::floor(phase)) * c;
    return kPAmplitude * wave(s, t.atrialStartS - kPLeadS, kPWidthS, c) + kQAmplitude * wave(s, kQOffsetS, kQWidthS, c) +
           kRAmplitude * wave(s, 0, kRWidthS, c) + kSAmplitude * wave(s, kSOffsetS, kSWidthS, c) +
           kTAmplitude * wave(s, t.ejectionEndS - kTLeadS, kTWidthS, c);
}

int EcgStrip::markerX() const { return kMarginPx + int(std::lround(m_phase * (width() - 2 * kMarginPx))); }

void EcgStrip::paintEvent(QPaintEvent*) {
    QPainter p(this);
    p.fillRect(rect(), Qt::black);
    if (!m_cycle) {
        p.setPen(QColor(150, 150, 150));
        p.drawText(rect().adjusted(kMarginPx, 0, -kMarginPx, 0), Qt::AlignVCenter | Qt::TextWordWrap,
                   m_stillReason.isEmpty() ? QStringLiteral("ECG: the heart is still") : m_stillReason);
        return;
    }
    p.setRenderHint(QPainter::Antialiasing);
    const int w = width() - 2 * kMarginPx, top = 4, h = height() - 8;
    auto yOf = [&](double v) { return top + h * (1.0 - (v + 0.3) / 1.3); };
    QPainterPath path;
    for (int x = 0; x <= w; ++x) {
        const QPointF pt(kMarginPx + x, yOf(traceAt(double(x) / w)));
        x == 0 ? path.moveTo(pt) : path.lineTo(pt);
    }
    p.setPen(QPen(QColor(60, 220, 90), 1.5));
    p.drawPath(path);
    p.setPen(QPen(QColor(255, 230, 80), 2));
    p.drawLine(markerX(), top, markerX(), top + h);
    p.setPen(QColor(60, 220, 90));
    p.drawText(rect().adjusted(kMarginPx, 0, -kMarginPx, -2), Qt::AlignRight | Qt::AlignBottom,
               QStringLiteral("HR %1 bpm").arg(int(std::lround(m_cycle->parameters().heartRateBpm))));
}

} // namespace teesim::ui
