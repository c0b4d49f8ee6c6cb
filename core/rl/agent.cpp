// The agent factories and what every agent shares (rl/agent.h, rl/policy.h): building an agent
// for a config, loading one from a model file, averaging weights of one run's files. Free of
// libtorch: it works through the Agent interface.

#include "rl/agent.h"

#include "common/error.h"
#include "rl/baselines.h"
#include "rl/crl_agent.h"
#include "rl/trainer.h"
#include "probe/probe_state.h"

#include <algorithm>
#include <filesystem>

namespace fs = std::filesystem;

namespace teesim::rl {

std::vector<std::array<float, probe::kDof>> Policy::actBatch(const std::vector<const uint8_t*>& observations,
                                                   const std::vector<const uint8_t*>& goals, bool deterministic) {
    TEE_CHECK_EQ(observations.size(), goals.size());
    std::vector<std::array<float, probe::kDof>> out;
    for (size_t i = 0; i < observations.size(); ++i) out.push_back(act(observations[i], goals[i], deterministic));
    return out;
}

std::array<float, probe::kDof> Agent::randomAction(Rng& rng) const {
    std::array<float, probe::kDof> a;
    for (auto& x : a) x = float(rng.uniform(-1, 1));
    return a;
}

std::unique_ptr<Agent> makeAgent(const AgentConfig& config, const std::string& device, uint64_t seed) {
    const std::string family = agentFamily(config.preset);
    if (family == "sac") return std::make_unique<SacAgent>(config, device, seed);
    if (family == "rl-tee") return std::make_unique<RlTeeAgent>(config, device, seed);
    return std::make_unique<CrlAgent>(config, device, seed);
}

std::unique_ptr<Agent> loadAgent(const std::string& path, ModelInfo* info) {
    const ModelFile file = ModelFile::read(path);
    auto agent = makeAgent(file.info.agent, "cpu", 0);
    agent->load(file, /*weightsOnly=*/true);
    if (info) *info = file.info;
    return agent;
}

Json averageModelFiles(const std::vector<std::string>& inputs, const std::string& out, const std::string& describedBy) {
    if (inputs.empty()) throw Error("averaging needs at least one model file");
    std::vector<std::unique_ptr<Agent>> agents;
    // The output's extra: what describes the policy's environment, which every input that
    // records it must agree on (checkpoints of older runs may lack it), and the latest step.
    Json extra = Json::object(), from = Json::array();
    int64_t envSteps = -1;
    auto describe = [&](const std::string& path, const Json& e) {
        for (const char* key : {"action_scale", "cohort", "view", "train_config"})
            if (e.contains(key)) {
                // Run configs are compared without what a resumed run may change (snapshots).
                const bool config = std::string(key) == "train_config";
                if (extra.contains(key) &&
                    (config ? TrainConfig::trainingPart(extra[key]) != TrainConfig::trainingPart(e[key]) : extra[key] != e[key]))
                    throw Error(path + ": its " + std::string(key) + " differs from the other inputs'");
                extra[key] = e[key];
            }
    };
    for (const auto& path : inputs) {
        ModelInfo info;
        agents.push_back(loadAgent(path, &info));
        const Json& e = info.extra;
        if (agents.back()->config().toJson() != agents.front()->config().toJson())
            throw Error(path + ": its config differs from " + inputs.front() + "'s (only models of one kind and config can be averaged)");
        describe(path, e);
        if (e.contains("env_steps")) envSteps = std::max(envSteps, e["env_steps"].get<int64_t>());
        from.push_back({{"file", fs::path(path).filename().string()}, {"env_steps", e.value("env_steps", Json())}});
    }
    if (!describedBy.empty()) {
        const ModelInfo described = ModelInfo::read(describedBy);
        if (described.agent.toJson() != agents.front()->config().toJson())
            throw Error(describedBy + ": its config differs from " + inputs.front() + "'s");
        describe(describedBy, described.extra);
    }
    std::vector<const Agent*> raw;
    for (const auto& a : agents) raw.push_back(a.get());
    auto result = makeAgent(agents.front()->config(), "cpu", 0);
    result->averageOf(raw);
    if (envSteps >= 0) extra["env_steps"] = envSteps;
    extra["averaged_from"] = from;
    result->saveModel(out, extra);
    return extra;
}

} // namespace teesim::rl
