// The ray-traced echo simulator (docs/ARCHITECTURE.md §4): a patient's per-tissue echo
// parameters and scene, the label image of a plane; the B-mode image is simulator_echo.cpp's.

#include "usim/simulator.h"

#include "common/error.h"
#include "usim/simulator_internal.h"

#include <algorithm>
#include <cmath>
#include <string>
#include <utility>
#include <vector>

namespace teesim::usim {

using namespace sim_detail;

namespace sim_detail {

void checkImageSize(int width, int height) {
    if (width < kMinImageSize || width > kMaxImageSize || height < kMinImageSize || height > kMaxImageSize)
        throw Error("ultrasound image size " + std::to_string(width) + "x" + std::to_string(height) +
                    ": width and height must each be in [" + std::to_string(kMinImageSize) + ", " +
                    std::to_string(kMaxImageSize) + "]");
}

} // namespace sim_detail

Simulator::Simulator(anatomy::PatientPtr patient, SimulatorConfig config, const anatomy::TissueTable& tissues, SceneQuality quality)
    : Simulator(patient, config, tissues, patient ? std::make_shared<const EmbreeScene>(patient->meshes(), quality) : nullptr) {}

Simulator::Simulator(anatomy::PatientPtr patient, SimulatorConfig config, const anatomy::TissueTable& tissues,
                     std::shared_ptr<const EmbreeScene> scene, std::shared_ptr<const TissueAnchor> anchor)
    : m_patient(std::move(patient)), m_config(config), m_tissues(std::make_shared<const anatomy::TissueTable>(tissues)),
      m_impl(std::make_unique<Impl>()) {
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
    im.scene = std::move(scene);
    im.anchor = std::move(anchor);
    if (!im.scene) throw Error("Simulator: no ray-tracing scene for patient '" + m_patient->id() + "'");
}

Simulator::~Simulator() = default;

std::shared_ptr<const Simulator> Simulator::withConfig(const SimulatorConfig& config) const {
    return std::make_shared<const Simulator>(m_patient, config, *m_tissues, m_impl->scene, m_impl->anchor);
}

Vec3 Simulator::speckleSourceOf(const Vec3& pointMm) const {
    if (!m_impl->anchor) return pointMm;
    const float p[3] = {float(pointMm.x()), float(pointMm.y()), float(pointMm.z())};
    float e[3];
    m_impl->anchor->map(p, e);
    return Vec3(e[0], e[1], e[2]);
}

Simulator::PolarGrid Simulator::polarGrid(int width, int height) const {
    checkImageSize(width, height);
    const auto geo = m_impl->geometry(m_config, width, height);
    return {geo->lines, geo->samples, m_config.echo.subRays};
}

UltrasoundImage Simulator::render(const probe::ImagePlane& plane, int width, int height, uint64_t seed) const {
    UltrasoundImage img;
    img.bmode = renderBmode(plane, width, height, seed);
    img.labels = renderLabels(plane, width, height);
    return img;
}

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

} // namespace teesim::usim
