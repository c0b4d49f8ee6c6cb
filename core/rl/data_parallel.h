#pragma once
// The torch side of data-parallel training (internal to core/rl): the Gloo process group and
// the collectives the agents call on their tensors.

#include <torch/torch.h>

#include <condition_variable>
#include <functional>
#include <memory>
#include <mutex>
#include <thread>
#include <string>
#include <vector>

namespace c10d {
class ProcessGroupGloo;
class Store;
} // namespace c10d

namespace teesim::rl {

class DataParallel {
public:
    DataParallel(c10::intrusive_ptr<c10d::Store> store, c10::intrusive_ptr<c10d::ProcessGroupGloo> group, int rank,
                 int worldSize, double timeoutS);
    ~DataParallel();
    int rank() const { return m_rank; }
    int worldSize() const { return m_worldSize; }

    // Gradients of the optimiser's parameters <- their mean over the ranks: one flattened
    // allreduce (an undefined gradient counts as zeros and is defined afterwards).
    void averageGradients(torch::optim::Optimizer& optimizer);
    // Every tensor <- rank 0's values (parameters and buffers at the start of a run).
    void broadcast(const std::vector<torch::Tensor>& tensors);
    // Elementwise reduction of a small CPU tensor over the ranks (in place).
    void allreduce(torch::Tensor& t, bool max);
    void barrier(const std::string& what);
    c10d::Store& store() { return *m_store; }
    // Gradient averaging so far: bytes reduced and seconds spent in the allreduces.
    double gradientBytes() const { return m_gradientBytes; }
    double gradientSeconds() const { return m_gradientSeconds; }

private:
    // Runs one collective; a failure becomes a teesim::Error naming the rank(s) that stopped
    // (from their heartbeats in the store) and what was being done.
    void collective(const std::string& what, const std::function<void()>& op);
    c10::intrusive_ptr<c10d::Store> m_store;
    c10::intrusive_ptr<c10d::ProcessGroupGloo> m_group;
    int m_rank, m_worldSize;
    double m_timeoutS;
    // A thread that counts in the store while this process lives (names dead ranks).
    std::thread m_heartbeat;
    std::mutex m_heartbeatMutex;
    std::condition_variable m_heartbeatWake;
    bool m_stopHeartbeat = false;
    double m_gradientBytes = 0, m_gradientSeconds = 0;
};

} // namespace teesim::rl
