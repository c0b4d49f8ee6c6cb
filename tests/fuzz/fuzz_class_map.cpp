// Fuzz target: class maps of multilabel segmentations (--labels PATH.json).
#include "anatomy/segmentation_import.h"
#include "fuzz_target.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
    const std::string path = teesim::fuzz::writeInput(data, size, "class_map.json");
    teesim::fuzz::expectAcceptOrRefuse(path, [&] { (void)teesim::anatomy::ClassMap::load(path); });
    return 0;
}
