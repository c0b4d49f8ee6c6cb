#pragma once
// The oesophagus centreline: a smooth polyline from superior to inferior parametrised by
// arc length (mm), with a rotation-minimising frame whose normal starts pointing anterior.

#include "common/geometry.h"

#include <vector>

namespace teesim::anatomy {

class Centreline {
public:
    Centreline() = default;
    // `points` ordered superior -> inferior (the direction of advance); lumen radius in mm.
    Centreline(std::vector<Vec3> points, double lumenRadiusMm);

    double lengthMm() const { return m_arcMm.empty() ? 0.0 : m_arcMm.back(); }
    double lumenRadiusMm() const { return m_lumenRadiusMm; }
    const std::vector<Vec3>& points() const { return m_points; }

    // Position at arc length s (clamped to [0, length]).
    Vec3 pointAt(double sMm) const;
    // Unit tangent (direction of advance) at s.
    Vec3 tangentAt(double sMm) const;
    // Unit normal of the rotation-minimising frame at s (anterior at the top, transported).
    Vec3 normalAt(double sMm) const;
    // Arc length of the centreline point closest to p.
    double closestArcLength(const Vec3& p) const;
    // The same, searching only arc lengths within windowMm of sHintMm (faster, local).
    double closestArcLength(const Vec3& p, double sHintMm, double windowMm) const;
    // Distance from p to the centreline.
    double distanceTo(const Vec3& p) const;

private:
    void locate(double sMm, size_t& seg, double& t) const;

    std::vector<Vec3> m_points;
    std::vector<double> m_arcMm;
    std::vector<Vec3> m_normals;  // one per point
    double m_lumenRadiusMm = 8.0;
};

} // namespace teesim::anatomy
