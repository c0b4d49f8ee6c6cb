#pragma once
// The learner's interface every trainable navigation agent implements (CRL and the per-view
// baselines) beside what it does as a policy (rl/policy.h), so that one trainer, one evaluator
// and one model-file format serve them all. Free of libtorch.

#include "common/json_util.h"
#include "common/rng.h"
#include "rl/agent_config.h"
#include "rl/model_info.h"
#include "rl/policy.h"
#include "probe/probe_state.h"

#include <array>
#include <cstdint>
#include <map>
#include <memory>
#include <string>
#include <vector>

namespace teesim::rl {

struct ReplayBatch;
class DataParallel;

// Namespaced metrics of one update ("critic/loss", "critic/accuracy", "actor/loss", ...).
using Metrics = std::map<std::string, double>;

class Agent : public virtual Policy {
public:
    ~Agent() override = default;

    // One learner update on a batch sampled by the replay buffer with samplePatients() and
    // sampleGamma().
    virtual Metrics update(const ReplayBatch& batch) = 0;
    // An action of the initial random-exploration phase, in this agent's action space.
    virtual std::array<float, probe::kDof> randomAction(Rng& rng) const;

    // How the trainer samples this agent's batches: patients per batch (0 = uniform) and the
    // geometric goal offset (0 = the next observation, as the TD baselines need).
    virtual int samplePatients() const = 0;
    virtual double sampleGamma() const = 0;
    // Whole learner state (networks, optimisers, update counter, RNG) or the inference model
    // only. Atomic. `extra` goes into the header (action scaling, step counters, view, ...).
    virtual void saveCheckpoint(const std::string& path, const Json& extra = {}) const = 0;
    virtual void saveModel(const std::string& path, const Json& extra = {}) const = 0;
    // Loads weights (and, for a checkpoint unless weightsOnly, the learner state) into this
    // agent from a file read once; throws teesim::Error for a foreign, truncated or mismatched
    // file. Returns the header's extra.
    virtual Json load(const ModelFile& file, bool weightsOnly = false) = 0;
    Json load(const std::string& path, bool weightsOnly = false) { return load(ModelFile::read(path), weightsOnly); }

    // Asynchronous collection: actors act with a copy of the learner's policy, refreshed
    // from it between learner phases, with exploration noise drawn from a seed the trainer
    // sets (so a run stays reproducible). `other` must be the same kind of agent.
    virtual void copyPolicyFrom(const Agent& other) = 0;
    // Weight averaging: this agent's weights become the mean of `agents`' weights (each of
    // this agent's kind and config, e.g. checkpoints of one run).
    virtual void averageOf(const std::vector<const Agent*>& agents) = 0;
    virtual void reseed(uint64_t seed) = 0;
    // Learning-rate schedule: the critic's and the actor's (a Q learner's) learning rates become
    // the configured ones times `scale` (in (0, 1]); the entropy temperature's stays. Checkpoints
    // keep the rates in force.
    virtual void setLearningRateScale(double scale) = 0;

    virtual int64_t updates() const = 0;
    virtual int64_t parameterCount() const = 0;
    const AgentConfig& config() const override { return m_config; }

    // Data-parallel training (rl/distributed.h): with a process group set, every optimiser
    // step first averages its gradients over the ranks (one allreduce per optimiser), and
    // synchroniseWeights() gives every rank rank 0's parameters and buffers.
    void setDataParallel(std::shared_ptr<DataParallel> dp) { m_dp = std::move(dp); }
    virtual void synchroniseWeights() = 0;

protected:
    explicit Agent(AgentConfig config) : m_config(std::move(config)) {}
    AgentConfig m_config;
    std::shared_ptr<DataParallel> m_dp;
};

// The agent class for a config's preset: crl-d / crl-b / crl-ba -> CrlAgent, sac -> SacAgent,
// rl-tee -> RlTeeAgent.
std::unique_ptr<Agent> makeAgent(const AgentConfig& config, const std::string& device = "cpu", uint64_t seed = 0);

// Reads a model or checkpoint file once and builds the matching agent with its weights loaded
// (inference; optimiser state skipped). Throws teesim::Error naming the problem for a bad file.
// `info` (if not null) receives what the file says.
std::unique_ptr<Agent> loadAgent(const std::string& path, ModelInfo* info = nullptr);

// Averages the weights of model or checkpoint files of one agent kind and config (checkpoints
// late in one run: stochastic weight averaging) and writes the result to `out` as a model
// (atomically). The header's extra: the run description (action scale, cohort, view,
// training config) the inputs record, which they must agree on; the latest input's
// environment steps; and "averaged_from" (each input's file name and environment steps).
// `describedBy` (optional): a model of the same run whose description fills in what the
// inputs lack (checkpoints written before checkpoints carried it). Returns that extra. Throws
// teesim::Error naming the file that does not match the others, or a bad file.
Json averageModelFiles(const std::vector<std::string>& inputs, const std::string& out, const std::string& describedBy = "");

// libtorch's intra-op threads for this process (set explicitly: on a shared 2-core machine
// more threads can be slower).
void setTorchThreads(int threads);
// Makes libtorch keep freed large CPU blocks for reuse instead of returning them to the
// system (cpu_allocator.cpp: fresh pages made an update several times slower). Idempotent; called by
// setTorchThreads.
void installCachingCpuAllocator();

} // namespace teesim::rl
