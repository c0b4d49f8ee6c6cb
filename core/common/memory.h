#pragma once
// Resource limits: what a reader is about to allocate, checked against the memory this
// machine has free before it allocates, so a file too large is refused with a message
// instead of exhausting the machine.

#include <cstdint>
#include <string>

namespace teesim {

// Memory available to a new allocation (MemAvailable of /proc/meminfo), in bytes; 0 when it
// cannot be read.
uint64_t availableMemoryBytes();
// Throws teesim::Error naming `file` when `bytes` exceed the available memory: "FILE: needs
// N MB <purpose>, only M MB of memory is available". Does nothing when it cannot be read.
void requireMemory(const std::string& file, uint64_t bytes, const std::string& purpose);

} // namespace teesim
