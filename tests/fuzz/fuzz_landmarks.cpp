// Fuzz target: the landmark sidecar of a label map ("<stem>.landmarks.json").
#include "anatomy/nifti_io.h"
#include "fuzz_target.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
    const std::string nifti = teesim::fuzz::scratchDir() + "/input.nii";
    const std::string path = teesim::fuzz::writeInput(data, size, "input.landmarks.json");
    teesim::fuzz::expectAcceptOrRefuse(path, [&] { (void)teesim::anatomy::readLandmarkSidecar(nifti); });
    return 0;
}
