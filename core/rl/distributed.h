#pragma once
// Data-parallel training over processes and machines with libtorch's c10d: a TCPStore
// rendezvous at the master (rank 0) and a Gloo process group. Each rank trains on its own
// environments, replay buffer and patient shard; the agents start from rank 0's weights and
// average their gradients after every backward (one flattened allreduce per optimiser), so
// every rank holds the same weights. Free of libtorch (the app includes it).

#include <cstdint>
#include <memory>
#include <string>
#include <vector>

namespace teesim::rl {

struct DistConfig {
    int worldSize = 1;                   // processes in the run (1: no distribution)
    int rank = 0;                        // this process, 0..worldSize-1; rank 0 is the master
    std::string masterAddr = "127.0.0.1";// host of rank 0's TCPStore
    int masterPort = 29500;              // its port; 0: a port the system picks (needs portFile)
    // --master-port-file: rank 0 writes the port it listens on there (atomically, once it
    // listens); with masterPort 0 the other ranks wait for the file within the timeout and
    // read the port from it (a folder every rank sees). Rank 0 removes it when it leaves.
    std::string portFile;
    double timeoutS = 300.0;             // rendezvous and collective timeout (--dist-timeout)
    bool enabled() const { return worldSize > 1; }
    // Throws teesim::UsageError naming the bad option.
    void validate() const;
    // torchrun's variables WORLD_SIZE, RANK, MASTER_ADDR, MASTER_PORT (unset: the defaults).
    static DistConfig fromEnvironment();
};

class DataParallel;  // the process group (torch; rl/data_parallel.h)

// This process's membership in a data-parallel run. Construction is the rendezvous: it
// throws teesim::Error (with the rank, host and port named) when the master cannot be
// reached or its port is taken, when a rank does not join within the timeout (or, with a
// port file, rank 0 writes no port there within it), or when the ranks were started with
// different configs (`configHash` differs from rank 0's).
class Distributed {
public:
    Distributed(const DistConfig& config, const std::string& configHash);
    ~Distributed();
    int rank() const { return m_config.rank; }
    int worldSize() const { return m_config.worldSize; }
    // The configuration with the master's port as used: the one rank 0 listens on.
    const DistConfig& config() const { return m_config; }

    // Collective decisions of the trainer, taken on every rank at the same point: the
    // logical AND / OR of every rank's flag.
    bool allOf(bool flag);
    bool anyOf(bool flag);
    // Every rank reaches this point (checkpoint commits).
    void barrier(const std::string& what);
    // Rank 0's value, on every rank.
    int64_t broadcastValue(int64_t value);

    // Gradient averaging so far (all optimisers): bytes reduced, seconds in the allreduces.
    double gradientBytes() const;
    double gradientSeconds() const;

    std::shared_ptr<DataParallel> dataParallel() const { return m_dp; }

private:
    DistConfig m_config;
    std::shared_ptr<DataParallel> m_dp;
    int64_t m_broadcasts = 0;  // broadcastValue calls so far: each uses its own store key
    bool m_wrotePortFile = false;  // rank 0 wrote config().portFile (removed on leaving)
};

} // namespace teesim::rl
