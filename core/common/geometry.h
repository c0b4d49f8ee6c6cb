#pragma once
// Geometry types. World frame: patient RAS, millimetres. Transforms are named aFromB.

#include <algorithm>
#include <cmath>

#include <Eigen/Core>
#include <Eigen/Geometry>

namespace teesim {

using Vec3 = Eigen::Vector3d;
using Vec3f = Eigen::Vector3f;
using Vec3i = Eigen::Vector3i;
using Mat3 = Eigen::Matrix3d;
using Isometry3 = Eigen::Isometry3d;

constexpr double kPi = 3.14159265358979323846;
inline double degToRad(double deg) { return deg * kPi / 180.0; }
inline double radToDeg(double rad) { return rad * 180.0 / kPi; }

// Rotation about a unit axis by an angle in degrees (right-handed).
inline Mat3 rotationAboutDeg(const Vec3& axis, double angleDeg) {
    return Eigen::AngleAxisd(degToRad(angleDeg), axis.normalized()).toRotationMatrix();
}

// Geodesic angle (deg) between two rotations: the angle of R1^T R2.
inline double geodesicAngleDeg(const Mat3& a, const Mat3& b) {
    const double c = std::clamp(((a.transpose() * b).trace() - 1.0) * 0.5, -1.0, 1.0);
    return radToDeg(std::acos(c));
}

// Any unit vector perpendicular to v.
inline Vec3 anyPerpendicular(const Vec3& v) {
    const Vec3 helper = std::abs(v.x()) < 0.9 ? Vec3::UnitX() : Vec3::UnitY();
    return v.cross(helper).normalized();
}

} // namespace teesim
