#pragma once
// What a trained policy does for the window and the evaluator (act, guide, score), apart from
// what a learner does (rl/agent.h: update, replay, checkpoints). Free of libtorch: the UI and
// the programs include it; the agents implement it in core/rl.

#include "env/policy_reading.h"
#include "rl/agent_config.h"
#include "rl/model_info.h"
#include "probe/probe_state.h"

#include <array>
#include <cstdint>
#include <memory>
#include <string>
#include <vector>

namespace teesim::rl {

class Policy {
public:
    virtual ~Policy() = default;
    // The preset and the network (observationSize: the side of the images it reads).
    virtual const AgentConfig& config() const = 0;
    // The action for an observation and a goal image (observationSize^2 bytes each; per-view
    // policies ignore the goal: theirs is fixed). Stochastic actions explore (training).
    virtual std::array<float, probe::kDof> act(const uint8_t* observation, const uint8_t* goal, bool deterministic = true) = 0;
    // Actions for several observations and goals at once (one forward pass where the policy
    // can). The default calls act() for each.
    virtual std::vector<std::array<float, probe::kDof>> actBatch(const std::vector<const uint8_t*>& observations,
                                                       const std::vector<const uint8_t*>& goals, bool deterministic);
    // Goal-conditioned policies take any goal image; per-view policies know one view only.
    virtual bool goalConditioned() const = 0;
};

// A goal-conditioned policy with its contrastive critic: what the trainer's guidance, the
// confidence meter and the evaluator's search and hybrid rows read.
class GuidancePolicy : public virtual Policy {
public:
    using Guidance = env::PolicyReading;
    // Critic-guided action selection (an inference-time option, not the seed's policy): the
    // candidate with the highest critic score among holding still and single-DOF moves of
    // +-1/4, +-1/2 and +-1.
    virtual std::array<float, probe::kDof> actBySearch(const uint8_t* observation, const uint8_t* goal) = 0;
    virtual std::vector<std::array<float, probe::kDof>> actBySearchBatch(const std::vector<const uint8_t*>& observations,
                                                               const std::vector<const uint8_t*>& goals) = 0;
    // The trainer's guidance: the search's move (search) or the deterministic actor's, in action
    // units, with the goal score (the critic's best score over the search's candidates: what the
    // confidence meter calibrates) and the scores the unsure and hold-still rules read
    // (eval/trainer_guidance.h).
    virtual Guidance guide(const uint8_t* observation, const uint8_t* goal, bool search) = 0;
    // The search's move where the goal score is at least nearScore (the goal is near), else the
    // actor's action (the long manoeuvres one step's critic score does not see the end of).
    virtual Guidance guideHybrid(const uint8_t* observation, const uint8_t* goal, double nearScore) = 0;
    virtual std::vector<std::array<float, probe::kDof>> actHybridBatch(const std::vector<const uint8_t*>& observations,
                                                             const std::vector<const uint8_t*>& goals, double nearScore) = 0;
    // The critic's score f(o, a, g) for one action (higher: the action leads towards g).
    virtual double score(const uint8_t* observation, const std::array<float, probe::kDof>& action, const uint8_t* goal) = 0;
};

// A goal-conditioned policy loaded for inference (weights only) and what its file says.
struct LoadedPolicy {
    std::shared_ptr<GuidancePolicy> policy;
    ModelInfo info;
};
// Builds the policy from a file read once. Throws teesim::Error naming the file for a per-view
// baseline or a bad file; the caller reports info.anatomyWarning().
LoadedPolicy loadGuidancePolicy(const ModelFile& file);
LoadedPolicy loadGuidancePolicy(const std::string& path);

} // namespace teesim::rl
