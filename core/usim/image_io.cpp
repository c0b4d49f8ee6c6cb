#include "usim/image_io.h"

#include "common/atomic_file.h"
#include "common/error.h"

#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include <array>
#include <cstdint>
#include <cstring>

namespace teesim::usim {

namespace {

constexpr std::array<unsigned char, 8> kPngSignature = {0x89, 'P', 'N', 'G', '\r', '\n', 0x1a, '\n'};
constexpr size_t kChunkOverheadBytes = 12;  // length, type, CRC

uint32_t crc32(const unsigned char* data, size_t n, uint32_t crc = 0) {
    static const std::array<uint32_t, 256> table = [] {
        std::array<uint32_t, 256> t{};
        for (uint32_t i = 0; i < 256; ++i) {
            uint32_t c = i;
            for (int k = 0; k < 8; ++k) c = (c & 1) ? 0xEDB88320u ^ (c >> 1) : c >> 1;
            t[i] = c;
        }
        return t;
    }();
    crc = ~crc;
    for (size_t i = 0; i < n; ++i) crc = table[(crc ^ data[i]) & 0xff] ^ (crc >> 8);
    return ~crc;
}

void putU32(std::vector<unsigned char>& out, uint32_t v) {
    for (int s = 24; s >= 0; s -= 8) out.push_back(static_cast<unsigned char>(v >> s));
}
void putU16(std::vector<unsigned char>& out, uint32_t v) {
    out.push_back(static_cast<unsigned char>(v >> 8));
    out.push_back(static_cast<unsigned char>(v));
}
uint32_t getU32(const unsigned char* p) { return uint32_t(p[0]) << 24 | uint32_t(p[1]) << 16 | uint32_t(p[2]) << 8 | p[3]; }

void putChunk(std::vector<unsigned char>& out, const char type[4], const std::vector<unsigned char>& data) {
    putU32(out, static_cast<uint32_t>(data.size()));
    const size_t start = out.size();
    out.insert(out.end(), type, type + 4);
    out.insert(out.end(), data.begin(), data.end());
    putU32(out, crc32(out.data() + start, out.size() - start));
}

struct Chunk {
    std::string type;
    std::vector<unsigned char> data;
};

// The chunks of a PNG file, their CRCs checked.
std::vector<Chunk> readChunks(const std::vector<unsigned char>& png, const char* what) {
    if (png.size() < kPngSignature.size() || std::memcmp(png.data(), kPngSignature.data(), kPngSignature.size()) != 0)
        throw Error(std::string(what) + ": not a PNG file (bad signature)");
    std::vector<Chunk> chunks;
    for (size_t at = kPngSignature.size(); at < png.size();) {
        if (png.size() - at < kChunkOverheadBytes) throw Error(std::string(what) + ": truncated PNG chunk");
        const uint32_t n = getU32(png.data() + at);
        if (n > png.size() - at - kChunkOverheadBytes) throw Error(std::string(what) + ": truncated PNG chunk");
        const unsigned char* type = png.data() + at + 4;
        if (crc32(type, n + 4) != getU32(type + 4 + n)) throw Error(std::string(what) + ": PNG chunk CRC mismatch");
        chunks.push_back({std::string(reinterpret_cast<const char*>(type), 4), {type + 4, type + 4 + n}});
        at += kChunkOverheadBytes + n;
        if (chunks.back().type == "IEND") break;
    }
    return chunks;
}

std::vector<unsigned char> frameControl(uint32_t sequence, const cv::Mat& frame, int frameMs) {
    std::vector<unsigned char> d;
    putU32(d, sequence);
    putU32(d, static_cast<uint32_t>(frame.cols));
    putU32(d, static_cast<uint32_t>(frame.rows));
    putU32(d, 0);  // x offset
    putU32(d, 0);  // y offset
    putU16(d, static_cast<uint32_t>(frameMs));
    putU16(d, 1000);  // the delay's denominator: milliseconds
    d.push_back(0);   // dispose: none
    d.push_back(0);   // blend: replace the region
    return d;
}

} // namespace

std::vector<unsigned char> encodeAnimatedPng(const std::vector<cv::Mat>& frames, int frameMs) {
    if (frames.empty()) throw Error("animated PNG: no frames");
    if (frameMs <= 0 || frameMs > 65535) throw Error("animated PNG: frame time " + std::to_string(frameMs) + " ms outside (0, 65535]");
    std::vector<unsigned char> out(kPngSignature.begin(), kPngSignature.end());
    uint32_t sequence = 0;
    for (size_t i = 0; i < frames.size(); ++i) {
        const cv::Mat& f = frames[i];
        if (f.size() != frames[0].size() || f.type() != frames[0].type() || (f.type() != CV_8UC1 && f.type() != CV_8UC3))
            throw Error("animated PNG: frame " + std::to_string(i) + " differs in size or type from the first (8-bit grey or BGR)");
        std::vector<unsigned char> png;
        if (!cv::imencode(".png", f, png)) throw Error("animated PNG: cannot encode frame " + std::to_string(i));
        const std::vector<Chunk> chunks = readChunks(png, "animated PNG frame");
        if (i == 0) {
            putChunk(out, "IHDR", chunks.at(0).data);
            std::vector<unsigned char> actl;
            putU32(actl, static_cast<uint32_t>(frames.size()));
            putU32(actl, 0);  // plays: forever
            putChunk(out, "acTL", actl);
        }
        putChunk(out, "fcTL", frameControl(sequence++, f, frameMs));
        for (const Chunk& c : chunks) {
            if (c.type != "IDAT") continue;
            if (i == 0) {
                putChunk(out, "IDAT", c.data);
                continue;
            }
            std::vector<unsigned char> fdat;
            putU32(fdat, sequence++);
            fdat.insert(fdat.end(), c.data.begin(), c.data.end());
            putChunk(out, "fdAT", fdat);
        }
    }
    putChunk(out, "IEND", {});
    return out;
}

void writeAnimatedPngAtomic(const std::string& path, const std::vector<cv::Mat>& frames, int frameMs) {
    writeFileAtomic(path, encodeAnimatedPng(frames, frameMs));
}

std::vector<cv::Mat> decodeAnimatedPng(const std::vector<unsigned char>& bytes) {
    const std::vector<Chunk> chunks = readChunks(bytes, "animated PNG");
    if (chunks.empty() || chunks[0].type != "IHDR") throw Error("animated PNG: the first chunk is not IHDR");
    std::vector<std::vector<unsigned char>> data;  // each frame's image data
    bool inFrame = false;
    for (const Chunk& c : chunks) {
        if (c.type == "fcTL") {
            data.emplace_back();
            inFrame = true;
        } else if (c.type == "IDAT" || c.type == "fdAT") {
            if (!inFrame) data.emplace_back(), inFrame = true;  // a plain PNG, or a default image outside the loop
            const size_t skip = c.type == "fdAT" ? 4 : 0;
            if (c.data.size() < skip) throw Error("animated PNG: short fdAT chunk");
            data.back().insert(data.back().end(), c.data.begin() + long(skip), c.data.end());
        }
    }
    std::vector<cv::Mat> frames;
    for (size_t i = 0; i < data.size(); ++i) {
        std::vector<unsigned char> png(kPngSignature.begin(), kPngSignature.end());
        putChunk(png, "IHDR", chunks[0].data);
        putChunk(png, "IDAT", data[i]);
        putChunk(png, "IEND", {});
        cv::Mat f = cv::imdecode(png, cv::IMREAD_UNCHANGED);
        if (f.empty()) throw Error("animated PNG: frame " + std::to_string(i) + " does not decode");
        frames.push_back(f);
    }
    return frames;
}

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
