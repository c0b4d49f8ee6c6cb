#pragma once
// The M-mode display under the live image, as an echo machine shows it: the B-mode image's
// brightness along one line through the sector (the M-mode cursor, from the apex at an angle),
// one column per frame shown, swept left to right over the last seconds with an erase bar ahead
// of the newest column. Two clicks on it measure the depth and the time between them (MAPSE:
// the mitral annulus' excursion along the cursor, in mm, in the image's true scale).

#include <QImage>
#include <QPointF>
#include <QWidget>

#include <optional>
#include <vector>

namespace teesim::ui {

class MmodeStrip : public QWidget {
    Q_OBJECT
public:
    static constexpr int kColumns = 240;     // frames kept: 8 s at 30 frames/s
    static constexpr int kSamples = 256;     // depths sampled along the cursor
    explicit MmodeStrip(QWidget* parent = nullptr);

    // The cursor's angle from the sector's centre line (degrees, positive to the image's right).
    void setCursorDeg(double deg);
    double cursorDeg() const { return m_cursorDeg; }
    // One frame: the B-mode image (grey) with its scale; its brightness along the cursor becomes
    // the next column. A new depth clears the sweep (the rows would mean other depths).
    void addFrame(const QImage& image, double mmPerPixel, double apexYPx, double depthMm, double seconds);
    void clear();
    int columnsWritten() const { return m_written; }
    const QImage& sweep() const { return m_sweep; }  // kColumns x kSamples, the newest column at newestColumn()
    int newestColumn() const { return (m_next + kColumns - 1) % kColumns; }
    double depthMm() const { return m_depthMm; }

    // Measuring on the sweep: two clicks' depth (mm) and time (s) apart; a third starts anew.
    std::optional<std::pair<double, double>> measurement() const;
    // A widget pixel's (column, depth mm) on the sweep, and back.
    std::optional<QPointF> sweepAt(const QPointF& widgetPx) const;
    QPointF widgetAt(int column, double depthMm) const;
    QSize sizeHint() const override { return {400, 120}; }

Q_SIGNALS:
    void measured();

protected:
    void paintEvent(QPaintEvent* event) override;
    void mousePressEvent(QMouseEvent* event) override;

private:
    QRect sweepRect() const;
    QImage m_sweep;
    std::vector<double> m_columnS;  // each column's time (s)
    int m_next = 0, m_written = 0;
    double m_cursorDeg = 0, m_depthMm = 0;
    std::vector<QPointF> m_ends;  // (column, depth mm)
};

} // namespace teesim::ui
