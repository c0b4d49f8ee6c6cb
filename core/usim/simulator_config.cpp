// The simulator's configs (validation, JSON) and the sector image's pixel layout.

#include "usim/simulator.h"

#include "common/error.h"
#include "usim/simulator_internal.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <string>

namespace teesim::usim {

using sim_detail::kTopMarginPx;

// ---------------------------------------------------------------------------------------
// Configs

const settings::Table<SectorConfig>& SectorConfig::fields() {
    using settings::between, settings::any;
    using C = SectorConfig;
    static const settings::Table<C> table = {
        {"sector_angle_deg", &C::sectorAngleDeg, between(10, 180), "deg", "full opening angle of the sector"},
        {"depth_mm", &C::depthMm, between(20, 300), "mm", "imaging depth"},
        {"scan_lines", &C::scanLines, between(128, 1024), "lines", "lines across the sector"},
        {"samples_per_line", &C::samplesPerLine, between(128, 4096), "samples", "axial samples of the polar image"},
        {"frequency_mhz", &C::frequencyMhz, between(1, 15), "MHz", "centre frequency (attenuation, speckle size)"},
        {"polar_grid", &C::polarGrid, any(), "",
         "polar resolution: matched (follows the output size) or fixed128 (the grid of earlier models)", "polar-grid",
         "matched|fixed128"},
    };
    return table;
}

const settings::Table<EchoConfig>& EchoConfig::fields() {
    using settings::between;
    using C = EchoConfig;
    static const settings::Table<C> table = {
        {"gain_db", &C::gainDb, between(-60, 60), "dB", "overall gain"},
        {"dynamic_range_db", &C::dynamicRangeDb, between(10, 120), "dB", "log-compression range"},
        {"tgc_db_per_cm", &C::tgcDbPerCm, between(-10, 10), "dB/cm", "extra time-gain compensation (on top of the automatic one)"},
        {"sub_rays", &C::subRays, between(1, 16), "rays", "jittered sub-rays per line (beam width / elevation)"},
        {"beam_width_mm", &C::beamWidthMm, between(0, 10), "mm", "lateral jitter of the sub-rays at 50 mm"},
        {"elevation_thickness_mm", &C::elevationThicknessMm, between(0, 10), "mm", "elevation jitter of the sub-rays"},
        {"interface_strength", &C::interfaceStrength, between(0, 100), "", "scale of specular reflections"},
        {"scatter_strength", &C::scatterStrength, between(0, 100), "", "scale of tissue speckle"},
        {"blur_sigma_px", &C::blurSigmaPx, between(0, 5), "px", "point-spread blur of the output image, pixels at 256 px"},
    };
    return table;
}

void SectorConfig::validate(const std::string& context) const {
    settings::validate(*this, fields(), context);
    if (polarGrid != "matched" && polarGrid != "fixed128")
        throwFieldError(context, "polar_grid", "must be \"matched\" or \"fixed128\" (got \"" + polarGrid + "\")");
}

void EchoConfig::validate(const std::string& context) const {
    settings::validate(*this, fields(), context);
    for (size_t b = 0; b < tgcBandsDb.size(); ++b)
        if (!(std::abs(tgcBandsDb[b]) <= kMaxTgcBandDb))
            throwFieldError(context, "tgc_bands_db", "entry " + std::to_string(b) + " is " + std::to_string(tgcBandsDb[b]) +
                                                         ", outside [-" + std::to_string(int(kMaxTgcBandDb)) + ", " +
                                                         std::to_string(int(kMaxTgcBandDb)) + "]");
}

double SectorConfig::frameRateHz() const {
    const double lines = std::max(1.0, std::ceil(kLinesPerDegree * sectorAngleDeg));
    return kSpeedOfSoundMmPerS / (2.0 * depthMm * lines);
}

void SimulatorConfig::validate() const {
    sector.validate("SimulatorConfig: sector");
    echo.validate("SimulatorConfig: echo");
}

Json SimulatorConfig::toJson() const {
    Json s = Json::object(), e = Json::object();
    settings::write(sector, SectorConfig::fields(), s);
    settings::write(echo, EchoConfig::fields(), e);
    if (echo.tgcBandsDb != EchoConfig{}.tgcBandsDb) e["tgc_bands_db"] = echo.tgcBandsDb;  // older files read as before
    return {{"sector", s}, {"echo", e}};
}

SimulatorConfig SimulatorConfig::legacy() {
    SimulatorConfig c;
    c.sector.polarGrid = "fixed128";
    return c;
}

SimulatorConfig SimulatorConfig::fromJson(const Json& j, const std::string& ctx) {
    SimulatorConfig c = legacy();
    if (j.contains("sector")) settings::read(c.sector, SectorConfig::fields(), requireField<Json>(j, "sector", ctx), ctx + ": sector");
    if (j.contains("echo")) {
        const Json& e = requireField<Json>(j, "echo", ctx);
        settings::read(c.echo, EchoConfig::fields(), e, ctx + ": echo");
        if (e.contains("tgc_bands_db")) {
            const Json& bands = e.at("tgc_bands_db");
            if (!bands.is_array() || bands.size() != size_t(kTgcBands) ||
                !std::all_of(bands.begin(), bands.end(), [](const Json& x) { return x.is_number(); }))
                throwFieldError(ctx + ": echo", "tgc_bands_db", "must be " + std::to_string(kTgcBands) + " numbers (dB)");
            for (int b = 0; b < kTgcBands; ++b) c.echo.tgcBandsDb[size_t(b)] = bands[size_t(b)].get<double>();
        }
    }
    try {
        c.validate();
    } catch (const Error& e) {
        throw Error(ctx + ": " + e.what());
    }
    return c;
}

// ---------------------------------------------------------------------------------------
// The machine's knobs

namespace knobs {

void check(const SimulatorConfig& c, const std::string& context) {
    auto within = [&](const char* knob, double v, double lo, double hi, const char* unit) {
        if (v >= lo && v <= hi) return;
        char b[160];
        std::snprintf(b, sizeof b, "%s: %s %g %s is outside the machine's %g..%g %s", context.c_str(), knob, v, unit, lo, hi, unit);
        throw Error(b);
    };
    within("depth", c.sector.depthMm, kMinDepthMm, kMaxDepthMm, "mm");
    within("sector width", c.sector.sectorAngleDeg, kMinSectorDeg, kMaxSectorDeg, "deg");
    within("gain", c.echo.gainDb, kMinGainDb, kMaxGainDb, "dB");
    within("dynamic range", c.echo.dynamicRangeDb, kMinDynamicRangeDb, kMaxDynamicRangeDb, "dB");
    if (std::find(kFrequenciesMhz.begin(), kFrequenciesMhz.end(), c.sector.frequencyMhz) == kFrequenciesMhz.end()) {
        char b[160];
        std::snprintf(b, sizeof b, "%s: frequency %g MHz: the probe transmits at 3.5, 5 or 7 MHz", context.c_str(), c.sector.frequencyMhz);
        throw Error(b);
    }
    c.validate();
}

Json record(const SimulatorConfig& c) {
    return {{"depth_mm", c.sector.depthMm},          {"sector_angle_deg", c.sector.sectorAngleDeg},
            {"frequency_mhz", c.sector.frequencyMhz}, {"frame_rate_hz", c.sector.frameRateHz()},
            {"gain_db", c.echo.gainDb},               {"dynamic_range_db", c.echo.dynamicRangeDb},
            {"tgc_bands_db", c.echo.tgcBandsDb}};
}

} // namespace knobs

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

} // namespace teesim::usim
