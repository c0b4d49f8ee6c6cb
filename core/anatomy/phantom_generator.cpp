#include "anatomy/phantom_generator.h"

#include "anatomy/tissue_table.h"
#include "common/error.h"
#include "common/rng.h"

#include <cmath>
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
                    if (inside(m_v.worldOf(i, j, k))) m_v.at(i, j, k) = label;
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

    // Tapered capsule from a (radius ra) to b (radius rb).
    void capsule(const Vec3& a, const Vec3& b, double ra, double rb, uint8_t label) {
        const double r = std::max(ra, rb);
        const Vec3 lo = a.cwiseMin(b) - Vec3::Constant(r), hi = a.cwiseMax(b) + Vec3::Constant(r);
        const Vec3 d = b - a;
        const double len2 = std::max(d.squaredNorm(), 1e-9);
        paint(lo, hi, label, [&](const Vec3& p) {
            const double t = std::clamp((p - a).dot(d) / len2, 0.0, 1.0);
            const double rr = ra + t * (rb - ra);
            return (a + t * d - p).squaredNorm() <= rr * rr;
        });
    }

    // A tube through points with per-point radii (offset added to every radius).
    void tube(const std::vector<Vec3>& pts, const std::vector<double>& radii, uint8_t label, double offset = 0) {
        for (size_t i = 0; i + 1 < pts.size(); ++i)
            capsule(pts[i], pts[i + 1], radii[i] + offset, radii[i + 1] + offset, label);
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

} // namespace

