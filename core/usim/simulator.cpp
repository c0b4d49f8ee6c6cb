#include "usim/simulator.h"

#include "common/error.h"
#include "common/rng.h"
#include "usim/embree_scene.h"
#include "usim/psf_filter.h"
#include "usim/speckle_field.h"

#include <opencv2/imgproc.hpp>

#include <algorithm>
#include <array>
#include <cmath>
#include <cstring>
#include <map>
#include <mutex>
#include <sstream>
#include <utility>
#include <vector>

namespace teesim::usim {

namespace {

constexpr int kMinImageSize = 64;
constexpr int kMaxImageSize = 512;
constexpr double kTopMarginPx = 2.0;        // rows above the sector apex
constexpr float kMergeMm = 0.5f;            // crossings closer than this are one interface
constexpr int kMaxHitsPerRay = 128;
constexpr int kIncidencePower = 2;         // echo ~ |cos|^p: oblique specular interfaces return less
constexpr double kHardReflection = 0.9;     // least R entering air (lung, outside) or bone
constexpr double kAirImpedanceMRayl = 0.5;  // below: air-like (near-total reflection)
constexpr double kBoneImpedanceMRayl = 4.0; // above: bone-like (near-total reflection)
constexpr double kInterfaceGain = 1000.0;    // specular echo scale relative to tissue speckle
constexpr double kWhiteDb = 15.0;           // echo level (10 log10 of intensity) shown white at 0 dB gain
constexpr double kNoiseDb = kWhiteDb - 52.0;// electronic noise floor (intensity, dB)
constexpr double kSpeckleCellMm5Mhz = 0.5;  // speckle cell at 5 MHz; scales with the wavelength
constexpr double kSpeckleCellFraction = 0.8; // speckle cell at least this many output pixels
constexpr double kTwoSpeckleRaysBelowMmPerPx = 1.0; // coarser outputs sample the speckle on one sub-ray
// Polar resolution matched to the output: scan lines per output pixel of arc at full depth,
// axial samples per output pixel of depth, and the floors below which a frame would lose the
// sector's shape (a 64x64 frame gets 35 lines x 89 samples, not 128 x 128 shrunk afterwards).
constexpr double kLinesPerArcPx = 0.5;
constexpr double kSamplesPerDepthPx = 2.0;
constexpr int kMinScanLines = 16;
constexpr int kMinSamples = 32;
constexpr int kFixedGridMin = 128;  // "fixed128": lines and samples at any output size
constexpr double kPulseSigmaMm5Mhz = 0.25;  // axial point-spread sigma at 5 MHz
constexpr double kRefineStepMm = 8.0;       // label sampling inside long segments (mesh-less boundaries);
                                            // each lookup is a likely cache miss in a large volume
constexpr double kBeamReferenceDepthMm = 50.0; // EchoConfig.beamWidthMm is given at this depth
constexpr float kDeadIntensity = 1e-12f;    // below: the line is shadowed, stop the echo walk
constexpr int kSpecklePrefetchSamples = 8;   // speckle cells fetched this many samples ahead of their use
constexpr float kCellOffset = 65536.0f;     // keeps speckle cell coordinates positive (multiple of 128)
// A patient's CT, where it has one: inside each tissue the scattering follows the local HU.
constexpr int kCalciumHu = 500;             // at and above, in a non-bone tissue: calcification (contrast-filled blood stays below)
constexpr float kCalciumScatterMean = 2.0f; // calcium scatters strongly: about 13 dB over soft tissue, near white
constexpr double kCalciumAttDbPerCmMhz = 5.0; // and attenuates: a few mm of it shadow what lies behind (bone: 20)
constexpr float kHuPerScatterEFold = 150.0f; // tissue denser by this many HU than its typical scatters e times more
constexpr float kMinHuGain = 0.5f, kMaxHuGain = 2.0f;
constexpr double kBloodPoolDensity = 0.1;   // tissues scattering sparser than this are blood pools: iodine contrast does not echo

std::string fmt(double v) {
    std::ostringstream os;
    os << v;
    return os.str();
}

void requireRange(const char* config, const char* field, double v, double lo, double hi) {
    if (!(v >= lo && v <= hi))
        throw Error(std::string(config) + ": field '" + field + "' = " + fmt(v) + " must be in [" + fmt(lo) +
                    ", " + fmt(hi) + "]");
}

void checkImageSize(int width, int height) {
    if (width < kMinImageSize || width > kMaxImageSize || height < kMinImageSize || height > kMaxImageSize)
        throw Error("ultrasound image size " + std::to_string(width) + "x" + std::to_string(height) +
                    ": width and height must each be in [" + std::to_string(kMinImageSize) + ", " +
                    std::to_string(kMaxImageSize) + "]");
}

// Fast log2 for positive normal floats (|error| < 1e-4): log compression of every polar sample.
inline float fastLog2(float x) {
    uint32_t bits;
    std::memcpy(&bits, &x, sizeof bits);
    const float e = static_cast<float>(static_cast<int>(bits >> 23) - 127);
    bits = (bits & 0x007FFFFFu) | 0x3F800000u;
    float m;
    std::memcpy(&m, &bits, sizeof m);
    const float p = -1.7417939f + (2.8212026f + (-1.4699568f + (0.44717955f - 0.056570851f * m) * m) * m) * m;
    return e + p;
}

inline float incidenceFactor(float cosInc) {
    float f = 1.0f;
    for (int i = 0; i < kIncidencePower; ++i) f *= cosInc;
    return f;
}
inline float dbToIntensity(float db) { return std::exp2(db * 0.33219281f); }  // 10^(dB/10)
inline float dbToAmplitude(float db) { return std::exp2(db * 0.16609640f); }  // 10^(dB/20)

// Nearest-voxel labels along a ray, the same rounding as LabelVolume::atWorld (lround) but
// without its libm calls; outside the volume: background.
struct VoxelRay {
    VoxelRay(const anatomy::LabelVolume& vol, const Vec3& org, const Vec3& dir)
        : v(vol.voxels.data()), nx(vol.dims.x()), ny(vol.dims.y()), nz(vol.dims.z()) {
        const Vec3 inv(1.0 / vol.spacingMm.x(), 1.0 / vol.spacingMm.y(), 1.0 / vol.spacingMm.z());
        o = (org - vol.originMm).cwiseProduct(inv);
        d = dir.cwiseProduct(inv);
    }
    uint8_t at(double t) const {
        const double x = o.x() + t * d.x(), y = o.y() + t * d.y(), z = o.z() + t * d.z();
        if (!(x > -0.5 && y > -0.5 && z > -0.5)) return anatomy::labels::kBackground;
        const int i = static_cast<int>(x + 0.5), j = static_cast<int>(y + 0.5), k = static_cast<int>(z + 0.5);
        if (i >= nx || j >= ny || k >= nz) return anatomy::labels::kBackground;
        return v[(static_cast<size_t>(k) * ny + j) * nx + i];
    }
    const uint8_t* v;
    int nx, ny, nz;
    Vec3 o, d;
};

int oddKernel(double sigma) {
    if (sigma < 0.3) return 1;
    return 2 * static_cast<int>(std::ceil(2.5 * sigma)) + 1;
}

// Precomputed per output size: polar grid, sector spans and the scan-conversion maps.
struct FrameGeometry {
    SectorLayout layout;
    int lines = 0;                       // scan lines of the polar image (rows)
    int samples = 0;                     // samples per line (columns)
    double drMm = 0.0;                   // axial sample spacing
    std::vector<double> lineAngleRad;    // [lines], from -half to +half
    std::vector<float> subLatFrac;       // [lines * subRays], lateral jitter (fraction of beam width)
    std::vector<float> subElevFrac;      // [lines * subRays], elevation jitter (fraction of thickness)
    std::vector<std::pair<int, int>> rowSpan; // [height], pixels [first, last) inside the sector
    cv::Mat map1, map2;                  // fixed-point remap polar -> sector

