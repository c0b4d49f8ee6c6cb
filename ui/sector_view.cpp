#include "ui/sector_view.h"

#include "ui/measure_marks.h"
#include "usim/measurements.h"

#include <QMouseEvent>
#include <QWheelEvent>
#include <QPainter>
#include <QtMath>

#include <algorithm>
#include <cmath>

namespace teesim::ui {

namespace {
constexpr int kHeaderGapPx = 12;      // between the title and the machine's header
constexpr double kCaliperMarkPx = 6;  // a caliper end's cross, half its size
constexpr double kTraceStepPx = 4;    // a drag lays a trace point every this many screen pixels
constexpr double kTraceClosePx = 8;   // a click this near a trace's first point ends it
constexpr double kWheelZoomStep = 1.25;  // one wheel notch's zoom factor
constexpr double kMm2PerCm2 = 100;
} // namespace

namespace {
constexpr double kSectorHeightFraction = 0.7;  // share of a square render the sector's depth takes (90 deg sector)
} // namespace

SectorView::SectorView(const QString& title, QWidget* parent) : QWidget(parent), m_title(title) {
    setMinimumSize(260, 220);
    setAutoFillBackground(false);
}

void SectorView::setHeader(const QString& header) {
    if (header == m_header) return;
    m_header = header;
    update();
}

void SectorView::setImage(const QImage& image, double mmPerPixel, double depthMm, double omniplaneDeg, double apexYPx) {
    m_image = image;
    m_apexYPx = apexYPx;
    m_mmPerPixel = mmPerPixel;
    m_depthMm = depthMm;
    m_omniplaneDeg = omniplaneDeg;
    m_message.clear();
    m_plain = false;
    update();
}

void SectorView::setPlainImage(const QImage& image, const QString& caption) {
    m_image = image;
    m_caption = caption;
    m_message.clear();
    m_plain = true;
    update();
}

void SectorView::setMessage(const QString& message) {
    m_message = message;
    update();
}

QRect SectorView::imageArea() const { return rect().adjusted(8, 24, -48, -8); }

QRect SectorView::sourceRect() const {
    if (m_image.isNull()) return {};
    if (m_plain) return m_image.rect();
    // The sector's apex sits at the top; below its depth the square image holds only black.
    const int rows = std::clamp(int(std::ceil(m_apexYPx + m_depthMm / m_mmPerPixel)) + 2, 1, m_image.height());
    return QRect(0, 0, m_image.width(), rows);
}

QRectF SectorView::shownSource() const {
    const QRectF all = sourceRect();
    if (m_zoom <= 1 || all.isEmpty()) return all;
    const QSizeF size = all.size() / m_zoom;
    const double cx = m_zoomCentre.x() / m_mmPerPixel + 0.5 * m_image.width(), cy = m_zoomCentre.y() / m_mmPerPixel + m_apexYPx + 0.5;
    const double left = std::clamp(cx - 0.5 * size.width(), all.left(), all.right() - size.width());
    const double top = std::clamp(cy - 0.5 * size.height(), all.top(), all.bottom() - size.height());
    return QRectF(QPointF(left, top), size);
}

void SectorView::setZoom(double factor, std::optional<QPointF> centreMm) {
    const double z = std::clamp(factor, 1.0, kMaxZoom);
    if (centreMm) m_zoomCentre = *centreMm;
    if (z == m_zoom && !centreMm) return;
    m_zoom = z;
    update();
    Q_EMIT zoomChanged(m_zoom);
}

QRect SectorView::imageRect() const {
    const QRect src = sourceRect();
    if (src.isEmpty()) return {};
    const QRect area = imageArea();
    const QSize scaled = src.size().scaled(area.size(), Qt::KeepAspectRatio);
    return QRect(area.x() + (area.width() - scaled.width()) / 2, area.y() + (area.height() - scaled.height()) / 2, scaled.width(),
                 scaled.height());
}

int SectorView::renderSide(int minSide, int maxSide) const {
    // The sector is about 0.7 of the square image's height: the square that gives one image
    // pixel per screen pixel (zoomed: in the region shown), rounded up to a multiple of 64.
    const QRect area = imageArea();
    const double side = m_zoom * std::max(double(area.width()), area.height() / kSectorHeightFraction);
    return std::clamp(int(std::ceil(side / 64.0)) * 64, minSide, maxSide);
}

void SectorView::paintEvent(QPaintEvent*) {
    QPainter p(this);
    p.fillRect(rect(), Qt::black);
    p.setRenderHint(QPainter::Antialiasing);
    p.setPen(QColor(200, 200, 200));
    p.drawText(QRect(8, 4, width() - 16, 18), Qt::AlignLeft | Qt::AlignVCenter, m_title);
    if (!m_header.isEmpty()) {  // beside the title, elided where the view is narrow
        const int titleWidth = p.fontMetrics().horizontalAdvance(m_title) + kHeaderGapPx;
        const QString shown = p.fontMetrics().elidedText(m_header, Qt::ElideRight, std::max(0, width() - 16 - titleWidth));
        p.setPen(QColor(120, 200, 255));
        p.drawText(QRect(8 + titleWidth, 4, width() - 16 - titleWidth, 18), Qt::AlignRight | Qt::AlignVCenter, shown);
        p.setPen(QColor(200, 200, 200));
    }
    if (m_image.isNull()) {
        p.drawText(rect(), Qt::AlignCenter, m_message.isEmpty() ? QStringLiteral("No image") : m_message);
        return;
    }
    const QRect target = imageRect();
    p.drawImage(QRectF(target), m_image, m_plain ? QRectF(sourceRect()) : shownSource());
    if (m_plain) {
        const QRect band(target.left(), target.bottom() - 22, target.width(), 22);
        p.fillRect(band, QColor(0, 0, 0, 170));
        p.setPen(QColor(240, 190, 90));
        p.drawText(band, Qt::AlignCenter, m_caption);
        return;
    }
    paintDepthScale(p, target);

    // Omniplane dial (top right): a half circle with the plane's angle, 0 deg to the right.
    const QPointF c(target.right() - 30, target.top() + 34);
    const double r = 20;
    p.setPen(QPen(QColor(230, 230, 230), 1.5));
    p.drawArc(QRectF(c.x() - r, c.y() - r, 2 * r, 2 * r), 0, 180 * 16);
    const double a = qDegreesToRadians(m_omniplaneDeg);
    p.setPen(QPen(QColor(255, 210, 80), 2.5));
    p.drawLine(c, c + QPointF(r * std::cos(a), -r * std::sin(a)));
    p.setPen(QColor(255, 210, 80));
    p.drawText(QRectF(c.x() - 30, c.y() + 2, 60, 16), Qt::AlignCenter, QString::number(qRound(m_omniplaneDeg)) + QChar(0xB0));
    if (m_zoom > 1) {
        p.setPen(QColor(120, 200, 255));
        p.drawText(QRect(target.left() + 4, target.top() + 2, 120, 16), Qt::AlignLeft, QStringLiteral("Zoom ×%1").arg(m_zoom, 0, 'f', 1));
    }
    p.setClipRect(target);  // a zoomed region's marks end at its edge
    paintCalipers(p);
    paintTrace(p);
}

// A tick per centimetre down the right side, labelled every 2 cm; zoomed, the region's depths.
void SectorView::paintDepthScale(QPainter& p, const QRect& target) const {
    const int x = target.right() + 6;
    p.setPen(QColor(120, 200, 255));
    for (int cm = 0; cm * 10 <= m_depthMm; ++cm) {
        const int y = int(std::lround(widgetAt(QPointF(0, cm * 10)).y()));
        if (y < target.top() - 1 || y > target.bottom() + 1) continue;
        p.drawLine(x, y, x + (cm % 2 == 0 ? 8 : 4), y);
        if (cm % 2 == 0 && cm > 0) p.drawText(x + 10, y + 4, QString::number(cm));
    }
    p.drawText(x, std::min(target.bottom(), int(widgetAt(QPointF(0, m_depthMm)).y())) + 18, QStringLiteral("cm"));
}

void SectorView::setTool(Tool tool) {
    m_tool = tool;
    if (tool != Tool::Distance) clearCalipers();
    if (tool != Tool::Trace && !m_trace.empty()) {
        m_trace.clear();
        m_traceFinished = false;
        update();
        Q_EMIT traceChanged();
    }
    setCursor(tool == Tool::None ? Qt::ArrowCursor : Qt::CrossCursor);
}

std::optional<double> SectorView::traceAreaCm2() const {
    if (!m_traceFinished) return std::nullopt;
    std::vector<usim::measure::PlanePoint> outline;
    for (const QPointF& q : m_trace) outline.emplace_back(q.x(), q.y());
    return usim::measure::outlineAreaMm2(outline) / kMm2PerCm2;
}

void SectorView::finishTrace() {
    if (m_traceFinished || m_trace.size() < 3) return;
    m_traceFinished = true;
    update();
    Q_EMIT traceChanged();
}

void SectorView::addTracePoint(const QPointF& mm) {
    if (m_traceFinished) m_trace.clear(), m_traceFinished = false;
    m_trace.push_back(mm);
    update();
    Q_EMIT traceChanged();
}

void SectorView::clearCalipers() {
    if (m_caliper.empty()) return;
    m_caliper.clear();
    update();
    Q_EMIT caliperChanged();
}

std::optional<double> SectorView::caliperMm() const {
    if (m_caliper.size() < 2) return std::nullopt;
    const QPointF d = m_caliper[1] - m_caliper[0];
    return std::hypot(d.x(), d.y());
}

// The image is drawn from sourceRect() onto imageRect(); a pixel's centre is at its index + 1/2
// there, and the plane's origin is the apex (SectorLayout's convention: the apex column at the
// image's centre).
std::optional<QPointF> SectorView::planeAt(const QPointF& w) const {
    const QRect target = imageRect();
    const QRectF src = shownSource();
    if (m_plain || target.isEmpty() || !QRectF(target).contains(w)) return std::nullopt;
    const double px = src.left() + (w.x() - target.left()) * src.width() / target.width() - 0.5;
    const double py = src.top() + (w.y() - target.top()) * src.height() / target.height() - 0.5;
    const double apexX = 0.5 * (m_image.width() - 1);
    return QPointF((px - apexX) * m_mmPerPixel, (py - m_apexYPx) * m_mmPerPixel);
}

QPointF SectorView::widgetAt(const QPointF& mm) const {
    const QRect target = imageRect();
    const QRectF src = shownSource();
    const double px = mm.x() / m_mmPerPixel + 0.5 * (m_image.width() - 1), py = mm.y() / m_mmPerPixel + m_apexYPx;
    return QPointF(target.left() + (px + 0.5 - src.left()) * target.width() / src.width(),
                   target.top() + (py + 0.5 - src.top()) * target.height() / src.height());
}

void SectorView::setMmodeCursor(std::optional<double> deg) {
    m_mmodeDeg = deg;
    update();
}

void SectorView::mousePressEvent(QMouseEvent* event) {
    QWidget::mousePressEvent(event);
    if (event->button() != Qt::LeftButton) return;
    const std::optional<QPointF> at = planeAt(event->position());
    if (!at) return;
    switch (m_tool) {
    case Tool::None: Q_EMIT pressedAt(*at); return;
    case Tool::Distance:
        if (m_caliper.size() >= 2) m_caliper.clear();
        m_caliper.push_back(*at);
        update();
        Q_EMIT caliperChanged();
        return;
    case Tool::Trace: {
        const bool backToFirst = !m_traceFinished && m_trace.size() >= 3 &&
                                 QLineF(widgetAt(m_trace.front()), event->position()).length() <= kTraceClosePx;
        if (backToFirst) finishTrace();
        else addTracePoint(*at);
        return;
    }
    }
}

void SectorView::mouseMoveEvent(QMouseEvent* event) {
    QWidget::mouseMoveEvent(event);
    if (m_tool != Tool::Trace || !(event->buttons() & Qt::LeftButton) || m_traceFinished || m_trace.empty()) return;
    const std::optional<QPointF> at = planeAt(event->position());
    if (at && QLineF(widgetAt(m_trace.back()), event->position()).length() >= kTraceStepPx) addTracePoint(*at);
}

void SectorView::mouseDoubleClickEvent(QMouseEvent* event) {
    if (m_tool == Tool::Trace && event->button() == Qt::LeftButton) finishTrace();  // the first click laid the point
    else QWidget::mouseDoubleClickEvent(event);
}

void SectorView::wheelEvent(QWheelEvent* event) {
    const std::optional<QPointF> at = planeAt(event->position());
    if (!at || event->angleDelta().y() == 0) return QWidget::wheelEvent(event);
    const double z = std::clamp(m_zoom * std::pow(kWheelZoomStep, event->angleDelta().y() / 120.0), 1.0, kMaxZoom);
    // The plane point under the pointer stays under it: the centre moves towards it.
    const QPointF centre = *at - (*at - (m_zoom > 1 ? m_zoomCentre : QPointF(0, 0.5 * m_depthMm))) * (m_zoom / z);
    setZoom(z, centre);
    event->accept();
}

void SectorView::paintCalipers(QPainter& p) const {
    if (m_plain || m_image.isNull()) return;
    if (m_mmodeDeg) {
        const double a = qDegreesToRadians(*m_mmodeDeg);
        p.setPen(QPen(QColor(255, 255, 255, 200), 1, Qt::DotLine));
        p.drawLine(widgetAt(QPointF(0, 0)), widgetAt(QPointF(m_depthMm * std::sin(a), m_depthMm * std::cos(a))));
    }
    if (m_caliper.empty()) return;
    const QColor colour = kMeasureColour;
    p.setPen(QPen(colour, 1.5));
    std::vector<QPointF> ends;
    for (const QPointF& mm : m_caliper) {
        ends.push_back(widgetAt(mm));
        drawMeasureMark(p, ends.back(), kCaliperMarkPx);
    }
    if (ends.size() < 2) return;
    p.setPen(QPen(colour, 1, Qt::DashLine));
    p.drawLine(ends[0], ends[1]);
    const QPointF mid = 0.5 * (ends[0] + ends[1]);
    p.setPen(colour);
    p.drawText(QRectF(mid.x() + 6, mid.y() - 18, 90, 16), Qt::AlignLeft | Qt::AlignVCenter, QStringLiteral("%1 mm").arg(*caliperMm(), 0, 'f', 1));
}

void SectorView::paintTrace(QPainter& p) const {
    if (m_plain || m_image.isNull() || m_trace.empty()) return;
    QPolygonF line;
    for (const QPointF& mm : m_trace) line << widgetAt(mm);
    p.setPen(QPen(kMeasureColour, 1.5));
    p.drawPolyline(line);
    drawMeasureMark(p, line.front(), kCaliperMarkPx);
    if (!m_traceFinished) return;
    p.setPen(QPen(kMeasureColour, 1, Qt::DashLine));
    p.drawLine(line.back(), line.front());  // the closing segment (a cavity's annulus)
    const QRectF box = line.boundingRect();
    p.setPen(kMeasureColour);
    p.drawText(QRectF(box.right() + 6, box.center().y() - 8, 100, 16), Qt::AlignLeft | Qt::AlignVCenter,
               QStringLiteral("%1 cm²").arg(*traceAreaCm2(), 0, 'f', 2));
}

} // namespace teesim::ui
