#pragma once
// Helpers shared by the test executables.

#include "common/error.h"

#include <functional>
#include <string>

namespace teesim::testing {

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
