#pragma once
// Helpers shared by the test executables.

#include "common/error.h"

#include <functional>
#include <string>

namespace teesim::testing {

// How long a test waits for background work (a patient built, a frame rendered, a dialog
// shown) before it fails: only a hang guard, so long enough for a machine busy with other
// work (a 90 s wait for a TotalSegmentator import once needed 123 s). The ctest TIMEOUT
// bounds the whole test.
constexpr int kAsyncWaitMs = 600000;

// The message of the teesim::Error that f throws, or "" when it throws none.
inline std::string errorOf(const std::function<void()>& f) {
    try {
        f();
    } catch (const Error& e) {
        return e.what();
    }
    return "";
}

} // namespace teesim::testing