    // Point-spread function, separable in the polar grid. Axial: one kernel. Lateral: the
    // beam width grows with depth while the lines spread apart, so depth bands get their own.
    // Gaussian kernels are symmetric: each is kept as its centre tap, then the taps at
    // distance 1, 2, ... (HalfKernel).
    HalfKernel kAxial;                   // normalised
    double axialPeak = 1.0;              // centre value of kAxial
    double axialEnergy = 1.0;            // sum of squares of kAxial
    struct Band {
        int j0 = 0, j1 = 0;              // samples [j0, j1)
        HalfKernel kEcho;                // lateral kernel for speckle amplitude (unit energy)
        HalfKernel kIface;               // lateral kernel for interface intensity (unit sum)
    };
    std::vector<Band> bands;
};

} // namespace

// ---------------------------------------------------------------------------------------
// Configs

void SectorConfig::validate() const {
    requireRange("SectorConfig", "sectorAngleDeg", sectorAngleDeg, 10.0, 180.0);
    requireRange("SectorConfig", "depthMm", depthMm, 20.0, 300.0);
    requireRange("SectorConfig", "scanLines", scanLines, 128, 1024);
    requireRange("SectorConfig", "samplesPerLine", samplesPerLine, 128, 4096);
    requireRange("SectorConfig", "frequencyMhz", frequencyMhz, 1.0, 15.0);
    if (polarGrid != "matched" && polarGrid != "fixed128")
        throw Error("SectorConfig: field 'polarGrid' must be \"matched\" or \"fixed128\" (got \"" + polarGrid + "\")");
}

void EchoConfig::validate() const {
    requireRange("EchoConfig", "gainDb", gainDb, -60.0, 60.0);
    requireRange("EchoConfig", "dynamicRangeDb", dynamicRangeDb, 10.0, 120.0);
    requireRange("EchoConfig", "tgcDbPerCm", tgcDbPerCm, -10.0, 10.0);
    requireRange("EchoConfig", "subRays", subRays, 1, 16);
    requireRange("EchoConfig", "beamWidthMm", beamWidthMm, 0.0, 10.0);
    requireRange("EchoConfig", "elevationThicknessMm", elevationThicknessMm, 0.0, 10.0);
    requireRange("EchoConfig", "interfaceStrength", interfaceStrength, 0.0, 100.0);
    requireRange("EchoConfig", "scatterStrength", scatterStrength, 0.0, 100.0);
    requireRange("EchoConfig", "blurSigmaPx", blurSigmaPx, 0.0, 5.0);
}

void SimulatorConfig::validate() const {
    sector.validate();
    echo.validate();
}

Json SimulatorConfig::toJson() const {
    return {{"sector", {{"sector_angle_deg", sector.sectorAngleDeg}, {"depth_mm", sector.depthMm}, {"scan_lines", sector.scanLines},
                        {"samples_per_line", sector.samplesPerLine}, {"frequency_mhz", sector.frequencyMhz},
                        {"polar_grid", sector.polarGrid}}},
            {"echo", {{"gain_db", echo.gainDb}, {"dynamic_range_db", echo.dynamicRangeDb}, {"tgc_db_per_cm", echo.tgcDbPerCm},
                      {"sub_rays", echo.subRays}, {"beam_width_mm", echo.beamWidthMm},
                      {"elevation_thickness_mm", echo.elevationThicknessMm}, {"interface_strength", echo.interfaceStrength},
                      {"scatter_strength", echo.scatterStrength}, {"blur_sigma_px", echo.blurSigmaPx}}}};
}

SimulatorConfig SimulatorConfig::legacy() {
    SimulatorConfig c;
    c.sector.polarGrid = "fixed128";
    return c;
}

SimulatorConfig SimulatorConfig::fromJson(const Json& j, const std::string& ctx) {
    SimulatorConfig c = legacy();
    if (j.contains("sector")) {
        const Json& s = requireField<Json>(j, "sector", ctx);
        const std::string sc = ctx + ": sector";
        optionalField(s, "sector_angle_deg", c.sector.sectorAngleDeg, sc);
        optionalField(s, "depth_mm", c.sector.depthMm, sc);
        optionalField(s, "scan_lines", c.sector.scanLines, sc);
        optionalField(s, "samples_per_line", c.sector.samplesPerLine, sc);
        optionalField(s, "frequency_mhz", c.sector.frequencyMhz, sc);
        optionalField(s, "polar_grid", c.sector.polarGrid, sc);
    }
    if (j.contains("echo")) {
        const Json& e = requireField<Json>(j, "echo", ctx);
        const std::string ec = ctx + ": echo";
        optionalField(e, "gain_db", c.echo.gainDb, ec);
        optionalField(e, "dynamic_range_db", c.echo.dynamicRangeDb, ec);
        optionalField(e, "tgc_db_per_cm", c.echo.tgcDbPerCm, ec);
        optionalField(e, "sub_rays", c.echo.subRays, ec);
        optionalField(e, "beam_width_mm", c.echo.beamWidthMm, ec);
        optionalField(e, "elevation_thickness_mm", c.echo.elevationThicknessMm, ec);
        optionalField(e, "interface_strength", c.echo.interfaceStrength, ec);
        optionalField(e, "scatter_strength", c.echo.scatterStrength, ec);
        optionalField(e, "blur_sigma_px", c.echo.blurSigmaPx, ec);
    }
    try {
        c.validate();
    } catch (const Error& e) {
        throw Error(ctx + ": " + e.what());
    }
    return c;
}

// ---------------------------------------------------------------------------------------
// Sector layout

SectorLayout SectorLayout::make(const SectorConfig& sector, int width, int height) {
    if (width < 2 || height < 2 + static_cast<int>(kTopMarginPx))
        throw Error("SectorLayout: image size " + std::to_string(width) + "x" + std::to_string(height) +
                    " is too small");
    const double half = degToRad(sector.sectorAngleDeg) * 0.5;
    const double sectorWidthMm = 2.0 * sector.depthMm * std::sin(std::min(half, kPi / 2));
    SectorLayout l;
    l.width = width;
    l.height = height;
    l.apexXPx = 0.5 * (width - 1);
    l.apexYPx = kTopMarginPx;
    l.mmPerPixel = std::max(sectorWidthMm / (width - 1), sector.depthMm / (height - 1 - kTopMarginPx));
    return l;
}

void SectorLayout::pixelToPlane(double px, double py, double& xMm, double& depthMm) const {
    xMm = (px - apexXPx) * mmPerPixel;
    depthMm = (py - apexYPx) * mmPerPixel;
}

bool SectorLayout::insideSector(const SectorConfig& sector, double px, double py) const {
    double x, d;
    pixelToPlane(px, py, x, d);
    const double r2 = x * x + d * d;
    if (r2 > sector.depthMm * sector.depthMm) return false;
    if (r2 == 0.0) return true;
    const double half = degToRad(sector.sectorAngleDeg) * 0.5;
    return std::atan2(std::abs(x), d) <= half + 1e-12;
}

// ---------------------------------------------------------------------------------------
// Implementation

namespace sim_detail {
struct Scratch;
struct WalkParams;
} // namespace sim_detail

struct Simulator::Impl {
    std::unique_ptr<EmbreeScene> scene;
    const SpeckleField* speckle = nullptr;
    const NoiseTable* noise = nullptr;

