#include "ui/mmode_strip.h"

#include "ui/measure_marks.h"

#include <QMouseEvent>
#include <QPainter>
#include <QtMath>

#include <algorithm>
#include <cmath>

namespace teesim::ui {

namespace {
constexpr int kEraseColumns = 4;       // the black bar ahead of the newest column
constexpr int kScaleMarginPx = 34;     // the depth scale's room on the left
constexpr double kMarkPx = 5;          // a measurement end's cross, half its size
} // namespace

MmodeStrip::MmodeStrip(QWidget* parent) : QWidget(parent), m_sweep(kColumns, kSamples, QImage::Format_Grayscale8), m_columnS(kColumns, 0.0) {
    setMinimumHeight(90);
    m_sweep.fill(0);
    setToolTip(QStringLiteral("M-mode: the image along the cursor over time; click twice to measure depth and time"));
}

void MmodeStrip::setCursorDeg(double deg) {
    if (deg == m_cursorDeg) return;
    m_cursorDeg = deg;
    clear();
}

void MmodeStrip::clear() {
    m_sweep.fill(0);
    m_next = m_written = 0;
    m_ends.clear();
    update();
}

void MmodeStrip::addFrame(const QImage& image, double mmPerPixel, double apexYPx, double depthMm, double seconds) {
    if (image.isNull() || mmPerPixel <= 0) return;
    if (depthMm != m_depthMm) {
        clear();
        m_depthMm = depthMm;
    }
    const QImage grey = image.format() == QImage::Format_Grayscale8 ? image : image.convertToFormat(QImage::Format_Grayscale8);
    const double a = qDegreesToRadians(m_cursorDeg), apexX = 0.5 * (grey.width() - 1);
    for (int r = 0; r < kSamples; ++r) {
        const double d = (r + 0.5) * depthMm / kSamples;  // along the cursor, mm
        const int x = int(std::lround(apexX + d * std::sin(a) / mmPerPixel)), y = int(std::lround(apexYPx + d * std::cos(a) / mmPerPixel));
        const bool inside = x >= 0 && y >= 0 && x < grey.width() && y < grey.height();
        m_sweep.scanLine(r)[m_next] = inside ? grey.constScanLine(y)[x] : 0;
    }
    m_columnS[size_t(m_next)] = seconds;
    m_next = (m_next + 1) % kColumns;
    ++m_written;
    update();
}

QRect MmodeStrip::sweepRect() const { return rect().adjusted(kScaleMarginPx, 4, -4, -4); }

std::optional<QPointF> MmodeStrip::sweepAt(const QPointF& w) const {
    const QRect r = sweepRect();
    if (!QRectF(r).contains(w) || m_depthMm <= 0) return std::nullopt;
    const int column = std::clamp(int((w.x() - r.left()) * kColumns / r.width()), 0, kColumns - 1);
    return QPointF(column, (w.y() - r.top()) * m_depthMm / r.height());
}

QPointF MmodeStrip::widgetAt(int column, double depthMm) const {
    const QRect r = sweepRect();
    return QPointF(r.left() + (column + 0.5) * r.width() / kColumns, r.top() + depthMm * r.height() / std::max(m_depthMm, 1e-9));
}

std::optional<std::pair<double, double>> MmodeStrip::measurement() const {
    if (m_ends.size() < 2) return std::nullopt;
    const double mm = std::abs(m_ends[1].y() - m_ends[0].y());
    const double s = std::abs(m_columnS[size_t(m_ends[1].x())] - m_columnS[size_t(m_ends[0].x())]);
    return std::make_pair(mm, s);
}

void MmodeStrip::mousePressEvent(QMouseEvent* event) {
    QWidget::mousePressEvent(event);
    if (event->button() != Qt::LeftButton) return;
    const std::optional<QPointF> at = sweepAt(event->position());
    if (!at || m_written == 0) return;
    if (m_ends.size() >= 2) m_ends.clear();
    m_ends.push_back(*at);
    update();
    Q_EMIT measured();
}

void MmodeStrip::paintEvent(QPaintEvent*) {
    QPainter p(this);
    p.fillRect(rect(), Qt::black);
    const QRect r = sweepRect();
    QImage shown = m_sweep.copy();
    for (int k = 0; k < kEraseColumns && m_written > 0; ++k) {  // the erase bar ahead of the newest column
        const int c = (m_next + k) % kColumns;
        for (int row = 0; row < kSamples; ++row) shown.scanLine(row)[c] = 0;
    }
    p.drawImage(r, shown);
    p.setPen(QColor(120, 200, 255));
    for (int cm = 0; m_depthMm > 0 && cm * 10 <= m_depthMm; cm += 2) {
        const int y = r.top() + int(cm * 10 * r.height() / m_depthMm);
        p.drawLine(r.left() - 6, y, r.left() - 1, y);
        if (cm > 0) p.drawText(QRect(0, y - 8, kScaleMarginPx - 8, 16), Qt::AlignRight | Qt::AlignVCenter, QString::number(cm));
    }
    p.drawText(QRect(2, r.top(), kScaleMarginPx, 14), Qt::AlignLeft, QStringLiteral("M"));
    if (m_ends.empty()) return;
    const QColor colour = kMeasureColour;
    p.setPen(QPen(colour, 1.5));
    std::vector<QPointF> ends;
    for (const QPointF& e : m_ends) {
        ends.push_back(widgetAt(int(e.x()), e.y()));
        drawMeasureMark(p, ends.back(), kMarkPx);
    }
    if (const auto m = measurement()) {
        p.setPen(QPen(colour, 1, Qt::DashLine));
        p.drawLine(ends[0], ends[1]);
        p.setPen(colour);
        p.drawText(QRectF(r.left() + 4, r.top() + 2, 220, 16), Qt::AlignLeft,
                   QStringLiteral("%1 mm · %2 ms").arg(m->first, 0, 'f', 1).arg(int(std::lround(1000 * m->second))));
    }
}

} // namespace teesim::ui
