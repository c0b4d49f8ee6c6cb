// Fuzz target: curricula (resources/curricula/*.json and the user's own).
#include "fuzz_target.h"
#include "curriculum/curriculum.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
    const std::string path = teesim::fuzz::writeInput(data, size, "curriculum.json");
    teesim::fuzz::expectAcceptOrRefuse(path, [&] { (void)teesim::curriculum::loadCurriculum(path); });
    return 0;
}