    // Per-label parameters (index = label ID).
    std::array<float, 256> impedance{};
    std::array<float, 256> attDbPerMm{};       // two-way, at the centre frequency
    std::array<float, 256> scatterMean{};
    std::array<float, 256> scatterSpread{};
    std::array<int, 256> scatterThreshold{};   // cell holds a scatterer when its u7 < this
    std::array<bool, 256> hard{};              // air- or bone-like: near-total reflection
    float tgcCapDbPerMm = 0.0f;                // soft-tissue two-way attenuation (TGC cap)
    // The patient's CT (null without one) and what the echo model compares it with.
    const int16_t* hu = nullptr;
    const anatomy::LabelVolume* volume = nullptr;
    std::array<float, 256> typicalHu{};
    std::array<bool, 256> bloodPool{};
    float calciumAttDbPerMm = 0.0f;
    int16_t huAt(float x, float y, float z) const;

    std::mutex cacheMutex;
    std::map<std::pair<int, int>, std::shared_ptr<const FrameGeometry>> cache;

    std::shared_ptr<const FrameGeometry> geometry(const SimulatorConfig& cfg, int width, int height);
    std::shared_ptr<FrameGeometry> buildGeometry(const SimulatorConfig& cfg, int width, int height) const;
    // One ray: speckle amplitude into `row`, interface intensity into `ifRow`.
    void walkRay(const sim_detail::WalkParams& wp, const float org[3], const float dir[3], sim_detail::Scratch& s,
                 float* row, float* ifRow, bool doSpeckle, bool doTgc) const;
    // The CT's effect on samples [j0, j1) of a piece of medium m: fills s.ctGain and s.ctQ,
    // returns calcium's two-way attenuation over the piece (dB).
    float ctAlongPiece(uint8_t m, const float org[3], const float dir[3], float dr, int j0, int j1, sim_detail::Scratch& s) const;
};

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

    // Polar resolution follows the output (kLinesPerArcPx, kSamplesPerDepthPx), within the
    // configured maxima.
    const double depthPx = sc.depthMm / g->layout.mmPerPixel;
    const double arcPx = 2.0 * half * depthPx;
    if (sc.polarGrid == "fixed128") {
        g->samples = std::clamp(static_cast<int>(std::lround(2.0 * depthPx)), kFixedGridMin, sc.samplesPerLine);
        g->lines = std::clamp(static_cast<int>(std::lround(0.375 * width)), kFixedGridMin, sc.scanLines);
    } else {
        g->samples = std::clamp(static_cast<int>(std::lround(kSamplesPerDepthPx * depthPx)), kMinSamples, sc.samplesPerLine);
        g->lines = std::clamp(static_cast<int>(std::lround(kLinesPerArcPx * arcPx)), kMinScanLines, sc.scanLines);
    }
    g->drMm = sc.depthMm / g->samples;
    g->lineAngleRad.resize(g->lines);
    for (int i = 0; i < g->lines; ++i) g->lineAngleRad[i] = -half + 2.0 * half * i / (g->lines - 1);

