#pragma once
// The Contrastive RL agent (Amadou et al., MICCAI 2024; Eysenbach et al. 2022): critic
// f(o, a, g) = <phi(o, a), psi(g)> / temperature with normalised psi, InfoNCE over the N x N
// batch matrix, optional K^2-augmented logits, and a tanh-Gaussian actor maximising f with
// automatic entropy tuning. The header is free of libtorch (pimpl): the app and UI include it.

#include "common/json_util.h"
#include "env/policy_reading.h"
#include "rl/agent.h"
#include "rl/crl_config.h"

#include <array>
#include <cstdint>
#include <map>
#include <memory>
#include <string>
#include <utility>
#include <vector>

namespace teesim::rl {

class CrlAgent : public Agent {
public:
    // device: "cpu" or "cuda" (throws teesim::Error when CUDA is unavailable).
    CrlAgent(CrlConfig config, const std::string& device = "cpu", uint64_t seed = 0);
    ~CrlAgent() override;
    CrlAgent(const CrlAgent&) = delete;
    CrlAgent& operator=(const CrlAgent&) = delete;

    // One critic + actor + temperature update on a batch sampled by the replay buffer.
    Metrics update(const CrlBatch& batch) override;

    // The critic's loss on a batch and the gradient of every critic parameter (flattened in
    // optimiser order), without a step. `reference` computes it with the previous
    // implementation of the critic pass; both draw the same random shifts from the agent's
    // generator (reseed between the two calls to compare them).
    std::pair<double, std::vector<float>> criticLossAndGradients(const CrlBatch& batch, bool reference);
    // update() with the previous implementation of the critic pass (benchmarks compare both).
    void useReferenceCriticPass(bool reference);

    // The policy's action for an observation and a goal image (observationSize^2 bytes each).
    std::array<float, 5> act(const uint8_t* observation, const uint8_t* goal, bool deterministic = true) override;
    std::vector<std::array<float, 5>> actBatch(const std::vector<const uint8_t*>& observations,
                                               const std::vector<const uint8_t*>& goals, bool deterministic) override;
    // Critic-guided action selection (an inference-time option, not the seed's policy): the
    // candidate with the highest critic score among holding still and single-DOF moves of
    // +-1/4, +-1/2 and +-1.
    std::array<float, 5> actBySearch(const uint8_t* observation, const uint8_t* goal);
    // actBySearch for several observations and goals at once (the evaluator's lockstep episodes).
    std::vector<std::array<float, 5>> actBySearchBatch(const std::vector<const uint8_t*>& observations,
                                                       const std::vector<const uint8_t*>& goals);
    // The trainer's guidance: actBySearch's move (search) or the deterministic actor's, in
    // action units, and the goal score: the critic's best score over the search's candidates
    // (higher: the critic expects the goal sooner from here), what the confidence meter
    // calibrates (eval/goal_confidence.h).
    // Beside it, what the trainer's "unsure" and hold-still rules read (eval/trainer_guidance.h):
    // the critic's scores of holding still, of the actor's action and their mean over the
    // search's candidates, all in the goal score's units.
    using Guidance = env::PolicyReading;
    Guidance guide(const uint8_t* observation, const uint8_t* goal, bool search);
    // Hybrid guidance: the search's move where the goal score is at least nearScore (the
    // goal is near: the search's short single-DOF moves end closer there), else the actor's
    // action (the long manoeuvres, which one step's critic score does not see the end of).
    Guidance guideHybrid(const uint8_t* observation, const uint8_t* goal, double nearScore);
    // guideHybrid's actions for several observations and goals at once.
    std::vector<std::array<float, 5>> actHybridBatch(const std::vector<const uint8_t*>& observations,
                                                     const std::vector<const uint8_t*>& goals, double nearScore);
    // The critic's score f(o, a, g) for one action (higher: the action leads towards g).
    double score(const uint8_t* observation, const std::array<float, 5>& action, const uint8_t* goal);

    // Whole learner state (networks, optimisers, update counter) or the inference model only.
    // Both atomic. `extra` is stored in the header (action scaling, step counters, ...).
    void saveCheckpoint(const std::string& path, const Json& extra = {}) const override;
    void saveModel(const std::string& path, const Json& extra = {}) const override;
    // Loads weights (and, for a checkpoint unless weightsOnly, optimisers, update counter and
    // RNG) into this agent; throws teesim::Error for a foreign, truncated or mismatched
    // file. Returns the header's extra. Fine-tuning (--init) loads weights only.
    Json load(const std::string& path, bool weightsOnly = false) override;
    // Reads only the header of a model or checkpoint file (validating it).
    static Json readHeader(const std::string& path);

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
CrlBatch syntheticBatch(const CrlConfig& config, uint64_t seed);

// Updates per second of a CRL agent on synthetic batches (after two warm-up updates), with
// the FLOPs of an update and the GEMM roofline measured on the same threads.
LearnerBenchFigures benchmarkLearner(const CrlConfig& config, int threads, double seconds, bool reference = false);
// FLOPs of one CRL update (forward and backward of every matrix product; elementwise ops,
// the optimiser and the loss's softmax not counted), from the layer shapes.
double updateFlops(const CrlConfig& config);
// GFLOP/s of torch::mm on the encoder's largest GEMM shape with `threads` intra-op threads:
// the faster of one product on all threads and one single-threaded product per thread.
double measureGemmPeakGflops(const CrlConfig& config, int threads, double seconds);
// A per-op table (self and total ms per update, calls) from libtorch's autograd profiler.
std::string profileLearner(const CrlConfig& config, int threads, int updates);

} // namespace teesim::rl
