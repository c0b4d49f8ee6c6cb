#pragma once
// The reward of the per-view baselines (SAC, RL-TEE style), computed from the poses the
// replay buffer stores: the decrease of a normalised distance to the goal pose,
//   d(p, g) = |origin(p) - origin(g)| / 5 mm + angle(p, g) / 10 deg,   r_t = d(p_t, g) - d(p_t+1, g),
// i.e. the reached-goal thresholds are the units. RL-TEE (Li et al. 2023) rewards each step by
// whether it moved towards the target pose; its exact reward is not published in a form we
// can reproduce, so this dense distance-improvement reward stands in for it (a telescoping
// sum: an episode's return is its total progress to the goal).

#include "common/geometry.h"
#include "rl/replay_buffer.h"

namespace teesim::rl {

struct PoseDistanceUnits {
    double mm = 5.0;
    double deg = 10.0;
};

// pose: transducer origin xyz, then its 3x3 rotation row-major (kPoseDim floats).
inline double poseDistance(const float* a, const float* b, PoseDistanceUnits u = {}) {
    Vec3 d;
    Mat3 ra, rb;
    for (int i = 0; i < 3; ++i) d[i] = double(a[i]) - double(b[i]);
    for (int r = 0; r < 3; ++r)
        for (int c = 0; c < 3; ++c) ra(r, c) = a[3 + 3 * r + c], rb(r, c) = b[3 + 3 * r + c];
    return d.norm() / u.mm + geodesicAngleDeg(ra, rb) / u.deg;
}

inline double improvementReward(const float* pose, const float* next, const float* goal, PoseDistanceUnits u = {}) {
    return poseDistance(pose, goal, u) - poseDistance(next, goal, u);
}

} // namespace teesim::rl
