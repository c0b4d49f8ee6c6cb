#pragma once
// Helpers shared by the test executables.

#include "common/error.h"

#include <QTemporaryDir>

#include <filesystem>
#include <functional>
#include <string>

namespace teesim::testing {

// How long a test waits for background work (a patient built, a frame rendered, a dialog
// shown) before it fails: only a hang guard, so long enough for a machine busy with other
// work (a 90 s wait for a TotalSegmentator import once needed 123 s). The ctest TIMEOUT
// bounds the whole test.
constexpr int kAsyncWaitMs = 600000;

// This test process's own temporary folder: a new folder with a unique name under the
// system's temporary folder (QTemporaryDir), removed with everything in it when the process
// ends normally. For the scratch files of a test's helpers; a test function that needs a
// folder only for itself takes a QTemporaryDir of its own.
inline const std::filesystem::path& processTempDir() {
    static const QTemporaryDir dir;
    static const std::filesystem::path path = [] {
        if (!dir.isValid()) throw Error("cannot create a temporary folder: " + dir.errorString().toStdString());
        return std::filesystem::path(dir.path().toStdString());
    }();
    return path;
}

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
