#pragma once
// A fast non-cryptographic digest (64-bit FNV-1a) for telling files and records apart, e.g.
// whether a journal was written for the same episodes and model files.

#include <cstddef>
#include <cstdint>
#include <cstdio>
#include <string>

namespace teesim {

class Digest {
public:
    Digest& add(const void* data, size_t n) {
        for (size_t i = 0; i < n; ++i) m_h = (m_h ^ static_cast<const unsigned char*>(data)[i]) * 1099511628211ull;
        return *this;
    }
    // The string's bytes and its end, so that ("ab", "c") and ("a", "bc") differ.
    Digest& add(const std::string& s) { return add(s.c_str(), s.size() + 1); }
    std::string hex() const {
        char out[17];
        std::snprintf(out, sizeof out, "%016llx", static_cast<unsigned long long>(m_h));
        return out;
    }

private:
    uint64_t m_h = 1469598103934665603ull;
};

} // namespace teesim
