#include "anatomy/centreline.h"

#include "common/error.h"

#include <limits>

namespace teesim::anatomy {

Centreline::Centreline(std::vector<Vec3> points, double lumenRadiusMm)
    : m_points(std::move(points)), m_lumenRadiusMm(lumenRadiusMm) {
    TEE_CHECK_GE(m_points.size(), size_t(2));
    m_arcMm.resize(m_points.size(), 0.0);
    for (size_t i = 1; i < m_points.size(); ++i)
        m_arcMm[i] = m_arcMm[i - 1] + (m_points[i] - m_points[i - 1]).norm();
    TEE_CHECK_GT(m_arcMm.back(), 0.0);

    // Rotation-minimising frame by parallel transport (double reflection would be finer;
    // the centreline is smooth and densely sampled, so projection transport suffices).
    m_normals.resize(m_points.size());
    auto tangentOf = [&](size_t i) {
        const size_t a = i == 0 ? 0 : i - 1;
        const size_t b = i + 1 < m_points.size() ? i + 1 : i;
        return Vec3((m_points[b] - m_points[a]).normalized());
    };
    Vec3 t0 = tangentOf(0);
    Vec3 n = Vec3::UnitY() - t0 * t0.dot(Vec3::UnitY());  // anterior
    if (n.norm() < 1e-6) n = anyPerpendicular(t0);
    m_normals[0] = n.normalized();
    for (size_t i = 1; i < m_points.size(); ++i) {
        const Vec3 t = tangentOf(i);
        Vec3 ni = m_normals[i - 1] - t * t.dot(m_normals[i - 1]);
        if (ni.norm() < 1e-9) ni = anyPerpendicular(t);
        m_normals[i] = ni.normalized();
    }
}

void Centreline::locate(double sMm, size_t& seg, double& t) const {
    sMm = std::clamp(sMm, 0.0, lengthMm());
    auto it = std::upper_bound(m_arcMm.begin(), m_arcMm.end(), sMm);
    size_t i = it == m_arcMm.begin() ? 0 : static_cast<size_t>(it - m_arcMm.begin()) - 1;
    if (i >= m_points.size() - 1) i = m_points.size() - 2;
    seg = i;
    const double len = m_arcMm[i + 1] - m_arcMm[i];
    t = len > 0 ? (sMm - m_arcMm[i]) / len : 0.0;
}

Vec3 Centreline::pointAt(double sMm) const {
    size_t i;
    double t;
    locate(sMm, i, t);
    return (1 - t) * m_points[i] + t * m_points[i + 1];
}

Vec3 Centreline::tangentAt(double sMm) const {
    // Central difference over +-2 mm: smooth across polyline vertices.
    const double h = 2.0;
    const double a = std::clamp(sMm - h, 0.0, lengthMm());
    const double b = std::clamp(sMm + h, 0.0, lengthMm());
    return (pointAt(b) - pointAt(a)).normalized();
}

Vec3 Centreline::normalAt(double sMm) const {
    size_t i;
    double t;
    locate(sMm, i, t);
    const Vec3 n = (1 - t) * m_normals[i] + t * m_normals[i + 1];
    const Vec3 tan = tangentAt(sMm);
    return (n - tan * tan.dot(n)).normalized();
}

double Centreline::closestArcLength(const Vec3& p) const {
    return closestArcLength(p, 0.5 * lengthMm(), lengthMm());
}

double Centreline::closestArcLength(const Vec3& p, double sHintMm, double windowMm) const {
    double best = std::numeric_limits<double>::max();
    double bestS = 0.0;
    size_t first, last;
    double t;
    locate(sHintMm - windowMm, first, t);
    locate(sHintMm + windowMm, last, t);
    for (size_t i = first; i <= last && i + 1 < m_points.size(); ++i) {
        const Vec3 d = m_points[i + 1] - m_points[i];
        const double len2 = d.squaredNorm();
        const double t = len2 > 0 ? std::clamp((p - m_points[i]).dot(d) / len2, 0.0, 1.0) : 0.0;
        const double dist2 = (m_points[i] + t * d - p).squaredNorm();
        if (dist2 < best) {
            best = dist2;
            bestS = m_arcMm[i] + t * (m_arcMm[i + 1] - m_arcMm[i]);
        }
    }
    return bestS;
}

double Centreline::distanceTo(const Vec3& p) const {
    return (pointAt(closestArcLength(p)) - p).norm();
}

} // namespace teesim::anatomy
