#include "anatomy/phantom_generator.h"

#include "anatomy/tissue_table.h"
#include "common/error.h"
#include "common/rng.h"

#include <cmath>
#include <functional>
#include <optional>
#include <vector>

namespace teesim::anatomy {

void PhantomConfig::validate() const {
    if (!(spacingMm >= 0.5 && spacingMm <= 4.0))
        throw Error("PhantomConfig: field 'spacingMm' must be in [0.5, 4] mm");
}

PhantomGenerator::PhantomGenerator(uint64_t seed, PhantomConfig config) : m_seed(seed), m_config(config) {
    m_config.validate();
}

namespace {

using namespace labels;

// Writes labels of analytic shapes into the volume; later shapes overwrite earlier ones.
class Painter {
public:
    explicit Painter(LabelVolume& v) : m_v(v) {}

    // Shapes painted while `region` is set change only voxels inside it (the organs below the
    // diaphragm, the lungs above it).
    void restrictTo(std::function<bool(const Vec3&)> region) { m_region = std::move(region); }

    template <class Inside>
    void paint(const Vec3& lo, const Vec3& hi, uint8_t label, Inside&& inside) {
        const Vec3 a = ((lo - m_v.originMm).array() / m_v.spacingMm.array()).floor();
        const Vec3 b = ((hi - m_v.originMm).array() / m_v.spacingMm.array()).ceil();
        const int i0 = std::max(0, int(a.x())), i1 = std::min(m_v.dims.x() - 1, int(b.x()));
        const int j0 = std::max(0, int(a.y())), j1 = std::min(m_v.dims.y() - 1, int(b.y()));
        const int k0 = std::max(0, int(a.z())), k1 = std::min(m_v.dims.z() - 1, int(b.z()));
        for (int k = k0; k <= k1; ++k)
            for (int j = j0; j <= j1; ++j)
                for (int i = i0; i <= i1; ++i)
                    if (const Vec3 p = m_v.worldOf(i, j, k); inside(p) && (!m_region || m_region(p))) m_v.at(i, j, k) = label;
    }

    // Ellipsoid with axes = columns of `axes` and semi-axes `radii`; optionally only where
    // (p - clipPoint).clipNormal >= 0.
    void ellipsoid(const Vec3& c, const Mat3& axes, const Vec3& radii, uint8_t label,
                   const Vec3& clipPoint = Vec3::Zero(), const Vec3& clipNormal = Vec3::Zero()) {
        Vec3 ext;
        for (int i = 0; i < 3; ++i) ext[i] = (axes.row(i).transpose().array() * radii.array()).matrix().norm();
        const Mat3 inv = axes.transpose();
        const bool clip = clipNormal.squaredNorm() > 0;
        paint(c - ext, c + ext, label, [&](const Vec3& p) {
            if (clip && (p - clipPoint).dot(clipNormal) < 0) return false;
            const Vec3 q = (inv * (p - c)).array() / radii.array();
            return q.squaredNorm() <= 1.0;
        });
    }

    // Tapered capsule from a (radius ra) to b (radius rb); with Start::kFlat it ends in a disc at a
    // (a frustum's end) rather than a half-sphere.
    enum class Start { kRounded, kFlat };
    void capsule(const Vec3& a, const Vec3& b, double ra, double rb, uint8_t label, Start start = Start::kRounded) {
        const double r = std::max(ra, rb);
        const Vec3 lo = a.cwiseMin(b) - Vec3::Constant(r), hi = a.cwiseMax(b) + Vec3::Constant(r);
        const Vec3 d = b - a;
        const double len2 = std::max(d.squaredNorm(), 1e-9);
        paint(lo, hi, label, [&](const Vec3& p) {
            const double along = (p - a).dot(d) / len2;
            if (start == Start::kFlat && along < 0) return false;
            const double t = std::clamp(along, 0.0, 1.0);
            const double rr = ra + t * (rb - ra);
            return (a + t * d - p).squaredNorm() <= rr * rr;
        });
    }

    // A tube through points with per-point radii (offset added to every radius); `start` shapes
    // its first end.
    void tube(const std::vector<Vec3>& pts, const std::vector<double>& radii, uint8_t label, double offset = 0,
              Start start = Start::kRounded) {
        for (size_t i = 0; i + 1 < pts.size(); ++i)
            capsule(pts[i], pts[i + 1], radii[i] + offset, radii[i + 1] + offset, label, i == 0 ? start : Start::kRounded);
    }

