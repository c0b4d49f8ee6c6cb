// Fuzz target: a training run's config.json (what `tee-cli train --resume` reads first).
#include "common/json_util.h"
#include "fuzz_target.h"
#include "rl/trainer.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
    const std::string path = teesim::fuzz::writeInput(data, size, "config.json");
    teesim::fuzz::expectAcceptOrRefuse(path, [&] { (void)teesim::rl::TrainConfig::fromJson(teesim::loadJsonFile(path), path); });
    return 0;
}
