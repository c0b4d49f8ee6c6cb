#include "ui/guidance_view.h"

#include <QPainter>
#include <QPainterPath>

#include <algorithm>

namespace teesim::ui {

namespace {
// Negative / positive direction of each DOF in sonographer's words.
const char* kWords[5][2] = {{"withdraw", "advance"},
                            {"counter-clockwise", "clockwise"},
                            {"omniplane −", "omniplane +"},
                            {"retroflex", "anteflex"},
                            {"flex left", "flex right"}};
} // namespace

GuidanceView::GuidanceView(QWidget* parent) : QWidget(parent) { setMinimumHeight(140); }

void GuidanceView::setGuidance(const probe::DofVector& action, const QString& source) {
    m_action = action;
    m_valid = true;
    m_unsure = m_holdStill = false;
    m_source = source;
    update();
}

void GuidanceView::clear(const QString& message) {
    m_valid = m_unsure = m_holdStill = false;
    m_band = -1;
    m_message = message;
    update();
}

void GuidanceView::setConfidence(int band) {
    m_band = std::clamp(band, -1, 2);
    update();
}

void GuidanceView::setHoldStill(const QString& message) {
    m_valid = m_unsure = false;
    m_holdStill = true;
    m_message = message;
    update();
}

void GuidanceView::setUnsure(const QString& message) {
    m_valid = m_holdStill = false;
    m_unsure = true;
    m_message = message;
    update();
}

namespace {
const char* kBandNames[3] = {"far", "closer", "at the goal"};
} // namespace

int GuidanceView::meterSegmentWidth(const QFontMetrics& fm) {
    int w = 0;
    for (const char* n : kBandNames) w = std::max(w, fm.horizontalAdvance(QString::fromUtf8(n)));
    return w + 14;
}

void GuidanceView::paintMeter(QPainter& p) const {
    // Three segments on the top line's right, the current one lit (red, amber, green).
    static const QColor kLit[3] = {QColor(220, 90, 80), QColor(230, 180, 60), QColor(80, 220, 120)};
    const int segW = meterSegmentWidth(p.fontMetrics()), h = 16, x0 = width() - 8 - 3 * segW, y = 3;
    for (int i = 0; i < 3; ++i) {
        const QRect r(x0 + i * segW, y, segW - 3, h);
        const bool lit = i == m_band;
        p.fillRect(r, lit ? kLit[i] : QColor(60, 60, 68));
        p.setPen(lit ? QColor(20, 20, 20) : QColor(150, 150, 160));
        p.drawText(r, Qt::AlignCenter, QString::fromUtf8(kBandNames[i]));
    }
}

void GuidanceView::paintEvent(QPaintEvent*) {
    QPainter p(this);
    p.setRenderHint(QPainter::Antialiasing);
    p.fillRect(rect(), QColor(30, 30, 34));
    if (m_band >= 0) paintMeter(p);
    p.setPen(QColor(220, 220, 220));
    if (!m_valid) {
        if (m_unsure) p.setPen(QColor(240, 190, 90));
        if (m_holdStill) p.setPen(QColor(80, 220, 120));
        p.drawText(rect().adjusted(8, m_band >= 0 ? 24 : 8, -8, -8), Qt::AlignCenter | Qt::TextWordWrap, m_message);
        return;
    }
    const int meterW = m_band >= 0 ? 3 * meterSegmentWidth(p.fontMetrics()) + 8 : 0;
    p.drawText(QRect(8, 2, width() - 16 - meterW, 18), Qt::AlignLeft | Qt::AlignVCenter,
               p.fontMetrics().elidedText(QStringLiteral("Guidance (%1)").arg(m_source), Qt::ElideRight, width() - 16 - meterW));
    const int rowH = (height() - 24) / 5, mid = width() / 2, half = width() / 2 - 120;
    for (int i = 0; i < 5; ++i) {
        const double a = std::clamp(m_action[i], -1.0, 1.0);
        const int y = 24 + i * rowH + rowH / 2;
        p.setPen(QColor(90, 90, 100));
        p.drawLine(mid - half, y, mid + half, y);
        const bool strong = std::abs(a) > 0.15;
        const QColor c = strong ? QColor(80, 220, 120) : QColor(120, 120, 130);
        const int tip = mid + int(a * half);
        p.setPen(QPen(c, 4, Qt::SolidLine, Qt::RoundCap));
        p.drawLine(mid, y, tip, y);
        if (std::abs(tip - mid) > 6) {
            const int dir = tip > mid ? 1 : -1;
            QPainterPath head;
            head.moveTo(tip + dir * 8, y);
            head.lineTo(tip - dir * 2, y - 7);
            head.lineTo(tip - dir * 2, y + 7);
            head.closeSubpath();
            p.fillPath(head, c);
        }
        p.setPen(QColor(200, 200, 200));
        p.drawText(QRect(4, y - 9, mid - half - 8, 18), Qt::AlignRight | Qt::AlignVCenter, kWords[i][0]);
        p.drawText(QRect(mid + half + 8, y - 9, 110, 18), Qt::AlignLeft | Qt::AlignVCenter, kWords[i][1]);
    }
}

} // namespace teesim::ui
