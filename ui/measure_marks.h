#pragma once
// How the measurement tools draw on an image (the live image's calipers and traces, the M-mode
// sweep's calipers): one colour and one end mark for all of them.

#include <QColor>
#include <QPainter>
#include <QPointF>

namespace teesim::ui {

inline const QColor kMeasureColour(120, 255, 160);

// A measurement end: a cross of half-size `halfPx` at widget pixel `at`.
inline void drawMeasureMark(QPainter& p, const QPointF& at, double halfPx) {
    p.drawLine(at - QPointF(halfPx, 0), at + QPointF(halfPx, 0));
    p.drawLine(at - QPointF(0, halfPx), at + QPointF(0, halfPx));
}

} // namespace teesim::ui
