// Fuzz target: the view library (resources/views.json).
#include "fuzz_target.h"
#include "views/view_catalogue.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
    const std::string path = teesim::fuzz::writeInput(data, size, "views.json");
    teesim::fuzz::expectAcceptOrRefuse(path, [&] { (void)teesim::views::ViewCatalogue::load(path); });
    return 0;
}
