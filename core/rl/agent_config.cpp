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

void AgentConfig::validate() const {
    auto bad = [](const char* field, const std::string& why) { throw Error(std::string("AgentConfig: field '") + field + "' " + why); };
    if (observationSize < 32 || observationSize > 256) bad("observationSize", "must be in 32..256");
    if (batchSize < 2) bad("batchSize", "must be >= 2");
    if (patientsPerBatch < 0) bad("patientsPerBatch", "must be >= 0");
    if (patientsPerBatch > 0 && batchSize % patientsPerBatch != 0) bad("patientsPerBatch", "must divide batchSize");
    if (augmentations < 1 || augmentations > 8) bad("augmentations", "must be in 1..8");
    if (shiftPixels < 0 || shiftPixels > observationSize / 4) bad("shiftPixels", "must be in 0..observationSize/4");
    if (encoderChannels < 4 || featureDim < 8 || hiddenDim < 8 || reprDim < 2) bad("encoderChannels", "network sizes too small");
    if (!(gamma > 0 && gamma < 1)) bad("gamma", "must be in (0, 1)");
    if (!(criticLr > 0 && actorLr > 0 && alphaLr > 0)) bad("criticLr", "learning rates must be > 0");
    if (!(initialTemperature > 0)) bad("initialTemperature", "must be > 0");
    if (!(reprL2 >= 0)) bad("reprL2", "must be >= 0");
    if (!(actorRandomGoals >= 0 && actorRandomGoals <= 1)) bad("actorRandomGoals", "must be in [0, 1]");
    if (!(twinGoalShare >= 0 && twinGoalShare <= 1)) bad("twinGoalShare", "must be in [0, 1]");
    if (twinGoalShare > 0 && (preset == "sac" || preset == "rl-tee")) bad("twinGoalShare", "is for goal-conditioned agents (crl-*), not " + preset);
    if (encoder != "cnn" && encoder != "conv3x3" && encoder != "resnet18") bad("encoder", "must be cnn, conv3x3 or resnet18");
    if (encoder == "cnn" && observationSize % 16 != 0) bad("observationSize", "must be a multiple of 16 for the cnn encoder");
}

Json AgentConfig::toJson() const {
    Json j = {{"preset", preset}, {"observation_size", observationSize}, {"batch_size", batchSize},
            {"patients_per_batch", patientsPerBatch}, {"augmentations", augmentations}, {"shift_pixels", shiftPixels},
            {"encoder_channels", encoderChannels}, {"feature_dim", featureDim}, {"hidden_dim", hiddenDim},
            {"repr_dim", reprDim}, {"gamma", gamma}, {"critic_lr", criticLr}, {"actor_lr", actorLr},
            {"alpha_lr", alphaLr}, {"initial_temperature", initialTemperature}, {"repr_l2", reprL2},
            {"target_entropy", targetEntropy}, {"actor_random_goals", actorRandomGoals}, {"encoder", encoder}};
    // Only when used, so that the configs of runs and models without it read as before.
    if (twinGoalShare > 0) j["twin_goal_share"] = twinGoalShare;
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
    optionalField(j, "observation_size", c.observationSize, context);
    optionalField(j, "batch_size", c.batchSize, context);
    optionalField(j, "patients_per_batch", c.patientsPerBatch, context);
    optionalField(j, "augmentations", c.augmentations, context);
    optionalField(j, "shift_pixels", c.shiftPixels, context);
    optionalField(j, "encoder_channels", c.encoderChannels, context);
    optionalField(j, "feature_dim", c.featureDim, context);
    optionalField(j, "hidden_dim", c.hiddenDim, context);
    optionalField(j, "repr_dim", c.reprDim, context);
    optionalField(j, "gamma", c.gamma, context);
    optionalField(j, "critic_lr", c.criticLr, context);
    optionalField(j, "actor_lr", c.actorLr, context);
    optionalField(j, "alpha_lr", c.alphaLr, context);
    optionalField(j, "initial_temperature", c.initialTemperature, context);
    optionalField(j, "repr_l2", c.reprL2, context);
    optionalField(j, "target_entropy", c.targetEntropy, context);
    optionalField(j, "actor_random_goals", c.actorRandomGoals, context);
    optionalField(j, "twin_goal_share", c.twinGoalShare, context);
    optionalField(j, "encoder", c.encoder, context);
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
