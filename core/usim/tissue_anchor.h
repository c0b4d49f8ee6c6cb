#pragma once
// Where the speckle of a moving heart comes from (docs/ARCHITECTURE.md §4): for a point of the
// patient at a cardiac phase, the end-diastolic point of tissue that moved there, so that the
// scatterers ride with the tissue and a point of myocardium keeps its speckle through the cycle.
// A regular grid over the heart's moving region holds each node's end-diastolic point; between
// nodes it is interpolated trilinearly, and outside the grid a point is its own.

#include "common/geometry.h"

#include <functional>
#include <vector>

namespace teesim::usim {

inline constexpr double kTissueAnchorSpacingMm = 3.0;

class TissueAnchor {
public:
    // The grid over the box [loMm, hiMm] at `spacingMm`, each node's end-diastolic point from
    // `edPointNear(point, guess)` (the motion's inverse at the phase, started from the guess:
    // the previous node's answer along a row).
    TissueAnchor(const Vec3& loMm, const Vec3& hiMm, double spacingMm, const std::function<Vec3(const Vec3&, const Vec3&)>& edPointNear);

    // The end-diastolic point of a point (itself outside the grid).
    void map(const float pointMm[3], float edMm[3]) const;
    bool covers(const float pointMm[3]) const;
    size_t memoryBytes() const { return m_ed.size() * sizeof(float); }

private:
    float m_origin[3] = {0, 0, 0};
    float m_inv = 1;  // nodes per mm
    int m_n[3] = {0, 0, 0};
    std::vector<float> m_ed;  // per node, x-fastest: the end-diastolic point (3 floats)
};

} // namespace teesim::usim