    // Vertical elliptic cylinder (axis along z) over the whole height.
    void cylinderZ(double cx, double cy, double rx, double ry, uint8_t label) {
        const Vec3 lo(cx - rx, cy - ry, m_v.originMm.z()), hi(cx + rx, cy + ry, m_v.worldMax().z());
        paint(lo, hi, label, [&](const Vec3& p) {
            const double x = (p.x() - cx) / rx, y = (p.y() - cy) / ry;
            return x * x + y * y <= 1.0;
        });
    }

private:
    LabelVolume& m_v;
    std::function<bool(const Vec3&)> m_region;
};

// Catmull-Rom curve through control points, sampled about every stepMm; radii interpolated.
void smoothCurve(const std::vector<Vec3>& ctrl, const std::vector<double>& ctrlRadii, double stepMm,
                 std::vector<Vec3>& pts, std::vector<double>& radii) {
    pts.clear();
    radii.clear();
    for (size_t i = 0; i + 1 < ctrl.size(); ++i) {
        const Vec3& p0 = ctrl[i == 0 ? 0 : i - 1];
        const Vec3& p1 = ctrl[i];
        const Vec3& p2 = ctrl[i + 1];
        const Vec3& p3 = ctrl[std::min(i + 2, ctrl.size() - 1)];
        const int n = std::max(2, int(std::ceil((p2 - p1).norm() / stepMm)));
        for (int s = 0; s < n; ++s) {
            const double t = double(s) / n, t2 = t * t, t3 = t2 * t;
            pts.push_back(0.5 * ((2 * p1) + (-p0 + p2) * t + (2 * p0 - 5 * p1 + 4 * p2 - p3) * t2 +
                                 (-p0 + 3 * p1 - 3 * p2 + p3) * t3));
            radii.push_back(ctrlRadii[i] + t * (ctrlRadii[i + 1] - ctrlRadii[i]));
        }
    }
    pts.push_back(ctrl.back());
    radii.push_back(ctrlRadii.back());
}

// Radius of an axis-aligned-in-`axes` ellipsoid along a unit direction.
double ellipsoidRadiusAlong(const Mat3& axes, const Vec3& radii, const Vec3& dir) {
    const Vec3 q = axes.transpose() * dir;
    return 1.0 / std::sqrt((q.array() / radii.array()).square().sum());
}

Mat3 frameFromAxis(const Vec3& n) {
    Mat3 f;
    const Vec3 e1 = anyPerpendicular(n);
    f.col(0) = e1;
    f.col(1) = n.cross(e1).normalized();
    f.col(2) = n;
    return f;
}


// Acoustic window and layering constants (mm).
constexpr double kAtrialWallMm = 2.0;
constexpr double kDiaphragmThicknessMm = 5.0;
constexpr double kDomeRadiusMm = 170.0;       // radius of curvature of the left dome
constexpr double kRightDomeRiseMm = 20.0;     // the right dome (over the liver) sits higher
constexpr double kHeartOnDiaphragmGapMm = 2.0;
constexpr double kMitralInsetMm = 4.0;        // mitral annulus inside the LA's outline
constexpr double kDeepGastricOffsetMm = 40.0; // the stomach's body this far below the apex

// Builds one phantom in named steps; every random draw happens in a fixed order, so the same
// seed gives the same patient bit for bit.
class Builder {
public:
    Builder(uint64_t seed, const PhantomConfig& config)
        : m_rng(seed * 0x9E3779B97F4A7C15ull + 0x5EED), m_config(config) {}

    Phantom build() {
        allocateVolume();
        sampleHeart();
        sampleVessels();
        sampleProbePath();
        Painter paint(m_out.volume);
        paintThorax(paint);
        paintAbdomen(paint);
        paintVessels(paint);
        paintChambers(paint);
        paintValves(paint);
        paint.tube(m_oesPts, m_oesR, kEsophagus);  // last: nothing overlaps the oesophagus
        fillLandmarks();
        return std::move(m_out);
    }

private:
    double U(double lo, double hi) { return m_rng.uniform(lo, hi); }

    void allocateVolume() {
        // The thorax from the upper oesophagus (arch level) to the stomach, RAS mm.
        const Vec3 lo(-130, -90, -165), hi(115, 140, 150);
        const double h = m_config.spacingMm;
        const Vec3i dims(int(std::floor((hi.x() - lo.x()) / h)) + 1, int(std::floor((hi.y() - lo.y()) / h)) + 1,
                         int(std::floor((hi.z() - lo.z()) / h)) + 1);
        m_out.volume = LabelVolume(dims, Vec3::Constant(h), lo, kSoftTissue);
    }

