#include "rl/agent_config.h"

#include "common/error.h"

namespace teesim::rl {

namespace {
constexpr const char* kPresetList = "crl-d, crl-b, crl-ba, crl-il, crl-bc, crl-ilft, sac or rl-tee";
}

AgentConfig AgentConfig::fromPreset(const std::string& name) {
    AgentConfig c;
    c.preset = name;
    if (name == "crl-d") {
        c.patientsPerBatch = 0;
        c.augmentations = 1;
    } else if (name == "crl-b") {
        c.patientsPerBatch = 2;
        c.augmentations = 1;
    } else if (name == "crl-ba") {
        c.patientsPerBatch = 2;
        c.augmentations = 2;
    } else if (name == "crl-il" || name == "crl-bc" || name == "crl-ilft") {
        c.patientsPerBatch = 2;
        c.augmentations = 2;
        c.imitationWeight = 1.0;
        if (name == "crl-il") c.criticActorWeight = 0.0;
        if (name == "crl-ilft") c.criticActorFromUpdates = c.imitationUntilUpdates = kImitationFirstUpdates;
    } else if (name == "sac" || name == "rl-tee") {
        // Per-view baselines: uniform batches of (o_t, a_t, o_t+1) transitions, TD targets
        // discounted by gamma over the short navigation episodes.
        c.patientsPerBatch = 0;
        c.augmentations = 1;
        c.gamma = 0.95;
    } else {
        throw Error("unknown preset '" + name + "' (expected " + kPresetList + ")");
    }
    return c;
}

const settings::Table<AgentConfig>& AgentConfig::fields() {
    using settings::atLeast, settings::between, settings::above, settings::strictlyBetween, settings::any;
    using C = AgentConfig;
    static const settings::Table<C> table = {
        {"observation_size", &C::observationSize, between(32, 256), "px", "side of the square B-mode input"},
        {"batch_size", &C::batchSize, between(2, 65536), "rows", "batch size (rows of the contrastive matrix)", "batch", "N"},
        {"patients_per_batch", &C::patientsPerBatch, atLeast(0), "patients", "contrastive patient batching: patients per batch (0: random batches)"},
        {"augmentations", &C::augmentations, between(1, 8), "", "K random shifts of observation and goal (1: no augmented loss)"},
        {"shift_pixels", &C::shiftPixels, atLeast(0), "px", "largest random shift"},
        {"encoder_channels", &C::encoderChannels, atLeast(4), "channels", "channels of the image encoder's first layers"},
        {"feature_dim", &C::featureDim, atLeast(8), "", "encoder output size"},
        {"hidden_dim", &C::hiddenDim, atLeast(8), "", "MLP width"},
        {"repr_dim", &C::reprDim, atLeast(2), "", "dimension of phi(o, a) and psi(g)"},
        {"gamma", &C::gamma, strictlyBetween(0, 1), "", "discount; CRL's positive goals lie Geom(1 - gamma) steps ahead", "gamma", "X"},
        {"critic_lr", &C::criticLr, above(0), "", "the critic's (a baseline's Q networks') Adam learning rate"},
        {"actor_lr", &C::actorLr, above(0), "", "the actor's Adam learning rate"},
        {"alpha_lr", &C::alphaLr, above(0), "", "the entropy temperature's Adam learning rate"},
        {"initial_temperature", &C::initialTemperature, above(0), "", "learned temperature dividing the logits, at the start"},
        {"repr_l2", &C::reprL2, atLeast(0), "", "L2 regularisation of phi(o, a)"},
        {"target_entropy", &C::targetEntropy, any(), "nats", "automatic entropy tuning target"},
        {"actor_random_goals", &C::actorRandomGoals, between(0, 1), "", "share of actor-training rows with a random goal"},
        {"twin_goal_share", &C::twinGoalShare, between(0, 1), "",
         "share of CRL training rows whose positive goal is seen in another of the\n"
         "active patients, at the same offset from the same library view (for goal\n"
         "images of another patient, as Template goals are; renders each step twice)",
         "twin-goals", "X", nullptr, false, /*omitWhenDefault=*/true},
        {"encoder", &C::encoder, any(), "", "cnn, conv3x3 or resnet18"},
        {"imitation_weight", &C::imitationWeight, atLeast(0), "",
         "weight of the actor's imitation of the simulator's expert (0: none, the seed method)",
         "imitation-weight", "X", nullptr, false, /*omitWhenDefault=*/true},
        {"critic_actor_weight", &C::criticActorWeight, atLeast(0), "",
         "weight of the CRL actor objective (0: the actor imitates the expert only)",
         "critic-actor-weight", "X", nullptr, false, /*omitWhenDefault=*/true},
        {"critic_actor_from_updates", &C::criticActorFromUpdates, atLeast(0), "updates",
         "the CRL actor objective is off before this many learner updates (imitation first)",
         "critic-actor-from", "N", nullptr, false, /*omitWhenDefault=*/true},
        {"imitation_until_updates", &C::imitationUntilUpdates, atLeast(0), "updates",
         "the imitation term is off from this many learner updates on (0: never)",
         "imitation-until", "N", nullptr, false, /*omitWhenDefault=*/true},
    };
    return table;
}

void AgentConfig::validate() const {
    settings::validate(*this, fields(), "AgentConfig");
    auto bad = [](const char* field, const std::string& why) { throw Error(std::string("AgentConfig: field '") + field + "' " + why); };
    if (patientsPerBatch > 0 && batchSize % patientsPerBatch != 0) bad("patients_per_batch", "must divide batch_size");
    if (shiftPixels > observationSize / 4) bad("shift_pixels", "must be at most observation_size / 4");
    const bool perView = agentFamily(preset) != "crl";
    if (twinGoalShare > 0 && perView) bad("twin_goal_share", "is for goal-conditioned agents (crl-*), not " + preset);
    if (imitationWeight > 0 && perView) bad("imitation_weight", "is for goal-conditioned agents (crl-*), not " + preset);
    if (criticActorWeight == 0 && imitationWeight == 0) bad("critic_actor_weight", "is 0 and so is imitation_weight: the actor would learn nothing");
    if (imitationUntilUpdates > 0 && (criticActorWeight == 0 || criticActorFromUpdates > imitationUntilUpdates))
        bad("imitation_until_updates", "leaves updates with neither actor term (the critic's starts at critic_actor_from_updates, weight critic_actor_weight)");
    if (encoder != "cnn" && encoder != "conv3x3" && encoder != "resnet18") bad("encoder", "must be cnn, conv3x3 or resnet18");
    if (encoder == "cnn" && observationSize % 16 != 0) bad("observation_size", "must be a multiple of 16 for the cnn encoder");
}

Json AgentConfig::toJson() const {
    Json j = {{"preset", preset}};
    settings::write(*this, fields(), j);
    return j;
}

AgentConfig AgentConfig::fromJson(const Json& j, const std::string& context) {
    const std::string preset = requireField<std::string>(j, "preset", context);
    AgentConfig c;
    try {
        c = fromPreset(preset);
    } catch (const Error& e) {
        throw Error(context + ": field 'preset': " + e.what());
    }
    settings::read(c, fields(), j, context);
    try {
        c.validate();
    } catch (const Error& e) {
        throw Error(context + ": " + e.what());
    }
    return c;
}

AgentConfig::ActorTerms AgentConfig::actorTermsAt(int64_t updates) const {
    ActorTerms t;
    t.critic = updates < criticActorFromUpdates ? 0.0 : criticActorWeight;
    t.imitation = imitationUntilUpdates > 0 && updates >= imitationUntilUpdates ? 0.0 : imitationWeight;
    return t;
}

std::string agentFamily(const std::string& preset) {
    if (preset == "sac" || preset == "rl-tee") return preset;
    AgentConfig::fromPreset(preset);  // every other known preset is a CRL one; an unknown one is refused
    return "crl";
}

} // namespace teesim::rl
