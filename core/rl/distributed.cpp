#include "rl/distributed.h"

#include "common/atomic_file.h"
#include "common/error.h"
#include "rl/data_parallel.h"

#include <torch/csrc/distributed/c10d/ProcessGroupGloo.hpp>
#include <torch/csrc/distributed/c10d/TCPStore.hpp>

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <fstream>
#include <sstream>
#include <thread>

namespace teesim::rl {

namespace {

std::chrono::milliseconds millis(double seconds) { return std::chrono::milliseconds(int64_t(seconds * 1000.0)); }

std::vector<uint8_t> bytesOf(const std::string& s) { return {s.begin(), s.end()}; }
std::string stringOf(const std::vector<uint8_t>& b) { return {b.begin(), b.end()}; }

bool isLoopback(const std::string& host) {
    return host == "localhost" || host == "::1" || host.rfind("127.", 0) == 0;
}

std::string heartbeatKey(int rank) { return "heartbeat/" + std::to_string(rank); }
constexpr std::chrono::milliseconds kHeartbeatPeriod(500);  // a live rank's heartbeat interval

long envLong(const char* name, long fallback, long lo, long hi) {
    const char* v = std::getenv(name);
    if (!v || !*v) return fallback;
    char* end = nullptr;
    const long x = std::strtol(v, &end, 10);
    if (*end || x < lo || x > hi)
        throw UsageError(std::string("environment variable ") + name + "='" + v + "' must be a whole number in " +
                         std::to_string(lo) + ".." + std::to_string(hi));
    return x;
}

// The port in a port file, 0 when the file is missing or holds no port (yet).
int portInFile(const std::string& file) {
    std::ifstream in(file);
    long port = 0;
    if (!(in >> port) || port < 1 || port > 65535) return 0;
    return int(port);
}

// Rank 0's port file, removed when it still names `port` (a later run may have replaced it).
void removePortFile(const std::string& file, int port) {
    if (portInFile(file) == port) std::remove(file.c_str());
}

std::string firstLine(const std::string& s) { return s.substr(0, s.find('\n')); }

} // namespace

void DistConfig::validate() const {
    if (worldSize < 1) throw UsageError("--world-size must be at least 1 (got " + std::to_string(worldSize) + ")");
    if (rank < 0 || rank >= worldSize)
        throw UsageError("--rank must be in 0.." + std::to_string(worldSize - 1) + " (got " + std::to_string(rank) + ")");
    if (masterAddr.empty()) throw UsageError("--master needs a host");
    if (masterPort < 0 || masterPort > 65535) throw UsageError("--master port must be in 0..65535");
    if (masterPort == 0 && portFile.empty())
        throw UsageError("--master HOST:0 (a port the system picks) needs --master-port-file FILE, where rank 0 writes the "
                         "port for the other ranks");
    if (!(timeoutS > 0 && timeoutS <= 86400)) throw UsageError("--dist-timeout must be in (0, 86400] seconds");
}

DistConfig DistConfig::fromEnvironment() {
    DistConfig c;
    c.worldSize = int(envLong("WORLD_SIZE", 1, -1000000, 1000000));
    c.rank = int(envLong("RANK", 0, -1000000, 1000000));
    if (const char* a = std::getenv("MASTER_ADDR"); a && *a) c.masterAddr = a;
    c.masterPort = int(envLong("MASTER_PORT", c.masterPort, 0, 65535));
    return c;
}

// ---- DataParallel ----------------------------------------------------------------------

DataParallel::DataParallel(c10::intrusive_ptr<c10d::Store> store, c10::intrusive_ptr<c10d::ProcessGroupGloo> group, int rank,
                           int worldSize, double timeoutS)
    : m_store(std::move(store)), m_group(std::move(group)), m_rank(rank), m_worldSize(worldSize), m_timeoutS(timeoutS) {
    m_heartbeat = std::thread([this] {
        int64_t count = 0;
        std::unique_lock<std::mutex> lock(m_heartbeatMutex);
        while (!m_stopHeartbeat) {
            lock.unlock();
            try {
                m_store->set(heartbeatKey(m_rank), bytesOf(std::to_string(++count)));
            } catch (const std::exception&) {
                // The master is gone; the next collective reports it.
            }
            lock.lock();
            m_heartbeatWake.wait_for(lock, kHeartbeatPeriod, [this] { return m_stopHeartbeat; });
        }
    });
}

DataParallel::~DataParallel() {
    {
        std::lock_guard<std::mutex> lock(m_heartbeatMutex);
        m_stopHeartbeat = true;
    }
    m_heartbeatWake.notify_all();
    m_heartbeat.join();
}

void DataParallel::collective(const std::string& what, const std::function<void()>& op) {
    try {
        op();
    } catch (const std::exception& e) {
        // Which ranks stopped: every live rank's heartbeat thread keeps counting while the
        // collectives are stuck; a killed rank's count stands still. No answer from the store
        // means the master itself is gone.
        std::string who;
        try {
            m_store->setTimeout(std::chrono::milliseconds(2000));
            auto counts = [&] {
                std::vector<std::string> c;
                for (int r = 0; r < m_worldSize; ++r) {
                    const auto key = heartbeatKey(r);
                    c.push_back(m_store->check({key}) ? stringOf(m_store->get(key)) : "");
                }
                return c;
            };
            const auto before = counts();
            std::this_thread::sleep_for(3 * kHeartbeatPeriod);
            const auto after = counts();
            for (int r = 0; r < m_worldSize; ++r)
                if (r != m_rank && before[size_t(r)] == after[size_t(r)]) who += (who.empty() ? "" : ", ") + std::to_string(r);
            who = who.empty() ? "another rank" : "rank " + who;
        } catch (const std::exception&) {
            who = "rank 0 (the master)";
        }
        std::string detail = e.what();
        detail = detail.substr(0, detail.find('\n'));
        throw Error("rank " + std::to_string(m_rank) + ": " + who + " stopped or became unreachable during " + what + " (" +
                    detail + ")");
    }
}

void DataParallel::averageGradients(torch::optim::Optimizer& optimizer) {
    std::vector<torch::Tensor> params;
    for (auto& group : optimizer.param_groups())
        for (auto& p : group.params()) params.push_back(p);
    std::vector<torch::Tensor> grads;
    for (auto& p : params) {
        if (!p.grad().defined()) p.mutable_grad() = torch::zeros_like(p);
        grads.push_back(p.grad().reshape({-1}));
    }
    // [total] one bucket: every parameter's gradient, in optimiser order.
    std::vector<torch::Tensor> bucket{torch::cat(grads).to(torch::kCPU)};
    const auto t0 = std::chrono::steady_clock::now();
    collective("gradient averaging", [&] { m_group->allreduce(bucket)->wait(); });
    m_gradientSeconds += std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    m_gradientBytes += double(bucket[0].numel()) * double(bucket[0].element_size());
    bucket[0].div_(double(m_worldSize));
    int64_t offset = 0;
    torch::NoGradGuard ng;
    for (auto& p : params) {
        const int64_t n = p.numel();
        p.grad().copy_(bucket[0].slice(0, offset, offset + n).view_as(p.grad()));
        offset += n;
    }
}

void DataParallel::broadcast(const std::vector<torch::Tensor>& tensors) {
    torch::NoGradGuard ng;
    std::vector<torch::Tensor> flat;
    for (const auto& t : tensors) flat.push_back(t.detach().to(torch::kCPU, torch::kFloat).reshape({-1}));
    std::vector<torch::Tensor> bucket{torch::cat(flat)};
    collective("the broadcast of rank 0's weights", [&] { m_group->broadcast(bucket)->wait(); });
    int64_t offset = 0;
    for (const auto& t : tensors) {
        const int64_t n = t.numel();
        auto target = t;
        target.copy_(bucket[0].slice(0, offset, offset + n).view(t.sizes()).to(t.dtype()));
        offset += n;
    }
}

void DataParallel::allreduce(torch::Tensor& t, bool max) {
    std::vector<torch::Tensor> v{t};
    c10d::AllreduceOptions o;
    o.reduceOp = max ? c10d::ReduceOp::MAX : c10d::ReduceOp::MIN;
    collective("a training-schedule decision", [&] { m_group->allreduce(v, o)->wait(); });
}

void DataParallel::barrier(const std::string& what) {
    // A barrier is an allreduce of one value: it fails like any collective when a rank stops.
    std::vector<torch::Tensor> v{torch::zeros({1})};
    collective(what, [&] { m_group->allreduce(v)->wait(); });
}

// ---- Distributed ------------------------------------------------------------------------

Distributed::Distributed(const DistConfig& config, const std::string& configHash) : m_config(config) {
    m_config.validate();
    const auto timeout = millis(m_config.timeoutS);
    const auto deadline = std::chrono::steady_clock::now() + timeout;
    const std::string me = "rank " + std::to_string(m_config.rank) + " of " + std::to_string(m_config.worldSize);
    const std::string within = " within " + std::to_string(int(m_config.timeoutS)) + " s";
    auto where = [this] { return m_config.masterAddr + ":" + std::to_string(m_config.masterPort); };
    auto connect = [&](int port, std::chrono::milliseconds t) {
        c10d::TCPStoreOptions o;
        o.port = uint16_t(port);
        o.isServer = m_config.rank == 0;
        o.numWorkers = size_t(m_config.worldSize);
        o.waitWorkers = false;  // joining is checked below, naming who is missing
        o.timeout = t;
        return c10::make_intrusive<c10d::TCPStore>(m_config.masterAddr, o);
    };
    c10::intrusive_ptr<c10d::TCPStore> store;
    if (m_config.rank != 0 && m_config.masterPort == 0) {
        // The port rank 0 writes once it listens. A file an earlier run left names a port no
        // one listens on: short connection attempts, reading the file again after each.
        for (;;) {
            const int port = portInFile(m_config.portFile);
            const auto left = std::chrono::duration_cast<std::chrono::milliseconds>(deadline - std::chrono::steady_clock::now());
            if (port) {
                try {
                    store = connect(port, std::clamp(left, std::chrono::milliseconds(100), std::chrono::milliseconds(2000)));
                    m_config.masterPort = port;
                    break;
                } catch (const std::exception& e) {
                    if (left.count() <= 0)
                        throw Error(me + ": cannot reach the master at " + m_config.masterAddr + ":" + std::to_string(port) +
                                    " (from " + m_config.portFile + ")" + within + ": " + firstLine(e.what()));
                }
            } else if (left.count() <= 0) {
                throw Error(me + ": rank 0 wrote no port to " + m_config.portFile + within +
                            " (is rank 0 running, and does this machine see that file?)");
            }
            std::this_thread::sleep_for(std::chrono::milliseconds(50));
        }
        store->setTimeout(timeout);
    } else {
        try {
            store = connect(m_config.masterPort, timeout);
        } catch (const std::exception& e) {
            if (m_config.rank == 0)
                throw Error(me + ": cannot listen on " + where() + " (is the port in use?): " + firstLine(e.what()));
            throw Error(me + ": cannot reach the master at " + where() + within + ": " + firstLine(e.what()));
        }
    }
    // Rank 0 removes its port file again if the rendezvous fails (and when it leaves the run).
    struct PortFileGuard {
        std::string file;
        int port = 0;
        ~PortFileGuard() {
            if (port) removePortFile(file, port);
        }
    } portFileGuard;
    if (m_config.rank == 0) {
        m_config.masterPort = store->getPort();
        if (!m_config.portFile.empty()) {
            writeFileAtomic(m_config.portFile, std::to_string(m_config.masterPort) + "\n");
            portFileGuard.file = m_config.portFile;
            portFileGuard.port = m_config.masterPort;
        }
    }
    try {
        store->set("config/" + std::to_string(m_config.rank), bytesOf(configHash));
        // Every rank waits for every other; on timeout, name the ranks that never came.
        std::vector<std::string> keys;
        for (int r = 0; r < m_config.worldSize; ++r) keys.push_back("config/" + std::to_string(r));
        while (!store->check(keys)) {
            if (std::chrono::steady_clock::now() > deadline) {
                std::string missing;
                for (int r = 0; r < m_config.worldSize; ++r)
                    if (!store->check({keys[size_t(r)]})) missing += (missing.empty() ? "" : ", ") + std::to_string(r);
                throw Error(me + ": rank " + missing + " did not join the run at " + where() + within);
            }
            std::this_thread::sleep_for(std::chrono::milliseconds(50));
        }
        const std::string master = stringOf(store->get("config/0"));
        if (master != configHash)
            throw Error(me + ": started with another configuration than rank 0 (config hash " + configHash + " vs " + master +
                        "): start every rank with the same options");
    } catch (const Error&) {
        throw;
    } catch (const std::exception& e) {
        std::string detail = e.what();
        throw Error(me + ": rendezvous at " + where() + " failed: " + detail.substr(0, detail.find('\n')));
    }
    try {
        auto options = c10d::ProcessGroupGloo::Options::create(timeout);
        options->devices.push_back(isLoopback(m_config.masterAddr) ? c10d::ProcessGroupGloo::createDeviceForHostname("127.0.0.1")
                                                                   : c10d::ProcessGroupGloo::createDefaultDevice());
        options->threads = 1;
        auto group = c10::make_intrusive<c10d::ProcessGroupGloo>(store, m_config.rank, m_config.worldSize, options);
        m_dp = std::make_shared<DataParallel>(store, group, m_config.rank, m_config.worldSize, m_config.timeoutS);
        m_wrotePortFile = portFileGuard.port != 0;
        portFileGuard.port = 0;
    } catch (const std::exception& e) {
        std::string detail = e.what();
        throw Error(me + ": could not connect to the other ranks (Gloo): " + detail.substr(0, detail.find('\n')));
    }
}

Distributed::~Distributed() {
    if (m_wrotePortFile) removePortFile(m_config.portFile, m_config.masterPort);
}

bool Distributed::allOf(bool flag) {
    auto t = torch::full({1}, flag ? 1.0f : 0.0f);
    m_dp->allreduce(t, false);
    return t.item<float>() > 0.5f;
}

bool Distributed::anyOf(bool flag) {
    auto t = torch::full({1}, flag ? 1.0f : 0.0f);
    m_dp->allreduce(t, true);
    return t.item<float>() > 0.5f;
}

void Distributed::barrier(const std::string& what) { m_dp->barrier(what); }

double Distributed::gradientBytes() const { return m_dp->gradientBytes(); }
double Distributed::gradientSeconds() const { return m_dp->gradientSeconds(); }

int64_t Distributed::broadcastValue(int64_t value) {
    // Through the store (exact for any 64-bit value); the barrier orders the reads after the write.
    const std::string key = "value/" + std::to_string(m_broadcasts++);
    if (m_config.rank == 0) m_dp->store().set(key, bytesOf(std::to_string(value)));
    barrier("a value broadcast");
    return std::stoll(stringOf(m_dp->store().get(key)));
}


} // namespace teesim::rl
