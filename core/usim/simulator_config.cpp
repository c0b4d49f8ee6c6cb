// The simulator's configs (validation, JSON) and the sector image's pixel layout.

#include "usim/simulator.h"

#include "common/error.h"
#include "usim/simulator_internal.h"

#include <algorithm>
#include <cmath>
#include <sstream>
#include <string>

namespace teesim::usim {

using sim_detail::kTopMarginPx;

namespace {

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

} // namespace teesim::usim
