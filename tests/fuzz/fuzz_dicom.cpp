// Fuzz target: CT slices as DICOM files (--ct FOLDER), read through VTK's DICOM parser.
#include "anatomy/dicom_io.h"
#include "fuzz_target.h"

#include <filesystem>

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
    const std::string path = teesim::fuzz::writeInput(data, size, "slice.dcm");
    const std::string dir = std::filesystem::path(path).parent_path().string();  // this process's scratch folder
    // Refusals name the folder, or the slice file in it.
    teesim::fuzz::expectAcceptOrRefuse(dir, [&] { (void)teesim::anatomy::readDicomSeries(dir); });
    return 0;
}
