// Fuzz target: the trainer's saved goals file (goals.json with its PNGs beside it).
#include "fuzz_target.h"
#include "curriculum/custom_goals.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
    const std::string path = teesim::fuzz::writeInput(data, size, "goals.json");
    teesim::fuzz::expectAcceptOrRefuse(path, [&] { (void)teesim::curriculum::loadCustomGoals(path); });
    return 0;
}
