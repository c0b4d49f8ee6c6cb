#pragma once
// What HeartMotion measures on an end-diastolic label map (internal to heart_motion.cpp and
// heart_motion_geometry.cpp): the LV's frame and radius profiles, the chambers' volumes and
// anchors, and a coarse grid of the fields' blending weights (docs/ARCHITECTURE.md §3).

#include "anatomy/heart_motion.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <memory>
#include <vector>

namespace teesim::anatomy {

// The chambers whose volumes the motion controls (indices of fieldVolumes' array).
inline constexpr int kLv = 0, kRv = 1, kLa = 2, kRa = 3;
// The chamber a label counts in (the LAA with the LA), or -1.
int chamberOf(uint8_t label);

inline constexpr double kMinAreaRatio = 0.05;  // no chamber collapses below this share of its ED size
inline constexpr int kCalibrationRounds = 10;
// The contractions at which the chambers are calibrated: end-systole (1) and two moments of
// diastole, when the LV has refilled half and three quarters of its stroke volume.
inline constexpr size_t kCalibrationKnots = 3;
inline constexpr double kCalibrationContractions[kCalibrationKnots] = {0.25, 0.5, 1.0};
// The most of its ED volume the RV ejects: a map whose RV is smaller than the LV's stroke volume
// allows (the phantom's RV cavity lacks the trabeculated volume) ejects this share, and the RA's
// excursion shrinks with it.
inline constexpr double kMaxRvEjection = 0.55;

// Cubic ease 0 -> 1 on [0, 1] (zero slope at both ends), and its fall 1 -> 0.
inline double smoothstep(double u) {
    u = std::clamp(u, 0.0, 1.0);
    return u * u * (3 - 2 * u);
}
inline double fall(double u) { return 1 - smoothstep(u); }

struct HeartCalibration {
    double lvGain = 1;           // on the cavity's cross-sectional scaling
    double thickeningShape = 0;  // the bump's weight in the cavity's scaling, per unit contraction
    // Each chamber's relative volume without its own scaling (what the descent and the
    // neighbours give it), piecewise linear in the contraction t through knots at
    // kCalibrationContractions, by chamber index.
    std::array<std::array<double, kCalibrationKnots>, 4> knots{};
    double base(int chamber, double t) const {
        const auto& y = knots[size_t(chamber)];
        double t0 = 0, y0 = 0;
        for (size_t i = 0; i < kCalibrationKnots; ++i) {
            const double t1 = kCalibrationContractions[i];
            if (t <= t1 || i + 1 == kCalibrationKnots) return 1 + y0 + (y[i] - y0) * (t - t0) / (t1 - t0);
            t0 = t1, y0 = y[i];
        }
        return 1;
    }
};

// The blending weights at a node of the coarse grid.
struct WeightNode {
    float g = 0;   // the pericardial region (1 in the heart, 0 far from it and near the static structures)
    float wl = 0;  // the LV's myocardium and cavity
    float wrv = 0, wla = 0, wra = 0;
};

// A valve as the ED map draws it: its annulus (centre, normal from the upstream chamber into the
// downstream one, radius) and its leaflets' length and angle from the annulus plane (towards the
// normal), measured in each meridian plane about the annulus ring (the leaflets' hinge).
struct ValveGeometry {
    bool present = false;
    uint8_t label = 0;
    Vec3 centre{0, 0, 0};
    Mat3 frame = Mat3::Identity();  // columns: two in-plane axes and the normal
    double ringRadiusMm = 0, leafletLengthMm = 0, edAngleRad = 0;
};
inline constexpr int kMitral = 0, kTricuspid = 1, kAortic = 2;

struct HeartGeometry {
    LabelVolume ed;
    // The LV's frame: u from the mitral centre to the apex; h = (apex - p).u, the height above it.
    Vec3 apex{0, 0, 0}, u{0, 0, 1}, mv{0, 0, 0};
    double lengthMm = 0;    // apex to mitral centre
    double hCapMm = 0;      // the epicardial apex (lowest LV myocardium), h < 0
    double hTopMm = 0;      // the base: the linear descent ends here
    double leftFadeMm = 0;  // above the base, the LV's descent fades to zero over this (the LA's far wall)
    double hRvApexMm = 0, hTvMm = 0, hRightTopMm = 0, rightFadeMm = 0;
    Vec3 lateral{1, 0, 0};  // from the mitral towards the tricuspid centre, across the axis
    double lateralSpanMm = 1;
    // Endocardial and epicardial radii against h (bins of profileStepMm from profileH0Mm).
    double profileH0Mm = 0, profileStepMm = 1;
    std::vector<double> rEndo, rEpi;
    double lvInsideShare = 1;  // of the LV's cavity voxels, those inside r_e(h) below the base
    // The cavity's scaling varies with height by a bump (0 at the apex and the base, 1 half-way)
    // so that the wall thickens by the set share at mid-ventricle; its mean over the cavity's
    // voxels, so that the cavity's volume does not depend on it.
    double bumpMean = 0;
    double bump(double h) const {
        if (h <= 0 || h >= lengthMm) return 0;
        const double s = std::sin(kPi * h / lengthMm);
        return s * s;
    }
    Vec3 anchorLa{0, 0, 0}, anchorRa{0, 0, 0};        // the atria scale about these
    double laReachMm = 1, raReachMm = 1;              // ... and beyond this distance the scaling's lever stops growing
    double rvOverLv = 1, laOverLv = 1, raOverRv = 1;  // ED volume ratios
    double rightStrokeScale = 1;  // the right heart's excursions over the cycle's (the RV ejects at most kMaxRvEjection)
    HeartCalibration calibration;
    // The weights' grid (trilinear between nodes; outside it everything is still).
    Vec3 gridOrigin{0, 0, 0};
    double gridStepMm = 3;
    Vec3i gridDims{0, 0, 0};
    std::vector<WeightNode> nodes;
    HeartMotion::Box box;
    std::array<ValveGeometry, 3> valves;  // mitral, tricuspid, aortic
    HeartMotion::Measured measured;