    // Sub-ray jitter: the first two at opposite quarter offsets (they also carry the
    // speckle, two elevation planes); the rest spread by a fixed hash.
    const int K = cfg.echo.subRays;
    g->subLatFrac.resize(static_cast<size_t>(g->lines) * K);
    g->subElevFrac.resize(static_cast<size_t>(g->lines) * K);
    for (int i = 0; i < g->lines; ++i) {
        for (int k = 0; k < K; ++k) {
            float lat = 0.0f, elev = 0.0f;
            if (K >= 2 && k < 2) {
                lat = k == 0 ? -0.25f : 0.25f;
                elev = k == 0 ? -0.25f : 0.25f;
            } else if (k >= 2) {
                lat = static_cast<float>(hash3(i, k, 1, 0xbea3u) * 0x1.0p-32 - 0.5);
                elev = static_cast<float>(hash3(i, k, 2, 0xbea3u) * 0x1.0p-32 - 0.5);
            }
            g->subLatFrac[static_cast<size_t>(i) * K + k] = lat;
            g->subElevFrac[static_cast<size_t>(i) * K + k] = elev;
        }
    }

    // Point-spread function. It acts on the signed speckle amplitude, so scatterers within a
    // resolution cell interfere: that interference is the speckle. Axially the pulse, but at
    // least half an output pixel (speckle finer than a pixel would alias in the scan
    // conversion); laterally the beam (FWHM beamWidthMm at 50 mm, growing with depth), again
    // at least half an output pixel.
    {
        const double axSigmaMm = std::max(kPulseSigmaMm5Mhz * 5.0 / sc.frequencyMhz, 0.5 * g->layout.mmPerPixel);
        const double axSigma = axSigmaMm / g->drMm;
        const int axK = oddKernel(axSigma);
        const cv::Mat kAxial = cv::getGaussianKernel(axK, std::max(axSigma, 0.01), CV_32F);
        g->kAxial = halfKernelOf(kAxial);
        g->axialPeak = kAxial.at<float>(axK / 2);
        g->axialEnergy = kAxial.dot(kAxial);
        const double beamAngleRad = cfg.echo.beamWidthMm / kBeamReferenceDepthMm;
        const double lineStepRad = 2.0 * half / (g->lines - 1);
        const double edgesMm[] = {0.0, 8.0, 16.0, 28.0, 45.0, 70.0, 110.0, 1e9};
        for (size_t b = 0; b + 1 < std::size(edgesMm); ++b) {
            FrameGeometry::Band band;
            band.j0 = std::clamp(static_cast<int>(std::lround(edgesMm[b] / g->drMm)), 0, g->samples);
            band.j1 = std::clamp(static_cast<int>(std::lround(edgesMm[b + 1] / g->drMm)), 0, g->samples);
            if (band.j0 >= band.j1) continue;
            const double r = std::sqrt(std::max(edgesMm[b], 4.0) * std::min(edgesMm[b + 1], sc.depthMm));
            const double sigmaMm = std::max(beamAngleRad / 2.355 * r, 0.5 * g->layout.mmPerPixel);
            const double sigmaLines = sigmaMm / (r * lineStepRad);
            const int k = oddKernel(sigmaLines);
            const cv::Mat kIface = cv::getGaussianKernel(k, std::max(sigmaLines, 0.01), CV_32F);
            const cv::Mat kEcho = kIface / std::sqrt(kIface.dot(kIface));
            band.kIface = halfKernelOf(kIface);
            band.kEcho = halfKernelOf(kEcho);
            g->bands.push_back(band);
        }
    }

    // Sector spans per row and the scan-conversion maps.
    g->rowSpan.assign(height, {0, 0});
    cv::Mat mapX(height, width, CV_32FC1, cv::Scalar(-16.0f));
    cv::Mat mapY(height, width, CV_32FC1, cv::Scalar(-16.0f));
    const float maxCol = static_cast<float>(g->samples - 1);
    const float maxRow = static_cast<float>(g->lines - 1);
    for (int y = 0; y < height; ++y) {
        int first = -1, last = -1;
        float* mx = mapX.ptr<float>(y);
        float* my = mapY.ptr<float>(y);
        for (int x = 0; x < width; ++x) {
            if (!g->layout.insideSector(sc, x, y)) continue;
            if (first < 0) first = x;
            last = x;
            double xm, dm;
            g->layout.pixelToPlane(x, y, xm, dm);
            const double r = std::hypot(xm, dm);
            const double theta = r > 0 ? std::atan2(xm, dm) : 0.0;
            mx[x] = std::clamp(static_cast<float>(r / g->drMm - 0.5), 0.0f, maxCol);
            my[x] = std::clamp(static_cast<float>((theta + half) / (2.0 * half) * (g->lines - 1)), 0.0f, maxRow);
        }
        // For sector angles <= 180 degrees each row's inside part is one interval.
        if (first >= 0) g->rowSpan[y] = {first, last + 1};
    }
    cv::convertMaps(mapX, mapY, g->map1, g->map2, CV_16SC2, false);
    return g;
}

Simulator::Simulator(anatomy::PatientPtr patient, SimulatorConfig config, const anatomy::TissueTable& tissues)
    : m_patient(std::move(patient)), m_config(config), m_impl(std::make_unique<Impl>()) {
    if (!m_patient) throw Error("Simulator: no patient");
    m_config.validate();
    const auto& vol = m_patient->labels();
    if (vol.dims.x() <= 0 || vol.dims.y() <= 0 || vol.dims.z() <= 0 ||
        vol.voxels.size() != static_cast<size_t>(vol.dims.x()) * vol.dims.y() * vol.dims.z())
        throw Error("Simulator: patient '" + m_patient->id() + "' has an empty or malformed label volume");

    Impl& im = *m_impl;
    const double f = m_config.sector.frequencyMhz;
    for (int id = 0; id < 256; ++id) {
        const anatomy::TissueProperties& t = tissues[id];
        im.impedance[id] = static_cast<float>(t.impedanceMRayl);
        im.attDbPerMm[id] = static_cast<float>(2.0 * t.attenuationDbPerCmMhz * f / 10.0);
        im.scatterMean[id] = static_cast<float>(t.scatterMean);
        im.scatterSpread[id] = static_cast<float>(t.scatterSpread);
        im.scatterThreshold[id] = static_cast<int>(std::clamp(std::lround(t.scatterDensity * 128.0), 0l, 128l));
        im.hard[id] = t.impedanceMRayl < kAirImpedanceMRayl || t.impedanceMRayl > kBoneImpedanceMRayl;
    }
    im.tgcCapDbPerMm = im.attDbPerMm[anatomy::labels::kSoftTissue];
    if (m_patient->hasCt()) {
        im.hu = m_patient->huVoxels().data();
        im.volume = &vol;
        for (int id = 0; id < 256; ++id) {
            im.typicalHu[id] = static_cast<float>(tissues[id].typicalHu);
            im.bloodPool[id] = tissues[id].scatterDensity < kBloodPoolDensity;
        }
        im.calciumAttDbPerMm = static_cast<float>(2.0 * kCalciumAttDbPerCmMhz * f / 10.0);
    }
    im.speckle = &SpeckleField::instance();
    im.noise = &NoiseTable::instance();
    im.scene = std::make_unique<EmbreeScene>(m_patient->meshes());
}

