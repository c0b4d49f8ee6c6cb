#pragma once
// A small, portable random generator: the same seed gives the same numbers on every
// platform and standard library (std:: distributions do not promise that), which is what
// "same seed, same patient, bit for bit" needs.

#include <cmath>
#include <cstdint>

namespace teesim {

class Rng {
public:
    explicit Rng(uint64_t seed = 0) { reseed(seed); }

    void reseed(uint64_t seed) {
        uint64_t x = seed;
        for (auto& s : m_state) s = splitMix(x);
        m_hasSpare = false;
    }

    // xoshiro256** step.
    uint64_t nextU64() {
        const uint64_t result = rotl(m_state[1] * 5, 7) * 9;
        const uint64_t t = m_state[1] << 17;
        m_state[2] ^= m_state[0];
        m_state[3] ^= m_state[1];
        m_state[1] ^= m_state[2];
        m_state[0] ^= m_state[3];
        m_state[2] ^= t;
        m_state[3] = rotl(m_state[3], 45);
        return result;
    }

    // Uniform in [0, 1).
    double uniform() { return static_cast<double>(nextU64() >> 11) * 0x1.0p-53; }
    double uniform(double lo, double hi) { return lo + (hi - lo) * uniform(); }
    // Uniform integer in [0, n).
    uint64_t below(uint64_t n) { return n == 0 ? 0 : nextU64() % n; }

    // Standard normal (Marsaglia polar method; portable).
    double normal() {
        if (m_hasSpare) {
            m_hasSpare = false;
            return m_spare;
        }
        double u, v, s;
        do {
            u = uniform(-1.0, 1.0);
            v = uniform(-1.0, 1.0);
            s = u * u + v * v;
        } while (s >= 1.0 || s == 0.0);
        const double f = std::sqrt(-2.0 * std::log(s) / s);
        m_spare = v * f;
        m_hasSpare = true;
        return u * f;
    }
    double normal(double mean, double stddev) { return mean + stddev * normal(); }

    // A derived, independent generator (for sub-tasks that must not shift the main stream).
    Rng fork(uint64_t salt) { return Rng(nextU64() ^ (salt * 0x9E3779B97F4A7C15ull)); }

    // Full state, for checkpoints.
    struct State {
        uint64_t s[4];
        double spare;
        bool hasSpare;
    };
    State state() const { return {{m_state[0], m_state[1], m_state[2], m_state[3]}, m_spare, m_hasSpare}; }
    void setState(const State& st) {
        for (int i = 0; i < 4; ++i) m_state[i] = st.s[i];
        m_spare = st.spare;
        m_hasSpare = st.hasSpare;
    }

private:
    static uint64_t rotl(uint64_t x, int k) { return (x << k) | (x >> (64 - k)); }
    static uint64_t splitMix(uint64_t& x) {
        uint64_t z = (x += 0x9E3779B97F4A7C15ull);
        z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9ull;
        z = (z ^ (z >> 27)) * 0x94D049BB133111EBull;
        return z ^ (z >> 31);
    }

    uint64_t m_state[4]{};
    double m_spare = 0.0;
    bool m_hasSpare = false;
};

// A stateless hash of integers to [0,1): used for noise fields anchored in patient space.
inline uint32_t hash3(int32_t x, int32_t y, int32_t z, uint32_t seed) {
    uint32_t h = seed * 0x27d4eb2du;
    h ^= static_cast<uint32_t>(x) * 0x85ebca6bu;
    h = (h << 13) | (h >> 19);
    h ^= static_cast<uint32_t>(y) * 0xc2b2ae35u;
    h = (h << 17) | (h >> 15);
    h ^= static_cast<uint32_t>(z) * 0x165667b1u;
    h ^= h >> 16;
    h *= 0x7feb352du;
    h ^= h >> 15;
    h *= 0x846ca68bu;
    h ^= h >> 16;
    return h;
}

} // namespace teesim