    // The heart hangs off the mid-oesophageal reference point O (where the ME 4CH transducer
    // sits): the LA directly in front of the oesophagus, the LV's long axis running from
    // behind the LA through the mitral valve to the apex, anterior, left and slightly down,
    // so the four-chamber, commissural, two-chamber and long-axis planes share one probe
    // position and differ by the omniplane angle (docs/ARCHITECTURE.md §2).
    void sampleHeart() {
        PhantomParameters& P = m_out.parameters;
        m_o = Vec3(U(-4, 2), U(-3, 3), 0.0);
        P.oesophagusTiltDeg = U(3, 9);
        m_oesOuterR = U(10.0, 12.0);
        P.heartAzimuthDeg = U(30, 42);    // from anterior towards the left, about the vertical
        P.heartElevationDeg = U(6, 14);   // below the transverse plane (supine: a fairly horizontal heart)
        P.heartTwistDeg = U(0, 10);       // about the long axis: + lowers the right heart (four-chamber omniplane 0-20 deg)
        const double az = degToRad(P.heartAzimuthDeg), el = degToRad(P.heartElevationDeg);
        m_u = Vec3(-std::sin(az) * std::cos(el), std::cos(az) * std::cos(el), -std::sin(el));
        m_v = (Vec3::UnitX() - m_u * m_u.dot(Vec3::UnitX())).normalized();
        m_v = rotationAboutDeg(m_u, P.heartTwistDeg) * m_v;
        m_w = m_u.cross(m_v);  // posterior-inferior; -w is anterior-superior
        m_heartAxes.col(0) = m_v;
        m_heartAxes.col(1) = m_w;
        m_heartAxes.col(2) = m_u;

        // Left atrium directly in front of the oesophagus.
        P.laRadiiMm[0] = U(28, 33);  // left-right
        P.laRadiiMm[1] = U(16, 19);  // antero-posterior
        P.laRadiiMm[2] = U(23, 28);  // supero-inferior
        m_laR = Vec3(P.laRadiiMm[0], P.laRadiiMm[1], P.laRadiiMm[2]);
        m_laAxes = rotationAboutDeg(Vec3::UnitZ(), -0.3 * P.heartAzimuthDeg);
        const double laGap = U(2.0, 6.0);
        // Its centre lies between straight ahead and the LV's axis, so the axis from the probe
        // crosses the LA's body (the two-chamber view shows a full LA above the mitral valve).
        const double laDir = 0.5 * az + degToRad(U(-4, 4));
        m_laC = m_o + (m_oesOuterR + laGap + kAtrialWallMm + m_laR.y()) * Vec3(-std::sin(laDir), std::cos(laDir), 0) +
                Vec3(0, 0, U(-4, 4));

        // Mitral valve where the axis from the probe leaves the LA; LV beyond it.
        const Vec3 axisOrigin = m_o + U(-3, 3) * m_v + U(-3, 3) * m_w;
        const std::optional<Vec3> exit = farIntersection(axisOrigin, m_u, m_laC, m_laAxes, m_laR);
        m_mv = (exit ? *exit : Vec3(m_laC + ellipsoidRadiusAlong(m_laAxes, m_laR, m_u) * m_u)) - kMitralInsetMm * m_u;
        m_mvNormal = (rotationAboutDeg(m_w, U(-6, 6)) * m_u).normalized();
        P.lvLengthMm = U(76, 90);
        P.lvCavityRadiusMm = U(22.5, 27);
        P.lvWallMm = U(8.5, 11.5);
        m_apex = m_mv + P.lvLengthMm * m_u;
        m_lvSemiU = 0.56 * P.lvLengthMm;
        m_lvC = m_apex - m_lvSemiU * m_u;

        // Aortic valve anterior, superior and rightward of the mitral valve (aortic-mitral
        // continuity); the root rises to the right and slightly forwards.
        const double beta = degToRad(U(-42, -32));
        m_avDir = (std::cos(beta) * m_v + std::sin(beta) * m_w).normalized();
        m_av = m_mv + U(22, 27) * m_avDir - 4.0 * m_u;
        m_rootAxis = Vec3(std::tan(degToRad(U(20, 32))), std::tan(degToRad(U(4, 14))), 1.0).normalized();
        P.aorticAnnulusRadiusMm = U(10.0, 13.0);
        P.aorticSinusRadiusMm = P.aorticAnnulusRadiusMm + U(3.5, 5.5);
        P.ascendingAortaRadiusMm = U(11.5, 16.5);
        P.descendingAortaRadiusMm = U(10.0, 14.0);

        // Right heart: the tricuspid annulus apically displaced from the mitral, the RA
        // beyond it to the right, the RV wrapping anteriorly.
        m_tv = m_mv + 0.08 * P.lvLengthMm * m_u + U(36, 41) * m_v;
        m_tvNormal = (rotationAboutDeg(m_w, -10) * m_u).normalized();
        P.mitralRadiusMm = U(14.0, 17.5);
        P.tricuspidRadiusMm = U(15.0, 19.0);
        m_rvC = m_mv + 0.38 * P.lvLengthMm * m_u + U(38, 42) * m_v - 10.0 * m_w;
        m_rvR = Vec3(U(18, 22), U(26, 31), 0.43 * P.lvLengthMm);
        m_raC = m_tv - 18.0 * m_tvNormal + 16.0 * m_v;
        m_raR = Vec3(U(19, 23), U(18, 22), U(21, 25));
        m_pv = m_av + Vec3(-16, 14, 10) + 4.0 * m_avDir;  // pulmonic valve, anterior-left-superior

        // The diaphragm's dome sits just under the heart.
        const double bottom = std::min({lowestPoint(m_lvC, m_heartAxes, lvOuterRadii()),
                                        lowestPoint(m_rvC, m_heartAxes, m_rvR + Vec3::Constant(4.0)),
                                        lowestPoint(m_raC, m_heartAxes, m_raR + Vec3::Constant(kAtrialWallMm))});
        P.diaphragmTopMm = bottom - kHeartOnDiaphragmGapMm;
        m_domeCentre = Vec3(m_lvC.x(), m_lvC.y(), 0);
    }

