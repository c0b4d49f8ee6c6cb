#pragma once
// Private to usim: what the simulator's source files share (docs/ARCHITECTURE.md §4). The
// echo model's constants, the per-output-size frame geometry (polar grid, point-spread
// kernels, scan-conversion maps) and the simulator's implementation state.
//  - simulator.cpp: the per-tissue parameters, the label image
//  - simulator_config.cpp: the configs and the sector layout
//  - simulator_geometry.cpp: the frame geometry and its cache
//  - simulator_echo.cpp: the B-mode image (ray walk, point spread, TGC, log compression, scan conversion)

#include "usim/embree_scene.h"
#include "usim/psf_filter.h"
#include "usim/simulator.h"
#include "usim/speckle_field.h"
#include "usim/tissue_anchor.h"

#include <opencv2/core.hpp>

#include <array>
#include <cmath>
#include <cstdint>
#include <map>
#include <memory>
#include <mutex>
#include <utility>
#include <vector>

namespace teesim::usim {

namespace sim_detail {

inline constexpr int kMinImageSize = 64;
inline constexpr int kMaxImageSize = 512;
inline constexpr double kTopMarginPx = 2.0;        // rows above the sector apex
inline constexpr float kMergeMm = 0.5f;            // crossings closer than this are one interface
inline constexpr int kMaxHitsPerRay = 128;
inline constexpr int kIncidencePower = 2;         // echo ~ |cos|^p: oblique specular interfaces return less
inline constexpr double kHardReflection = 0.9;     // least R entering air (lung, outside) or bone
inline constexpr double kAirImpedanceMRayl = 0.5;  // below: air-like (near-total reflection)
inline constexpr double kBoneImpedanceMRayl = 4.0; // above: bone-like (near-total reflection)
inline constexpr double kInterfaceGain = 1000.0;    // specular echo scale relative to tissue speckle
inline constexpr double kWhiteDb = 15.0;           // echo level (10 log10 of intensity) shown white at 0 dB gain
inline constexpr double kNoiseDb = kWhiteDb - 52.0;// electronic noise floor (intensity, dB)
inline constexpr double kSpeckleCellMm5Mhz = 0.5;  // speckle cell at 5 MHz; scales with the wavelength
inline constexpr double kSpeckleCellFraction = 0.8; // speckle cell at least this many output pixels
inline constexpr double kTwoSpeckleRaysBelowMmPerPx = 1.0; // coarser outputs sample the speckle on one sub-ray
// Polar resolution matched to the output: scan lines per output pixel of arc at full depth,
// axial samples per output pixel of depth, and the floors below which a frame would lose the
// sector's shape (a 64x64 frame gets 35 lines x 89 samples, not 128 x 128 shrunk afterwards).
inline constexpr double kLinesPerArcPx = 0.5;
inline constexpr double kSamplesPerDepthPx = 2.0;
inline constexpr int kMinScanLines = 16;
inline constexpr int kMinSamples = 32;
inline constexpr int kFixedGridMin = 128;  // "fixed128": lines and samples at any output size
inline constexpr double kPulseSigmaMm5Mhz = 0.25;  // axial point-spread sigma at 5 MHz
inline constexpr double kRefineStepMm = 8.0;       // label sampling inside long segments (mesh-less boundaries);
                                                   // each lookup is a likely cache miss in a large volume
inline constexpr double kBeamReferenceDepthMm = 50.0; // EchoConfig.beamWidthMm is given at this depth
inline constexpr double kMaxAutoTgcDb = 80.0;      // the receiver's gain range for the automatic TGC (5 MHz: ~15 cm of soft tissue)
inline constexpr float kDeadIntensity = 1e-12f;    // below: the line is shadowed, stop the echo walk
inline constexpr float kAnchorChunkMm = 6.0f;      // a beating heart's speckle: its tissue anchor taken this often along a ray
inline constexpr int kSpecklePrefetchSamples = 8;   // speckle cells fetched this many samples ahead of their use
inline constexpr float kCellOffset = 65536.0f;     // keeps speckle cell coordinates positive (multiple of 128)
// A patient's CT, where it has one: inside each tissue the scattering follows the local HU.
inline constexpr int kCalciumHu = 500;             // at and above, in a non-bone tissue: calcification (contrast-filled blood stays below)
inline constexpr float kCalciumScatterMean = 2.0f; // calcium scatters strongly: about 13 dB over soft tissue, near white
inline constexpr double kCalciumAttDbPerCmMhz = 5.0; // and attenuates: a few mm of it shadow what lies behind (bone: 20)
inline constexpr float kHuPerScatterEFold = 150.0f; // tissue denser by this many HU than its typical scatters e times more
inline constexpr float kMinHuGain = 0.5f, kMaxHuGain = 2.0f;
inline constexpr double kBloodPoolDensity = 0.1;   // tissues scattering sparser than this are blood pools: iodine contrast does not echo

// The beam's angular width: EchoConfig::beamWidthMm at kBeamReferenceDepthMm and the reference
// frequency, narrowing in proportion to the wavelength.
inline double beamAngleRadOf(const SimulatorConfig& c) {
    return c.echo.beamWidthMm * (kReferenceFrequencyMhz / c.sector.frequencyMhz) / kBeamReferenceDepthMm;
}

// Throws teesim::Error unless width and height are each in [kMinImageSize, kMaxImageSize].
void checkImageSize(int width, int height);

// The odd size of a Gaussian kernel of `sigma` (1: no blur).
inline int oddKernel(double sigma) {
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

struct Scratch;     // per-thread buffers of a frame (simulator_echo.cpp)
struct WalkParams;  // what one ray walk needs, fixed for a frame (simulator_echo.cpp)

} // namespace sim_detail

struct Simulator::Impl {
    std::shared_ptr<const EmbreeScene> scene;
    std::shared_ptr<const TissueAnchor> anchor;  // a beating heart's phase: where its speckle comes from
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
    std::map<std::pair<int, int>, std::shared_ptr<const sim_detail::FrameGeometry>> cache;