Simulator::~Simulator() = default;

Simulator::PolarGrid Simulator::polarGrid(int width, int height) const {
    checkImageSize(width, height);
    const auto geo = m_impl->geometry(m_config, width, height);
    return {geo->lines, geo->samples, m_config.echo.subRays};
}

namespace sim_detail {

// Per-thread scratch buffers, reused between frames.
struct Scratch {
    cv::Mat echo;               // [lines, samples] float, speckle amplitude (signed: scatterers interfere)
    cv::Mat iface;              // [lines, samples] float, specular interface intensity
    cv::Mat polar8;             // [lines, samples] uint8, log-compressed
    std::vector<float> tgcSum;  // [samples], sum over lines of the capped attenuation (dB)
    std::vector<float> gain;    // [samples], linear TGC gain
    std::vector<float> pieceT;  // medium pieces along a ray: start distance
    std::vector<uint8_t> pieceLabel;
    std::vector<float> pieceCos;// |cos| of the interface at the piece start (1 if implicit)
    std::vector<float> ctGain;  // [samples] scatter amplitude factor from the CT (< 0: calcium)
    std::vector<float> ctQ;     // [samples] extra one-way amplitude factor per sample (calcium's attenuation)
    std::vector<float> filterBuffer; // the point-spread filters' copy of a row or a band
};

Scratch& scratch() {
    thread_local Scratch s;
    return s;
}

} // namespace sim_detail
using sim_detail::Scratch;
using sim_detail::scratch;

cv::Mat Simulator::renderLabels(const probe::ImagePlane& plane, int width, int height) const {
    checkImageSize(width, height);
    const auto geo = m_impl->geometry(m_config, width, height);
    const SectorLayout& L = geo->layout;
    const anatomy::LabelVolume& vol = m_patient->labels();
    cv::Mat out(height, width, CV_8UC1, cv::Scalar(0));

    // Voxel coordinates are affine in the pixel coordinates: walk each row.
    const Vec3 inv(1.0 / vol.spacingMm.x(), 1.0 / vol.spacingMm.y(), 1.0 / vol.spacingMm.z());
    const Vec3 stepX = (L.mmPerPixel * plane.lateral()).cwiseProduct(inv);
    const int nx = vol.dims.x(), ny = vol.dims.y(), nz = vol.dims.z();
    const uint8_t* vox = vol.voxels.data();
    // The volume is mostly out of cache and a row crosses it obliquely: each row's voxel
    // indices are computed (and their voxels fetched) while the previous row is filled in.
    auto indexRow = [&](int y, std::vector<int32_t>& idx) {
        const auto [x0, x1] = geo->rowSpan[y];
        double xm, dm;
        L.pixelToPlane(0.0, y, xm, dm);
        const Vec3 base = (plane.worldOf(xm, dm) - vol.originMm).cwiseProduct(inv);
        for (int x = x0; x < x1; ++x) {
            // Nearest voxel, the same rounding as LabelVolume::atWorld (lround).
            int32_t& voxel = idx[static_cast<size_t>(x)];
            voxel = -1;
            const double vx = base.x() + x * stepX.x();
            const double vy = base.y() + x * stepX.y();
            const double vz = base.z() + x * stepX.z();
            if (!(vx > -0.5 && vy > -0.5 && vz > -0.5)) continue;
            const int i = static_cast<int>(vx + 0.5), j = static_cast<int>(vy + 0.5), k = static_cast<int>(vz + 0.5);
            if (i >= nx || j >= ny || k >= nz) continue;
            voxel = static_cast<int32_t>((static_cast<size_t>(k) * ny + j) * nx + i);
            __builtin_prefetch(vox + voxel);
        }
    };
    auto fillRow = [&](int y, const std::vector<int32_t>& idx) {
        const auto [x0, x1] = geo->rowSpan[y];
        uint8_t* row = out.ptr<uint8_t>(y);
        for (int x = x0; x < x1; ++x)
            if (const int32_t v = idx[static_cast<size_t>(x)]; v >= 0) row[x] = vox[v];
    };
    std::vector<int32_t> pending(static_cast<size_t>(width)), next(static_cast<size_t>(width));
    int pendingRow = -1;
    for (int y = 0; y < height; ++y) {
        if (geo->rowSpan[y].first >= geo->rowSpan[y].second) continue;
        indexRow(y, next);
        if (pendingRow >= 0) fillRow(pendingRow, pending);
        std::swap(pending, next);
        pendingRow = y;
    }
    if (pendingRow >= 0) fillRow(pendingRow, pending);
    return out;
}

namespace sim_detail {

// Everything one ray walk needs, fixed for a frame.
struct WalkParams {
    float dr = 0.0f;           // axial sample spacing, mm
    float depth = 0.0f;        // imaging depth, mm
    int samples = 0;
    float invCell = 0.0f;      // speckle cells per mm
    float ifScale = 0.0f;      // interface intensity per R cos^p A, incl. 1/K and the PSF peak
    float scatterAmpScale = 0.0f; // speckle amplitude scale, incl. PSF energy and 1/sqrt(rays)
};

} // namespace sim_detail
using sim_detail::WalkParams;

