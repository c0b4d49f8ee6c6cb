#include "common/memory.h"

#include "common/error.h"

#include <fstream>
#include <sstream>

namespace teesim {

uint64_t availableMemoryBytes() {
    std::ifstream in("/proc/meminfo");
    std::string key;
    uint64_t kb = 0;
    std::string unit;
    while (in >> key >> kb >> unit)
        if (key == "MemAvailable:") return kb * 1024;
    return 0;
}

void requireMemory(const std::string& file, uint64_t bytes, const std::string& purpose) {
    const uint64_t available = availableMemoryBytes();
    if (available == 0 || bytes <= available) return;
    constexpr uint64_t kMiB = 1024 * 1024;
    throw Error(file + ": needs " + std::to_string(bytes / kMiB) + " MB " + purpose + ", only " + std::to_string(available / kMiB) +
                " MB of memory is available");
}

} // namespace teesim
