#pragma once
// A periodic 3D noise field for tissue speckle, anchored in patient (world) space so the
// speckle moves with the anatomy and not with the probe. Built once per process and
// shared by every Simulator (it does not depend on the patient).

#include <cstddef>
#include <cstdint>
#include <vector>

namespace teesim::usim {

class SpeckleField {
public:
    static constexpr int kSizeLog2 = 7;                 // 128 cells per axis (>= 4)
    static constexpr int kSize = 1 << kSizeLog2;
    static constexpr int kMask = kSize - 1;
    static constexpr float kGaussianScale = 1.0f / 32.0f; // int8 -> standard normal

    // The process-wide field (thread-safe lazy construction).
    static const SpeckleField& instance();

    // Cell value: low byte = int8 Gaussian amplitude noise (x kGaussianScale); bits 9..15 =
    // uniform density noise u7 in [0, 128) (a cell holds a scatterer when u7 < 128 * mu1);
    // bit 8 = the scatterer's sign (its phase: echoes of neighbouring scatterers interfere).
    uint16_t cell(int i, int j, int k) const { return m_cells[index(i, j, k)]; }
    // Storage index of cell (i, j, k), periodic. Cells are stored in 4x4x4 bricks (128 bytes)
    // so that a ray's consecutive samples mostly stay within a cache line or two.
    static uint32_t index(int i, int j, int k) {
        constexpr int B = kSizeLog2 - 2;  // log2 of bricks per axis
        const uint32_t x = static_cast<uint32_t>(i) & kMask, y = static_cast<uint32_t>(j) & kMask,
                       z = static_cast<uint32_t>(k) & kMask;
        const uint32_t brick = ((z >> 2) << (2 * B)) | ((y >> 2) << B) | (x >> 2);
        return (brick << 6) | ((z & 3u) << 4) | ((y & 3u) << 2) | (x & 3u);
    }
    const uint16_t* data() const { return m_cells.data(); }

private:
    SpeckleField();
    std::vector<uint16_t> m_cells; // [kSize^3], see index()
};

// A table of exponentially distributed (mean 1) noise values for the per-frame electronic
// noise: sampled at seed-dependent offsets instead of drawing fresh numbers per frame.
class NoiseTable {
public:
    static constexpr int kSizeLog2 = 16;
    static constexpr int kSize = 1 << kSizeLog2;
    static constexpr int kMask = kSize - 1;
    static const NoiseTable& instance();
    const float* data() const { return m_values.data(); }

private:
    NoiseTable();
    std::vector<float> m_values; // [kSize]
};

} // namespace teesim::usim