namespace {

// Medium pieces along one ray: media between interfaces (the label at each segment's
// midpoint); segments longer than kRefineStepMm are sampled piecewise and a label change
// inside is located by bisection, so boundaries without a mesh (soft tissue / outside the
// body) still change the medium.
void buildMedia(const anatomy::LabelVolume& vol, const Vec3& org, const Vec3& dir, const RayHit* hits, int nh,
                float depth, Scratch& s) {
    s.pieceT.clear();
    s.pieceLabel.clear();
    s.pieceCos.clear();
    const VoxelRay voxels(vol, org, dir);
    auto labelAt = [&](double t) { return voxels.at(t); };
    auto addPiece = [&](float t, uint8_t label, float cosInc) {
        if (!s.pieceLabel.empty() && s.pieceLabel.back() == label) return;
        s.pieceT.push_back(t);
        s.pieceLabel.push_back(label);
        s.pieceCos.push_back(cosInc);
    };
    float t0 = 0.0f, c0 = 1.0f;
    for (int h = 0; h <= nh; ++h) {
        const float t1 = h < nh ? std::min(hits[h].tMm, depth) : depth;
        const double len = t1 - t0;
        const int pieces = std::max(1, static_cast<int>(len / kRefineStepMm));
        double prevMid = t0;
        for (int p = 0; p < pieces; ++p) {
            const double mid = t0 + (p + 0.5) * len / pieces;
            const uint8_t label = labelAt(mid);
            if (p == 0) {
                addPiece(t0, label, c0);
            } else if (label != s.pieceLabel.back()) {
                // A boundary without a mesh between prevMid and mid: bisect to ~0.25 mm. Its
                // normal is unknown: take it as facing the beam.
                const uint8_t before = s.pieceLabel.back();
                double lo = prevMid, hi = mid;
                for (int it = 0; it < 5; ++it) {
                    const double m = 0.5 * (lo + hi);
                    (labelAt(m) == before ? lo : hi) = m;
                }
                addPiece(static_cast<float>(0.5 * (lo + hi)), label, 1.0f);
            }
            prevMid = mid;
        }
        if (h < nh) {
            t0 = t1;
            c0 = hits[h].cosIncidence;
        }
    }
}

} // namespace

UltrasoundImage Simulator::render(const probe::ImagePlane& plane, int width, int height, uint64_t seed) const {
    UltrasoundImage img;
    img.bmode = renderBmode(plane, width, height, seed);
    img.labels = renderLabels(plane, width, height);
    return img;
}

