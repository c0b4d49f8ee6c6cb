#include "anatomy/heart_motion.h"

#include "anatomy/heart_motion_geometry.h"
#include "anatomy/patient.h"
#include "anatomy/tissue_table.h"
#include "common/error.h"

#include <algorithm>
#include <cmath>

namespace teesim::anatomy {

namespace {

constexpr double kApexTaperMm = 10.0;   // below the epicardial apex, the LV's descent fades over this
constexpr double kBaseTaperMm = 12.0;   // above the base, the LV's radial motion fades over this
constexpr double kLvSpillMm = 10.0;     // outside the epicardium, the LV's radial motion fades over this
constexpr double kInverseTolMm = 0.02;  // the backward warp's residual
constexpr int kFixedPointSteps = 8;     // before Newton takes over
constexpr int kNewtonSteps = 6;
constexpr double kJacobianStepMm = 0.25;  // finite differences of the field

double frac(double x) { return x - std::floor(x); }

// The LV's descent towards its apex (mm) at height h above it.
double leftDescent(const HeartGeometry& g, double mapseMm, double h) {
    const double slope = mapseMm / g.lengthMm;
    if (h < g.hCapMm) return slope * g.hCapMm * fall((g.hCapMm - h) / kApexTaperMm);
    if (h <= g.hTopMm) return slope * h;
    return slope * g.hTopMm * fall((h - g.hTopMm) / g.leftFadeMm);
}

// The right heart's descent towards the RV's apex (mm).
double rightDescent(const HeartGeometry& g, double tapseMm, double h) {
    const double slope = tapseMm / (g.hTvMm - g.hRvApexMm);
    if (h <= g.hRvApexMm) return 0;
    if (h <= g.hRightTopMm) return slope * (h - g.hRvApexMm);
    return slope * (g.hRightTopMm - g.hRvApexMm) * fall((h - g.hRightTopMm) / g.rightFadeMm);
}

// The bump's weight (per unit contraction t) that thickens the wall at mid-ventricle by `ratio`
// when the cavity's mean cross-sectional scaling is c2 and the LV shortens to l: from
// (c r_e + ratio w)^2 = c^2 r_e^2 + (r_o^2 - r_e^2) / l at half the length, kept such that every
// height's scaling stays within [kMinAreaRatio, 1].
double thickeningShapeFor(const HeartGeometry& g, double c2, double l, double ratio, double t) {
    const double h = 0.5 * g.lengthMm, rE = g.endoRadius(h), rO = g.epiRadius(h), w = rO - rE, b = g.bumpMean;
    if (rE <= 0 || w <= 0 || t <= 0 || b <= 0 || b >= 1) return 0;
    const double cMid = ((rO * rO - rE * rE) / l - ratio * ratio * w * w) / (2 * rE * ratio * w);
    const double lo = std::max((kMinAreaRatio / c2 - 1) / (1 - b), (1 - 1 / c2) / b);
    const double hi = std::min((1 / c2 - 1) / (1 - b), (1 - kMinAreaRatio / c2) / b);
    if (lo > hi) return 0;
    const double a = cMid > 0 ? (cMid * cMid / c2 - 1) / (1 - b) : lo;
    return std::clamp(a, lo, hi) / t;
}

// r'^2 - r^2 of the LV's cross-sectional map at radius r (the cavity scaled by c, the wall
// incompressible), for r >= rE.
double wallAreaChange(double c2, double invL, double rE, double r) { return (c2 - 1) * rE * rE + (r * r - rE * rE) * (invL - 1); }

}  // namespace

// ---------------------------------------------------------------------------------------------
// The field

bool HeartMotion::Frame::moves(const Vec3& p) const { return !m_atRest && sampleWeights(*m_g, p).g > 0; }

Vec3 HeartMotion::Frame::displace(const Vec3& p) const {
    if (m_atRest) return p;
    const HeartGeometry& g = *m_g;
    const WeightNode w = sampleWeights(g, p);
    if (w.g <= 0) return p;
    const Vec3 q = p - g.apex;
    const double h = -q.dot(g.u);
    const Vec3 perp = q + h * g.u;  // from the axis
    const double r = perp.norm();

    // The LV's own field: the cross-section's radial map, fading above the base.
    Vec3 lv = Vec3::Zero();
    if (r > 1e-9 && w.wl > 0) {
        const double rE = g.endoRadius(h), rO = std::max(rE, g.epiRadius(h));
        const double invL = 1 / m_l;
        // The cavity's cross-sectional scaling at this height.
        const double c2 = m_shape == 0 ? m_c2 : std::max(kMinAreaRatio, m_c2 * (1 + m_shape * (g.bump(h) - g.bumpMean)));
        double ratio;  // radial displacement over r
        if (r <= rE) {
            ratio = (m_shape == 0 ? m_c : std::sqrt(c2)) - 1;
        } else if (r <= rO) {
            const double dA = wallAreaChange(c2, invL, rE, r);
            ratio = dA / ((std::sqrt(r * r + dA) + r) * r);
        } else {
            const double dA = wallAreaChange(c2, invL, rE, rO);
            const double sum = std::sqrt(rO * rO + dA) + rO;
            const double drO = sum > 0 ? dA / sum : 0.0;
            ratio = drO * fall((r - rO) / kLvSpillMm) / r;
        }
        const double taper = h <= g.hTopMm ? 1.0 : fall((h - g.hTopMm) / kBaseTaperMm);
        lv = taper * ratio * perp;
    }
    const double dl = leftDescent(g, m_mapseMm, h);
    Vec3 d = dl * g.u + w.wl * lv;
    if (w.wrv > 0 && r > 1e-9) {
        // The RV's free wall moves towards the LV's epicardium (the RV wraps the LV): the gap
        // between them scales by sRv. Zero on the epicardium, so the LV's wall keeps its own map;
        // fading outwards with the RV's weight, so the tissue outside follows without folding.
        // It stops at the tricuspid annulus: the RA above it does not take part.
        const double gap = std::max(0.0, r - g.epiRadius(h));
        const double below = h <= g.hTvMm ? 1.0 : fall((h - g.hTvMm) / kBaseTaperMm);
        d += below * w.wrv * (m_sRv - 1) * (gap / r) * perp;
    }

    // Outside the LV's myocardium: the right heart's descent and the chambers' own scaling.
    if (w.wl < 1) {
        const double lambda = smoothstep((p - g.mv).dot(g.lateral) / g.lateralSpanMm);
        Vec3 rest = lambda * (rightDescent(g, m_tapseMm, h) - dl) * g.u;
        // The atria's scaling, whose lever stops growing beyond their reach (the tissue around
        // them then follows a displacement that fades with their weight).
        auto scaling = [&](double s, const Vec3& anchor, double reachMm) {
            const Vec3 a = p - anchor;
            const double n = a.norm();
            return Vec3((s - 1) * (n > reachMm ? reachMm / n : 1.0) * a);
        };
        if (w.wla > 0) rest += w.wla * scaling(m_sLa, g.anchorLa, g.laReachMm);
        if (w.wra > 0) rest += w.wra * scaling(m_sRa, g.anchorRa, g.raReachMm);
        d += (1 - w.wl) * rest;
    }
    return p + w.g * d;
}

Vec3 HeartMotion::Frame::edPointOf(const Vec3& target) const {
    if (m_atRest) return target;
    return invertNear(target, target - (displace(target) - target));
}

// The ED point x with displace(x) = target, from a first guess: fixed-point steps (the field's
// gradient is mostly well below 1), then Newton steps where they stall.
// Where the field folds (it may, in the fat around the base at end-systole) the iterate closest
// to an answer is kept; one that lands where nothing moves but not on the target is refused for
// the target itself (a still point maps onto itself only).
Vec3 HeartMotion::Frame::invertNear(const Vec3& target, Vec3 x) const {
    const double tol2 = kInverseTolMm * kInverseTolMm;
    Vec3 best = target;
    double bestErr2 = (displace(target) - target).squaredNorm();
    auto keep = [&](const Vec3& candidate, double err2) {
        if (err2 < bestErr2 && std::isfinite(err2)) best = candidate, bestErr2 = err2;
    };
    for (int i = 0; i < kFixedPointSteps && bestErr2 >= tol2; ++i) {
        const Vec3 residual = displace(x) - target;
        keep(x, residual.squaredNorm());
        x -= residual;
    }
    for (int i = 0; i < kNewtonSteps && bestErr2 >= tol2; ++i) {
        const Vec3 y = displace(x), residual = y - target;
        keep(x, residual.squaredNorm());
        Mat3 j;
        for (int a = 0; a < 3; ++a) j.col(a) = (displace(x + kJacobianStepMm * Vec3::Unit(a)) - y) / kJacobianStepMm;
        x -= j.partialPivLu().solve(residual);
        if (!x.allFinite()) break;  // a singular Jacobian: keep the best so far
    }
    if (bestErr2 >= tol2 && x.allFinite()) keep(x, (displace(x) - target).squaredNorm());
    if (!moves(best) && (best - target).squaredNorm() > tol2) return target;
    return best;
}

double HeartMotion::Frame::jacobian(const Vec3& x) const {
    const Vec3 y = displace(x);
    Mat3 j;
    for (int a = 0; a < 3; ++a) j.col(a) = (displace(x + kJacobianStepMm * Vec3::Unit(a)) - y) / kJacobianStepMm;
    return j.determinant();
}

HeartMotion::Frame HeartMotion::frame(double phase) const { return frameWith(phase, m_g->calibration); }

HeartMotion::Frame HeartMotion::frameWith(double phase, const HeartCalibration& cal) const {
    Frame f;
    f.m_g = m_g.get();
    f.m_phase = frac(phase);
    const HeartGeometry& g = *m_g;
    const double t = m_cycle.contraction(f.m_phase);
    f.m_mapseMm = m_cycle.mitralAnnulusMm(f.m_phase);
    f.m_tapseMm = m_cycle.tricuspidAnnulusMm(f.m_phase);
    f.m_l = (g.lengthMm - f.m_mapseMm) / g.lengthMm;
    f.m_c2 = std::max(kMinAreaRatio, (1 + cal.lvGain * (lvTarget(f.m_phase) - 1) / g.lvInsideShare) / f.m_l);
    f.m_c = std::sqrt(f.m_c2);
    f.m_shape = cal.thickeningShape * t;
    f.m_sRv = std::max(kMinAreaRatio, rvTarget(f.m_phase) / cal.base(kRv, t));
    f.m_sLa = std::cbrt(std::max(kMinAreaRatio, laTarget(f.m_phase) / cal.base(kLa, t)));
    f.m_sRa = std::cbrt(std::max(kMinAreaRatio, raTarget(f.m_phase) / cal.base(kRa, t)));
    f.m_atRest = f.m_mapseMm == 0 && f.m_tapseMm == 0 && f.m_c2 == 1 && f.m_sRv == 1 && f.m_sLa == 1 && f.m_sRa == 1;
    return f;
}

double HeartMotion::lvTarget(double phase) const { return m_cycle.lvVolume(phase); }
double HeartMotion::rvTarget(double phase) const {
    return 1 - m_g->rightStrokeScale * (1 - m_cycle.rvVolume(phase, m_g->rvOverLv));
}
double HeartMotion::laTarget(double phase) const { return m_cycle.laVolume(phase, m_g->laOverLv); }
double HeartMotion::raTarget(double phase) const {
    return 1 + m_g->rightStrokeScale * (m_cycle.raVolume(phase, m_g->raOverRv, m_g->rvOverLv) - 1);
}

// ---------------------------------------------------------------------------------------------
// Construction

std::string HeartMotion::refusal(const LabelVolume& ed, const Landmarks& landmarks) { return heartRefusal(ed, landmarks); }

HeartMotion::HeartMotion(const Patient& patient, const CardiacParameters& parameters)
    : HeartMotion(patient.labels(), patient.landmarks(), parameters) {}

HeartMotion::HeartMotion(const LabelVolume& ed, const Landmarks& landmarks, const CardiacParameters& parameters)
    : m_cycle(parameters) {
    if (const std::string why = refusal(ed, landmarks); !why.empty()) throw Error(why);
    m_g = measureHeart(ed, landmarks);
    const double rvEjected = 1 - m_cycle.rvVolume(m_cycle.timing().ejectionEndS / m_cycle.cycleS(), m_g->rvOverLv);
    m_g->rightStrokeScale = rvEjected > kMaxRvEjection ? kMaxRvEjection / rvEjected : 1.0;
    calibrate();
}

HeartMotion::~HeartMotion() = default;
HeartMotion::HeartMotion(HeartMotion&&) noexcept = default;
HeartMotion& HeartMotion::operator=(HeartMotion&&) noexcept = default;

const HeartMotion::Measured& HeartMotion::measured() const { return m_g->measured; }
HeartMotion::Box HeartMotion::movingBox() const { return m_g->box; }

// The chambers' relative volumes under a frame: the field's Jacobian summed over each chamber's
// ED voxels (every other voxel along each axis).
std::array<double, 4> HeartMotion::fieldVolumes(const Frame& f) const {
    const HeartGeometry& g = *m_g;
    std::array<double, 4> sum{}, n{};
    const Box& b = g.box;
    for (int k = b.lo.z(); k <= b.hi.z(); k += 2)
        for (int j = b.lo.y(); j <= b.hi.y(); j += 2)
            for (int i = b.lo.x(); i <= b.hi.x(); i += 2) {
                const int c = chamberOf(g.ed.at(i, j, k));
                if (c < 0) continue;
                sum[size_t(c)] += f.jacobian(g.ed.worldOf(i, j, k));
                n[size_t(c)] += 1;
            }
    for (size_t c = 0; c < sum.size(); ++c) sum[c] = n[c] > 0 ? sum[c] / n[c] : 1.0;
    return sum;
}

// The phase in diastole at which the LV's contraction has fallen to t (0 < t < 1).
double HeartMotion::diastolicPhaseAt(double t) const {
    const CardiacTiming& tm = m_cycle.timing();
    double lo = tm.relaxationEndS / tm.cycleS, hi = 1;
    for (int i = 0; i < 60; ++i) {
        const double mid = 0.5 * (lo + hi);
        (m_cycle.contraction(mid) > t ? lo : hi) = mid;
    }
    return 0.5 * (lo + hi);
}

// Calibrates the chambers' drives: the LV's gain on its cavity's scaling that meets its volume
// at end-systole (in the field, then in the label map) and the bump's weight that thickens its
// wall by the set share; for the others the volume that the descent and the neighbours give
// them (their field volume over their own scaling) at end-systole and at two moments of
// diastole, so that each chamber's field volume meets its target there (joint fixed-point
// rounds, as the chambers' fields overlap a little); other phases follow by interpolation in
// the contraction.
void HeartMotion::calibrate() {
    HeartGeometry& g = *m_g;
    const double es = m_cycle.timing().ejectionEndS / m_cycle.cycleS();
    std::array<double, kCalibrationKnots> phases{};
    for (size_t i = 0; i < kCalibrationKnots; ++i)
        phases[i] = kCalibrationContractions[i] >= 1 ? es : diastolicPhaseAt(kCalibrationContractions[i]);
    const double lvT = lvTarget(es);
    auto own = [](const Frame& f, int c) {
        return c == kRv ? f.m_sRv : c == kLa ? f.m_sLa * f.m_sLa * f.m_sLa : f.m_sRa * f.m_sRa * f.m_sRa;
    };
    HeartCalibration cal;
    for (int round = 0; round < kCalibrationRounds; ++round) {
        HeartCalibration next = cal;
        for (size_t i = 0; i < kCalibrationKnots; ++i) {
            const Frame f = frameWith(phases[i], cal);
            const std::array<double, 4> v = fieldVolumes(f);
            if (phases[i] == es) {
                next.lvGain += (lvT - v[kLv]) / (lvT - 1);
                next.thickeningShape =
                    thickeningShapeFor(g, f.m_c2, f.m_l, m_cycle.wallThicknessRatio(es), m_cycle.contraction(es));
            }
            for (const int c : {kRv, kLa, kRa}) next.knots[size_t(c)][i] = v[size_t(c)] / own(f, c) - 1;
        }
        cal = next;
    }
    g.calibration = cal;
    // The label map's LV at end-systole differs a little from the field's volume (the voxels'
    // rounding, the mitral leaflets closing over the inflow): one step more on the map itself.
    const double edLv = double(g.ed.histogram()[labels::kVentricleLeft]);
    const double esLv = double(labelsAt(es).histogram()[labels::kVentricleLeft]) / edLv;
    g.calibration.lvGain += (lvT - esLv) / (lvT - 1);
    const std::array<double, 4> v = fieldVolumes(frame(es));
    Measured& m = g.measured;
    m.lvEsTarget = lvT, m.rvEsTarget = rvTarget(es), m.laEsTarget = laTarget(es), m.raEsTarget = raTarget(es);
    m.lvEsField = v[kLv], m.rvEsField = v[kRv], m.laEsField = v[kLa], m.raEsField = v[kRa];
}

// ---------------------------------------------------------------------------------------------
// The label map at a phase

LabelVolume HeartMotion::labelsAt(double phase) const {
    const HeartGeometry& g = *m_g;
    LabelVolume out = g.ed;
    const Frame f = frame(phase);
    if (f.m_atRest) return out;
    const ValveAngles valves = valveAnglesAt(g, m_cycle, f.m_phase);
    const Box& b = g.box;
    for (int k = b.lo.z(); k <= b.hi.z(); ++k)
        for (int j = b.lo.y(); j <= b.hi.y(); ++j) {
            Vec3 shift = Vec3::Zero();  // the previous voxel's displacement: the next one's first guess
            for (int i = b.lo.x(); i <= b.hi.x(); ++i) {
                const Vec3 q = g.ed.worldOf(i, j, k);
                if (sampleWeights(g, q).g <= 0) {
                    shift.setZero();
                    continue;
                }
                const Vec3 x = f.invertNear(q, q - shift);
                shift = q - x;
                out.at(i, j, k) = valveLabelAt(g, valves, x, g.ed.at(i, j, k));
            }
        }
    return out;
}

}  // namespace teesim::anatomy
