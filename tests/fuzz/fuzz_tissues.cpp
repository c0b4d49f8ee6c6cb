// Fuzz target: the label table (resources/tissues.json).
#include "anatomy/tissue_table.h"
#include "fuzz_target.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
    const std::string path = teesim::fuzz::writeInput(data, size, "tissues.json");
    teesim::fuzz::expectAcceptOrRefuse(path, [&] { (void)teesim::anatomy::TissueTable::load(path); });
    return 0;
}
