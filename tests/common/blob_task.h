#pragma once
// The small learning task of the rl tests: a point moves in the unit square, observations and
// goals are 32x32 images of a blob at its position, and actions 0-1 move it (the other three
// are ignored).

#include "rl/agent_config.h"
#include "probe/probe_state.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdint>
#include <string>
#include <vector>

namespace teesim::testing {

constexpr int kBlobSide = 32;
constexpr double kBlobStep = 0.08;  // largest move per step and axis (unit square)

inline void renderBlob(double x, double y, std::vector<uint8_t>& img) {
    img.resize(kBlobSide * kBlobSide);
    for (int r = 0; r < kBlobSide; ++r)
        for (int c = 0; c < kBlobSide; ++c) {
            const double dx = (c + 0.5) / kBlobSide - x, dy = (r + 0.5) / kBlobSide - y;
            img[size_t(r * kBlobSide + c)] = uint8_t(255.0 * std::exp(-(dx * dx + dy * dy) / (2 * 0.06 * 0.06)));
        }
}

inline void moveBlob(double& x, double& y, const std::array<float, probe::kDof>& a) {
    x = std::clamp(x + kBlobStep * std::clamp(double(a[0]), -1.0, 1.0), 0.0, 1.0);
    y = std::clamp(y + kBlobStep * std::clamp(double(a[1]), -1.0, 1.0), 0.0, 1.0);
}

// A small network for the blob images, fast learning rates, gamma 0.9.
inline rl::AgentConfig blobConfig(const std::string& preset) {
    rl::AgentConfig c = rl::AgentConfig::fromPreset(preset);
    c.observationSize = kBlobSide;
    c.batchSize = 64;
    c.encoderChannels = 8;
    c.featureDim = 64;
    c.hiddenDim = 128;
    c.gamma = 0.9;
    c.criticLr = 1e-3;
    c.actorLr = 1e-3;
    return c;
}

} // namespace teesim::testing