    Vec3 lvOuterRadii() const {
        const PhantomParameters& P = m_out.parameters;
        return Vec3(P.lvCavityRadiusMm + P.lvWallMm, P.lvCavityRadiusMm + P.lvWallMm, m_lvSemiU + 0.8 * P.lvWallMm);
    }

    // Height of the diaphragm's upper surface above (x, y): a dome under the heart, higher on
    // the right over the liver.
    double diaphragmZ(double x, double y) const {
        const double dx = x - m_domeCentre.x(), dy = y - m_domeCentre.y();
        const double right = std::clamp((x - (m_o.x() + 10.0)) / 50.0, 0.0, 1.0);
        return m_out.parameters.diaphragmTopMm - (dx * dx + dy * dy) / (2.0 * kDomeRadiusMm) +
               kRightDomeRiseMm * right * right * (3 - 2 * right);
    }
    bool belowDiaphragm(const Vec3& p) const { return p.z() < diaphragmZ(p.x(), p.y()) - kDiaphragmThicknessMm; }

    void sampleVessels() {
        PhantomParameters& P = m_out.parameters;
        // Aorta: root, ascending aorta, an arch over the right pulmonary artery passing left
        // of the oesophagus, and the descending aorta left and slightly behind it at the LA's
        // level, crossing behind it towards the hiatus.
        const Vec3 asc1 = m_av + 30.0 * m_rootAxis, asc2 = m_av + 50.0 * m_rootAxis;
        P.archHeightMm = asc2.z() + U(18, 26) - m_o.z();
        // The arch runs nearly level for a few centimetres (the upper-oesophageal views image it
        // along its length) from the brachiocephalic origin to the left subclavian.
        const Vec3 apex(m_o.x() - U(16, 20), m_o.y() + U(8, 12), m_o.z() + P.archHeightMm);
        const Vec3 towardsAscending = Vec3(asc2.x() - apex.x(), asc2.y() - apex.y(), 0).normalized();
        const Vec3 prox = apex + 16.0 * towardsAscending - Vec3(0, 0, 2);
        const double dx = U(22, 26), dy = U(3, 8);
        const Vec3 dist(m_o.x() - dx + 2, m_o.y() - 2, apex.z() - 4);
        const Vec3 d1(m_o.x() - dx, m_o.y() - dy, apex.z() - 30);
        m_descLa = Vec3(m_o.x() - dx, m_o.y() - dy, m_laC.z());
        const Vec3 d2(m_o.x() - dx + 5, m_o.y() - dy - 6, m_o.z() - 45);
        const Vec3 d3(m_o.x() - 8, m_o.y() - 16, m_o.z() - 95);
        const Vec3 d4(m_o.x() - 4, m_o.y() - 18, -165);
        const double ra = P.ascendingAortaRadiusMm, rd = P.descendingAortaRadiusMm;
        smoothCurve({m_av, m_av + 12.0 * m_rootAxis, asc1, asc2, prox, apex, dist, d1, m_descLa, d2, d3, d4},
                    {P.aorticAnnulusRadiusMm, P.aorticSinusRadiusMm, ra * 0.95, ra, ra * 0.95, ra * 0.9, rd, rd, rd, rd, rd * 0.95,
                     rd * 0.9},
                    2.0, m_aoPts, m_aoR);
        m_descAxis = (d2 - d1).normalized();

        // Venae cavae: the SVC straight up from the RA's roof, the IVC down through the liver.
        m_raTop = m_raC + Vec3(0, 0, m_raR.z() * 0.8);
        m_raBottom = m_raC - Vec3(0, 0, m_raR.z() * 0.8);
        m_cavaR = U(8, 10);

        // Pulmonary artery from the RVOT; the right PA runs behind the ascending aorta.
        const Vec3 paBif = m_pv + Vec3(-8, -20, 34);
        const double pr = U(11, 14);
        smoothCurve({m_pv, m_pv + Vec3(-5, -6, 18), paBif}, {pr, pr, pr}, 2.0, m_paPts, m_paR);
        smoothCurve({paBif, paBif + Vec3(-22, -14, -2), paBif + Vec3(-38, -24, -8)}, {pr * 0.8, pr * 0.75, pr * 0.7}, 2.0,
                    m_lpaPts, m_lpaR);
        smoothCurve({paBif, paBif + Vec3(20, -8, -4), Vec3(m_laC.x() + 40, m_laC.y() - 10, paBif.z() - 10)},
                    {pr * 0.8, pr * 0.75, pr * 0.7}, 2.0, m_rpaPts, m_rpaR);

        // Left atrial appendage off the LA's anterolateral wall, beside the PA and LV free wall.
        const Vec3 laaOutward = Vec3(-0.75, 0.55, 0.40).normalized();
        m_laaOrifice = m_laC + ellipsoidRadiusAlong(m_laAxes, m_laR, laaOutward) * laaOutward;
        P.laaLengthMm = U(25, 42);
        P.laaBendDeg = U(10, 100);   // windsock (straight) ... chicken wing (sharply bent)
        P.laaBaseRadiusMm = U(8, 11.5);
        const Vec3 laaD1 = (laaOutward + 0.7 * Vec3::UnitY()).normalized();
        const Vec3 bendAxis = laaD1.cross(-Vec3::UnitZ()).normalized();
        const Vec3 laaD2 = rotationAboutDeg(bendAxis, P.laaBendDeg) * laaD1;
        const Vec3 laaMid = m_laaOrifice + 0.5 * P.laaLengthMm * laaD1;
        m_laaTip = laaMid + 0.5 * P.laaLengthMm * laaD2;
        smoothCurve({m_laaOrifice - 4.0 * laaOutward, m_laaOrifice, laaMid, m_laaTip},
                    {P.laaBaseRadiusMm, P.laaBaseRadiusMm, P.laaBaseRadiusMm * 0.75, 3.5}, 1.5, m_laaPts, m_laaR);
    }

