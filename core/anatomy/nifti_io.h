#pragma once
// NIfTI-1 import/export of label maps (VTK's reader and writer), with a landmark sidecar.

#include "anatomy/label_volume.h"
#include "anatomy/landmarks.h"

#include <cstdint>
#include <optional>
#include <string>

namespace teesim::anatomy {

// Reads a label map (.nii or .nii.gz). Integer labels 0..255 of any integer or integral
// float type are accepted; the orientation must be axis-aligned (any axis order and sign:
// the volume is reoriented to RAS). Throws teesim::Error naming the file and the problem for a
// missing, malformed, truncated or unsupported file.
// The header is validated before any voxel is read: dimensions >= 1 and at most
// kMaxNiftiVoxels voxels, finite positive spacing, a known datatype, and for .nii files a
// vox_offset inside the file and the whole payload present.
constexpr int64_t kMaxNiftiVoxels = int64_t(1) << 28;  // 268M voxels: a 0.5 mm whole-thorax CT fits
LabelVolume readNiftiLabels(const std::string& path);

// Writes a label map as uint8 NIfTI with an RAS qform/sform; atomic (temp file + rename).
void writeNiftiLabels(const std::string& path, const LabelVolume& volume);

// The landmark sidecar next to a label map: "<stem>.landmarks.json".
std::string landmarkSidecarPath(const std::string& niftiPath);
void writeLandmarkSidecar(const std::string& niftiPath, const Landmarks& landmarks);
// Reads the sidecar when it exists; throws teesim::Error on a malformed one.
std::optional<Landmarks> readLandmarkSidecar(const std::string& niftiPath);

} // namespace teesim::anatomy
