#pragma once
// Shows a TEE sector image the way TEE machines do: the image, a depth scale in centimetres
// along the sector's edge and the omniplane angle as a dial with its value.

#include <QImage>
#include <QPointF>
#include <QWidget>

#include <optional>
#include <vector>

namespace teesim::ui {

class SectorView : public QWidget {
    Q_OBJECT
public:
    explicit SectorView(const QString& title, QWidget* parent = nullptr);
    // The image, its scale (mm per image pixel, depth of the sector, the apex's row) and the
    // omniplane angle.
    void setImage(const QImage& image, double mmPerPixel, double depthMm, double omniplaneDeg, double apexYPx = 0);
    void setMessage(const QString& message);
    // The machine's settings as its image header shows them (right of the title).
    void setHeader(const QString& header);
    const QString& header() const { return m_header; }
    // An image without a scale (a goal image from a file): drawn whole, keeping its aspect,
    // without depth scale or omniplane dial, with `caption` across its foot.
    void setPlainImage(const QImage& image, const QString& caption);
    bool plain() const { return m_plain; }
    const QImage& image() const { return m_image; }
    double depthMm() const { return m_depthMm; }        // the shown image's scale
    double mmPerPixel() const { return m_mmPerPixel; }
    // Where the sector is drawn (widget pixels): the image cropped to the sector's depth,
    // scaled to the free area keeping its aspect, centred; empty without an image.
    QRect imageRect() const;
    // The square render size that shows the sector at about one image pixel per screen pixel.
    int renderSide(int minSide, int maxSide) const;
    QSize sizeHint() const override { return {420, 340}; }

    // The measurement tools; one at a time. Distance calipers: a left click puts a caliper's end
    // there; with two ends the view shows their distance in the image's true scale (mm), and a
    // third click starts a new measurement. Trace: clicks (or a drag) lay an outline's points; a
    // double click, or a click back on its first point, ends it, and the view shows the area it
    // encloses (cm²). A cavity is traced from one annulus hinge round to the other: the closing
    // segment is the annulus. The points are held in the image plane (lateral and depth mm from
    // the apex), so they stay on the same tissue when the depth, the sector width or the zoom
    // changes. Choosing a tool clears what the other one measured.
    enum class Tool { None, Distance, Trace };
    void setTool(Tool tool);
    Tool tool() const { return m_tool; }
    bool measuring() const { return m_tool == Tool::Distance; }
    void clearCalipers();
    const std::vector<QPointF>& caliperEnds() const { return m_caliper; }  // x lateral mm, y depth mm
    std::optional<double> caliperMm() const;                              // with two ends
    const std::vector<QPointF>& trace() const { return m_trace; }          // plane mm, in the order laid
    bool traceFinished() const { return m_traceFinished; }
    std::optional<double> traceAreaCm2() const;                           // a finished trace's
    void finishTrace();  // ends the trace being laid (at least 3 points)

    // Zoom of a region (the image's true scale is kept: calipers and traces measure in mm at any
    // zoom): the factor in [1, kMaxZoom] and the plane point (mm) at the view's centre, moved
    // inwards where the region would leave the sector's image. The mouse wheel zooms about the
    // pointer.
    static constexpr double kMaxZoom = 4.0;
    void setZoom(double factor, std::optional<QPointF> centreMm = std::nullopt);
    double zoom() const { return m_zoom; }
    QPointF zoomCentre() const { return m_zoomCentre; }
    // The M-mode cursor: a line from the apex at an angle from the centre line (degrees, positive
    // to the right); none: not drawn.
    void setMmodeCursor(std::optional<double> deg);
    // A widget pixel's point in the image plane (none off the image or without a scaled one), and back.
    std::optional<QPointF> planeAt(const QPointF& widgetPx) const;
    QPointF widgetAt(const QPointF& planeMm) const;

Q_SIGNALS:
    void caliperChanged();
    void traceChanged();
    void zoomChanged(double factor);
    void pressedAt(QPointF planeMm);  // a left click on the sector while not measuring

protected:
    void paintEvent(QPaintEvent*) override;
    void mousePressEvent(QMouseEvent* event) override;
    void mouseMoveEvent(QMouseEvent* event) override;
    void mouseDoubleClickEvent(QMouseEvent* event) override;
    void wheelEvent(QWheelEvent* event) override;

private:
    QRect imageArea() const;
    QRect sourceRect() const;     // the image's rows that hold the sector (apex margin + depth)
    QRectF shownSource() const;   // the part of sourceRect() shown: all of it, or the zoomed region
    void paintDepthScale(QPainter& p, const QRect& target) const;
    void paintCalipers(QPainter& p) const;
    void paintTrace(QPainter& p) const;
    void addTracePoint(const QPointF& planeMm);
    QString m_title, m_message, m_caption, m_header;
    bool m_plain = false;
    QImage m_image;
    double m_mmPerPixel = 1, m_depthMm = 140, m_omniplaneDeg = 0, m_apexYPx = 0;
    Tool m_tool = Tool::None;
    double m_zoom = 1;
    QPointF m_zoomCentre{0, 70};
    std::optional<double> m_mmodeDeg;
    std::vector<QPointF> m_caliper;
    std::vector<QPointF> m_trace;
    bool m_traceFinished = false;
};

} // namespace teesim::ui