    // The probe's path: the oesophagus (superior -> inferior) nearly straight at the LA's
    // level, then forwards and to the left through the hiatus into the stomach, which runs
    // under the diaphragm beneath the LV towards the apex.
    void sampleProbePath() {
        PhantomParameters& P = m_out.parameters;
        const double t = std::tan(degToRad(P.oesophagusTiltDeg));
        const double ox = m_o.x(), oy = m_o.y();
        // Below the LA it leaves the spine, forwards and to the left, to the hiatus.
        Vec3 ge(ox - 20, oy + 26, 0);
        ge.z() = diaphragmZ(ge.x(), ge.y()) - kDiaphragmThicknessMm - 2.0;
        const Vec3 hiatus(ox - 10, oy + 12, std::min(0.5 * (ge.z() - 30.0), -45.0));
        const std::vector<Vec3> ctrl = {{ox + 4, oy - 10, 148}, {ox + 3, oy + 100 * t - 6, 100}, {ox + 1, oy + 50 * t, 50},
                                        {ox, oy, 0},           {ox - 2, oy - 30 * t + 2, -30},  hiatus,
                                        ge};
        smoothCurve(ctrl, std::vector<double>(ctrl.size(), m_oesOuterR), 2.0, m_oesPts, m_oesR);

        // The stomach lies collapsed around the probe, whose face presses on its upper wall
        // just under the diaphragm.
        P.stomachRadiusMm = U(11, 14);
        const double r = P.stomachRadiusMm;
        auto under = [&](double x, double y) { return Vec3(x, y, diaphragmZ(x, y) - kDiaphragmThicknessMm - 0.5 * r); };
        const Vec3 s1 = under(m_lvC.x() + 10, m_lvC.y() - 14);
        // Under the apex, in the plane of the LV's long axis and outflow (the deep
        // transgastric long-axis view looks up that plane from below the apex).
        const Vec3 laxNormal = m_u.cross(m_av - m_apex).normalized();
        const Vec3 down = (Vec3(0, 0, -1) + laxNormal.z() * laxNormal).normalized();
        const Vec3 belowApex = m_apex + kDeepGastricOffsetMm * down;
        const Vec3 s2 = under(belowApex.x(), belowApex.y());
        const Vec3 ahead = (s2 - s1).normalized();
        const Vec3 s3 = s2 + 15.0 * ahead - Vec3(0, 0, 3), s4 = s3 + 25.0 * ahead - Vec3(0, 0, 6);
        const Vec3 s0 = 0.5 * (ge + s1);
        smoothCurve({ge, s0, s1, s2, s3, s4}, {r * 0.8, r, r, r, r, r * 0.8}, 2.0, m_stomachPts, m_stomachR);
        m_fundus = ge + Vec3(-24, -10, 14);  // bulging above the cardia, under the left dome
        m_fundusR = Vec3(U(17, 20), U(15, 18), U(14, 17));
    }

