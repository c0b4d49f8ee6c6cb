// Fuzz target: the NIfTI readers (.nii, and .nii.gz when the input is gzip data): the label-map
// reader, and the importer that tells this project's label maps from CTs, masks and other
// tools' maps, and reads a multilabel map with TotalSegmentator's class map.
#include "anatomy/nifti_io.h"
#include "anatomy/segmentation_import.h"
#include "fuzz_target.h"

#include <algorithm>

namespace {

// The importer resamples onto a grid covering the image and derives valves and walls over all
// of it: a legitimate image spanning a metre takes seconds. Inputs whose import grid (at 4 mm)
// exceeds this many voxels skip it, so the fuzzer keeps its pace.
constexpr double kMaxImportGridVoxels = 64.0 * 64.0 * 64.0;
constexpr double kFuzzVoxelMm = 4.0;

bool smallImportGrid(const std::string& path) {
    try {
        const teesim::anatomy::NiftiImage img = teesim::anatomy::readNiftiImage(path);
        Eigen::Vector3d lo = Eigen::Vector3d::Constant(1e300), hi = -lo;
        for (int c = 0; c < 8; ++c) {
            const Eigen::Vector4d idx((c & 1) ? img.dims.x() - 1 : 0, (c & 2) ? img.dims.y() - 1 : 0, (c & 4) ? img.dims.z() - 1 : 0, 1);
            const Eigen::Vector3d w = (img.worldFromIndex * idx).head<3>();
            lo = lo.cwiseMin(w);
            hi = hi.cwiseMax(w);
        }
        const Eigen::Vector3d n = (hi - lo) / kFuzzVoxelMm + Eigen::Vector3d::Ones();
        return n.allFinite() && n.prod() <= kMaxImportGridVoxels;
    } catch (const std::exception&) {
        return true;  // a refusal: the importer must refuse it too, and quickly
    }
}

} // namespace

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
    using namespace teesim::anatomy;
    const bool gz = size >= 2 && data[0] == 0x1f && data[1] == 0x8b;
    const std::string path = teesim::fuzz::writeInput(data, size, gz ? "input.nii.gz" : "input.nii");
    teesim::fuzz::expectAcceptOrRefuse(path, [&] { (void)readNiftiLabels(path); });
    if (!smallImportGrid(path)) return 0;
    ImportOptions o;
    o.paths = {path};
    o.voxelMm = kFuzzVoxelMm;
    teesim::fuzz::expectAcceptOrRefuse(path, [&] { (void)importSegmentation(o); });
    o.labels = "total";
    teesim::fuzz::expectAcceptOrRefuse(path, [&] { (void)importSegmentation(o); });
    return 0;
}
