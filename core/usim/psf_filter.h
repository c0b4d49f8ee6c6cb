#pragma once
// The echo model's point-spread filters on the polar image (scan lines x samples, float):
// symmetric Gaussian kernels along the lines (axial) and across them (lateral), edges
// replicated. The same sums as OpenCV's separable filter with BORDER_REPLICATE, without its
// per-call set-up, which dominated at observation sizes (16 calls per frame).

#include <opencv2/core.hpp>

#include <vector>

namespace teesim::usim {

// A symmetric kernel of 2r + 1 taps as its centre tap, then the taps at distance 1..r.
using HalfKernel = std::vector<float>;
// From a [2r + 1, 1] CV_32F kernel (cv::getGaussianKernel); throws teesim::Error if it is not
// symmetric or of even length.
HalfKernel halfKernelOf(const cv::Mat& kernel);

// Along each row of a CV_32FC1 image, in place. `scratch` is reused between calls.
void filterRows(cv::Mat& image, const HalfKernel& h, std::vector<float>& scratch);
// Across the rows, on columns [j0, j1) of a CV_32FC1 image, in place.
void filterColumns(cv::Mat& image, int j0, int j1, const HalfKernel& h, std::vector<float>& scratch);

} // namespace teesim::usim
