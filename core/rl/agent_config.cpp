#include "rl/agent_config.h"

#include "common/error.h"

namespace teesim::rl {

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
    } else if (name == "sac" || name == "rl-tee") {
        // Per-view baselines: uniform batches of (o_t, a_t, o_t+1) transitions, TD targets
        // discounted by gamma over the short navigation episodes.
        c.patientsPerBatch = 0;
        c.augmentations = 1;
        c.gamma = 0.95;
    } else {
        throw Error("unknown preset '" + name + "' (expected crl-d, crl-b, crl-ba, sac or rl-tee)");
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
    };
    return table;
}

void AgentConfig::validate() const {
    settings::validate(*this, fields(), "AgentConfig");
    auto bad = [](const char* field, const std::string& why) { throw Error(std::string("AgentConfig: field '") + field + "' " + why); };
    if (patientsPerBatch > 0 && batchSize % patientsPerBatch != 0) bad("patients_per_batch", "must divide batch_size");
    if (shiftPixels > observationSize / 4) bad("shift_pixels", "must be at most observation_size / 4");
    if (twinGoalShare > 0 && (preset == "sac" || preset == "rl-tee")) bad("twin_goal_share", "is for goal-conditioned agents (crl-*), not " + preset);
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

std::string agentFamily(const std::string& preset) {
    if (preset == "crl-d" || preset == "crl-b" || preset == "crl-ba") return "crl";
    if (preset == "sac" || preset == "rl-tee") return preset;
    throw Error("unknown preset '" + preset + "' (expected crl-d, crl-b, crl-ba, sac or rl-tee)");
}

} // namespace teesim::rl
