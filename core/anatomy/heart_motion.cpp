#include "anatomy/heart_motion.h"

#include "anatomy/heart_motion_geometry.h"
#include "anatomy/patient.h"
#include "common/error.h"

#include <algorithm>
#include <cmath>
#include <cstdio>

namespace teesim::anatomy {

namespace {

constexpr double kApexTaperMm = 10.0;     // below the epicardial apex, the LV's descent fades over this
constexpr double kBaseTaperMm = 12.0;     // above the base, the LV's radial motion fades over this
constexpr double kLvSpillMm = 10.0;       // outside the epicardium, the LV's radial motion fades over this
constexpr double kInverseTolMm = 0.02;    // the backward warp's residual
constexpr int kFixedPointSteps = 8;       // before Newton takes over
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

// r'^2 - r^2 of the LV's cross-sectional map at radius r (the cavity scaled by c, the wall
// incompressible), for r >= rE.
double wallAreaChange(double c2, double invL, double rE, double r) { return (c2 - 1) * rE * rE + (r * r - rE * rE) * (invL - 1); }

} // namespace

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
        double ratio;  // radial displacement over r
        if (r <= rE) {
            ratio = m_c - 1;
        } else if (r <= rO) {
            const double dA = wallAreaChange(m_c2, invL, rE, r);
            ratio = dA / ((std::sqrt(r * r + dA) + r) * r);
        } else {
            const double dA = wallAreaChange(m_c2, invL, rE, rO);
            const double sum = std::sqrt(rO * rO + dA) + rO;
            const double drO = sum > 0 ? dA / sum : 0.0;
            ratio = drO * fall((r - rO) / kLvSpillMm) / r;
        }
        const double taper = h <= g.hTopMm ? 1.0 : fall((h - g.hTopMm) / kBaseTaperMm);
        lv = taper * ratio * perp;
    }
    const double dl = leftDescent(g, m_mapseMm, h);
    Vec3 d = dl * g.u + w.wl * lv;

    // Outside the LV's myocardium: the right heart's descent and the chambers' own scaling.
    if (w.wl < 1) {
        const double lambda = smoothstep((p - g.mv).dot(g.lateral) / g.lateralSpanMm);
        Vec3 rest = lambda * (rightDescent(g, m_tapseMm, h) - dl) * g.u;
        if (w.wrv > 0) {
            const Vec3 a = p - g.anchorRv;
            rest += w.wrv * (m_sRv - 1) * (a - a.dot(g.u) * g.u);
        }
        if (w.wla > 0) rest += w.wla * (m_sLa - 1) * (p - g.anchorLa);
        if (w.wra > 0) rest += w.wra * (m_sRa - 1) * (p - g.anchorRa);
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
Vec3 HeartMotion::Frame::invertNear(const Vec3& target, Vec3 x) const {
    for (int i = 0; i < kFixedPointSteps; ++i) {
        const Vec3 residual = displace(x) - target;
        if (residual.squaredNorm() < kInverseTolMm * kInverseTolMm) return x;
        x -= residual;
    }
    for (int i = 0; i < kNewtonSteps; ++i) {
        const Vec3 y = displace(x), residual = y - target;
        if (residual.squaredNorm() < kInverseTolMm * kInverseTolMm) return x;
        Mat3 j;
        for (int a = 0; a < 3; ++a) j.col(a) = (displace(x + kJacobianStepMm * Vec3::Unit(a)) - y) / kJacobianStepMm;
        x -= j.partialPivLu().solve(residual);
    }
    return x;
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
    f.m_sRv = std::sqrt(std::max(kMinAreaRatio, rvTarget(f.m_phase) / (1 + cal.rvBeta * t)));
    f.m_sLa = std::cbrt(std::max(kMinAreaRatio, laTarget(f.m_phase) / (1 + cal.laBeta * t)));
    f.m_sRa = std::cbrt(std::max(kMinAreaRatio, raTarget(f.m_phase) / (1 + cal.raBeta * t)));
    f.m_atRest = f.m_mapseMm == 0 && f.m_tapseMm == 0 && f.m_c2 == 1 && f.m_sRv == 1 && f.m_sLa == 1 && f.m_sRa == 1;
    return f;
}

double HeartMotion::lvTarget(double phase) const { return m_cycle.lvVolume(phase); }
double HeartMotion::rvTarget(double phase) const { return 1 - m_g->rightStrokeScale * (1 - m_cycle.rvVolume(phase, m_g->rvOverLv)); }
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
                const double jd = f.jacobian(g.ed.worldOf(i, j, k));
                if (!std::isfinite(jd)) { const Vec3 p = g.ed.worldOf(i, j, k); const Vec3 y = f.displace(p); std::fprintf(stderr, "NaN at %d %d %d chamber %d: %g %g %g c2 %g l %g s %g %g %g\n", i, j, k, c, y.x(), y.y(), y.z(), f.m_c2, f.m_l, f.m_sRv, f.m_sLa, f.m_sRa); std::abort(); }
                sum[size_t(c)] += jd;
                n[size_t(c)] += 1;
            }
    for (size_t c = 0; c < sum.size(); ++c) sum[c] = n[c] > 0 ? sum[c] / n[c] : 1.0;
    return sum;
}

// Calibrates the chambers' drives at end-systole: the LV's gain on its cavity's scaling and the
// other chambers' share of volume change that the descent and their neighbours give them, so
// that each chamber's field volume meets its target there (a few joint fixed-point rounds).
void HeartMotion::calibrate() {
    HeartGeometry& g = *m_g;
    const double es = m_cycle.timing().ejectionEndS / m_cycle.cycleS();
    const double t = m_cycle.contraction(es);
    const double lvT = lvTarget(es), rvT = rvTarget(es), laT = laTarget(es), raT = raTarget(es);
    HeartCalibration cal;
    std::array<double, 4> v{};
    for (int round = 0; round < kCalibrationRounds; ++round) {
        const Frame f = frameWith(es, cal);
        v = fieldVolumes(f);
        cal.lvGain += (lvT - v[kLv]) / (lvT - 1);
        cal.rvBeta = (v[kRv] / (f.m_sRv * f.m_sRv) - 1) / t;
        cal.laBeta = (v[kLa] / (f.m_sLa * f.m_sLa * f.m_sLa) - 1) / t;
        cal.raBeta = (v[kRa] / (f.m_sRa * f.m_sRa * f.m_sRa) - 1) / t;
    }
    g.calibration = cal;
    v = fieldVolumes(frame(es));
    Measured& m = g.measured;
    m.lvEsTarget = lvT, m.rvEsTarget = rvT, m.laEsTarget = laT, m.raEsTarget = raT;
    m.lvEsField = v[kLv], m.rvEsField = v[kRv], m.laEsField = v[kLa], m.raEsField = v[kRa];
}

// ---------------------------------------------------------------------------------------------
// The label map at a phase

LabelVolume HeartMotion::labelsAt(double phase) const {
    const HeartGeometry& g = *m_g;
    LabelVolume out = g.ed;
    const Frame f = frame(phase);
    if (f.m_atRest) return out;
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
                out.at(i, j, k) = g.ed.atWorld(x, g.ed.at(i, j, k));
            }
        }
    return out;
}

} // namespace teesim::anatomy
