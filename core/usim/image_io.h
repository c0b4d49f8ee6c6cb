#pragma once
// Writing simulator images: PNG files written atomically, and the colour label overlay
// used by the CLI, the README pictures and the trainer's teaching mode.

#include "anatomy/tissue_table.h"

#include <opencv2/core.hpp>

#include <string>
#include <vector>

namespace teesim::usim {

// Encodes as PNG and writes via temp file + rename; throws teesim::Error naming the path.
void writePngAtomic(const std::string& path, const cv::Mat& image);

// A loop of frames (same size and type, CV_8UC1 or CV_8UC3) as an animated PNG: each frame
// shown for `frameMs` milliseconds, played forever; viewers without APNG show the first frame.
// Throws teesim::Error for no frames, mismatched frames or a delay outside (0, 65535] ms.
std::vector<unsigned char> encodeAnimatedPng(const std::vector<cv::Mat>& frames, int frameMs);
void writeAnimatedPngAtomic(const std::string& path, const std::vector<cv::Mat>& frames, int frameMs);
// The frames of an animated PNG written by encodeAnimatedPng (each decoded as a PNG of its own);
// a plain PNG is one frame. Throws teesim::Error on a malformed file.
std::vector<cv::Mat> decodeAnimatedPng(const std::vector<unsigned char>& bytes);

// B-mode (CV_8UC1) blended with the label colours (alpha in [0, 1]); BGR CV_8UC3.
// Label 0 and soft tissue stay uncoloured.
cv::Mat labelOverlay(const cv::Mat& bmode, const cv::Mat& labels, const anatomy::TissueTable& tissues, double alpha = 0.45);

// Side-by-side tiles with a caption under each (all tiles resized to the first one's size).
cv::Mat montage(const std::vector<cv::Mat>& tiles, const std::vector<std::string>& captions, int columns);

} // namespace teesim::usim