    void paintThorax(Painter& paint) {
        // Lungs above the diaphragm, then the mediastinum carved out of them as soft tissue.
        paint.restrictTo([this](const Vec3& p) { return p.z() >= diaphragmZ(p.x(), p.y()); });
        paint.ellipsoid(Vec3(U(82, 90), 0, 25), Mat3::Identity(), Vec3(58, 85, 160), kLungRight);
        paint.ellipsoid(Vec3(U(-95, -88), -5, 25), Mat3::Identity(), Vec3(52, 80, 160), kLungLeft);
        paint.restrictTo({});
        paint.cylinderZ(-8, -22, 48, 42, kSoftTissue);  // posterior mediastinum
        paint.ellipsoid(m_lvC + 8.0 * m_v - 8.0 * m_w, m_heartAxes, Vec3(60, 58, 72), kSoftTissue);  // heart + pericardial fat
        paint.ellipsoid(m_laC + Vec3(0, 10, 25), Mat3::Identity(), Vec3(52, 45, 50), kSoftTissue);   // great vessels
        paint.ellipsoid(Vec3(m_o.x() - 2, m_o.y() + 18, m_o.z() + m_out.parameters.archHeightMm), Mat3::Identity(),
                        Vec3(45, 42, 45), kSoftTissue);  // superior mediastinum around the arch
        paint.cylinderZ(0, U(-55, -50), 17, 15, kSpine);  // vertebral bodies
    }

    void paintAbdomen(Painter& paint) {
        // Diaphragm: a muscular sheet under the heart and the lungs.
        const LabelVolume& v = m_out.volume;
        const Vec3 lo = v.originMm, hi = v.worldMax();
        const double zMax = m_out.parameters.diaphragmTopMm + kRightDomeRiseMm + 1.0;
        paint.paint(Vec3(lo.x(), lo.y(), lo.z()), Vec3(hi.x(), hi.y(), zMax), kDiaphragm, [&](const Vec3& p) {
            const double zd = diaphragmZ(p.x(), p.y());
            return p.z() <= zd && p.z() > zd - kDiaphragmThicknessMm;
        });
        // Liver: the right lobe under the right dome, the left lobe reaching under the heart.
        const double top = m_out.parameters.diaphragmTopMm;
        paint.restrictTo([this](const Vec3& p) { return belowDiaphragm(p); });
        paint.ellipsoid(Vec3(m_o.x() + U(45, 55), m_o.y() + 25, top - 45), Mat3::Identity(), Vec3(85, 75, 60), kLiver);
        paint.ellipsoid(Vec3(m_lvC.x() + 20, m_lvC.y() + 12, top - 22), Mat3::Identity(), Vec3(U(45, 55), 38, 16), kLiver);
        // Stomach: fundus under the left dome and the body along the probe's path.
        paint.ellipsoid(m_fundus, Mat3::Identity(), m_fundusR, kStomach);
        paint.tube(m_stomachPts, m_stomachR, kStomach);
        paint.restrictTo({});
    }

    void paintVessels(Painter& paint) {
        // Walls (tissue) first, lumens after.
        // The lumen starts flat at the aortic annulus (below it is the LVOT); the wall rounds
        // off around the LVOT's top.
        paint.tube(m_aoPts, m_aoR, kHeartWall, 2.0);
        paint.tube(m_aoPts, m_aoR, kAorta, 0.0, Painter::Start::kFlat);
        const Vec3 svcEnd = m_raTop + Vec3(2, -6, 85), ivcEnd = m_raBottom + Vec3(-4, -10, -110);
        paint.capsule(m_raTop, svcEnd, m_cavaR + 1.5, m_cavaR + 1.5, kHeartWall);
        paint.capsule(m_raTop, svcEnd, m_cavaR, m_cavaR, kSuperiorVenaCava);
        paint.capsule(m_raBottom, ivcEnd, m_cavaR + 2.5, m_cavaR + 2.5, kHeartWall);
        paint.capsule(m_raBottom, ivcEnd, m_cavaR + 1, m_cavaR + 1, kInferiorVenaCava);
    }

