#include "probe/kinematics.h"

#include "common/error.h"

#include <cmath>

namespace teesim::probe {

void KinematicsConfig::validate() const {
    if (!(tipLengthMm >= 5 && tipLengthMm <= 80)) throw Error("KinematicsConfig: field 'tipLengthMm' must be in [5, 80]");
    if (!(probeRadiusMm > 0 && probeRadiusMm < 15)) throw Error("KinematicsConfig: field 'probeRadiusMm' must be in (0, 15)");
    if (!(wallAllowanceMm >= 0 && wallAllowanceMm <= 10))
        throw Error("KinematicsConfig: field 'wallAllowanceMm' must be in [0, 10]");
    if (shaftSamples < 2) throw Error("KinematicsConfig: field 'shaftSamples' must be >= 2");
}

Kinematics::Kinematics(const anatomy::Centreline& centreline, KinematicsConfig config)
    : m_centreline(&centreline), m_config(config) {
    m_config.validate();
    TEE_CHECK_GT(centreline.lengthMm(), m_config.tipLengthMm + 2.0);
}

ProbeLimits Kinematics::limits() const {
    ProbeLimits l;
    l.advanceMinMm = 0.0;
    l.advanceMaxMm = m_centreline->lengthMm() - m_config.tipLengthMm - 1.0;
    return l;
}

double Kinematics::maxRadialOffsetMm() const { return m_centreline->lumenRadiusMm() + m_config.wallAllowanceMm; }

ProbePose Kinematics::forward(const ProbeState& input) const {
    const ProbeState s = limits().clamp(input);
    const anatomy::Centreline& c = *m_centreline;
    const double base = s.advanceMm;

    // Shaft frame at the base of the flexible tip: t along the centreline, a = transducer
    // face (anterior at zero rotation), l = a x t (patient's left at zero rotation).
    const Vec3 basePt = c.pointAt(base);
    const Vec3 t = c.tangentAt(base);
    const Vec3 a = rotationAboutDeg(t, s.rotationDeg) * c.normalAt(base);
    const Vec3 l = a.cross(t).normalized();

    // Constant-curvature bend towards the combined flexion direction.
    const Vec3 bend = s.anteflexDeg * a - s.lateralFlexDeg * l;
    const double thetaDeg = bend.norm();
    const double L = m_config.tipLengthMm;
    Vec3 tipEnd = basePt + L * t;
    Mat3 R = Mat3::Identity();
    std::vector<Vec3> arc;
    const int arcSamples = std::max(2, m_config.shaftSamples / 3);
    if (thetaDeg > 1e-6) {
        const Vec3 d = bend / thetaDeg;
        const Vec3 k = t.cross(d).normalized();
        const double theta = degToRad(thetaDeg);
        auto along = [&](double frac) {
            const double th = theta * frac;
            return Vec3(basePt + L * frac * ((std::sin(th) / th) * t + ((1 - std::cos(th)) / th) * d));
        };
        tipEnd = along(1.0);
        R = Eigen::AngleAxisd(theta, k).toRotationMatrix();
        for (int i = 1; i <= arcSamples; ++i) arc.push_back(along(double(i) / arcSamples));
    } else {
        for (int i = 1; i <= arcSamples; ++i) arc.push_back(basePt + L * double(i) / arcSamples * t);
    }
    const Vec3 tTip = R * t, aTip = R * a, lTip = R * l;

    // Transducer centre: on the face, a little behind the tip end.
    Vec3 centre = tipEnd - 6.0 * tTip + (m_config.probeRadiusMm - 1.0) * aTip;

    // Wall constraint: the tip cannot leave the (slightly distensible) oesophagus.
    ProbePose pose;
    const double sNear = c.closestArcLength(centre, base + L, 2.0 * L + 20.0);
    const Vec3 near = c.pointAt(sNear);
    const Vec3 radial = centre - near;
    const double rho = radial.norm();
    const double rhoMax = maxRadialOffsetMm();
    Vec3 push = Vec3::Zero();
    if (rho > rhoMax) {
        push = -(rho - rhoMax) * radial / rho;
        pose.pressedOnWall = true;
    }
    centre += push;
    tipEnd += push;

    pose.plane.originMm = centre;
    const double w = degToRad(s.omniplaneDeg);
    const Vec3 lateral = (std::cos(w) * lTip - std::sin(w) * tTip).normalized();
    pose.plane.rotation.col(0) = lateral;
    pose.plane.rotation.col(1) = aTip;
    pose.plane.rotation.col(2) = lateral.cross(aTip);

    pose.worldFromTip = Isometry3::Identity();
    pose.worldFromTip.linear().col(0) = lTip;
    pose.worldFromTip.linear().col(1) = aTip;
    pose.worldFromTip.linear().col(2) = tTip;
    pose.worldFromTip.translation() = tipEnd;
    pose.shaftBaseMm = basePt + push;

    // Display polyline: the shaft along the centreline (last 150 mm), then the bent tip
    // (shifted with the push, blended in along the arc).
    const int shaftN = m_config.shaftSamples - arcSamples;
    const double start = std::max(0.0, base - 150.0);
    for (int i = 0; i <= shaftN; ++i) pose.shaftMm.push_back(c.pointAt(start + (base - start) * double(i) / shaftN));
    for (int i = 0; i < int(arc.size()); ++i) pose.shaftMm.push_back(arc[i] + push * (double(i + 1) / arc.size()));
    return pose;
}

PoseError poseError(const ImagePlane& a, const ImagePlane& b) {
    return {(a.originMm - b.originMm).norm(), geodesicAngleDeg(a.rotation, b.rotation)};
}

} // namespace teesim::probe
