#pragma once
// What every fuzz target shares: the input written to a file (the readers open paths, as the
// CLI and the trainer do), and the rule each reader is held to. A reader either accepts the
// input or refuses it with a teesim::Error whose message is one line naming the file; any
// other exception, a crash, a hang or a sanitizer report is a finding.

#include "common/error.h"

#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <exception>
#include <string>

namespace teesim::fuzz {

// Writes the input to `name` in this process's scratch folder (in /dev/shm when present) and
// returns the path.
std::string writeInput(const uint8_t* data, size_t size, const std::string& name);
// The scratch folder itself (created on first use).
std::string scratchDir();

// Runs `read` and holds its outcome to the rule above. `path` is the file the message must
// name ("" for readers of a stream).
template <class F>
void expectAcceptOrRefuse(const std::string& path, F&& read) {
    try {
        read();
    } catch (const Error& e) {
        const std::string m = e.what();
        if (m.empty() || m.find('\n') != std::string::npos || (!path.empty() && m.find(path) == std::string::npos)) {
            std::fprintf(stderr, "finding: the refusal does not name the file %s in one line: \"%s\"\n", path.c_str(), m.c_str());
            std::abort();
        }
    } catch (const std::exception& e) {
        std::fprintf(stderr, "finding: %s: an exception other than teesim::Error escaped the reader: %s\n", path.c_str(), e.what());
        std::abort();
    }
}

} // namespace teesim::fuzz
