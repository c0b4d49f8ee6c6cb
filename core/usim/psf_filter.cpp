#include "usim/psf_filter.h"

#include "common/error.h"

#include <algorithm>
#include <cstddef>
#include <string>

namespace teesim::usim {

HalfKernel halfKernelOf(const cv::Mat& kernel) {
    if (kernel.type() != CV_32FC1 || kernel.cols != 1 || kernel.rows % 2 != 1)
        throw Error("point-spread kernel: expected an odd [n, 1] float kernel, got " + std::to_string(kernel.rows) + "x" +
                    std::to_string(kernel.cols));
    const int r = kernel.rows / 2;
    HalfKernel h(static_cast<size_t>(r) + 1);
    for (int t = 0; t <= r; ++t) {
        if (kernel.at<float>(r + t) != kernel.at<float>(r - t))
            throw Error("point-spread kernel: not symmetric at distance " + std::to_string(t));
        h[static_cast<size_t>(t)] = kernel.at<float>(r + t);
    }
    return h;
}

void filterRows(cv::Mat& image, const HalfKernel& h, std::vector<float>& scratch) {
    const int r = static_cast<int>(h.size()) - 1, n = image.cols;
    if (r < 1 || n < 1) return;
    scratch.resize(static_cast<size_t>(n + 2 * r));
    for (int i = 0; i < image.rows; ++i) {
        float* row = image.ptr<float>(i);
        std::fill(scratch.begin(), scratch.begin() + r, row[0]);
        std::copy(row, row + n, scratch.begin() + r);
        std::fill(scratch.begin() + r + n, scratch.end(), row[n - 1]);
        const float* p = scratch.data() + r;
        for (int j = 0; j < n; ++j) row[j] = h[0] * p[j];
        for (int t = 1; t <= r; ++t) {
            const float k = h[static_cast<size_t>(t)];
            for (int j = 0; j < n; ++j) row[j] += k * (p[j - t] + p[j + t]);
        }
    }
}

void filterColumns(cv::Mat& image, int j0, int j1, const HalfKernel& h, std::vector<float>& scratch) {
    const int r = static_cast<int>(h.size()) - 1, rows = image.rows, w = j1 - j0;
    if (r < 1 || w < 1 || rows < 1) return;
    scratch.resize(static_cast<size_t>(rows) * w);
    for (int i = 0; i < rows; ++i)
        std::copy(image.ptr<float>(i) + j0, image.ptr<float>(i) + j1, scratch.begin() + static_cast<ptrdiff_t>(i) * w);
    auto line = [&](int i) { return scratch.data() + static_cast<ptrdiff_t>(std::clamp(i, 0, rows - 1)) * w; };
    for (int i = 0; i < rows; ++i) {
        float* o = image.ptr<float>(i) + j0;
        const float* c = line(i);
        for (int j = 0; j < w; ++j) o[j] = h[0] * c[j];
        for (int t = 1; t <= r; ++t) {
            const float k = h[static_cast<size_t>(t)];
            const float *a = line(i - t), *b = line(i + t);
            for (int j = 0; j < w; ++j) o[j] += k * (a[j] + b[j]);
        }
    }
}

} // namespace teesim::usim
