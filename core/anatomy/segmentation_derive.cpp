// What a CT segmentation lacks for the echo model, derived from what it has: the valves
// (annulus and closed leaflets) where two blood pools meet, the atrial and RV walls as
// shells around the chambers, and the heart's voxels no structure claims as wall.

#include "anatomy/segmentation_internal.h"

#include "anatomy/tissue_table.h"
#include "common/error.h"

#include <Eigen/Eigenvalues>

#include <algorithm>
#include <cmath>
#include <initializer_list>

namespace teesim::anatomy::import_detail {

namespace {

constexpr double kAtrialWallMm = 2.0;          // derived atrial wall thickness
constexpr double kRvWallMm = 4.0;              // derived RV free-wall thickness
constexpr double kValveAvoidMm = 9.0;          // the mitral valve keeps this far from the aorta (the LVOT lies there)
constexpr double kValveHalfThicknessMm = 3.0;  // a derived valve keeps the junction voxels this close to its plane

// Box dilation by n voxels (Chebyshev distance), separable.
std::vector<uint8_t> dilate(const std::vector<uint8_t>& mask, const Vec3i& d, int n) {
    std::vector<uint8_t> a = mask, b(mask.size());
    const size_t stride[3] = {1, size_t(d.x()), size_t(d.x()) * d.y()};
    for (int axis = 0; axis < 3; ++axis) {
        const int len = d[axis];
        for (size_t base = 0; base < a.size(); ++base) {
            // base runs over every voxel; each voxel's own coordinate along the axis:
            const int c = int((base / stride[axis]) % size_t(len));
            uint8_t v = 0;
            for (int o = -n; o <= n && !v; ++o) {
                const int q = c + o;
                if (q >= 0 && q < len) v = a[base + size_t(q - c) * stride[axis]];
            }
            b[base] = v;
        }
        std::swap(a, b);
    }
    return a;
}

std::vector<uint8_t> maskOf(const LabelVolume& v, std::initializer_list<uint8_t> ls) {
    std::vector<uint8_t> m(v.voxelCount(), 0);
    for (size_t n = 0; n < m.size(); ++n)
        for (uint8_t l : ls)
            if (v.voxels[n] == l) m[n] = 1;
    return m;
}

bool isGap(uint8_t l) { return l == labels::kBackground || l == labels::kSoftTissue || l == kHeartRemainder; }


// Valve annulus and closed leaflets where two blood pools meet: the voxels of each within a
// voxel of the other, and the gap voxels (unlabelled, or the heart's unclaimed voxels)
// within two voxels of both, which bridges a thin gap the segmentation left between them.
size_t deriveValve(LabelVolume& v, uint8_t a, uint8_t b, uint8_t valve, int avoid = -1) {
    const auto ma = maskOf(v, {a}), mb = maskOf(v, {b});
    const auto da1 = dilate(ma, v.dims, 1), db1 = dilate(mb, v.dims, 1);
    const auto da2 = dilate(da1, v.dims, 1), db2 = dilate(db1, v.dims, 1);
    // The mitral valve is the LA-LV junction away from the LVOT: where the LA touches the
    // outflow tract under the aortic root (the aorto-mitral curtain) is no valve.
    std::vector<uint8_t> avoided;
    if (avoid >= 0)
        avoided = dilate(maskOf(v, {uint8_t(avoid)}), v.dims, std::max(1, int(std::lround(kValveAvoidMm / v.spacingMm.minCoeff()))));
    std::vector<size_t> junction;
    for (size_t i = 0; i < v.voxelCount(); ++i) {
        const uint8_t l = v.voxels[i];
        if (!avoided.empty() && avoided[i]) continue;
        if ((l == a && db1[i]) || (l == b && da1[i]) || (isGap(l) && da2[i] && db2[i])) junction.push_back(i);
    }
    if (junction.empty()) return 0;
    // The valve is a disc: where the two pools also touch elsewhere (a seam along a wall the
    // segmentation left out), those voxels lie off the disc's plane. Fit the plane to the
    // junction (its thinnest principal direction), then keep what lies near it, twice.
    auto worldOfIndex = [&](size_t i) {
        const int x = int(i % size_t(v.dims.x())), y = int((i / size_t(v.dims.x())) % size_t(v.dims.y())),
                  z = int(i / (size_t(v.dims.x()) * size_t(v.dims.y())));
        return v.worldOf(x, y, z);
    };
    for (int pass = 0; pass < 2 && junction.size() >= 8; ++pass) {
        Vec3 c = Vec3::Zero();
        for (size_t i : junction) c += worldOfIndex(i);
        c /= double(junction.size());
        Eigen::Matrix3d cov = Eigen::Matrix3d::Zero();
        for (size_t i : junction) {
            const Vec3 d = worldOfIndex(i) - c;
            cov += d * d.transpose();
        }
        const Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> eig(cov);
        const Vec3 normal = eig.eigenvectors().col(0);
        std::vector<size_t> kept;
        for (size_t i : junction)
            if (std::abs((worldOfIndex(i) - c).dot(normal)) <= kValveHalfThicknessMm) kept.push_back(i);
        if (kept.size() < 8) break;
        junction.swap(kept);
    }
    for (size_t i : junction) v.voxels[i] = valve;
    return junction.size();
}

// Atrial and RV walls as shells: gap voxels within the wall thickness of the chamber.
size_t deriveWalls(LabelVolume& v) {
    const double s = v.spacingMm.minCoeff();
    const int atrialN = std::max(1, int(std::lround(kAtrialWallMm / s)));
    const int rvN = std::max(1, int(std::lround(kRvWallMm / s)));
    const auto atria = dilate(maskOf(v, {labels::kAtriumLeft, labels::kAtriumRight, labels::kAtrialAppendageLeft}), v.dims, atrialN);
    const auto rv = dilate(maskOf(v, {labels::kVentricleRight}), v.dims, rvN);
    size_t n = 0;
    for (size_t i = 0; i < v.voxelCount(); ++i)
        if (isGap(v.voxels[i]) && v.voxels[i] != kHeartRemainder && (atria[i] || rv[i])) {
            v.voxels[i] = labels::kHeartWall;
            ++n;
        }
    return n;
}

} // namespace

void deriveMissingStructures(LabelVolume& v, std::map<int, std::string>& originOf, std::vector<std::string>& warnings) {
    const auto hist = v.histogram();
    const bool givenWall = hist[labels::kHeartWall] > 0;
    struct ValveJunction {
        uint8_t a, b, valve;
        int avoid;
        const char* what;
    };
    for (const ValveJunction& j :
         {ValveJunction{labels::kAtriumLeft, labels::kVentricleLeft, labels::kValveMitral, labels::kAorta, "the LA-LV junction"},
          ValveJunction{labels::kAtriumRight, labels::kVentricleRight, labels::kValveTricuspid, -1, "the RA-RV junction"},
          ValveJunction{labels::kVentricleLeft, labels::kAorta, labels::kValveAortic, -1, "the LV-aorta junction"}}) {
        if (hist[j.valve] > 0) continue;
        if (deriveValve(v, j.a, j.b, j.valve, j.avoid) > 0)
            originOf[j.valve] = std::string("derived: annulus and closed leaflets at ") + j.what;
        else
            warnings.push_back(std::string("no ") + nameOfLabel(j.valve) + ": " + nameOfLabel(j.a) + " and " + nameOfLabel(j.b) +
                               " do not meet");
    }
    std::string wallOrigin = givenWall ? originOf[labels::kHeartWall] : "";
    if (!givenWall && deriveWalls(v) > 0)
        wallOrigin = "derived: shells of " + numberText(kAtrialWallMm) + " mm around the atria and " + numberText(kRvWallMm) + " mm around the RV";
    if (hist[kHeartRemainder] > 0) {
        for (auto& l : v.voxels)
            if (l == kHeartRemainder) l = labels::kHeartWall;
        wallOrigin += (wallOrigin.empty() ? "" : "; ") + std::string("the heart's voxels no chamber, myocardium or vessel claims (") +
                      originOf[kHeartRemainder] + ")";
    }
    if (!wallOrigin.empty()) originOf[labels::kHeartWall] = wallOrigin;
}

} // namespace teesim::anatomy::import_detail
