#pragma once
// A label map: uint8 label per voxel, axis-aligned in the RAS world frame (mm).
// worldMm = originMm + index .* spacingMm; voxels are stored x fastest, then y, then z.

#include "common/geometry.h"

#include <array>
#include <cstdint>
#include <vector>

namespace teesim::anatomy {

struct LabelVolume {
    Vec3i dims{0, 0, 0};
    Vec3 spacingMm{1, 1, 1};
    Vec3 originMm{0, 0, 0};
    std::vector<uint8_t> voxels;

    LabelVolume() = default;
    LabelVolume(const Vec3i& d, const Vec3& spacing, const Vec3& origin, uint8_t fill = 0)
        : dims(d), spacingMm(spacing), originMm(origin),
          voxels(static_cast<size_t>(d.x()) * d.y() * d.z(), fill) {}

    size_t voxelCount() const { return voxels.size(); }
    size_t index(int i, int j, int k) const {
        return (static_cast<size_t>(k) * dims.y() + j) * dims.x() + i;
    }
    bool inside(int i, int j, int k) const {
        return i >= 0 && j >= 0 && k >= 0 && i < dims.x() && j < dims.y() && k < dims.z();
    }
    uint8_t at(int i, int j, int k) const { return voxels[index(i, j, k)]; }
    uint8_t& at(int i, int j, int k) { return voxels[index(i, j, k)]; }
    Vec3 worldOf(int i, int j, int k) const {
        return originMm + Vec3(i * spacingMm.x(), j * spacingMm.y(), k * spacingMm.z());
    }
    Vec3 worldMax() const { return worldOf(dims.x() - 1, dims.y() - 1, dims.z() - 1); }
    // Nearest-voxel label at a world point; `outside` beyond the volume.
    uint8_t atWorld(const Vec3& p, uint8_t outside = 0) const {
        const int i = static_cast<int>(std::lround((p.x() - originMm.x()) / spacingMm.x()));
        const int j = static_cast<int>(std::lround((p.y() - originMm.y()) / spacingMm.y()));
        const int k = static_cast<int>(std::lround((p.z() - originMm.z()) / spacingMm.z()));
        return inside(i, j, k) ? at(i, j, k) : outside;
    }
    double voxelVolumeMl() const { return spacingMm.prod() / 1000.0; }
    std::array<size_t, 256> histogram() const {
        std::array<size_t, 256> h{};
        for (uint8_t v : voxels) ++h[v];
        return h;
    }
    bool operator==(const LabelVolume& o) const {
        return dims == o.dims && spacingMm == o.spacingMm && originMm == o.originMm && voxels == o.voxels;
    }
};

} // namespace teesim::anatomy
