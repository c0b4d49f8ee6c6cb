#pragma once
// An exclusive advisory lock on a file (flock) for an object's lifetime: two processes that
// would write the same files (two trainings of one run folder) cannot both hold it. The
// kernel releases it when the holder exits or is killed, so no lock outlives its process.

#include <string>

namespace teesim {

class FileLock {
public:
    // Locks `path` (created if missing; it then holds the holder's pid). Throws teesim::Error
    // naming `what` and the holder's pid when another holder has it.
    FileLock(const std::string& path, const std::string& what);
    ~FileLock();
    FileLock(const FileLock&) = delete;
    FileLock& operator=(const FileLock&) = delete;

private:
    int m_fd = -1;
};

} // namespace teesim