    std::shared_ptr<const sim_detail::FrameGeometry> geometry(const SimulatorConfig& cfg, int width, int height);
    std::shared_ptr<sim_detail::FrameGeometry> buildGeometry(const SimulatorConfig& cfg, int width, int height) const;

    // The echo of every scan line's sub-rays into the scratch's polar images (speckle
    // amplitude, interface intensity) and the attenuation the TGC compensates.
    void traceLines(const SimulatorConfig& cfg, const sim_detail::FrameGeometry& geo, const probe::ImagePlane& plane,
                    const anatomy::LabelVolume& vol, sim_detail::Scratch& s) const;
    // One ray: speckle amplitude into `row`, interface intensity into `ifRow`.
    void walkRay(const sim_detail::WalkParams& wp, const float org[3], const float dir[3], sim_detail::Scratch& s,
                 float* row, float* ifRow, bool doSpeckle, bool doTgc) const;
    // The specular echo where piece p of the ray's medium begins, received through the
    // two-way intensity factor A, into `ifRow`; returns the interface's reflection R.
    float interfaceEcho(const sim_detail::WalkParams& wp, const sim_detail::Scratch& s, size_t p, float A, float* ifRow) const;
    // The speckle of samples [j0, j1) of a piece of medium m beginning at ta, into `row`.
    void speckleAlongPiece(const sim_detail::WalkParams& wp, const float org[3], const float dir[3], const sim_detail::Scratch& s,
                           uint8_t m, int j0, int j1, float ta, float A, float* row) const;
    // The CT's effect on samples [j0, j1) of a piece of medium m: fills s.ctGain and s.ctQ,
    // returns calcium's two-way attenuation over the piece (dB).
    float ctAlongPiece(uint8_t m, const float org[3], const float dir[3], float dr, int j0, int j1, sim_detail::Scratch& s) const;
    // Envelope plus interfaces, TGC, electronic noise, gain and log compression: s.polar8.
    void logCompress(const EchoConfig& ec, const sim_detail::FrameGeometry& geo, uint64_t seed, sim_detail::Scratch& s) const;
};

} // namespace teesim::usim
