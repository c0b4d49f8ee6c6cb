#pragma once
// The one place where cv::Mat crosses into Qt.

#include <QImage>

#include <opencv2/core.hpp>

namespace teesim::ui {

// CV_8UC1 -> Grayscale8, CV_8UC3 (BGR) -> RGB888; a deep copy.
QImage toQImage(const cv::Mat& mat);
// Grayscale8 -> CV_8UC1, any other format -> CV_8UC3 (BGR); a deep copy.
cv::Mat toMat(const QImage& image);

} // namespace teesim::ui
