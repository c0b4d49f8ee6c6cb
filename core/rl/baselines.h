#pragma once
// The per-view baselines of the seed paper's tables (one model per standard view; the goal is
// that view, so the goal image is not an input). Free of libtorch.
//
//  SacAgent — Soft Actor-Critic (Haarnoja et al. 2018) on images: twin Q networks on a
//    shared encoder trained by the critic loss, Polyak-averaged targets, a tanh-Gaussian
//    actor on detached features, automatic entropy tuning; all 5 DOF. Reward: rewards.h.
//  RlTeeAgent — after RL-TEE (Li et al. 2023): one model per view controlling 3 of the 5
//    DOF (advance/withdraw, rotation, omniplane; the flexions stay where they start) with
//    discrete steps, learned by a dueling double DQN with Polyak targets and epsilon-greedy
//    exploration. RL-TEE's attention modules and its exact reward are not reproduced: the
//    encoder is the common one and the reward is rewards.h's.

#include "rl/agent.h"
#include "probe/probe_state.h"

namespace teesim::rl {

// What the per-view baselines share: one-step TD batches, no goal input, and the model files,
// policy copies and counters of their libtorch state.
class BaselineAgent : public Agent {
public:
    ~BaselineAgent() override;
    int samplePatients() const override { return 0; }
    double sampleGamma() const override { return 0.0; }
    bool goalConditioned() const override { return false; }
    void saveCheckpoint(const std::string& path, const Json& extra = {}) const override;
    void saveModel(const std::string& path, const Json& extra = {}) const override;
    Json load(const ModelFile& file, bool weightsOnly = false) override;
    using Agent::load;
    void copyPolicyFrom(const Agent& other) override;
    void averageOf(const std::vector<const Agent*>& agents) override;
    void reseed(uint64_t seed) override;
    void setLearningRateScale(double scale) override;
    void synchroniseWeights() override;
    int64_t updates() const override;
    int64_t parameterCount() const override;
    struct State;  // the libtorch state (opaque outside core/rl)

protected:
    // Validates the config (its preset must be `preset`), picks the device, seeds, and builds
    // the image encoder and its target copy.
    BaselineAgent(AgentConfig config, std::unique_ptr<State> state, const std::string& preset, const std::string& device,
                  uint64_t seed);
    std::unique_ptr<State> m_state;
};

class SacAgent : public BaselineAgent {
public:
    SacAgent(AgentConfig config, const std::string& device = "cpu", uint64_t seed = 0);
    Metrics update(const ReplayBatch& batch) override;
    std::array<float, probe::kDof> act(const uint8_t* observation, const uint8_t* goal, bool deterministic = true) override;
    struct Impl;
};

class RlTeeAgent : public BaselineAgent {
public:
    // Discrete actions: 0 = hold still, then +/- one step of advance, rotation, omniplane.
    static constexpr int kActions = 7;
    static std::array<float, probe::kDof> actionVector(int index);
    // The discrete action nearest to a stored action vector.
    static int actionIndex(const float* action);
    // Exploration: epsilon falls linearly from 1 to kFinalEpsilon over kEpsilonUpdates updates.
    static constexpr double kFinalEpsilon = 0.05;
    static constexpr int kEpsilonUpdates = 4000;

    RlTeeAgent(AgentConfig config, const std::string& device = "cpu", uint64_t seed = 0);
    Metrics update(const ReplayBatch& batch) override;
    std::array<float, probe::kDof> act(const uint8_t* observation, const uint8_t* goal, bool deterministic = true) override;
    std::array<float, probe::kDof> randomAction(Rng& rng) const override;
    double epsilon() const;
    struct Impl;
};

} // namespace teesim::rl