    void paintChambers(Painter& paint) {
        const PhantomParameters& P = m_out.parameters;
        // Walls (tissue) first, cavities after: a later cavity carves its neighbour's wall,
        // leaving the septa as tissue.
        paint.ellipsoid(m_rvC, m_heartAxes, m_rvR + Vec3::Constant(4.0), kHeartWall);
        paint.ellipsoid(m_rvC, m_heartAxes, m_rvR, kVentricleRight);
        paint.capsule(m_rvC - 0.2 * P.lvLengthMm * m_u, m_pv, 16.0, 15.0, kHeartWall);  // RVOT
        paint.capsule(m_rvC - 0.2 * P.lvLengthMm * m_u, m_pv, 12.5, 12.0, kVentricleRight);
        paint.ellipsoid(m_raC, m_heartAxes, m_raR + Vec3::Constant(kAtrialWallMm), kHeartWall);
        paint.ellipsoid(m_raC, m_heartAxes, m_raR, kAtriumRight);
        paint.tube(m_laaPts, m_laaR, kHeartWall, 1.5);
        paint.ellipsoid(m_laC, m_laAxes, m_laR + Vec3::Constant(kAtrialWallMm), kHeartWall);
        paint.ellipsoid(m_laC, m_laAxes, m_laR, kAtriumLeft);
        paint.tube(m_laaPts, m_laaR, m_config.labelAppendage ? kAtrialAppendageLeft : kAtriumLeft);

        // LV: myocardium shell clipped at the base, cavity inside, two papillary muscles; the
        // LVOT joins the aortic root.
        const Vec3 lvR(P.lvCavityRadiusMm, P.lvCavityRadiusMm, m_lvSemiU);
        paint.ellipsoid(m_lvC, m_heartAxes, lvOuterRadii(), kMyocardium, m_mv - 2.0 * m_u, m_u);
        paint.ellipsoid(m_lvC, m_heartAxes, lvR, kVentricleLeft, m_mv - 2.0 * m_u, m_u);
        for (const double angleDeg : {200.0, 80.0}) {  // anterolateral, posteromedial
            const double a = degToRad(angleDeg);
            const Vec3 radial = std::cos(a) * m_v + std::sin(a) * m_w;
            const Vec3 base = m_mv + 0.6 * P.lvLengthMm * m_u + (P.lvCavityRadiusMm - 1.0) * radial;
            const Vec3 tip = m_mv + 0.3 * P.lvLengthMm * m_u + 0.55 * P.lvCavityRadiusMm * radial;
            paint.capsule(base, tip, 5.0, 2.5, kMyocardium);
        }
        m_lvot = m_av - 10.0 * m_rootAxis;
        paint.capsule(m_lvot - 12.0 * m_rootAxis, m_av, P.aorticAnnulusRadiusMm - 1.0, P.aorticAnnulusRadiusMm, kVentricleLeft);
        // The aortic root from the annulus over the LVOT's rounded top, then the PA (in front of
        // the LA and LAA).
        paint.capsule(m_av, m_av + 12.0 * m_rootAxis, P.aorticAnnulusRadiusMm, P.aorticSinusRadiusMm, kAorta,
                      Painter::Start::kFlat);
        paint.tube(m_paPts, m_paR, kHeartWall, 1.5);
        paint.tube(m_lpaPts, m_lpaR, kHeartWall, 1.5);
        paint.tube(m_rpaPts, m_rpaR, kHeartWall, 1.5);
        paint.tube(m_paPts, m_paR, kPulmonaryArtery);
        paint.tube(m_lpaPts, m_lpaR, kPulmonaryArtery);
        paint.tube(m_rpaPts, m_rpaR, kPulmonaryArtery);
    }

    // The open atrioventricular leaflets reach this far into the ventricle, per annulus radius
    // (the mitral 18-23 mm, as the anterior leaflet's 23-26 mm length hangs open). The closed aortic
    // cusps coapt over a height, from their foot to kCoaptationTopCentreMm in the centre and
    // kCommissureHeightMm at the commissures, on the wall near the sinotubular junction.
    static constexpr double kOpenMitralDepthPerRadius = 1.3;
    static constexpr double kOpenTricuspidDepthPerRadius = 0.85;
    static constexpr double kCoaptationTopCentreMm = 4.0;
    static constexpr double kCommissureHeightMm = 14.0;

    // Valves in diastole: atrioventricular valves open, aortic valve closed.
    void paintValves(Painter& paint) {
        const PhantomParameters& P = m_out.parameters;
        auto openValve = [&](const Vec3& c, const Vec3& n, double radius, double depthPerRadius, uint8_t label) {
            const Mat3 f = frameFromAxis(n);
            const double leaflet = depthPerRadius * radius, thick = 1.6;
            const Vec3 ext = Vec3::Constant(radius + leaflet + 3);
            paint.paint(c - ext, c + ext, label, [&](const Vec3& p) {
                const Vec3 q = f.transpose() * (p - c);
                const double rho = std::hypot(q.x(), q.y()), hz = q.z();
                const double ring = std::hypot(rho - radius, hz);
                if (ring <= 2.5) return true;  // annulus
                if (hz < 0 || hz > leaflet) return false;
                const double surf = radius - 0.45 * radius * hz / leaflet;  // funnel into the ventricle
                return std::abs(rho - surf) <= thick;
            });
        };
        openValve(m_mv, m_mvNormal, P.mitralRadiusMm, kOpenMitralDepthPerRadius, kValveMitral);
        openValve(m_tv, m_tvNormal, P.tricuspidRadiusMm, kOpenTricuspidDepthPerRadius, kValveTricuspid);
        const Mat3 f = frameFromAxis(m_rootAxis);
        const double r = P.aorticAnnulusRadiusMm;
        const double phase = U(0, 120);
        const Vec3 ext = Vec3::Constant(r + 4);
        paint.paint(m_av - ext, m_av + ext, kValveAortic, [&](const Vec3& p) {
            const Vec3 q = f.transpose() * (p - m_av);
            const double rho = std::hypot(q.x(), q.y());
            if (std::hypot(rho - r, q.z()) <= 2.2) return true;  // annulus
            // Closed cusps: three coaptation surfaces meeting in the centre, curving towards the
            // aorta at their foot and rising to the commissures at the wall.
            const double s = std::min(rho / r, 1.0), hz = q.z() - 3.0 * (1.0 - s);
            if (rho > r || hz < -2.5 || q.z() > kCoaptationTopCentreMm + s * (kCommissureHeightMm - kCoaptationTopCentreMm))
                return false;
            for (int k = 0; k < 3; ++k) {
                const double a = degToRad(phase + 120.0 * k);
                const double along = q.x() * std::cos(a) + q.y() * std::sin(a);
                const double across = -q.x() * std::sin(a) + q.y() * std::cos(a);
                if (along >= 0 && std::abs(across) <= 1.1) return true;
            }
            return false;
        });
    }

