#pragma once
// CT series as scanners write them: a folder of DICOM files, one axial (or any orientation)
// slice per file, each read with GDCM (uncompressed or compressed: JPEG, JPEG-LS, JPEG 2000,
// RLE) and assembled here, where the geometry is checked: one orientation and pixel grid,
// slices stacked along their normal at an even spacing, no two at one position.

#include "anatomy/nifti_io.h"

#include <string>

namespace teesim::anatomy {

inline constexpr int kMaxDicomSlices = 4096;

// The series in `dir` (files that are no DICOM images are skipped) in HU (rescaled), with
// its voxel-to-world transform (RAS). Throws teesim::Error naming the folder or file and the
// problem.
NiftiImage readDicomSeries(const std::string& dir);

} // namespace teesim::anatomy
