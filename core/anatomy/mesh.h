#pragma once
// A triangle surface of one structure, extracted from the label volume.

#include "common/geometry.h"

#include <cstdint>
#include <vector>

namespace teesim::anatomy {

struct TriangleMesh {
    uint8_t label = 0;
    std::vector<Vec3f> verticesMm;            // world frame
    std::vector<Eigen::Vector3i> triangles;   // vertex indices, consistently wound
};

} // namespace teesim::anatomy
