#include "anatomy/heart_motion_geometry.h"

#include "anatomy/tissue_table.h"
#include "common/error.h"

#include <cmath>
#include <limits>

namespace teesim::anatomy {

using namespace labels;

namespace {

constexpr double kMinChamberMl = 5.0;  // a chamber smaller than this counts as missing
constexpr double kMinLvLengthMm = 20.0;
constexpr double kGridStepMm = 3.0;          // the weights' grid
constexpr double kPericardiumInnerMm = 4.0;  // the heart's walls: fully moving this far outside its cavities and myocardium
constexpr double kPericardiumFadeMm = 28.0;  // then the motion fades to nothing over this
constexpr double kGridMarginMm = kPericardiumInnerMm + kPericardiumFadeMm + 2 * kGridStepMm;
// Still within this of the oesophagus, the spine and the aorta nearer to the oesophagus than to
// the aortic valve (the descending aorta and the arch's far side): a trilinear cell's diagonal
// (5.2 mm), a voxel's rounding (1.3 mm) and a voxel's distance to the node that flags it
// (2.6 mm) together reach 9.1 mm, so the ED labels there stay exactly.
constexpr double kStaticClearMm = 9.5;
constexpr double kStaticRampMm = 12.0;
constexpr double kLvMarginMm = 5.5;  // the LV's weight is exactly 1 over its myocardium (a cell's diagonal, 5.2 mm)
constexpr double kLvRampMm = 15.0;
constexpr double kChamberMarginMm = 2.0;  // the other chambers' weights: 1 in the cavity, fading across the wall
constexpr double kChamberRampMm = 35.0;
// Above the mitral centre the LV's descent stays linear this far (the cavity's clip, the aortic annulus).
constexpr double kBaseBandMm = 3.0;
constexpr double kMinFadeMm = 10.0;
constexpr double kProfileMaxRadiusMm = 80.0;
constexpr double kAtrialReachShare = 1.5;  // the atria's scaling lever, in radii of their equivalent sphere

bool isHeart(uint8_t l) {
    return l == kAtriumLeft || l == kAtriumRight || l == kVentricleLeft || l == kVentricleRight || l == kMyocardium ||
           l == kValveMitral || l == kValveTricuspid || l == kValveAortic || l == kAtrialAppendageLeft;
}

// Squared Euclidean distance transform along one line (Felzenszwalb & Huttenlocher), in place.
void edtLine(std::vector<double>& f, std::vector<double>& d, std::vector<int>& v, std::vector<double>& z) {
    const int n = int(f.size());
    int k = 0;
    v[0] = 0;
    z[0] = -std::numeric_limits<double>::infinity();
    z[1] = std::numeric_limits<double>::infinity();
    for (int q = 1; q < n; ++q) {
        double s;
        while (true) {
            s = ((f[size_t(q)] + q * q) - (f[size_t(v[size_t(k)])] + v[size_t(k)] * v[size_t(k)])) / (2.0 * (q - v[size_t(k)]));
            if (s > z[size_t(k)] || k == 0) break;
            --k;
        }
        if (s <= z[size_t(k)]) s = z[size_t(k)];
        ++k;
        v[size_t(k)] = q;
        z[size_t(k)] = s;
        z[size_t(k) + 1] = std::numeric_limits<double>::infinity();
    }
    k = 0;
    for (int q = 0; q < n; ++q) {
        while (z[size_t(k) + 1] < q) ++k;
        const double dq = q - v[size_t(k)];
        d[size_t(q)] = dq * dq + f[size_t(v[size_t(k)])];
    }
    f = d;
}

// Distance (mm) from every node of a grid to the nearest node flagged in `mask`.
std::vector<float> distanceField(const std::vector<uint8_t>& mask, uint8_t bit, const Vec3i& dims, double stepMm) {
    const double big = 1e12;
    std::vector<double> dist(mask.size());
    for (size_t i = 0; i < mask.size(); ++i) dist[i] = (mask[i] & bit) ? 0.0 : big;
    const int n[3] = {dims.x(), dims.y(), dims.z()};
    const size_t stride[3] = {1, size_t(n[0]), size_t(n[0]) * size_t(n[1])};
    for (int axis = 0; axis < 3; ++axis) {
        const int len = n[axis];
        const size_t ulen = static_cast<size_t>(len);
        std::vector<double> f(ulen), d(ulen), z(ulen + 1);
        std::vector<int> v(ulen);
        const int a1 = (axis + 1) % 3, a2 = (axis + 2) % 3;
        for (int p = 0; p < n[a1]; ++p)
            for (int q = 0; q < n[a2]; ++q) {
                const size_t base = size_t(p) * stride[a1] + size_t(q) * stride[a2];
                for (int s = 0; s < len; ++s) f[size_t(s)] = dist[base + size_t(s) * stride[axis]];
                edtLine(f, d, v, z);
                for (int s = 0; s < len; ++s) dist[base + size_t(s) * stride[axis]] = f[size_t(s)];
            }
    }
    std::vector<float> out(mask.size());
    for (size_t i = 0; i < mask.size(); ++i) out[i] = float(std::sqrt(dist[i]) * stepMm);
    return out;
}

double heightOf(const HeartGeometry& g, const Vec3& p) { return (g.apex - p).dot(g.u); }
double radiusOf(const HeartGeometry& g, const Vec3& p) {
    const Vec3 q = p - g.apex;
    return (q - q.dot(g.u) * g.u).norm();
}

// The voxel box holding the heart's labels, widened by the grid's margin.
HeartMotion::Box heartBox(const LabelVolume& v) {
    Vec3i lo = v.dims, hi(-1, -1, -1);
    for (int k = 0; k < v.dims.z(); ++k)
        for (int j = 0; j < v.dims.y(); ++j)
            for (int i = 0; i < v.dims.x(); ++i)
                if (isHeart(v.at(i, j, k))) {
                    lo = lo.cwiseMin(Vec3i(i, j, k));
                    hi = hi.cwiseMax(Vec3i(i, j, k));
                }
    HeartMotion::Box b;
    for (int a = 0; a < 3; ++a) {
        const int m = int(std::ceil(kGridMarginMm / v.spacingMm[a]));
        b.lo[a] = std::max(0, lo[a] - m);
        b.hi[a] = std::min(v.dims[a] - 1, hi[a] + m);
    }
    return b;
}

// The LVOT's top, the half-ball under the aortic annulus, is fibrous (the aortomitral curtain): it
// follows the root, not the LV's contraction, so the motion's measures read it as the root's.
bool inOutflowTop(const HeartGeometry& g, const Vec3& p) {
    const ValveGeometry& av = g.valves[kAortic];
    if (!(av.ringRadiusMm > 0) || !av.centre.allFinite()) return false;
    const Vec3 d = p - av.centre;
    return d.dot(av.frame.col(2)) < 0 && d.norm() <= av.ringRadiusMm;
}

// Every voxel of the heart's box with its label as the motion reads it.
template <class F>
void forEachVoxel(const HeartGeometry& g, F&& f) {
    const HeartMotion::Box& b = g.box;
    for (int k = b.lo.z(); k <= b.hi.z(); ++k)
        for (int j = b.lo.y(); j <= b.hi.y(); ++j)
            for (int i = b.lo.x(); i <= b.hi.x(); ++i) {
                const uint8_t l = g.ed.at(i, j, k);
                f(i, j, k, l == kVentricleLeft && inOutflowTop(g, g.ed.worldOf(i, j, k)) ? kAorta : l);
            }
}

// Where a ring's share of a label drops below one half, interpolated within its radius bin.
double crossing(const std::vector<double>& share, double stepMm) {
    for (size_t k = 0; k < share.size(); ++k)
        if (share[k] < 0.5) {
            const double before = k == 0 ? 1.0 : share[k - 1];
            return std::max(0.0, (double(k) + before + share[k] - 1) * stepMm);
        }
    return double(share.size()) * stepMm;
}

// The LV's endocardial and epicardial radii against the height above the apex, from the share of
// cavity (and of cavity or myocardium) in rings around the long axis; smoothed along h.
void measureProfiles(HeartGeometry& g) {
    const double step = g.ed.spacingMm.maxCoeff();
    double hLo = 1e9, hHi = -1e9;
    forEachVoxel(g, [&](int i, int j, int k, uint8_t l) {
        if (l != kVentricleLeft && l != kMyocardium) return;
        const double h = heightOf(g, g.ed.worldOf(i, j, k));
        hLo = std::min(hLo, h), hHi = std::max(hHi, h);
    });
    g.hCapMm = std::min(hLo, -1.0);
    g.profileH0Mm = hLo, g.profileStepMm = step;
    const size_t nh = size_t(std::ceil((hHi - hLo) / step)) + 1, nr = size_t(kProfileMaxRadiusMm / step);
    std::vector<double> total(nh * nr), lv(nh * nr), in(nh * nr);
    forEachVoxel(g, [&](int i, int j, int k, uint8_t l) {
        const Vec3 p = g.ed.worldOf(i, j, k);
        const double hb = std::round((heightOf(g, p) - hLo) / step), rb = std::floor(radiusOf(g, p) / step);
        if (hb < 0 || hb >= double(nh) || rb >= double(nr)) return;
        const size_t c = size_t(hb) * nr + size_t(rb);
        // The valves' leaflets lie in the lumen: they count as cavity here.
        const bool cavity = l == kVentricleLeft || l == kValveMitral || l == kValveAortic;
        total[c] += 1;
        lv[c] += cavity;
        in[c] += cavity || l == kMyocardium;
    });
    std::vector<double> endo(nh), epi(nh), shareLv(nr), shareIn(nr);
    for (size_t b = 0; b < nh; ++b) {
        for (size_t k = 0; k < nr; ++k) {
            const double t = total[b * nr + k];
            shareLv[k] = t > 0 ? lv[b * nr + k] / t : 0;
            shareIn[k] = t > 0 ? in[b * nr + k] / t : 0;
        }
        endo[b] = crossing(shareLv, step);
        epi[b] = std::max(endo[b], crossing(shareIn, step));
    }
    g.rEndo.assign(nh, 0);
    g.rEpi.assign(nh, 0);
    for (size_t b = 0; b < nh; ++b) {
        const size_t a = b == 0 ? 0 : b - 1, c = std::min(b + 1, nh - 1);
        g.rEndo[b] = 0.25 * (endo[a] + 2 * endo[b] + endo[c]);
        g.rEpi[b] = std::max(g.rEndo[b], 0.25 * (epi[a] + 2 * epi[b] + epi[c]));
    }
    // Above the mitral centre the radii hold their value there (the cavity's clip and the
    // annulus would otherwise make the radial motion change abruptly with height).
    const double atBase = std::clamp((g.lengthMm - hLo) / step, 0.0, double(nh - 1));
    const size_t b0 = size_t(atBase);
    for (size_t b = b0 + 1; b < nh; ++b) g.rEndo[b] = g.rEndo[b0], g.rEpi[b] = g.rEpi[b0];
    if (nh < 2) g.rEndo.resize(2, 0), g.rEpi.resize(2, 0);
}

struct ChamberStats {
    double count = 0;
    Vec3 sum = Vec3::Zero();
    double hMin = 1e9, hMax = -1e9;
    Vec3 centroid() const { return sum / std::max(count, 1.0); }
};

// The chambers' ED volumes, the right heart's heights and the anchors the atria scale about.
void measureChambers(HeartGeometry& g, const Landmarks& lm) {
    std::array<ChamberStats, 4> s;
    double myo = 0, lvInside = 0, bumpSum = 0;
    forEachVoxel(g, [&](int i, int j, int k, uint8_t l) {
        if (l == kMyocardium) myo += 1;
        const int c = chamberOf(l);
        if (c < 0) return;
        const Vec3 p = g.ed.worldOf(i, j, k);
        const double h = heightOf(g, p);
        ChamberStats& st = s[size_t(c)];
        st.count += 1, st.sum += p, st.hMin = std::min(st.hMin, h), st.hMax = std::max(st.hMax, h);
        if (c == kLv && h <= g.hTopMm && radiusOf(g, p) <= g.endoRadius(h)) lvInside += 1, bumpSum += g.bump(h);
    });
    const double ml = g.ed.voxelVolumeMl();
    HeartMotion::Measured& m = g.measured;
    m.lvMl = s[kLv].count * ml, m.rvMl = s[kRv].count * ml, m.laMl = s[kLa].count * ml, m.raMl = s[kRa].count * ml;
    m.myocardiumMl = myo * ml;
    g.rvOverLv = m.rvMl / m.lvMl, g.laOverLv = m.laMl / m.lvMl, g.raOverRv = m.raMl / m.rvMl;
    g.lvInsideShare = std::max(0.1, lvInside / s[kLv].count);
    g.bumpMean = lvInside > 0 ? bumpSum / lvInside : 0;

    g.leftFadeMm = std::max(kMinFadeMm, s[kLa].hMax - g.hTopMm);
    g.hTvMm = heightOf(g, lm.tricuspidCentre);
    g.hRvApexMm = std::min(s[kRv].hMin, g.hTvMm - kMinFadeMm);
    g.hRightTopMm = g.hTvMm + kBaseBandMm;
    g.rightFadeMm = std::max(kMinFadeMm, s[kRa].hMax - g.hRightTopMm);
    Vec3 across = lm.tricuspidCentre - g.mv;
    across -= across.dot(g.u) * g.u;
    g.lateralSpanMm = std::max(kMinFadeMm, across.norm());
    g.lateral = across.norm() > 1e-6 ? Vec3(across.normalized()) : anyPerpendicular(g.u);

    // The atria scale about their centroids (about a far wall, their expansion would reach too
    // far into the tissue around them for the fields to fade without folding), up to a lever of
    // kAtrialReachShare of their equivalent sphere's radius.
    g.anchorLa = s[kLa].centroid();
    g.anchorRa = s[kRa].centroid();
    const double mm3 = g.ed.spacingMm.prod();
    g.laReachMm = kAtrialReachShare * std::cbrt(3 * s[kLa].count * mm3 / (4 * kPi));
    g.raReachMm = kAtrialReachShare * std::cbrt(3 * s[kRa].count * mm3 / (4 * kPi));
}

enum : uint8_t { kBitHeart = 1, kBitStatic = 2, kBitLv = 4, kBitRv = 8, kBitLa = 16, kBitRa = 32 };

// The weights' grid: each node flags the labels of the ED voxels nearest to it, distance
// transforms turn the flags into distances, and the distances into smooth weights.
void buildWeights(HeartGeometry& g, const Landmarks& lm) {
    const Vec3 lo = g.ed.worldOf(g.box.lo.x(), g.box.lo.y(), g.box.lo.z());
    const Vec3 hi = g.ed.worldOf(g.box.hi.x(), g.box.hi.y(), g.box.hi.z());
    g.gridStepMm = kGridStepMm;
    g.gridOrigin = lo;
    for (int a = 0; a < 3; ++a) g.gridDims[a] = int(std::ceil((hi[a] - lo[a]) / kGridStepMm)) + 2;
    const size_t nodes = size_t(g.gridDims.x()) * size_t(g.gridDims.y()) * size_t(g.gridDims.z());
    std::vector<uint8_t> mask(nodes, 0);
    auto nodeOf = [&](const Vec3& p) {
        const Vec3 x = ((p - g.gridOrigin) / kGridStepMm).array().round();
        return (size_t(x.z()) * size_t(g.gridDims.y()) + size_t(x.y())) * size_t(g.gridDims.x()) + size_t(x.x());
    };
    forEachVoxel(g, [&](int i, int j, int k, uint8_t l) {
        if (l == kEsophagus) mask[nodeOf(g.ed.worldOf(i, j, k))] |= kBitStatic;
    });
    const std::vector<float> oesophagus = distanceField(mask, kBitStatic, g.gridDims, kGridStepMm);
    forEachVoxel(g, [&](int i, int j, int k, uint8_t l) {
        const Vec3 p = g.ed.worldOf(i, j, k);
        const size_t n = nodeOf(p);
        uint8_t bits = 0;
        if (isHeart(l)) bits |= kBitHeart;
        if (l == kSpine || (l == kAorta && oesophagus[n] < (p - lm.aorticValveCentre).norm())) bits |= kBitStatic;
        if (l == kVentricleLeft || l == kMyocardium) bits |= kBitLv;
        const int c = chamberOf(l);
        if (c == kRv) bits |= kBitRv;
        if (c == kLa) bits |= kBitLa;
        if (c == kRa) bits |= kBitRa;
        mask[n] |= bits;
    });
    auto dist = [&](uint8_t bit) { return distanceField(mask, bit, g.gridDims, kGridStepMm); };
    const std::vector<float> heart = dist(kBitHeart), still = dist(kBitStatic), lv = dist(kBitLv), rv = dist(kBitRv),
                             la = dist(kBitLa), ra = dist(kBitRa);
    auto weight = [](double d, double margin, double ramp) { return float(fall((d - margin) / ramp)); };
    g.nodes.assign(nodes, {});
    for (size_t n = 0; n < nodes; ++n) {
        WeightNode& w = g.nodes[n];
        w.g = weight(heart[n], kPericardiumInnerMm, kPericardiumFadeMm) *
              float(smoothstep((still[n] - kStaticClearMm) / kStaticRampMm));
        w.wl = weight(lv[n], kLvMarginMm, kLvRampMm);
        w.wrv = weight(rv[n], kChamberMarginMm, kChamberRampMm);
        w.wla = weight(la[n], kChamberMarginMm, kChamberRampMm);
        w.wra = weight(ra[n], kChamberMarginMm, kChamberRampMm);
    }
    // The grid's outer nodes are still, so that the field is zero where the grid ends.
    for (int k = 0; k < g.gridDims.z(); ++k)
        for (int j = 0; j < g.gridDims.y(); ++j)
            for (int i = 0; i < g.gridDims.x(); ++i)
                if (i == 0 || j == 0 || k == 0 || i == g.gridDims.x() - 1 || j == g.gridDims.y() - 1 || k == g.gridDims.z() - 1)
                    g.nodes[(size_t(k) * size_t(g.gridDims.y()) + size_t(j)) * size_t(g.gridDims.x()) + size_t(i)].g = 0;
}

}  // namespace

int chamberOf(uint8_t l) {
    switch (l) {
    case kVentricleLeft: return kLv;
    case kVentricleRight: return kRv;
    case kAtriumLeft:
    case kAtrialAppendageLeft: return kLa;
    case kAtriumRight: return kRa;
    default: return -1;
    }
}

std::string heartRefusal(const LabelVolume& ed, const Landmarks& lm) {
    const auto hist = ed.histogram();
    std::string missing;
    for (const uint8_t l : {kVentricleLeft, kMyocardium, kVentricleRight, kAtriumLeft, kAtriumRight})
        if (double(hist[l]) * ed.voxelVolumeMl() < kMinChamberMl)
            missing += (missing.empty() ? "" : ", ") + TissueTable::defaultTable()[l].name;
    if (!missing.empty()) return "heart motion: the label map lacks " + missing + "; the heart stays static";
    if (!lm.lvApex.allFinite() || !lm.mitralCentre.allFinite() || !lm.tricuspidCentre.allFinite() ||
        !lm.aorticValveCentre.allFinite())
        return "heart motion: the LV apex, the mitral, tricuspid or aortic valve centre is unknown; the heart stays static";
    if ((lm.lvApex - lm.mitralCentre).norm() < kMinLvLengthMm)
        return "heart motion: the LV's long axis (apex to mitral centre) is shorter than " + numberText(kMinLvLengthMm) +
               " mm; the heart stays static";
    return {};
}

std::unique_ptr<HeartGeometry> measureHeart(const LabelVolume& ed, const Landmarks& lm) {
    auto g = std::make_unique<HeartGeometry>();
    g->ed = ed;
    g->apex = lm.lvApex;
    g->mv = lm.mitralCentre;
    g->lengthMm = (lm.lvApex - lm.mitralCentre).norm();
    g->u = (lm.lvApex - lm.mitralCentre) / g->lengthMm;
    g->hTopMm = g->lengthMm + kBaseBandMm;
    g->box = heartBox(ed);
    measureValves(*g, lm);
    measureProfiles(*g);
    measureChambers(*g, lm);
    buildWeights(*g, lm);
    return g;
}

}  // namespace teesim::anatomy