    double endoRadius(double h) const { return profileAt(rEndo, h); }
    double epiRadius(double h) const { return profileAt(rEpi, h); }
    double profileAt(const std::vector<double>& prof, double h) const {
        const double x = std::clamp((h - profileH0Mm) / profileStepMm, 0.0, double(prof.size() - 1));
        const size_t i = std::min(size_t(x), prof.size() - 2);
        const double a = x - double(i);
        return prof[i] + a * (prof[i + 1] - prof[i]);
    }
};

// Trilinear weights at a point (all zero outside the grid).
inline WeightNode sampleWeights(const HeartGeometry& g, const Vec3& p) {
    const Vec3 x = (p - g.gridOrigin) / g.gridStepMm;
    // (Checked before the conversion to int: NaN and far points are outside.)
    if (!(x.x() >= 0 && x.y() >= 0 && x.z() >= 0 && x.x() < g.gridDims.x() - 1 && x.y() < g.gridDims.y() - 1 &&
          x.z() < g.gridDims.z() - 1))
        return {};
    const int i = int(x.x()), j = int(x.y()), k = int(x.z());
    const float fx = float(x.x() - i), fy = float(x.y() - j), fz = float(x.z() - k);
    const size_t sx = 1, sy = size_t(g.gridDims.x()), sz = sy * size_t(g.gridDims.y());
    const size_t base = size_t(k) * sz + size_t(j) * sy + size_t(i);
    WeightNode out;
    for (int c = 0; c < 8; ++c) {
        const int dx = c & 1, dy = (c >> 1) & 1, dz = c >> 2;
        const float wgt = (dx ? fx : 1 - fx) * (dy ? fy : 1 - fy) * (dz ? fz : 1 - fz);
        const WeightNode& n = g.nodes[base + size_t(dx) * sx + size_t(dy) * sy + size_t(dz) * sz];
        out.g += wgt * n.g;
        out.wl += wgt * n.wl;
        out.wrv += wgt * n.wrv;
        out.wla += wgt * n.wla;
        out.wra += wgt * n.wra;
    }
    return out;
}

std::string heartRefusal(const LabelVolume& ed, const Landmarks& landmarks);
std::unique_ptr<HeartGeometry> measureHeart(const LabelVolume& ed, const Landmarks& landmarks);

// The valves (heart_motion_valves.cpp): measured on the ED map, and the label that the valves'
// swing about their annuli brings to an ED point (the label map's warp applies it before the
// field's); `outside` beyond the map.
void measureValves(HeartGeometry& g, const Landmarks& landmarks);
struct ValveAngles {
    double mitral = 0, tricuspid = 0, aortic = 0;  // the leaflets' angle from the annulus plane at a phase (rad)
};
ValveAngles valveAnglesAt(const HeartGeometry& g, const CardiacCycle& cycle, double phase);
uint8_t valveLabelAt(const HeartGeometry& g, const ValveAngles& angles, const Vec3& edPointMm, uint8_t outside);

}  // namespace teesim::anatomy
