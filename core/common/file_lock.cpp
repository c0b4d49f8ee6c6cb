#include "common/file_lock.h"

#include "common/error.h"

#include <cerrno>
#include <cstring>
#include <string>

#include <fcntl.h>
#include <sys/file.h>
#include <unistd.h>

namespace teesim {

FileLock::FileLock(const std::string& path, const std::string& what) {
    m_fd = ::open(path.c_str(), O_RDWR | O_CREAT | O_CLOEXEC, 0644);
    if (m_fd < 0) throw Error(path + ": cannot open the lock file (" + std::strerror(errno) + ")");
    if (::flock(m_fd, LOCK_EX | LOCK_NB) != 0) {
        const int err = errno;
        char buf[32] = {};
        const ssize_t n = ::pread(m_fd, buf, sizeof buf - 1, 0);
        ::close(m_fd);
        m_fd = -1;
        if (err != EWOULDBLOCK) throw Error(path + ": cannot lock (" + std::strerror(err) + ")");
        std::string holder = n > 0 ? std::string(buf, size_t(n)) : std::string("unknown");
        while (!holder.empty() && (holder.back() == '\n' || holder.back() == ' ')) holder.pop_back();
        throw Error(what + " is in use by another process (pid " + holder + "); stop it or let it finish first");
    }
    const std::string pid = std::to_string(::getpid()) + "\n";
    if (::ftruncate(m_fd, 0) != 0 || ::pwrite(m_fd, pid.data(), pid.size(), 0) != ssize_t(pid.size())) {
        // The lock holds without the pid; only the message of a refused second holder loses it.
    }
}

FileLock::~FileLock() {
    if (m_fd >= 0) ::close(m_fd);  // releases the lock
}

} // namespace teesim