    void fillLandmarks() {
        const PhantomParameters& P = m_out.parameters;
        Landmarks& L = m_out.landmarks;
        L.lvApex = m_apex;
        L.mitralCentre = m_mv;
        L.mitralNormal = m_mvNormal;
        L.tricuspidCentre = m_tv;
        L.aorticValveCentre = m_av;
        L.aorticRootAxis = m_rootAxis;
        L.lvot = m_lvot;
        L.laaOrifice = m_laaOrifice;
        L.laaTip = m_laaTip;
        L.laCentre = m_laC;
        L.rvCentre = m_rvC;
        L.lvCentre = m_mv + 0.5 * P.lvLengthMm * m_u;
        L.lvBase = m_mv + kLvBaseBelowAnnulusMm * m_u;
        L.raCentre = m_raC;
        L.rvot = m_rvC - 0.2 * P.lvLengthMm * m_u + 0.6 * (m_pv - (m_rvC - 0.2 * P.lvLengthMm * m_u));
        L.pulmonicValveCentre = m_pv;
        L.svcJunction = m_raTop;
        L.ivcJunction = m_raBottom;
        L.ascendingAorta = m_av + 35.0 * m_rootAxis;
        L.ascendingAortaAxis = m_rootAxis;
        L.descendingAorta = m_descLa;
        L.descendingAortaAxis = m_descAxis;
        size_t top = 0;
        for (size_t i = 0; i < m_aoPts.size(); ++i)
            if (m_aoPts[i].z() > m_aoPts[top].z()) top = i;
        L.archApex = m_aoPts[top];
        const size_t a = top == 0 ? 0 : top - 1, b = std::min(top + 1, m_aoPts.size() - 1);
        L.archAxis = (m_aoPts[b] - m_aoPts[a]).normalized();
    }

    // Where a ray from `origin` along `dir` leaves an ellipsoid (the farther root); none if
    // the line misses it.
    static std::optional<Vec3> farIntersection(const Vec3& origin, const Vec3& dir, const Vec3& c, const Mat3& axes, const Vec3& radii) {
        const Vec3 o = (axes.transpose() * (origin - c)).array() / radii.array();
        const Vec3 d = (axes.transpose() * dir).array() / radii.array();
        const double A = d.squaredNorm(), B = 2 * o.dot(d), C = o.squaredNorm() - 1.0;
        const double disc = B * B - 4 * A * C;
        if (disc <= 0) return std::nullopt;
        return origin + ((-B + std::sqrt(disc)) / (2 * A)) * dir;
    }
    // Lowest z of an ellipsoid.
    static double lowestPoint(const Vec3& c, const Mat3& axes, const Vec3& radii) {
        double s = 0;
        for (int i = 0; i < 3; ++i) s += std::pow(axes(2, i) * radii[i], 2);
        return c.z() - std::sqrt(s);
    }

    Rng m_rng;
    PhantomConfig m_config;
    Phantom m_out;
    // Heart frame: u = long axis (base -> apex), v = rightward, w = u x v.
    Vec3 m_o, m_u, m_v, m_w;
    Mat3 m_heartAxes, m_laAxes;
    double m_oesOuterR = 11, m_lvSemiU = 0, m_cavaR = 9;
    Vec3 m_laR, m_laC, m_mv, m_mvNormal, m_apex, m_lvC, m_avDir, m_av, m_rootAxis, m_lvot;
    Vec3 m_tv, m_tvNormal, m_rvC, m_rvR, m_raC, m_raR, m_pv, m_raTop, m_raBottom;
    Vec3 m_domeCentre, m_descLa, m_descAxis, m_laaOrifice, m_laaTip, m_fundus, m_fundusR;
    std::vector<Vec3> m_aoPts, m_paPts, m_lpaPts, m_rpaPts, m_laaPts, m_oesPts, m_stomachPts;
    std::vector<double> m_aoR, m_paR, m_lpaR, m_rpaR, m_laaR, m_oesR, m_stomachR;
};

} // namespace

Phantom PhantomGenerator::generate() const { return Builder(m_seed, m_config).build(); }

} // namespace teesim::anatomy
