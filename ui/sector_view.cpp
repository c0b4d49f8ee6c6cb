#include "ui/sector_view.h"

#include <QMouseEvent>
#include <QPainter>
#include <QtMath>

#include <algorithm>
#include <cmath>

namespace teesim::ui {

namespace {
constexpr int kHeaderGapPx = 12;      // between the title and the machine's header
constexpr double kCaliperMarkPx = 6;  // a caliper end's cross, half its size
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
    // pixel per screen pixel, rounded up to a multiple of 64.
    const QRect area = imageArea();
    const double side = std::max(double(area.width()), area.height() / kSectorHeightFraction);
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
    const QRect src = sourceRect();
    p.drawImage(target, m_image, src);
    if (m_plain) {
        const QRect band(target.left(), target.bottom() - 22, target.width(), 22);
        p.fillRect(band, QColor(0, 0, 0, 170));
        p.setPen(QColor(240, 190, 90));
        p.drawText(band, Qt::AlignCenter, m_caption);
        return;
    }

    // Depth scale: a tick per centimetre down the right side, labelled every 2 cm.
    const double pxPerMm = double(target.height()) / (src.height() * m_mmPerPixel);
    const int x = target.right() + 6;
    p.setPen(QColor(120, 200, 255));
    for (int cm = 0; cm * 10 <= m_depthMm; ++cm) {
        const int y = target.top() + 2 + int(cm * 10 * pxPerMm);
        p.drawLine(x, y, x + (cm % 2 == 0 ? 8 : 4), y);
        if (cm % 2 == 0 && cm > 0) p.drawText(x + 10, y + 4, QString::number(cm));
    }
    p.drawText(x, target.top() + int(m_depthMm * pxPerMm) + 18, QStringLiteral("cm"));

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
    paintCalipers(p);
}

void SectorView::setMeasuring(bool on) {
    m_measuring = on;
    if (!on) clearCalipers();
    setCursor(on ? Qt::CrossCursor : Qt::ArrowCursor);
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
    const QRect target = imageRect(), src = sourceRect();
    if (m_plain || target.isEmpty() || !QRectF(target).contains(w)) return std::nullopt;
    const double px = (w.x() - target.left()) * src.width() / target.width() - 0.5;
    const double py = (w.y() - target.top()) * src.height() / target.height() - 0.5;
    const double apexX = 0.5 * (m_image.width() - 1);
    return QPointF((px - apexX) * m_mmPerPixel, (py - m_apexYPx) * m_mmPerPixel);
}

QPointF SectorView::widgetAt(const QPointF& mm) const {
    const QRect target = imageRect(), src = sourceRect();
    const double px = mm.x() / m_mmPerPixel + 0.5 * (m_image.width() - 1), py = mm.y() / m_mmPerPixel + m_apexYPx;
    return QPointF(target.left() + (px + 0.5) * target.width() / src.width(), target.top() + (py + 0.5) * target.height() / src.height());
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
    if (!m_measuring) {
        Q_EMIT pressedAt(*at);
        return;
    }
    if (m_caliper.size() >= 2) m_caliper.clear();
    m_caliper.push_back(*at);
    update();
    Q_EMIT caliperChanged();
}

void SectorView::paintCalipers(QPainter& p) const {
    if (m_plain || m_image.isNull()) return;
    if (m_mmodeDeg) {
        const double a = qDegreesToRadians(*m_mmodeDeg);
        p.setPen(QPen(QColor(255, 255, 255, 200), 1, Qt::DotLine));
        p.drawLine(widgetAt(QPointF(0, 0)), widgetAt(QPointF(m_depthMm * std::sin(a), m_depthMm * std::cos(a))));
    }
    if (m_caliper.empty()) return;
    const QColor colour(120, 255, 160);
    p.setPen(QPen(colour, 1.5));
    std::vector<QPointF> ends;
    for (const QPointF& mm : m_caliper) {
        const QPointF w = widgetAt(mm);
        ends.push_back(w);
        p.drawLine(w - QPointF(kCaliperMarkPx, 0), w + QPointF(kCaliperMarkPx, 0));
        p.drawLine(w - QPointF(0, kCaliperMarkPx), w + QPointF(0, kCaliperMarkPx));
    }
    if (ends.size() < 2) return;
    p.setPen(QPen(colour, 1, Qt::DashLine));
    p.drawLine(ends[0], ends[1]);
    const QPointF mid = 0.5 * (ends[0] + ends[1]);
    p.setPen(colour);
    p.drawText(QRectF(mid.x() + 6, mid.y() - 18, 90, 16), Qt::AlignLeft | Qt::AlignVCenter, QStringLiteral("%1 mm").arg(*caliperMm(), 0, 'f', 1));
}

} // namespace teesim::ui
