#include "rl/model_info.h"

#include "anatomy/phantom_generator.h"
#include "common/error.h"
#include "rl/model_file.h"
#include "probe/probe_state.h"

namespace teesim::rl {

namespace {
// The training run's environment record (extra.train_config.env), {} when none.
Json envRecord(const Json& extra) {
    const Json tc = extra.value("train_config", Json::object());
    if (!tc.is_object()) return Json::object();
    const Json e = tc.value("env", Json::object());
    return e.is_object() ? e : Json::object();
}

void readRunDescription(ModelInfo& m) {
    const Json e = envRecord(m.extra);
    if (e.contains("action_scale") && e["action_scale"].is_array()) {
        const auto a = e["action_scale"].get<std::vector<double>>();
        if (a.size() == 5) m.actionScale = probe::DofVector{a[0], a[1], a[2], a[3], a[4]};
    }
    if (e.contains("episode_length") && e["episode_length"].is_number_integer()) m.episodeLength = e["episode_length"].get<int>();
    if (e.contains("start_views") && e["start_views"].is_array())
        for (const auto& v : e["start_views"])
            if (v.is_string()) m.startViews.push_back(v.get<std::string>());
    if (m.extra.contains("view") && m.extra["view"].is_string()) m.view = m.extra["view"].get<std::string>();
    if (m.extra.contains("cohort") && m.extra["cohort"].is_string()) m.cohort = m.extra["cohort"].get<std::string>();
    m.simulator = simulatorOfModel(m.extra, m.path);
    m.anatomyVersion = anatomyVersionOfModel(m.extra);
}
} // namespace

std::string ModelInfo::family() const { return agentFamily(agent.preset); }

std::string ModelInfo::anatomyWarning() const { return anatomyMismatchWarning(extra, path); }

ModelInfo ModelInfo::fromHeader(Json header, const std::string& path, uint32_t version) {
    ModelInfo m;
    m.path = path;
    m.formatVersion = version;
    m.kind = header.value("kind", "model");
    m.agent = AgentConfig::fromJson(header.at("config"), path + ": config");
    m.extra = header.value("extra", Json::object());
    readRunDescription(m);
    if (m.extra.contains(eval::kGoalConfidenceKey))
        m.calibration = eval::GoalConfidence::fromJson(m.extra.at(eval::kGoalConfidenceKey), path + ": goal_confidence");
    m.defaultGuidance = eval::recordedGuidance(m.extra, path);
    m.header = std::move(header);
    return m;
}

ModelInfo ModelInfo::read(const std::string& path, std::string* archive) {
    uint32_t version = 0;
    Json header = parseModelFile(path, archive, &version);
    return fromHeader(std::move(header), path, version);
}

ModelFile ModelFile::read(const std::string& path) {
    ModelFile f;
    f.info = ModelInfo::read(path, &f.archive);
    return f;
}

usim::SimulatorConfig simulatorOfModel(const Json& extra, const std::string& context) {
    if (!extra.is_object()) return usim::SimulatorConfig::legacy();
    const Json tc = extra.value("train_config", Json::object());
    if (!tc.is_object() || !tc.contains("simulator")) return usim::SimulatorConfig::legacy();
    return usim::SimulatorConfig::fromJson(tc["simulator"], context + ": train_config: simulator");
}

int anatomyVersionOfModel(const Json& extra) {
    if (!extra.is_object()) return 1;
    const Json tc = extra.value("train_config", Json::object());
    if (!tc.is_object() || !tc.contains("anatomy_version") || !tc["anatomy_version"].is_number_integer()) return 1;
    return tc["anatomy_version"].get<int>();
}

std::string anatomyMismatchWarning(const Json& extra, const std::string& modelPath) {
    const int trained = anatomyVersionOfModel(extra);
    if (trained == anatomy::kAnatomyVersion) return "";
    const std::string head = modelPath + ": trained on anatomy version " + std::to_string(trained) + " (this build's: " +
                             std::to_string(anatomy::kAnatomyVersion) + ")";
    // Version 3 is version 2 with the heart beating: a version-2 model saw the still heart's images.
    if (trained == 2 && anatomy::kAnatomyVersion == 3)
        return head + "; it saw only the still heart, so its guidance on the beating heart is untested until it is retrained";
    return head + ": the heart, oesophagus and abdomen changed with the 22-view library; its guidance is unreliable until it is "
                  "retrained";
}

} // namespace teesim::rl
