#include "rl/train_bench.h"

#include "common/json_util.h"
#include "rl/trainer.h"

#include <algorithm>
#include <chrono>
#include <filesystem>
#include <fstream>
#include <vector>

#include <unistd.h>

namespace fs = std::filesystem;

namespace teesim::rl {

TrainConfig trainBenchConfig() {
    TrainConfig c;
    c.maxPatients = 8;
    c.updatesPerStep = 0.1;
    c.totalSteps = int64_t(1) << 40;
    c.logEverySteps = 400;
    return c;
}

namespace {

std::vector<Json> readMetrics(const std::string& dir) {
    std::vector<Json> recs;
    std::ifstream in(RunFiles::metrics(dir));
    for (std::string line; std::getline(in, line);)
        if (!line.empty()) recs.push_back(Json::parse(line));
    return recs;
}

} // namespace

std::optional<TrainBenchFigures> benchmarkTraining(const TrainConfig& config, double seconds, const std::function<bool()>& stop,
                                                   const std::string& scratchDir) {
    config.validate();
    const fs::path dir = !scratchDir.empty() ? fs::path(scratchDir)
                                             : fs::temp_directory_path() / ("tee-bench-train-" + std::to_string(::getpid()));
    fs::remove_all(dir);
    Trainer t(config, dir.string());
    const auto t0 = std::chrono::steady_clock::now();
    t.run([&] { return (stop && stop()) || std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count() > seconds; }, {});
    const std::vector<Json> recs = readMetrics(dir.string());
    fs::remove_all(dir);
    // The learning phase: from the first record with updates to the last.
    auto first = std::find_if(recs.begin(), recs.end(), [](const Json& r) { return r.value("updates", 0) > 0; });
    if (first == recs.end() || first + 1 >= recs.end()) return std::nullopt;
    const Json& a = *first;
    const Json& b = recs.back();
    TrainBenchFigures f;
    f.learningSeconds = b["time_s"].get<double>() - a["time_s"].get<double>();
    f.envSteps = b["env_steps"].get<int64_t>() - a["env_steps"].get<int64_t>();
    f.updates = b["updates"].get<int64_t>() - a["updates"].get<int64_t>();
    f.envStepsPerSec = double(f.envSteps) / f.learningSeconds;
    f.updatesPerSec = double(f.updates) / f.learningSeconds;
    f.totalSeconds = b["time_s"].get<double>();
    return f;
}

} // namespace teesim::rl
