#pragma once
// What a model or checkpoint file says about itself, read in one place (docs/ARCHITECTURE.md
// §8): the agent family and preset, the training run's description (action scale, episode
// length, start views, simulator, anatomy version, cohort, view), the goal-confidence
// calibration and the default guidance. Free of libtorch: the CLI, the window and the evaluator
// ask it; rl/policy.h loads the weights from the same read.

#include "common/json_util.h"
#include "eval/goal_confidence.h"
#include "eval/guidance_choice.h"
#include "rl/agent_config.h"
#include "usim/simulator.h"
#include "probe/probe_state.h"

#include <array>
#include <cstdint>
#include <optional>
#include <string>
#include <vector>

namespace teesim::rl {

struct ModelInfo {
    std::string path;
    uint32_t formatVersion = 0;
    Json header;                 // the validated header as written: kind, config, extra
    std::string kind = "model";  // "model" or "checkpoint"
    AgentConfig agent;             // the agent's preset and network (the header's config)
    Json extra = Json::object(); // the header's extra: the run's description, counters, calibration
    // The training run's description (extra.train_config; absent in files before it was recorded).
    std::string view;                              // a per-view baseline's view; "" for goal-conditioned models
    std::string cohort;                            // "" when not recorded
    std::optional<probe::DofVector> actionScale;
    std::optional<int> episodeLength;
    std::vector<std::string> startViews;           // the run's start views (and goals' views)
    usim::SimulatorConfig simulator;               // what its observations were rendered with
    int anatomyVersion = 1;                        // 1 for models that recorded none
    // The trainer's calibration (tee-cli calibrate) and the guidance it chose, when recorded.
    std::optional<eval::GoalConfidence> calibration;
    std::optional<eval::GuidanceChoice> defaultGuidance;

    // "crl", "sac" or "rl-tee".
    std::string family() const;
    // Goal-conditioned (crl-d, crl-b, crl-ba): takes any goal image; per-view baselines do not.
    bool goalConditioned() const { return family() == "crl"; }
    // A warning for a model trained on another anatomy version than this build's patients, or
    // "" when it matches. Names the file and both versions.
    std::string anatomyWarning() const;

    // Reads and validates the file once (magic, version, checksum, header and every field above);
    // the weights' bytes go to `archive` when it is given. Throws teesim::Error naming the file and
    // the field for a missing, foreign, truncated, corrupt or future-version file.
    static ModelInfo read(const std::string& path, std::string* archive = nullptr);
    // The same from a header already split off its file (format `version`).
    static ModelInfo fromHeader(Json header, const std::string& path, uint32_t version);
};

// A model file read once: what it says and its weights' bytes (rl/policy.h and rl/agent.h load
// agents from it, so that the file is read one time).
struct ModelFile {
    ModelInfo info;
    std::string archive;
    static ModelFile read(const std::string& path);
};

// The simulator configuration a model was trained with, from its header's extra (its
// training run's config); SimulatorConfig::legacy() for models that recorded none. Throws
// teesim::Error for a malformed record.
usim::SimulatorConfig simulatorOfModel(const Json& extra, const std::string& context);
// The anatomy version a model was trained on (its training run's config); 1 for models that
// recorded none (releases before the 22-view library).
int anatomyVersionOfModel(const Json& extra);
// ModelInfo::anatomyWarning for a header's extra.
std::string anatomyMismatchWarning(const Json& extra, const std::string& modelPath);

} // namespace teesim::rl
