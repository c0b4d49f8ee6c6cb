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

// A child blocked in the middle of writing `path`: the FIFO at its temporary path stays open
// for reading (so the child neither finishes nor fails its write) until this is destroyed,
// after the kill.
class MidWriteBlock {
public:
    MidWriteBlock() = default;
    MidWriteBlock(const MidWriteBlock&) = delete;
    MidWriteBlock& operator=(const MidWriteBlock&) = delete;
    ~MidWriteBlock() {
        if (m_fd >= 0) ::close(m_fd);
    }
    bool writing = false;
    std::string fifo;

private:
    friend bool blockChildMidWrite(QProcess&, const std::string&, MidWriteBlock&);
    int m_fd = -1;
};

// Lets the child write `path` into a FIFO at its temporary path, reads the first bytes of the
// write and leaves the child blocked in it; true (and block.writing) once it is there. Kill the child
// while `block` lives. The pipe holds one page (F_SETPIPE_SZ), so a write of more than 8 KB
// blocks; a smaller one would complete and rename its FIFO onto `path` (the tests check).
inline bool blockChildMidWrite(QProcess& child, const std::string& path, MidWriteBlock& block) {
    // atomicTempPath names the writer's pid last: this process's path, with the child's pid.
    const std::string mine = atomicTempPath(path), pid = std::to_string(::getpid());
    if (mine.size() < pid.size() || mine.compare(mine.size() - pid.size(), pid.size(), pid) != 0) return block.writing;
    block.fifo = mine.substr(0, mine.size() - pid.size()) + std::to_string(child.processId());
    if (::mkfifo(block.fifo.c_str(), 0644) != 0) return block.writing;
    block.m_fd = ::open(block.fifo.c_str(), O_RDONLY | O_NONBLOCK | O_CLOEXEC);
    if (block.m_fd < 0 || ::fcntl(block.m_fd, F_SETPIPE_SZ, 4096) < 0) return block.writing;
    child.write("go\n");
    child.waitForBytesWritten(10000);
    pollfd p{block.m_fd, POLLIN, 0};
    char head[4096];
    block.writing = ::poll(&p, 1, 60000) == 1 && ::read(block.m_fd, head, sizeof head) > 0;
    return block.writing;
}

} // namespace teesim::testing
