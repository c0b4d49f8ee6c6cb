#include "common/atomic_file.h"

#include "common/error.h"

#include <cerrno>
#include <cstdio>
#include <cstring>
#include <fcntl.h>
#include <filesystem>
#include <signal.h>
#include <unistd.h>

namespace teesim {

std::string atomicTempPath(const std::string& path) {
    return path + ".tmp." + std::to_string(::getpid());
}

void commitAtomic(const std::string& tempPath, const std::string& path) {
    if (std::rename(tempPath.c_str(), path.c_str()) != 0) {
        const std::string why = std::strerror(errno);
        std::remove(tempPath.c_str());
        throw Error(path + ": cannot write (" + why + ")");
    }
}

static void writeAll(const std::string& path, const char* data, size_t size) {
    const std::string tmp = atomicTempPath(path);
    const int fd = ::open(tmp.c_str(), O_WRONLY | O_CREAT | O_TRUNC, 0644);
    if (fd < 0) throw Error(path + ": cannot write (" + std::strerror(errno) + ")");
    size_t done = 0;
    while (done < size) {
        const ssize_t n = ::write(fd, data + done, size - done);
        if (n < 0) {
            if (errno == EINTR) continue;
            const std::string why = std::strerror(errno);
            ::close(fd);
            std::remove(tmp.c_str());
            throw Error(path + ": cannot write (" + why + ")");
        }
        done += static_cast<size_t>(n);
    }
    ::fsync(fd);
    ::close(fd);
    commitAtomic(tmp, path);
}

void writeFileAtomic(const std::string& path, const std::string& bytes) {
    writeAll(path, bytes.data(), bytes.size());
}

void writeFileAtomic(const std::string& path, const std::vector<unsigned char>& bytes) {
    writeAll(path, reinterpret_cast<const char*>(bytes.data()), bytes.size());
}

int removeStaleTempFiles(const std::string& dir) {
    namespace fs = std::filesystem;
    int removed = 0;
    std::error_code ec;
    for (const auto& e : fs::directory_iterator(dir, ec)) {
        const std::string name = e.path().filename().string();
        const auto at = name.rfind(".tmp.");
        if (at == std::string::npos || at + 5 >= name.size()) continue;
        const std::string pid = name.substr(at + 5);
        if (pid.find_first_not_of("0123456789") != std::string::npos || pid.size() > 9) continue;
        // Alive (or not ours to signal): its writer may still be at work.
        if (::kill(pid_t(std::stoi(pid)), 0) == 0 || errno != ESRCH) continue;
        removed += fs::remove(e.path(), ec) ? 1 : 0;
    }
    return removed;
}

} // namespace teesim
