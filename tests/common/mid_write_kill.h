#pragma once
// Kills in the middle of an atomic write that do not depend on timing: before the child
// (started with its "wait for go" option) writes, the test puts a FIFO where the child's
// temporary file goes (atomicTempPath with the child's pid). The child's write then blocks
// once the pipe is full, and the test kills it after reading the first bytes.

#include "common/atomic_file.h"

#include <QProcess>

#include <fcntl.h>
#include <iostream>
#include <poll.h>
#include <string>
#include <sys/stat.h>
#include <unistd.h>

namespace teesim::testing {

// In the child: blocks until the test says "go" on standard input.
inline void waitForGo() {
    std::string go;
    std::getline(std::cin, go);
}

// Lets the child write `path` into a FIFO at its temporary path, reads the first bytes of the
// write and leaves the child blocked in it; true once the child is there. Kill it next. The
// pipe holds one page: the write must be larger than two (a smaller one would complete, and its
// FIFO be renamed onto `path`).
inline bool blockChildMidWrite(QProcess& child, const std::string& path) {
    // atomicTempPath names the writer's pid last: this process's path, with the child's pid.
    const std::string mine = atomicTempPath(path), pid = std::to_string(::getpid());
    if (mine.size() < pid.size() || mine.compare(mine.size() - pid.size(), pid.size(), pid) != 0) return false;
    const std::string fifo = mine.substr(0, mine.size() - pid.size()) + std::to_string(child.processId());
    if (::mkfifo(fifo.c_str(), 0644) != 0) return false;
    const int fd = ::open(fifo.c_str(), O_RDONLY | O_NONBLOCK);
    if (fd < 0) return false;
    ::fcntl(fd, F_SETPIPE_SZ, 4096);
    child.write("go\n");
    child.waitForBytesWritten(10000);
    pollfd p{fd, POLLIN, 0};
    char head[4096];
    const bool writing = ::poll(&p, 1, 60000) == 1 && ::read(fd, head, sizeof head) > 0;
    ::close(fd);  // the child's write now blocks or fails; it is killed either way
    return writing;
}

} // namespace teesim::testing