cv::Mat Simulator::renderBmode(const probe::ImagePlane& plane, int width, int height, uint64_t seed) const {
    checkImageSize(width, height);
    const auto geo = m_impl->geometry(m_config, width, height);
    const Impl& im = *m_impl;
    const SectorConfig& sc = m_config.sector;
    const EchoConfig& ec = m_config.echo;
    const anatomy::LabelVolume& vol = m_patient->labels();

    const int nLines = geo->lines, nSamples = geo->samples;
    Scratch& s = scratch();
    s.echo.create(nLines, nSamples, CV_32FC1);
    s.echo.setTo(0.0f);
    s.iface.create(nLines, nSamples, CV_32FC1);
    s.iface.setTo(0.0f);
    s.tgcSum.assign(nSamples, 0.0f);

    const int K = ec.subRays;
    // Speckle over two elevation offsets; small outputs (pixels >= ~1 mm, far coarser than
    // the elevation offsets) use one, which saves a quarter of a 128x128 frame.
    const int speckleRays = std::min(K, geo->layout.mmPerPixel < kTwoSpeckleRaysBelowMmPerPx ? 2 : 1);
    const double beamAngleRad = ec.beamWidthMm / kBeamReferenceDepthMm;

    WalkParams wp;
    wp.dr = static_cast<float>(geo->drMm);
    wp.depth = static_cast<float>(sc.depthMm);
    wp.samples = nSamples;
    // Scatterer cells: a fixed size for a given output size (so the speckle is anchored in the
    // patient), not below kSpeckleCellFraction of a pixel: the scan lines and samples must
    // sample several points per cell, or the speckle changes when the probe moves.
    wp.invCell = static_cast<float>(
        1.0 / std::max(kSpeckleCellMm5Mhz * 5.0 / sc.frequencyMhz, kSpeckleCellFraction * geo->layout.mmPerPixel));
    // An interface (continuous across lines) keeps its peak intensity through the blur. The
    // sub-rays of a line add their interface echoes incoherently: on an oblique surface they
    // hit at different depths and the echo spreads out and weakens.
    wp.ifScale = static_cast<float>(kInterfaceGain * ec.interfaceStrength / geo->axialPeak / K);
    // Incoherent scatterers keep their mean intensity through the blur (the lateral kernels
    // have unit energy already).
    wp.scatterAmpScale = static_cast<float>(std::sqrt(ec.scatterStrength / (geo->axialEnergy * speckleRays)));

    const Vec3 ax = plane.axial(), lat = plane.lateral(), elev = plane.elevation();
    RayHit hits[kMaxHitsPerRay];
    for (int i = 0; i < nLines; ++i) {
        float* row = s.echo.ptr<float>(i);
        float* ifRow = s.iface.ptr<float>(i);
        for (int k = 0; k < K; ++k) {
            const size_t jk = static_cast<size_t>(i) * K + k;
            const double theta = geo->lineAngleRad[i] + geo->subLatFrac[jk] * beamAngleRad;
            const Vec3 dirD = std::cos(theta) * ax + std::sin(theta) * lat;
            const Vec3 orgD = plane.originMm + (geo->subElevFrac[jk] * ec.elevationThicknessMm) * elev;
            const float org[3] = {float(orgD.x()), float(orgD.y()), float(orgD.z())};
            const float dir[3] = {float(dirD.x()), float(dirD.y()), float(dirD.z())};
            const int nh = im.scene->traceAll(org, dir, wp.depth, kMergeMm, hits, kMaxHitsPerRay);
            buildMedia(vol, orgD, dirD, hits, nh, wp.depth, s);
            im.walkRay(wp, org, dir, s, row, ifRow, k < speckleRays, k == 0);
        }
    }

    // Point-spread function: axial over the whole polar image, lateral per depth band.
    if (geo->kAxial.size() > 1) {
        filterRows(s.echo, geo->kAxial, s.filterBuffer);
        filterRows(s.iface, geo->kAxial, s.filterBuffer);
    }
    for (const auto& band : geo->bands) {
        if (band.kIface.size() <= 1) continue;
        filterColumns(s.echo, band.j0, band.j1, band.kEcho, s.filterBuffer);
        filterColumns(s.iface, band.j0, band.j1, band.kIface, s.filterBuffer);
    }

    // Automatic TGC: per depth, the mean two-way attenuation over the lines (each capped at
    // soft tissue's, so shadows do not blow up the gain), plus the user's dB/cm.
    s.gain.resize(nSamples);
    for (int j = 0; j < nSamples; ++j) {
        const double rCm = (j + 0.5) * geo->drMm / 10.0;
        const double db = s.tgcSum[j] / nLines + ec.tgcDbPerCm * rCm;
        s.gain[j] = static_cast<float>(std::pow(10.0, db / 10.0));
    }

    // Envelope (speckle intensity = amplitude^2) plus interfaces, TGC, electronic noise, gain, log compression.
    s.polar8.create(nLines, nSamples, CV_8UC1);
    const float* noise = im.noise->data();
    const float noiseLin = static_cast<float>(std::pow(10.0, kNoiseDb / 10.0));
    const float a = static_cast<float>(255.0 * 10.0 * std::log10(2.0) / ec.dynamicRangeDb);
    const float b = static_cast<float>(255.0 * (ec.gainDb - (kWhiteDb - ec.dynamicRangeDb)) / ec.dynamicRangeDb);
    const auto seedLo = static_cast<int32_t>(seed & 0xFFFFFFFFu);
    const auto seedHi = static_cast<int32_t>(seed >> 32);
    for (int i = 0; i < nLines; ++i) {
        const float* e = s.echo.ptr<float>(i);
        const float* f = s.iface.ptr<float>(i);
        uint8_t* o = s.polar8.ptr<uint8_t>(i);
        const uint32_t off = hash3(i, seedLo, seedHi, 0x0e1ec7u);
        const float* gain = s.gain.data();
        // In runs over which the noise table does not wrap: plain loops the compiler vectorises.
        for (int j0 = 0; j0 < nSamples;) {
            const uint32_t start = (off + static_cast<uint32_t>(j0)) & NoiseTable::kMask;
            const int j1 = j0 + std::min(nSamples - j0, static_cast<int>(NoiseTable::kSize - start));
            const float* nz = noise + start - j0;
            for (int j = j0; j < j1; ++j) {
                const float x = (e[j] * e[j] + f[j]) * gain[j] + noiseLin * nz[j];
                const float v = x < 1e-30f ? 1e-30f : x;  // selects, not branches: the loop vectorises
                const float pix = a * fastLog2(v) + b;
                const float lo = pix < 0.0f ? 0.0f : pix;
                o[j] = static_cast<uint8_t>((lo > 255.0f ? 255.0f : lo) + 0.5f); // 255.5 truncates to 255
            }
            j0 = j1;
        }
    }

    // Scan conversion, output blur, sector mask.
    cv::Mat bmode;
    cv::remap(s.polar8, bmode, geo->map1, geo->map2, cv::INTER_LINEAR, cv::BORDER_CONSTANT, cv::Scalar(0));
    const double outSigma = ec.blurSigmaPx * std::min(width, height) / 256.0;
    const int outKernel = oddKernel(outSigma);
    if (outKernel > 1)
        cv::GaussianBlur(bmode, bmode, cv::Size(outKernel, outKernel), outSigma, outSigma, cv::BORDER_REPLICATE);
    for (int y = 0; y < height; ++y) {
        uint8_t* row = bmode.ptr<uint8_t>(y);
        const auto [x0, x1] = geo->rowSpan[y];
        if (x0 >= x1) {
            std::memset(row, 0, width);
            continue;
        }
        std::memset(row, 0, x0);
        std::memset(row + x1, 0, width - x1);
    }
    return bmode;
}

