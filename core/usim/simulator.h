#pragma once
// Ray-traced B-mode simulation of a phased-array TEE sector (docs/ARCHITECTURE.md §4).
//
// One Embree scene per patient (built once, in the constructor) holds every structure's
// mesh; each scan line is traced through all interfaces; between interfaces the medium
// comes from the label volume. render() is const and thread-safe: many threads may render
// one patient at once.

#include "anatomy/patient.h"
#include "anatomy/tissue_table.h"
#include "common/json_util.h"
#include "common/settings.h"
#include "probe/kinematics.h"

#include <opencv2/core.hpp>

#include <array>
#include <cstdint>
#include <memory>
#include <string>

namespace teesim::usim {

struct SectorConfig {
    double sectorAngleDeg = 90.0;     // full opening angle of the sector
    double depthMm = 140.0;           // imaging depth
    int scanLines = 192;              // lines across the sector (>= 128)
    int samplesPerLine = 512;         // axial samples of the polar image
    double frequencyMhz = 5.0;        // centre frequency (attenuation, speckle size)
    // Polar resolution: "matched" follows the output size (about 0.5 lines per pixel of arc
    // and 2 samples per pixel of depth); "fixed128" is the grid of models trained before it
    // (at least 128 lines and 128 samples at any size), kept so that they see what they
    // were trained on.
    std::string polarGrid = "matched";
    // The frame rate a machine scanning this sector would reach: one pulse per line, each
    // waiting for the echo from the full depth (speed of sound kSpeedOfSoundMmPerS), with
    // kLinesPerDegree lines per degree of the sector (a wider or deeper sector, a lower rate).
    double frameRateHz() const;
    // The table's ranges and the polar grid's name; errors name `context` and the JSON key.
    void validate(const std::string& context = "SectorConfig") const;
    // Every field, declared once (common/settings.h): a simulator config's "sector" object.
    static const settings::Table<SectorConfig>& fields();
};

inline constexpr double kSpeedOfSoundMmPerS = 1540e3;
inline constexpr double kLinesPerDegree = 128.0 / 90.0;  // a 90° sector scanned with 128 lines
inline constexpr int kTgcBands = 8;                      // the machine's TGC slide pots, near field to far
inline constexpr double kMaxTgcBandDb = 20.0;            // each pot: ± this much gain
inline constexpr double kReferenceFrequencyMhz = 5.0;    // EchoConfig's beam width is given at this frequency

struct EchoConfig {
    double gainDb = 0.0;              // overall gain
    double dynamicRangeDb = 55.0;     // log-compression range
    double tgcDbPerCm = 0.0;          // extra time-gain compensation (on top of the automatic one)
    // The TGC pots: extra gain at kTgcBands depths evenly spaced over the sector (band b's centre
    // at (b + 1/2) / kTgcBands of the depth), interpolated linearly between the centres.
    // Not one of the table's fields (an array): a config's "tgc_bands_db", written when not all 0.
    std::array<double, kTgcBands> tgcBandsDb{};
    int subRays = 3;                  // jittered sub-rays per line (beam width / elevation)
    double beamWidthMm = 1.2;         // lateral jitter of the sub-rays at 50 mm and 5 MHz (narrower as the frequency rises)
    double elevationThicknessMm = 2.0;// elevation jitter of the sub-rays
    double interfaceStrength = 1.0;   // scale of specular reflections
    double scatterStrength = 1.0;     // scale of tissue speckle
    double blurSigmaPx = 0.7;         // point-spread blur of the output image, pixels at 256 px
    void validate(const std::string& context = "EchoConfig") const;  // the table's ranges
    // Every field, declared once (common/settings.h): a simulator config's "echo" object.
    static const settings::Table<EchoConfig>& fields();
};

struct SimulatorConfig {
    SectorConfig sector;
    EchoConfig echo;
    void validate() const;
    // Recorded in run configs and model files: every field that changes the images, as the
    // objects "sector" and "echo" (their tables).
    Json toJson() const;
    // Missing fields keep their defaults, except polarGrid: a config written before it
    // existed is "fixed128" (`legacyDefaults`). Throws teesim::Error naming the bad field.
    static SimulatorConfig fromJson(const Json& j, const std::string& context);
    // The simulator of models that recorded none.
    static SimulatorConfig legacy();
};

// An echo machine's knobs, as the trainer's imaging controls and `tee-cli simulate` offer them:
// the fields of a SimulatorConfig a sonographer turns, and their ranges.
namespace knobs {
inline constexpr double kMinDepthMm = 40, kMaxDepthMm = 200, kDepthStepMm = 10;
inline constexpr double kMinSectorDeg = 30, kMaxSectorDeg = 90, kSectorStepDeg = 10;
inline constexpr double kMinGainDb = -30, kMaxGainDb = 30;
inline constexpr double kMinDynamicRangeDb = 30, kMaxDynamicRangeDb = 90;
inline constexpr std::array<double, 3> kFrequenciesMhz = {3.5, 5.0, 7.0};  // the probe's transmit frequencies
// Throws teesim::Error naming the knob (`context`: "--depth", the control's name) outside its range.
void check(const SimulatorConfig& config, const std::string& context = "imaging");
// The knobs' values (and the frame rate they give) as a record: depth_mm, sector_angle_deg,
// frequency_mhz, frame_rate_hz, gain_db, dynamic_range_db, tgc_bands_db.
Json record(const SimulatorConfig& config);
} // namespace knobs

struct UltrasoundImage {
    cv::Mat bmode;   // CV_8UC1, the scan-converted sector; 0 outside the sector
    cv::Mat labels;  // CV_8UC1, label ID per pixel; 0 outside the sector
};

// Pixel geometry of a sector image: the apex is at the top centre, depth grows downward,
// pixels are square. Shared by the simulator and the UI (depth scale, overlays).
struct SectorLayout {
    int width = 0, height = 0;
    double mmPerPixel = 1.0;
    double apexXPx = 0.0, apexYPx = 0.0;
    static SectorLayout make(const SectorConfig& sector, int width, int height);
    // In-plane mm (x lateral, depth) of a pixel centre.
    void pixelToPlane(double px, double py, double& xMm, double& depthMm) const;
    bool insideSector(const SectorConfig& sector, double px, double py) const;
};

// How carefully the scene's BVH is built: High for a patient's scene (built once, traced
// most), Medium for the scenes of a beating heart's phases (about a sixth of the build time,
// traced about as fast).
enum class SceneQuality { High, Medium };

class EmbreeScene;   // the ray-tracing scene (private to usim)
class TissueAnchor;  // a beating heart's phase: the end-diastolic point of its tissue (tissue_anchor.h)

class Simulator {
public:
    Simulator(anatomy::PatientPtr patient, SimulatorConfig config = {},
              const anatomy::TissueTable& tissues = anatomy::TissueTable::defaultTable(),
              SceneQuality quality = SceneQuality::High);
    // With a scene built for the patient's meshes elsewhere (a beating heart's phase: its
    // moving surfaces over the shared still ones).
    // `anchor`, when given, takes each point's speckle from the end-diastolic point of its tissue.
    Simulator(anatomy::PatientPtr patient, SimulatorConfig config, const anatomy::TissueTable& tissues,
              std::shared_ptr<const EmbreeScene> scene, std::shared_ptr<const TissueAnchor> anchor = nullptr);
    ~Simulator();
    Simulator(const Simulator&) = delete;
    Simulator& operator=(const Simulator&) = delete;

