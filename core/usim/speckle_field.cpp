#include "usim/speckle_field.h"

#include "common/rng.h"

#include <algorithm>
#include <cmath>

namespace teesim::usim {

SpeckleField::SpeckleField() : m_cells(static_cast<size_t>(kSize) * kSize * kSize) {
    // A fixed seed: the field is part of the simulator's definition, identical in every run.
    // Cells are i.i.d., so the storage order (bricks) does not change the statistics.
    Rng rng(0x5bec1e5eedull);
    for (auto& c : m_cells) {
        const double g = std::clamp(std::lround(rng.normal() / kGaussianScale), -127l, 127l);
        const auto gByte = static_cast<uint8_t>(static_cast<int8_t>(g));
        const auto uByte = static_cast<uint8_t>(rng.nextU64() >> 56);
        c = static_cast<uint16_t>(gByte | (uByte << 8));
    }
}

const SpeckleField& SpeckleField::instance() {
    static const SpeckleField field;
    return field;
}

NoiseTable::NoiseTable() : m_values(kSize) {
    Rng rng(0xe1ec7bull);
    for (auto& v : m_values) v = static_cast<float>(-std::log(1.0 - rng.uniform()));
}

const NoiseTable& NoiseTable::instance() {
    static const NoiseTable table;
    return table;
}

} // namespace teesim::usim
