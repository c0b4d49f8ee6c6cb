// Fuzz target: the NIfTI readers (.nii, and .nii.gz when the input is gzip data): the label-map
// reader, and the importer that tells this project's label maps from CTs, masks and other
// tools' maps, and reads a multilabel map with TotalSegmentator's class map.
#include "anatomy/nifti_io.h"
#include "anatomy/segmentation_import.h"
#include "fuzz_target.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
    using namespace teesim::anatomy;
    const bool gz = size >= 2 && data[0] == 0x1f && data[1] == 0x8b;
    const std::string path = teesim::fuzz::writeInput(data, size, gz ? "input.nii.gz" : "input.nii");
    teesim::fuzz::expectAcceptOrRefuse(path, [&] { (void)readNiftiLabels(path); });
    ImportOptions o;
    o.paths = {path};
    teesim::fuzz::expectAcceptOrRefuse(path, [&] { (void)importSegmentation(o); });
    o.labels = "total";
    teesim::fuzz::expectAcceptOrRefuse(path, [&] { (void)importSegmentation(o); });
    return 0;
}