    // A B-mode image and its label image of width x height (64..512 each) for a plane.
    // `seed` drives the per-frame electronic noise only; speckle is anchored in the patient.
    UltrasoundImage render(const probe::ImagePlane& plane, int width, int height, uint64_t seed = 0) const;
    // The B-mode image alone (observations: render() without the label image).
    cv::Mat renderBmode(const probe::ImagePlane& plane, int width, int height, uint64_t seed = 0) const;
    // The label image alone (cheaper: no echo model).
    cv::Mat renderLabels(const probe::ImagePlane& plane, int width, int height) const;

    // The polar image an output size is rendered on: scan lines, samples per line, and the
    // sub-rays traced per line.
    struct PolarGrid {
        int lines = 0, samples = 0, subRays = 0;
    };
    PolarGrid polarGrid(int width, int height) const;

    // The same patient, scene and tissues imaged with other settings (an echo machine's knobs:
    // depth, sector width, frequency, gain, TGC, dynamic range); nothing is rebuilt but the
    // per-tissue attenuation. Throws teesim::Error for a config out of range.
    std::shared_ptr<const Simulator> withConfig(const SimulatorConfig& config) const;

    // The point whose speckle a point shows: itself, or at a beating heart's phase the
    // end-diastolic point of the tissue there.
    Vec3 speckleSourceOf(const Vec3& pointMm) const;

    const SimulatorConfig& config() const { return m_config; }
    const anatomy::Patient& patient() const { return *m_patient; }

private:
    struct Impl;
    anatomy::PatientPtr m_patient;
    SimulatorConfig m_config;
    std::shared_ptr<const anatomy::TissueTable> m_tissues;
    std::unique_ptr<Impl> m_impl;
};

} // namespace teesim::usim
