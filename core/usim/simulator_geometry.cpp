// The simulator's frame geometry per output size (docs/ARCHITECTURE.md §4): the polar grid
// the scan lines are traced on, the sub-rays' jitter, the point-spread kernels and the
// scan-conversion maps from the polar image to the sector; built once per size and cached.

#include "usim/simulator_internal.h"

#include "common/rng.h"

#include <opencv2/imgproc.hpp>

#include <algorithm>
#include <cmath>
#include <iterator>

namespace teesim::usim {

using namespace sim_detail;

namespace {

// Polar resolution follows the output (kLinesPerArcPx, kSamplesPerDepthPx), within the
// configured maxima. `half`: half the sector angle (rad).
void choosePolarGrid(const SectorConfig& sc, int width, double half, FrameGeometry& g) {
    const double depthPx = sc.depthMm / g.layout.mmPerPixel;
    const double arcPx = 2.0 * half * depthPx;
    if (sc.polarGrid == "fixed128") {
        g.samples = std::clamp(static_cast<int>(std::lround(2.0 * depthPx)), kFixedGridMin, sc.samplesPerLine);
        g.lines = std::clamp(static_cast<int>(std::lround(0.375 * width)), kFixedGridMin, sc.scanLines);
    } else {
        g.samples = std::clamp(static_cast<int>(std::lround(kSamplesPerDepthPx * depthPx)), kMinSamples, sc.samplesPerLine);
        g.lines = std::clamp(static_cast<int>(std::lround(kLinesPerArcPx * arcPx)), kMinScanLines, sc.scanLines);
    }
    g.drMm = sc.depthMm / g.samples;
    g.lineAngleRad.resize(g.lines);
    for (int i = 0; i < g.lines; ++i) g.lineAngleRad[i] = -half + 2.0 * half * i / (g.lines - 1);
}

// Sub-ray jitter: the first two at opposite quarter offsets (they also carry the
// speckle, two elevation planes); the rest spread by a fixed hash.
void jitterSubRays(int K, FrameGeometry& g) {
    g.subLatFrac.resize(static_cast<size_t>(g.lines) * K);
    g.subElevFrac.resize(static_cast<size_t>(g.lines) * K);
    for (int i = 0; i < g.lines; ++i) {
        for (int k = 0; k < K; ++k) {
            float lat = 0.0f, elev = 0.0f;
            if (K >= 2 && k < 2) {
                lat = k == 0 ? -0.25f : 0.25f;
                elev = k == 0 ? -0.25f : 0.25f;
            } else if (k >= 2) {
                lat = static_cast<float>(hash3(i, k, 1, 0xbea3u) * 0x1.0p-32 - 0.5);
                elev = static_cast<float>(hash3(i, k, 2, 0xbea3u) * 0x1.0p-32 - 0.5);
            }
            g.subLatFrac[static_cast<size_t>(i) * K + k] = lat;
            g.subElevFrac[static_cast<size_t>(i) * K + k] = elev;
        }
    }
}

// Point-spread function. It acts on the signed speckle amplitude, so scatterers within a
// resolution cell interfere: that interference is the speckle. Axially the pulse, but at
// least half an output pixel (speckle finer than a pixel would alias in the scan
// conversion); laterally the beam (FWHM beamWidthMm at 50 mm and 5 MHz, growing with depth
// and narrowing with frequency), again
// at least half an output pixel.
void buildPointSpread(const SimulatorConfig& cfg, double half, FrameGeometry& g) {
    const SectorConfig& sc = cfg.sector;
    const double axSigmaMm = std::max(kPulseSigmaMm5Mhz * 5.0 / sc.frequencyMhz, 0.5 * g.layout.mmPerPixel);
    const double axSigma = axSigmaMm / g.drMm;
    const int axK = oddKernel(axSigma);
    const cv::Mat kAxial = cv::getGaussianKernel(axK, std::max(axSigma, 0.01), CV_32F);
    g.kAxial = halfKernelOf(kAxial);
    g.axialPeak = kAxial.at<float>(axK / 2);
    g.axialEnergy = kAxial.dot(kAxial);
    const double beamAngleRad = beamAngleRadOf(cfg);
    const double lineStepRad = 2.0 * half / (g.lines - 1);
    const double edgesMm[] = {0.0, 8.0, 16.0, 28.0, 45.0, 70.0, 110.0, 1e9};
    for (size_t b = 0; b + 1 < std::size(edgesMm); ++b) {
        FrameGeometry::Band band;
        band.j0 = std::clamp(static_cast<int>(std::lround(edgesMm[b] / g.drMm)), 0, g.samples);
        band.j1 = std::clamp(static_cast<int>(std::lround(edgesMm[b + 1] / g.drMm)), 0, g.samples);
        if (band.j0 >= band.j1) continue;
        const double r = std::sqrt(std::max(edgesMm[b], 4.0) * std::min(edgesMm[b + 1], sc.depthMm));
        const double sigmaMm = std::max(beamAngleRad / 2.355 * r, 0.5 * g.layout.mmPerPixel);
        const double sigmaLines = sigmaMm / (r * lineStepRad);
        const int k = oddKernel(sigmaLines);
        const cv::Mat kIface = cv::getGaussianKernel(k, std::max(sigmaLines, 0.01), CV_32F);
        const cv::Mat kEcho = kIface / std::sqrt(kIface.dot(kIface));
        band.kIface = halfKernelOf(kIface);
        band.kEcho = halfKernelOf(kEcho);
        g.bands.push_back(band);
    }
}

// Sector spans per row and the scan-conversion maps.
void buildScanConversion(const SectorConfig& sc, int width, int height, double half, FrameGeometry& g) {
    g.rowSpan.assign(height, {0, 0});
    cv::Mat mapX(height, width, CV_32FC1, cv::Scalar(-16.0f));
    cv::Mat mapY(height, width, CV_32FC1, cv::Scalar(-16.0f));
    const float maxCol = static_cast<float>(g.samples - 1);
    const float maxRow = static_cast<float>(g.lines - 1);
    for (int y = 0; y < height; ++y) {
        int first = -1, last = -1;
        float* mx = mapX.ptr<float>(y);
        float* my = mapY.ptr<float>(y);
        for (int x = 0; x < width; ++x) {
            if (!g.layout.insideSector(sc, x, y)) continue;
            if (first < 0) first = x;
            last = x;
            double xm, dm;
            g.layout.pixelToPlane(x, y, xm, dm);
            const double r = std::hypot(xm, dm);
            const double theta = r > 0 ? std::atan2(xm, dm) : 0.0;
            mx[x] = std::clamp(static_cast<float>(r / g.drMm - 0.5), 0.0f, maxCol);
            my[x] = std::clamp(static_cast<float>((theta + half) / (2.0 * half) * (g.lines - 1)), 0.0f, maxRow);
        }
        // For sector angles <= 180 degrees each row's inside part is one interval.
        if (first >= 0) g.rowSpan[y] = {first, last + 1};
    }
    cv::convertMaps(mapX, mapY, g.map1, g.map2, CV_16SC2, false);
}

} // namespace

std::shared_ptr<const FrameGeometry> Simulator::Impl::geometry(const SimulatorConfig& cfg, int width, int height) {
    const auto key = std::make_pair(width, height);
    {
        std::lock_guard<std::mutex> lock(cacheMutex);
        if (auto it = cache.find(key); it != cache.end()) return it->second;
    }
    // Built outside the lock (a few ms at 512x512); a race only builds it twice.
    std::shared_ptr<const FrameGeometry> built = buildGeometry(cfg, width, height);
    std::lock_guard<std::mutex> lock(cacheMutex);
    auto [it, inserted] = cache.emplace(key, built);
    return it->second;
}

std::shared_ptr<FrameGeometry> Simulator::Impl::buildGeometry(const SimulatorConfig& cfg, int width, int height) const {
    const SectorConfig& sc = cfg.sector;
    auto g = std::make_shared<FrameGeometry>();
    g->layout = SectorLayout::make(sc, width, height);
    const double half = degToRad(sc.sectorAngleDeg) * 0.5;
    choosePolarGrid(sc, width, half, *g);
    jitterSubRays(cfg.echo.subRays, *g);
    buildPointSpread(cfg, half, *g);
    buildScanConversion(sc, width, height, half, *g);
    return g;
}

} // namespace teesim::usim
