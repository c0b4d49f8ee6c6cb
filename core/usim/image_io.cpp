#include "usim/image_io.h"

#include "common/atomic_file.h"
#include "common/error.h"

#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

namespace teesim::usim {

void writePngAtomic(const std::string& path, const cv::Mat& image) {
    std::vector<unsigned char> bytes;
    if (image.empty() || !cv::imencode(".png", image, bytes)) throw Error(path + ": cannot encode PNG");
    writeFileAtomic(path, bytes);
}

cv::Mat labelOverlay(const cv::Mat& bmode, const cv::Mat& labels, const anatomy::TissueTable& tissues, double alpha) {
    TEE_CHECK(bmode.type() == CV_8UC1 && labels.type() == CV_8UC1 && bmode.size() == labels.size());
    cv::Mat out(bmode.size(), CV_8UC3);
    std::array<cv::Vec3b, 256> lut;
    std::array<bool, 256> tint{};
    for (int i = 0; i < 256; ++i) {
        const auto& c = tissues[i].colour;
        lut[i] = cv::Vec3b(c[2], c[1], c[0]);
        tint[i] = tissues.has(i) && i != anatomy::labels::kBackground && i != anatomy::labels::kSoftTissue;
    }
    for (int y = 0; y < bmode.rows; ++y)
        for (int x = 0; x < bmode.cols; ++x) {
            const uint8_t g = bmode.at<uint8_t>(y, x);
            const uint8_t l = labels.at<uint8_t>(y, x);
            cv::Vec3b px(g, g, g);
            if (tint[l])
                for (int k = 0; k < 3; ++k) px[k] = cv::saturate_cast<uint8_t>((1 - alpha) * g + alpha * lut[l][k]);
            out.at<cv::Vec3b>(y, x) = px;
        }
    return out;
}

cv::Mat montage(const std::vector<cv::Mat>& tiles, const std::vector<std::string>& captions, int columns) {
    TEE_CHECK(!tiles.empty() && columns > 0);
    const cv::Size size = tiles.front().size();
    const int captionH = 22;
    const int rows = (int(tiles.size()) + columns - 1) / columns;
    cv::Mat out(rows * (size.height + captionH), columns * size.width, CV_8UC3, cv::Scalar(24, 24, 24));
    for (size_t i = 0; i < tiles.size(); ++i) {
        cv::Mat t = tiles[i];
        if (t.channels() == 1) cv::cvtColor(t, t, cv::COLOR_GRAY2BGR);
        if (t.size() != size) cv::resize(t, t, size);
        const int cx = int(i % columns) * size.width, cy = int(i / columns) * (size.height + captionH);
        t.copyTo(out(cv::Rect(cx, cy, size.width, size.height)));
        if (i < captions.size())
            cv::putText(out, captions[i], {cx + 6, cy + size.height + 16}, cv::FONT_HERSHEY_SIMPLEX, 0.45,
                        cv::Scalar(235, 235, 235), 1, cv::LINE_AA);
    }
    return out;
}

} // namespace teesim::usim