Phantom PhantomGenerator::generate() const {
    Rng rng(m_seed * 0x9E3779B97F4A7C15ull + 0x5EED);
    auto U = [&](double lo, double hi) { return rng.uniform(lo, hi); };
    Phantom out;
    PhantomParameters& P = out.parameters;

    // Volume: the mediastinum and the lungs around it, RAS mm.
    const Vec3 lo(-115, -85, -120), hi(115, 130, 110);
    const double h = m_config.spacingMm;
    const Vec3i dims(int(std::floor((hi.x() - lo.x()) / h)) + 1, int(std::floor((hi.y() - lo.y()) / h)) + 1,
                     int(std::floor((hi.z() - lo.z()) / h)) + 1);
    out.volume = LabelVolume(dims, Vec3::Constant(h), lo, kSoftTissue);
    Painter paint(out.volume);

    // --- Oesophagus centreline (superior -> inferior); it drifts left and anterior towards
    // the hiatus, crossing in front of the descending aorta.
    const double ox = U(-4, 2), oy = U(-3, 3);
    const std::vector<Vec3> oesCtrl = {
        {ox + 2, oy - 6, 112}, {ox + 1, oy - 3, 60}, {ox - 2, oy, 20}, {ox - 4, oy + 1, -20},
        {ox - 9, oy + 6, -60}, {ox - 19, oy + 15, -100}, {ox - 27, oy + 23, -124}};
    std::vector<Vec3> oesPts;
    std::vector<double> oesR;
    const double oesOuterR = U(10.0, 12.0);
    smoothCurve(oesCtrl, std::vector<double>(oesCtrl.size(), oesOuterR), 2.0, oesPts, oesR);
    auto oesAtZ = [&](double z) {
        for (size_t i = 0; i + 1 < oesPts.size(); ++i)
            if (oesPts[i].z() >= z && oesPts[i + 1].z() <= z) {
                const double t = (oesPts[i].z() - z) / std::max(1e-9, oesPts[i].z() - oesPts[i + 1].z());
                return Vec3(oesPts[i] + t * (oesPts[i + 1] - oesPts[i]));
            }
        return oesPts.back();
    };

    // --- Heart frame: u = long axis (base -> apex), anterior-left-inferior.
    P.heartAzimuthDeg = U(25, 38);    // from anterior towards the left, about the vertical
    P.heartElevationDeg = U(14, 24);  // below the transverse plane
    P.heartTwistDeg = U(-10, 10);     // about the long axis
    const double az = degToRad(P.heartAzimuthDeg), el = degToRad(P.heartElevationDeg);
    const Vec3 u(-std::sin(az) * std::cos(el), std::cos(az) * std::cos(el), -std::sin(el));
    Vec3 v = (Vec3::UnitX() - u * u.dot(Vec3::UnitX())).normalized();
    v = rotationAboutDeg(u, P.heartTwistDeg) * v;
    const Vec3 w = u.cross(v);  // posterior-inferior; -w is anterior-superior

    // --- Left atrium directly anterior to the oesophagus.
    const double zLa = U(-4, 10);
    const Vec3 oesLa = oesAtZ(zLa);
    P.laRadiiMm[0] = U(27, 32);  // left-right
    P.laRadiiMm[1] = U(16, 19);  // antero-posterior
    P.laRadiiMm[2] = U(22, 27);  // supero-inferior
    const Vec3 laR(P.laRadiiMm[0], P.laRadiiMm[1], P.laRadiiMm[2]);
    const Mat3 laAxes = rotationAboutDeg(Vec3::UnitZ(), -0.3 * P.heartAzimuthDeg);
    const double atrialWall = 2.0;
    const double laGap = U(3.0, 8.0);
    // The oesophagus runs behind the LA's right half: the LV axis then points away from
    // the probe, as the ME views need. The gap is measured at the oesophagus.
    const double laLeftOfOes = U(10, 18);
    const double laBackAtOes = laR.y() * std::sqrt(1.0 - std::pow(laLeftOfOes / laR.x(), 2));
    const Vec3 laC(oesLa.x() - laLeftOfOes, oesLa.y() + oesOuterR + laGap + atrialWall + laBackAtOes, zLa);

    // --- Mitral valve at the LA's boundary along the long axis; LV beyond it.
    const Vec3 mv = laC + (ellipsoidRadiusAlong(laAxes, laR, u) - 4.0) * u;
    const Vec3 mvNormal = (rotationAboutDeg(w, U(-6, 6)) * u).normalized();
    P.lvLengthMm = U(80, 95);
    P.lvCavityRadiusMm = U(22.5, 27);
    P.lvWallMm = U(8.5, 11.5);
    const Vec3 apex = mv + P.lvLengthMm * u;
    const double lvSemiU = 0.56 * P.lvLengthMm;
    const Vec3 lvC = apex - lvSemiU * u;
    Mat3 heartAxes;
    heartAxes.col(0) = v;
    heartAxes.col(1) = w;
    heartAxes.col(2) = u;

    // --- Aortic valve anterior-superior (and rightward) of the mitral valve.
    const double beta = degToRad(U(-56, -44));
    const Vec3 avDir = (std::cos(beta) * v + std::sin(beta) * w).normalized();
    const Vec3 av = mv + U(22, 27) * avDir - 4.0 * u;
    const Vec3 rootAxis = (-std::cos(degToRad(50)) * u + std::sin(degToRad(50)) * avDir).normalized();
    P.aorticAnnulusRadiusMm = U(10.0, 13.0);
    P.aorticSinusRadiusMm = P.aorticAnnulusRadiusMm + U(3.5, 5.5);
    P.ascendingAortaRadiusMm = U(11.5, 16.5);
    P.descendingAortaRadiusMm = U(10.0, 14.0);

    // --- Right heart.
    const Vec3 tv = mv + 0.08 * P.lvLengthMm * u + U(33, 38) * v - 4.0 * w;
    const Vec3 tvNormal = (rotationAboutDeg(w, -10) * u).normalized();
    P.mitralRadiusMm = U(14.0, 17.5);
    P.tricuspidRadiusMm = U(15.0, 19.0);
    const Vec3 rvC = mv + 0.38 * P.lvLengthMm * u + U(36, 40) * v - 10.0 * w;
    const Vec3 rvR(U(18, 22), U(26, 31), 0.43 * P.lvLengthMm);
    const Vec3 raC = tv - 18.0 * tvNormal + 12.0 * v;
    const Vec3 raR(U(19, 23), U(18, 22), U(21, 25));
    const Vec3 pv = av + Vec3(-16, 14, 10) + 4.0 * avDir;  // pulmonary valve, anterior-left-superior

    // --- Lungs first, then the mediastinum carved out of them as soft tissue.
    paint.ellipsoid(Vec3(U(82, 90), 0, 0), Mat3::Identity(), Vec3(58, 82, 140), kLungRight);
    paint.ellipsoid(Vec3(U(-95, -88), -5, 0), Mat3::Identity(), Vec3(52, 78, 140), kLungLeft);
    paint.cylinderZ(-8, -22, 48, 42, kSoftTissue);  // posterior mediastinum
    paint.ellipsoid(lvC + 8.0 * v - 8.0 * w, heartAxes, Vec3(60, 58, 72), kSoftTissue);  // heart + pericardial fat
    paint.ellipsoid(laC + Vec3(0, 10, 25), Mat3::Identity(), Vec3(52, 45, 50), kSoftTissue);  // great vessels
    paint.cylinderZ(0, U(-55, -50), 17, 15, kSpine);  // vertebral bodies

    // --- Descending aorta and arch (painted before the heart, which sits in front of it).
    const Vec3 p2 = av + 25.0 * rootAxis;
    const Vec3 p3 = p2 + 30.0 * Vec3(0.15, 0.1, 1.0).normalized();
    const Vec3 arch(p3.x() - 25, p3.y() - 10, p3.z() + 16);
    const Vec3 d1(oesLa.x() - U(24, 28), oesLa.y() - U(10, 14), p3.z() + 4);
    std::vector<Vec3> aoCtrl = {av - 2.0 * rootAxis, av + 12.0 * rootAxis, p2, p3, arch, d1,
                                Vec3(oesLa.x() - 26, oesLa.y() - 13, zLa + 10),
                                Vec3(oesLa.x() - 24, oesLa.y() - 16, zLa - 40),
                                Vec3(oesLa.x() - 16, oesLa.y() - 21, zLa - 85), Vec3(oesLa.x() - 8, oesLa.y() - 22, -126)};
    const double ra = P.ascendingAortaRadiusMm, rd = P.descendingAortaRadiusMm;
    std::vector<double> aoCtrlR = {P.aorticAnnulusRadiusMm, P.aorticSinusRadiusMm, ra * 0.95, ra, ra * 0.9, rd, rd, rd, rd * 0.95, rd * 0.9};
    std::vector<Vec3> aoPts;
    std::vector<double> aoR;
    smoothCurve(aoCtrl, aoCtrlR, 2.0, aoPts, aoR);

    // --- Superior / inferior vena cava into the RA.
    const Vec3 raTop = raC + Vec3(0, 0, raR.z() * 0.8);
    const Vec3 raBottom = raC - Vec3(0, 0, raR.z() * 0.8);
    const double cavaR = U(8, 10);

    // --- Pulmonary artery from the RVOT.
    const Vec3 paBif = pv + Vec3(-8, -20, 34);
    std::vector<Vec3> paPts, lpaPts, rpaPts;
    std::vector<double> paR, lpaR, rpaR;
    const double pr = U(11, 14);
    smoothCurve({pv, pv + Vec3(-5, -6, 18), paBif}, {pr, pr, pr}, 2.0, paPts, paR);
    smoothCurve({paBif, paBif + Vec3(-22, -14, -2), paBif + Vec3(-38, -24, -8)}, {pr * 0.8, pr * 0.75, pr * 0.7}, 2.0, lpaPts, lpaR);
    smoothCurve({paBif, paBif + Vec3(20, -8, -4), Vec3(laC.x() + 40, laC.y() - 5, paBif.z() - 10)}, {pr * 0.8, pr * 0.75, pr * 0.7}, 2.0, rpaPts, rpaR);

    // --- Left atrial appendage off the LA's anterolateral wall, beside the PA and LV free wall.
    const Vec3 laaOutward = Vec3(-0.75, 0.55, 0.40).normalized();
    const Vec3 laaOrifice = laC + ellipsoidRadiusAlong(laAxes, laR, laaOutward) * laaOutward;
    P.laaLengthMm = U(25, 42);
    P.laaBendDeg = U(10, 100);   // windsock (straight) ... chicken wing (sharply bent)
    P.laaBaseRadiusMm = U(8, 11.5);
    const Vec3 laaD1 = (laaOutward + 0.7 * Vec3::UnitY()).normalized();
    const Vec3 bendAxis = laaD1.cross(-Vec3::UnitZ()).normalized();
    const Vec3 laaD2 = rotationAboutDeg(bendAxis, P.laaBendDeg) * laaD1;
    const Vec3 laaMid = laaOrifice + 0.5 * P.laaLengthMm * laaD1;
    const Vec3 laaTip = laaMid + 0.5 * P.laaLengthMm * laaD2;
    std::vector<Vec3> laaPts;
    std::vector<double> laaR;
    smoothCurve({laaOrifice - 4.0 * laaOutward, laaOrifice, laaMid, laaTip},
                {P.laaBaseRadiusMm, P.laaBaseRadiusMm, P.laaBaseRadiusMm * 0.75, 3.5}, 1.5, laaPts, laaR);
    const uint8_t laaLabel = m_config.labelAppendage ? kAtrialAppendageLeft : kAtriumLeft;

    // Walls (tissue) first, cavities after: a later cavity carves its neighbour's wall,
    // leaving the septa as tissue.
    paint.tube(aoPts, aoR, kHeartWall, 2.0);
    paint.tube(aoPts, aoR, kAorta);
    paint.capsule(raTop, raTop + Vec3(6, -4, 80), cavaR + 1.5, cavaR + 1.5, kHeartWall);
    paint.capsule(raTop, raTop + Vec3(6, -4, 80), cavaR, cavaR, kSuperiorVenaCava);
    paint.capsule(raBottom, raBottom + Vec3(-4, -6, -90), cavaR + 2.5, cavaR + 2.5, kHeartWall);
    paint.capsule(raBottom, raBottom + Vec3(-4, -6, -90), cavaR + 1, cavaR + 1, kInferiorVenaCava);

    paint.ellipsoid(rvC, heartAxes, rvR + Vec3::Constant(4.0), kHeartWall);
    paint.ellipsoid(rvC, heartAxes, rvR, kVentricleRight);
    paint.capsule(rvC - 0.2 * P.lvLengthMm * u, pv, 16.0, 15.0, kHeartWall);  // RVOT
    paint.capsule(rvC - 0.2 * P.lvLengthMm * u, pv, 12.5, 12.0, kVentricleRight);
    paint.ellipsoid(raC, heartAxes, raR + Vec3::Constant(atrialWall), kHeartWall);
    paint.ellipsoid(raC, heartAxes, raR, kAtriumRight);
    paint.tube(laaPts, laaR, kHeartWall, 1.5);
    paint.ellipsoid(laC, laAxes, laR + Vec3::Constant(atrialWall), kHeartWall);
    paint.ellipsoid(laC, laAxes, laR, kAtriumLeft);
    paint.tube(laaPts, laaR, laaLabel);

    // LV: myocardium shell clipped at the base, cavity inside; the LVOT joins the aortic root.
    const Vec3 lvR(P.lvCavityRadiusMm, P.lvCavityRadiusMm, lvSemiU);
    paint.ellipsoid(lvC, heartAxes, lvR + Vec3(P.lvWallMm, P.lvWallMm, 0.8 * P.lvWallMm), kMyocardium, mv - 2.0 * u, u);
    paint.ellipsoid(lvC, heartAxes, lvR, kVentricleLeft, mv - 2.0 * u, u);
    const Vec3 lvotPt = av - 10.0 * rootAxis;
    paint.capsule(lvotPt - 12.0 * rootAxis, av, P.aorticAnnulusRadiusMm - 1.0, P.aorticAnnulusRadiusMm, kVentricleLeft);
    // The aortic root over the LVOT end, then the PA (in front of the LA and LAA).
    paint.capsule(av, av + 12.0 * rootAxis, P.aorticAnnulusRadiusMm, P.aorticSinusRadiusMm, kAorta);
    paint.tube(paPts, paR, kHeartWall, 1.5);
    paint.tube(lpaPts, lpaR, kHeartWall, 1.5);
    paint.tube(rpaPts, rpaR, kHeartWall, 1.5);
    paint.tube(paPts, paR, kPulmonaryArtery);
    paint.tube(lpaPts, lpaR, kPulmonaryArtery);
    paint.tube(rpaPts, rpaR, kPulmonaryArtery);

    // --- Valves (diastole: atrioventricular valves open, aortic valve closed).
    auto openValve = [&](const Vec3& c, const Vec3& n, double radius, uint8_t label) {
        const Mat3 f = frameFromAxis(n);
        const double leaflet = 0.85 * radius, thick = 1.6;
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
    openValve(mv, mvNormal, P.mitralRadiusMm, kValveMitral);
    openValve(tv, tvNormal, P.tricuspidRadiusMm, kValveTricuspid);
    {
        const Mat3 f = frameFromAxis(rootAxis);
        const double r = P.aorticAnnulusRadiusMm;
        const double phase = U(0, 120);
        const Vec3 ext = Vec3::Constant(r + 4);
        paint.paint(av - ext, av + ext, kValveAortic, [&](const Vec3& p) {
            const Vec3 q = f.transpose() * (p - av);
            const double rho = std::hypot(q.x(), q.y());
            if (std::hypot(rho - r, q.z()) <= 2.2) return true;  // annulus
            // Closed cusps: three coaptation lines meeting in the centre, curving towards the aorta.
            const double hz = q.z() - 3.0 * (1.0 - std::min(rho / r, 1.0));
            if (rho > r || std::abs(hz) > 2.5) return false;
            for (int k = 0; k < 3; ++k) {
                const double a = degToRad(phase + 120.0 * k);
                const double along = q.x() * std::cos(a) + q.y() * std::sin(a);
                const double across = -q.x() * std::sin(a) + q.y() * std::cos(a);
                if (along >= 0 && std::abs(across) <= 1.1) return true;
            }
            return false;
        });
    }

    // --- Oesophagus last: nothing overlaps it.
    paint.tube(oesPts, oesR, kEsophagus);

    Landmarks& L = out.landmarks;
    L.lvApex = apex;
    L.mitralCentre = mv;
    L.mitralNormal = mvNormal;
    L.tricuspidCentre = tv;
    L.aorticValveCentre = av;
    L.aorticRootAxis = rootAxis;
    L.lvot = lvotPt;
    L.laaOrifice = laaOrifice;
    L.laaTip = laaTip;
    L.laCentre = laC;
    L.rvCentre = rvC;
    return out;
}

} // namespace teesim::anatomy