// One ray through its medium pieces: interface echoes, transmission loss, attenuation,
// speckle (signed amplitudes), and the attenuation the TGC compensates.
void Simulator::Impl::walkRay(const WalkParams& wp, const float org[3], const float dir[3], Scratch& s, float* row,
                              float* ifRow, bool doSpeckle, bool doTgc) const {
    const float dr = wp.dr;
    const int nSamples = wp.samples;
    const uint16_t* field = speckle->data();

    float A = 1.0f;      // two-way intensity factor (transmission x attenuation) at t
    float attDb = 0.0f;  // two-way attenuation by the media (dB) at t, for the TGC
    int jNext = 0;       // next sample not yet walked
    const size_t nPieces = s.pieceLabel.size();
    for (size_t p = 0; p < nPieces && A > 0.0f; ++p) {
        const uint8_t m = s.pieceLabel[p];
        const float ta = s.pieceT[p];
        const float tb = p + 1 < nPieces ? s.pieceT[p + 1] : wp.depth;
        if (p > 0) {
            const uint8_t prev = s.pieceLabel[p - 1];
            const float z1 = impedance[prev], z2 = impedance[m];
            float R = (z1 + z2) > 0.0f ? (z1 - z2) / (z1 + z2) : 0.0f;
            R *= R;
            if (hard[m] && m != prev) R = std::max(R, static_cast<float>(kHardReflection));
            if (R > 0.0f) {
                // Specular echo: R scaled by the incidence, received through everything in front.
                const float c = s.pieceCos[p];
                const float v = wp.ifScale * R * incidenceFactor(c) * A;
                const float sPos = ta / dr - 0.5f;
                const int j0 = static_cast<int>(std::floor(sPos));
                const float fr = sPos - j0;
                if (j0 >= 0 && j0 < nSamples) ifRow[j0] += v * (1.0f - fr);
                if (j0 + 1 >= 0 && j0 + 1 < nSamples) ifRow[j0 + 1] += v * fr;
                A *= (1.0f - R);
            }
        }
        // Samples with their centre in [ta, tb).
        const int jEnd = std::min(nSamples, static_cast<int>(std::ceil(tb / dr - 0.5f)));
        const float kAtt = attDbPerMm[m];
        float ctDb = 0.0f;  // calcium's extra two-way attenuation in this piece, dB
        if (hu && jNext < jEnd) ctDb = ctAlongPiece(m, org, dir, dr, jNext, jEnd, s);
        if (jNext < jEnd) {
            const float r0 = (jNext + 0.5f) * dr;
            if (doTgc) {
                for (int j = jNext; j < jEnd; ++j) {
                    const float r = (j + 0.5f) * dr;
                    s.tgcSum[j] += std::min(attDb + kAtt * (r - ta), tgcCapDbPerMm * r);
                }
            }
            const int thr = scatterThreshold[m];
            // Amplitude ~ sqrt(intensity factor): decays by 10^(-dB/20) per sample.
            float ampA = std::sqrt(A) * dbToAmplitude(-kAtt * (r0 - ta));
            if (doSpeckle && thr > 0 && ampA * ampA > kDeadIntensity) {
                const float qa = dbToAmplitude(-kAtt * dr);
                const float mu0 = scatterMean[m] * wp.scatterAmpScale;
                const float sg = scatterSpread[m] * SpeckleField::kGaussianScale * wp.scatterAmpScale;
                const float cs = wp.invCell;
                const float cx0 = (org[0] + r0 * dir[0]) * cs + kCellOffset;
                const float cy0 = (org[1] + r0 * dir[1]) * cs + kCellOffset;
                const float cz0 = (org[2] + r0 * dir[2]) * cs + kCellOffset;
                const float sx = dir[0] * dr * cs, sy = dir[1] * dr * cs, sz = dir[2] * dr * cs;
                if (!hu) {
                    for (int j = jNext, n = 0; j < jEnd; ++j, ++n) {
                        // The field (4 MB) is mostly out of cache: fetch the cell a few samples ahead.
                        const int na = n + kSpecklePrefetchSamples;
                        __builtin_prefetch(field + SpeckleField::index(static_cast<int>(cx0 + na * sx), static_cast<int>(cy0 + na * sy),
                                                                       static_cast<int>(cz0 + na * sz)));
                        const uint32_t cell = field[SpeckleField::index(static_cast<int>(cx0 + n * sx),
                                                                        static_cast<int>(cy0 + n * sy),
                                                                        static_cast<int>(cz0 + n * sz))];
                        const float amp = mu0 + sg * static_cast<float>(static_cast<int8_t>(cell & 0xFFu));
                        const float signedAmp = (cell & 0x100u) ? -amp : amp;
                        row[j] += (static_cast<int>(cell >> 9) < thr ? signedAmp : 0.0f) * ampA;
                        ampA *= qa;
                    }
                } else {
                    // With a CT: the tissue's scattering scaled by its local density; calcium
                    // scatters wherever it is, brightly, and attenuates what lies behind it.
                    const float muCa = kCalciumScatterMean * wp.scatterAmpScale;
                    for (int j = jNext, n = 0; j < jEnd; ++j, ++n) {
                        const int na = n + kSpecklePrefetchSamples;
                        __builtin_prefetch(field + SpeckleField::index(static_cast<int>(cx0 + na * sx), static_cast<int>(cy0 + na * sy),
                                                                       static_cast<int>(cz0 + na * sz)));
                        const uint32_t cell = field[SpeckleField::index(static_cast<int>(cx0 + n * sx),
                                                                        static_cast<int>(cy0 + n * sy),
                                                                        static_cast<int>(cz0 + n * sz))];
                        const float g = s.ctGain[j];
                        const float tissueAmp = mu0 + sg * static_cast<float>(static_cast<int8_t>(cell & 0xFFu));
                        const float amp = g < 0.0f ? muCa + (tissueAmp - mu0) : tissueAmp * g;
                        const float signedAmp = (cell & 0x100u) ? -amp : amp;
                        row[j] += (g < 0.0f || static_cast<int>(cell >> 9) < thr ? signedAmp : 0.0f) * ampA;
                        ampA *= qa * s.ctQ[j];
                    }
                }
            }
            jNext = jEnd;
        }
        A *= dbToIntensity(-kAtt * (tb - ta) - ctDb);
        attDb += kAtt * (tb - ta);
        if (A < kDeadIntensity) A = 0.0f;
    }
    // A shadowed tail counts as fully attenuated soft tissue for the TGC.
    if (doTgc)
        for (int j = jNext; j < nSamples; ++j) s.tgcSum[j] += tgcCapDbPerMm * (j + 0.5f) * dr;
}

int16_t Simulator::Impl::huAt(float x, float y, float z) const {
    const anatomy::LabelVolume& v = *volume;
    const int i = static_cast<int>(std::lround((x - v.originMm.x()) / v.spacingMm.x()));
    const int j = static_cast<int>(std::lround((y - v.originMm.y()) / v.spacingMm.y()));
    const int k = static_cast<int>(std::lround((z - v.originMm.z()) / v.spacingMm.z()));
    return v.inside(i, j, k) ? hu[v.index(i, j, k)] : static_cast<int16_t>(typicalHu[0]);
}

float Simulator::Impl::ctAlongPiece(uint8_t m, const float org[3], const float dir[3], float dr, int j0, int j1, Scratch& s) const {
    if (static_cast<int>(s.ctGain.size()) < j1) {
        s.ctGain.resize(static_cast<size_t>(j1));
        s.ctQ.resize(static_cast<size_t>(j1));
    }
    const float calciumQ = dbToAmplitude(-calciumAttDbPerMm * dr);
    float db = 0.0f;
    for (int j = j0; j < j1; ++j) {
        const float r = (j + 0.5f) * dr;
        const int h = huAt(org[0] + r * dir[0], org[1] + r * dir[1], org[2] + r * dir[2]);
        if (!hard[m] && h >= kCalciumHu) {
            s.ctGain[j] = -1.0f;
            s.ctQ[j] = calciumQ;
            db += calciumAttDbPerMm * dr;
        } else {
            s.ctGain[j] = bloodPool[m] ? 1.0f
                                       : std::clamp(std::exp((static_cast<float>(h) - typicalHu[m]) / kHuPerScatterEFold), kMinHuGain, kMaxHuGain);
            s.ctQ[j] = 1.0f;
        }
    }
    return db;
}

} // namespace teesim::usim
