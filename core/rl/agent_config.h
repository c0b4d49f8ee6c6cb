#pragma once
// The configuration of every agent family (Contrastive RL: crl-d, crl-b, crl-ba; the per-view
// baselines: sac, rl-tee) and its named presets (no torch here).

#include "common/json_util.h"
#include "common/settings.h"

#include <string>

namespace teesim::rl {

struct AgentConfig {
    std::string preset = "crl-ba";    // name of the preset this config started from
    int observationSize = 64;         // square B-mode input, pixels
    int batchSize = 256;              // N: rows of the N x N contrastive matrix
    int patientsPerBatch = 2;         // contrastive patient batching: N / P rows per patient; 0 = random batches (CRL-D)
    int augmentations = 2;            // K random shifts of observation and goal; 1 = no augmented loss
    int shiftPixels = 4;              // largest random shift, pixels
    int encoderChannels = 32;         // channels of the image encoder's first layers
    int featureDim = 256;             // encoder output size
    int hiddenDim = 256;              // MLP width
    int reprDim = 64;                 // dimension of phi(o, a) and psi(g)
    double gamma = 0.99;              // discount: future goal offset T - t ~ Geom(1 - gamma)
    double criticLr = 3e-4;           // Adam learning rates
    double actorLr = 3e-4;
    double alphaLr = 3e-4;
    double initialTemperature = 1.0;  // learned temperature dividing the logits
    double reprL2 = 1e-3;             // L2 regularisation of phi(o, a)
    double targetEntropy = -5.0;      // automatic entropy tuning target (-|A|)
    // Share of actor-training rows whose goal is another row's (a random goal); the rest use
    // their own future goal, as in the reference CRL implementation (Eysenbach et al. 2022).
    // With only random goals the actor never sees nearby goals and learns large moves.
    double actorRandomGoals = 0.5;
    // Cross-patient goals: the share of rows whose positive goal is o_T seen in another
    // patient (its twin image: the same offset from the same library view; see
    // env::EnvConfig::twinImages), so that a goal image of another patient's view (a Template
    // goal) means this patient's own pose of that view. 0: the seed method's goals only.
    double twinGoalShare = 0.0;
    std::string encoder = "cnn";      // "cnn" (patch-merging CNN, CPU default), "conv3x3" or "resnet18"
    // Learning from the simulator's expert (docs/ARCHITECTURE.md §6): the actor's loss is
    //   alpha log pi - criticActorWeight * q' + imitationWeight * |pi_det(o, g_cmd) - a_expert|^2
    // (the seed method: criticActorWeight 1, no imitation term),
    // where a_expert is the expert's action from o towards the trajectory's commanded goal g_cmd
    // (replay expert labels, collected DAgger-style) and, with an imitation term, q' is the
    // critic's score over its batch mean magnitude times kImitationCriticScale (as TD3+BC
    // normalises Q); without one, q' is the score itself (the seed method). The critic is trained
    // contrastively on the same data either way. Schedules, in learner updates: the critic's term
    // is off before criticActorFromUpdates (imitation first), the imitation term off from
    // imitationUntilUpdates on (0: never off).
    double imitationWeight = 0.0;
    double criticActorWeight = 1.0;
    int64_t criticActorFromUpdates = 0;
    int64_t imitationUntilUpdates = 0;
    // The weights of the actor's two terms at a learner update.
    struct ActorTerms {
        double critic = 1.0, imitation = 0.0;
    };
    ActorTerms actorTermsAt(int64_t updates) const;
    // Whether any update uses the expert's labels (the replay then stores them).
    bool usesExpert() const { return imitationWeight > 0; }

    // "crl-d" (random batches), "crl-b" (+ patient batching), "crl-ba" (+ augmented loss);
    // learning from the expert, each on crl-ba's critic: "crl-il" (the actor imitates the expert
    // only), "crl-bc" (the CRL actor objective plus an imitation term, as in TD3+BC) and
    // "crl-ilft" (imitation for kImitationFirstUpdates updates, then the CRL objective alone);
    // the baselines "sac" and "rl-tee" share the encoder, MLP and optimiser settings
    // (criticLr for their Q networks; gamma is their TD discount).
    static AgentConfig fromPreset(const std::string& name);
    void validate() const;
    Json toJson() const;
    static AgentConfig fromJson(const Json& j, const std::string& context);
    // Every field but the preset, declared once (common/settings.h).
    static const settings::Table<AgentConfig>& fields();
};

inline constexpr int64_t kImitationFirstUpdates = 100000;  // crl-ilft's imitation phase, learner updates
inline constexpr double kImitationCriticScale = 2.5;  // TD3+BC's alpha: the critic term's scale against the imitation term

// The agent family of a preset: "crl" (crl-d, crl-b, crl-ba and the expert's crl-il, crl-bc,
// crl-ilft), "sac" or "rl-tee".
std::string agentFamily(const std::string& preset);

} // namespace teesim::rl
