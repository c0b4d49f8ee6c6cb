// The valves' motion (docs/ARCHITECTURE.md §3): each leaflet swings about its annulus ring in the
// meridian plane through the valve's axis. The mitral and tricuspid leaflets, drawn open on the ED
// map (a funnel into the ventricle), close to a shallow cone across the annulus over isovolumic contraction,
// stay shut through systole and open with the cycle's mitralOpening in E and A (back to the ED
// map's opening at the atrial kick's peak, which they keep to the R wave); the aortic cusps, drawn
// closed, swing up towards the root's wall with aorticOpening in ejection only.
//
// In a meridian plane the hinge is the ring; a point lies at a distance from it and an angle from
// the annulus plane (towards the normal). The swing maps the angles of the sector between the
// upstream and the downstream axis monotonically, taking the ED leaflets' angle to the
// phase's, and fades with the distance beyond the leaflets' length: one-to-one in each plane, so
// the label map's warp inverts it exactly.

#include "anatomy/heart_motion_geometry.h"

#include "anatomy/tissue_table.h"

#include <Eigen/Eigenvalues>

#include <cmath>

namespace teesim::anatomy {

namespace {

constexpr double kValveReachMm = 40.0;  // valve voxels this far from its centre count
constexpr double kRingHalfMm = 2.5;     // the annulus ring's half-thickness
constexpr double kNearPlaneMm = 1.5;    // the ring's radius: from voxels this near the annulus plane
constexpr size_t kMinLeafletVoxels = 20;
constexpr double kValveFadeMm = 3.0;                   // beyond the leaflets' length the swing fades over this
constexpr double kAorticOpenRad = 80.0 * kPi / 180.0;  // open cusps lie almost along the root's wall
// Closed atrioventricular leaflets form a shallow cone into the ventricle (their coaptation lies
// 6-8 mm below the annulus, not flat across it): a short-axis plane through the base at
// end-systole still cuts them.
constexpr double kClosedLeafletRad = 25.0 * kPi / 180.0;
constexpr double kSectorLowRad = -0.5 * kPi;           // the swing's sector: from the upstream axis ...
constexpr double kSectorHighRad = 0.5 * kPi;           // ... to the downstream axis (the walls beyond the ring stay)

double percentile(std::vector<double> v, double q) {
    if (v.empty()) return 0;
    const size_t k = std::min(v.size() - 1, size_t(q * double(v.size() - 1)));
    std::nth_element(v.begin(), v.begin() + std::ptrdiff_t(k), v.end());
    return v[k];
}

Mat3 frameAbout(const Vec3& n) {
    Mat3 f;
    f.col(0) = anyPerpendicular(n);
    f.col(1) = n.cross(f.col(0)).normalized();
    f.col(2) = n;
    return f;
}

// The normal of a valve's voxels (their covariance's least axis), oriented along `towards`.
Vec3 planeNormal(const std::vector<Vec3>& pts, const Vec3& towards) {
    Vec3 mean = Vec3::Zero();
    for (const Vec3& p : pts) mean += p;
    mean /= double(std::max<size_t>(pts.size(), 1));
    Mat3 cov = Mat3::Zero();
    for (const Vec3& p : pts) cov += (p - mean) * (p - mean).transpose();
    const Vec3 n = Eigen::SelfAdjointEigenSolver<Mat3>(cov).eigenvectors().col(0);
    return n.dot(towards) >= 0 ? n : Vec3(-n);
}

ValveGeometry measureValve(const HeartGeometry& g, uint8_t label, const Vec3& centre, Vec3 normal) {
    ValveGeometry v;
    v.label = label;
    v.centre = centre;
    std::vector<Vec3> pts;
    const HeartMotion::Box& b = g.box;
    for (int k = b.lo.z(); k <= b.hi.z(); ++k)
        for (int j = b.lo.y(); j <= b.hi.y(); ++j)
            for (int i = b.lo.x(); i <= b.hi.x(); ++i)
                if (g.ed.at(i, j, k) == label && (g.ed.worldOf(i, j, k) - centre).norm() <= kValveReachMm)
                    pts.push_back(g.ed.worldOf(i, j, k));
    if (pts.size() < kMinLeafletVoxels || !centre.allFinite()) return v;
    if (!normal.allFinite() || normal.norm() < 1e-9) normal = planeNormal(pts, g.u);
    v.frame = frameAbout(normal.normalized());
    std::vector<double> nearPlane, dist, angle;
    for (const Vec3& p : pts) {
        const Vec3 q = v.frame.transpose() * (p - centre);
        if (std::abs(q.z()) < kNearPlaneMm) nearPlane.push_back(std::hypot(q.x(), q.y()));
    }
    v.ringRadiusMm = percentile(nearPlane, 0.95) - kRingHalfMm;
    for (const Vec3& p : pts) {
        const Vec3 q = v.frame.transpose() * (p - centre);
        const double a = v.ringRadiusMm - std::hypot(q.x(), q.y()), d = std::hypot(a, q.z());
        if (d <= kRingHalfMm + 0.5) continue;  // the ring itself
        dist.push_back(d);
        angle.push_back(std::atan2(q.z(), a));
    }
    v.leafletLengthMm = percentile(dist, 0.95);
    v.edAngleRad = percentile(angle, 0.5);
    v.present = dist.size() >= kMinLeafletVoxels && v.ringRadiusMm > kRingHalfMm && v.edAngleRad > kSectorLowRad + 0.1 &&
                v.edAngleRad < std::min(kAorticOpenRad, kSectorHighRad - 0.1);
    return v;
}

// The atrioventricular leaflets' closure: 0 as on the ED map (open), 1 closed (kClosedLeafletRad).
double closure(const CardiacCycle& c, double phase) {
    const CardiacTiming& t = c.timing();
    const double s = c.secondsOf(phase);
    const double atrialPeakS = 0.5 * (t.atrialStartS + t.cycleS);
    if (s < t.contractionEndS) return smoothstep(s / t.contractionEndS);
    if (s < atrialPeakS) return 1 - c.mitralOpening(phase);
    return 0;
}

// The ED point that one valve's swing brings to x: in x's meridian half-plane of the valve (radius
// rho from the axis, height b above the annulus plane), the leaflets' sector turns from the ED
// angle to `angle`, fading out past the leaflets' length.
Vec3 swingSource(const ValveGeometry& v, double angle, const Vec3& x) {
    if (!v.present || angle == v.edAngleRad) return x;
    const Vec3 q = v.frame.transpose() * (x - v.centre);
    const double rho = std::hypot(q.x(), q.y()), b = q.z();
    if (rho < 1e-9) return x;
    const double reach = v.ringRadiusMm + v.leafletLengthMm + kValveFadeMm;
    if (rho * rho + b * b > reach * reach) return x;
    const double a = v.ringRadiusMm - rho, d = std::hypot(a, b);
    const double w = fall((d - v.leafletLengthMm) / kValveFadeMm);
    const double th = std::atan2(b, a);
    if (w <= 0 || th <= kSectorLowRad || th >= kSectorHighRad) return x;
    const double lo = kSectorLowRad, hi = kSectorHighRad, ed = v.edAngleRad;
    const double moved = ed + w * (angle - ed);  // where the ED leaflets' angle goes
    const double src = th <= moved ? lo + (th - lo) * (ed - lo) / (moved - lo) : ed + (th - moved) * (hi - ed) / (hi - moved);
    const double rho0 = v.ringRadiusMm - d * std::cos(src), z0 = d * std::sin(src);
    return v.centre + v.frame * Vec3(q.x() / rho * rho0, q.y() / rho * rho0, z0);
}

// The cavities on either side of each valve: blood the swing carries across the annulus plane
// takes the label of the side it arrives in.
struct Sides {
    uint8_t upstream, downstream;
};
constexpr Sides kSides[3] = {{labels::kAtriumLeft, labels::kVentricleLeft},
                             {labels::kAtriumRight, labels::kVentricleRight},
                             {labels::kVentricleLeft, labels::kAorta}};

}  // namespace

void measureValves(HeartGeometry& g, const Landmarks& lm) {
    using namespace labels;
    const Vec3 none = Vec3::Constant(kNan);
    g.valves[kMitral] = measureValve(g, kValveMitral, lm.mitralCentre, lm.mitralNormal);
    g.valves[kTricuspid] = measureValve(g, kValveTricuspid, lm.tricuspidCentre, none);
    g.valves[kAortic] = measureValve(g, kValveAortic, lm.aorticValveCentre, lm.aorticRootAxis);
}

ValveAngles valveAnglesAt(const HeartGeometry& g, const CardiacCycle& cycle, double phase) {
    ValveAngles a;
    const double shut = closure(cycle, phase);
    a.mitral = kClosedLeafletRad + (g.valves[kMitral].edAngleRad - kClosedLeafletRad) * (1 - shut);
    a.tricuspid = kClosedLeafletRad + (g.valves[kTricuspid].edAngleRad - kClosedLeafletRad) * (1 - shut);
    const double ed = g.valves[kAortic].edAngleRad;
    a.aortic = ed + cycle.aorticOpening(phase) * (kAorticOpenRad - ed);
    return a;
}

// Only the valve whose centre is nearest swings a point (the aortic valve lies next to the mitral
// valve's anterior leaflet).
uint8_t valveLabelAt(const HeartGeometry& g, const ValveAngles& angles, const Vec3& x, uint8_t outside) {
    const double angle[3] = {angles.mitral, angles.tricuspid, angles.aortic};
    int nearest = -1;
    double best = 0;
    for (int i = 0; i < 3; ++i) {
        const ValveGeometry& v = g.valves[size_t(i)];
        if (!v.present) continue;
        const double d = (x - v.centre).squaredNorm();
        if (nearest < 0 || d < best) nearest = i, best = d;
    }
    if (nearest < 0) return g.ed.atWorld(x, outside);
    const ValveGeometry& v = g.valves[size_t(nearest)];
    const Vec3 src = swingSource(v, angle[nearest], x);
    const uint8_t l = g.ed.atWorld(src, outside);
    if (src == x) return l;
    const Sides& side = kSides[nearest];
    if (l != side.upstream && l != side.downstream) return l;
    const double hzSrc = (src - v.centre).dot(v.frame.col(2)), hz = (x - v.centre).dot(v.frame.col(2));
    if (hz < 0 && hzSrc >= 0) return side.upstream;
    if (hz > 0 && hzSrc <= 0) return side.downstream;
    return l;
}

}  // namespace teesim::anatomy
