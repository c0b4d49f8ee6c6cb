#pragma once
// The Contrastive RL agent (Amadou et al., MICCAI 2024; Eysenbach et al. 2022): critic
// f(o, a, g) = <phi(o, a), psi(g)> / temperature with normalised psi, InfoNCE over the N x N
// batch matrix, optional K^2-augmented logits, and a tanh-Gaussian actor maximising f with
// automatic entropy tuning: a learner (rl/agent.h) and a guidance policy (rl/policy.h). The
// header is free of libtorch (pimpl); the window needs only rl/policy.h.

#include "common/json_util.h"
#include "env/policy_reading.h"
#include "rl/agent.h"
#include "rl/agent_config.h"
#include "probe/probe_state.h"

#include <array>
#include <cstdint>
#include <map>
#include <memory>
#include <string>
#include <utility>
#include <vector>

namespace teesim::rl {

class CrlAgent : public Agent, public GuidancePolicy {
public:
    // device: "cpu" or "cuda" (throws teesim::Error when CUDA is unavailable).
    CrlAgent(AgentConfig config, const std::string& device = "cpu", uint64_t seed = 0);
    ~CrlAgent() override;
    CrlAgent(const CrlAgent&) = delete;
    CrlAgent& operator=(const CrlAgent&) = delete;

    // One critic + actor + temperature update on a batch sampled by the replay buffer.
    Metrics update(const ReplayBatch& batch) override;

    // The critic's loss on a batch and the gradient of every critic parameter (flattened in
    // optimiser order), without a step. `reference` computes it with the previous
    // implementation of the critic pass; both draw the same random shifts from the agent's
    // generator (reseed between the two calls to compare them).
    std::pair<double, std::vector<float>> criticLossAndGradients(const ReplayBatch& batch, bool reference);
    // update() with the previous implementation of the critic pass (benchmarks compare both).
    void useReferenceCriticPass(bool reference);

    // The policy's action for an observation and a goal image (observationSize^2 bytes each).
    std::array<float, probe::kDof> act(const uint8_t* observation, const uint8_t* goal, bool deterministic = true) override;
    std::vector<std::array<float, probe::kDof>> actBatch(const std::vector<const uint8_t*>& observations,
                                               const std::vector<const uint8_t*>& goals, bool deterministic) override;
    // GuidancePolicy (rl/policy.h): the critic search, the trainer's guidance and the critic's score.
    std::array<float, probe::kDof> actBySearch(const uint8_t* observation, const uint8_t* goal) override;
    std::vector<std::array<float, probe::kDof>> actBySearchBatch(const std::vector<const uint8_t*>& observations,
                                                       const std::vector<const uint8_t*>& goals) override;
    Guidance guide(const uint8_t* observation, const uint8_t* goal, bool search) override;
    Guidance guideHybrid(const uint8_t* observation, const uint8_t* goal, double nearScore) override;
    std::vector<std::array<float, probe::kDof>> actHybridBatch(const std::vector<const uint8_t*>& observations,
                                                     const std::vector<const uint8_t*>& goals, double nearScore) override;
    double score(const uint8_t* observation, const std::array<float, probe::kDof>& action, const uint8_t* goal) override;

    // Whole learner state (networks, optimisers, update counter) or the inference model only.
    // Both atomic. `extra` is stored in the header (action scaling, step counters, ...).
    void saveCheckpoint(const std::string& path, const Json& extra = {}) const override;
    void saveModel(const std::string& path, const Json& extra = {}) const override;
    // Loads weights (and, for a checkpoint unless weightsOnly, optimisers, update counter and
    // RNG) into this agent; throws teesim::Error for a foreign, truncated or mismatched
    // file. Returns the header's extra. Fine-tuning (--init) loads weights only.
    Json load(const ModelFile& file, bool weightsOnly = false) override;
    using Agent::load;

    int samplePatients() const override { return m_config.patientsPerBatch; }
    double sampleGamma() const override { return m_config.gamma; }
    bool goalConditioned() const override { return true; }
    // libtorch's intra-op threads for this process (= setTorchThreads).
    static void setThreads(int threads) { setTorchThreads(threads); }
    int64_t updates() const override;
    int64_t parameterCount() const override;
    void copyPolicyFrom(const Agent& other) override;
    void setLearningRateScale(double scale) override;
    void averageOf(const std::vector<const Agent*>& agents) override;
    void reseed(uint64_t seed) override;
    void synchroniseWeights() override;

    struct Impl;  // the libtorch state (opaque outside core/rl)

private:
    void write(const std::string& path, const Json& extra, bool checkpoint) const;
    std::unique_ptr<Impl> m_impl;
};

// A goal-conditioned model's agent (weights only: inference, or a model rewritten with a new
// header); loadGuidancePolicy (rl/policy.h) without the learner. Throws teesim::Error naming the
// file for a per-view baseline or a bad file.
std::shared_ptr<CrlAgent> loadCrlAgent(const ModelFile& file);

struct LearnerBenchFigures {
    double updatesPerSec = 0;
    int updates = 0;
    int64_t parameters = 0;
    double flopsPerUpdate = 0;   // forward + backward, counted from the layer shapes (0: not counted, resnet18)
    double achievedGflops = 0;   // flopsPerUpdate x updatesPerSec
    std::string gemmShape;       // the encoder's largest GEMM, "[M x K] x [K x N]"
    double gemmPeakGflops = 0;   // torch::mm of that shape on the same threads (measureGemmPeakGflops): the roofline
};
// A batch of uniform-noise images and random actions (benchmarks, tests).
ReplayBatch syntheticBatch(const AgentConfig& config, uint64_t seed);

// Updates per second of a CRL agent on synthetic batches (after two warm-up updates), with
// the FLOPs of an update and the GEMM roofline measured on the same threads.
LearnerBenchFigures benchmarkLearner(const AgentConfig& config, int threads, double seconds, bool reference = false);
// FLOPs of one CRL update (forward and backward of every matrix product; elementwise ops,
// the optimiser and the loss's softmax not counted), from the layer shapes.
double updateFlops(const AgentConfig& config);
// GFLOP/s of torch::mm on the encoder's largest GEMM shape with `threads` intra-op threads:
// the faster of one product on all threads and one single-threaded product per thread.
double measureGemmPeakGflops(const AgentConfig& config, int threads, double seconds);
// A per-op table (self and total ms per update, calls) from libtorch's autograd profiler.
std::string profileLearner(const AgentConfig& config, int threads, int updates);

} // namespace teesim::rl
