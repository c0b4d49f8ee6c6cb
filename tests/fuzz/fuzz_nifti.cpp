// Fuzz target: the NIfTI label-map reader (.nii, and .nii.gz when the input is gzip data).
#include "anatomy/nifti_io.h"
#include "fuzz_target.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
    const bool gz = size >= 2 && data[0] == 0x1f && data[1] == 0x8b;
    const std::string path = teesim::fuzz::writeInput(data, size, gz ? "input.nii.gz" : "input.nii");
    teesim::fuzz::expectAcceptOrRefuse(path, [&] { (void)teesim::anatomy::readNiftiLabels(path); });
    return 0;
}
