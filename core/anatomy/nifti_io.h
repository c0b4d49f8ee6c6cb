#pragma once
// NIfTI-1 import/export of label maps (VTK's reader and writer), with a landmark sidecar.

#include "anatomy/label_volume.h"
#include "anatomy/landmarks.h"

#include <Eigen/Core>

#include <cstdint>
#include <optional>
#include <string>
#include <vector>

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

// Any NIfTI-1 image (a mask, a multilabel map, a CT), its values as floats (exact for
// integers up to 2^24) and its voxel-to-world transform from the sform (else the qform).
// Header checks as for readNiftiLabels; any orientation, oblique included.
struct NiftiImage {
    std::string path;
    Vec3i dims{0, 0, 0};
    Eigen::Matrix4d worldFromIndex = Eigen::Matrix4d::Identity();  // RAS mm of voxel (i, j, k)
    std::vector<float> values;                                     // x fastest, then y, then z
    std::string description;                                       // the header's descrip field
    bool hasOrientation = false;                                   // qform or sform code > 0
};
NiftiImage readNiftiImage(const std::string& path);
// The image as a label map reoriented to RAS (axis-aligned orientations only); throws for a
// value that is not an integer in 0..255.
LabelVolume labelsFromImage(const NiftiImage& image);
// The header's descrip field (80 characters at most), without reading the voxels.
std::string readNiftiDescription(const std::string& path);

// What this project writes into a label map's descrip field: a label map carrying it uses
// resources/tissues.json's IDs, and is never taken for another tool's.
inline constexpr const char* kLabelMapDescription = "tee-trainer label map (tissues.json IDs)";

enum class NiftiOrientation {
    Ras,  // stored in RAS order: identity rotation
    Lps,  // stored as a CT scanner stores it (DICOM LPS): x and y flipped
};
struct NiftiWriteOptions {
    NiftiOrientation orientation = NiftiOrientation::Ras;
    std::string description = kLabelMapDescription;  // the descrip field; empty leaves it blank
};

// Writes a label map as uint8 NIfTI with qform = sform; atomic (temp file + rename).
void writeNiftiLabels(const std::string& path, const LabelVolume& volume, const NiftiWriteOptions& options = {});
// Writes int16 values (a CT in HU) on a label map's grid; atomic.
void writeNiftiInt16(const std::string& path, const LabelVolume& grid, const std::vector<int16_t>& values,
                     const NiftiWriteOptions& options);

// The landmark sidecar next to a label map: "<stem>.landmarks.json".
std::string landmarkSidecarPath(const std::string& niftiPath);
void writeLandmarkSidecar(const std::string& niftiPath, const Landmarks& landmarks);
// Reads the sidecar when it exists; throws teesim::Error on a malformed one.
std::optional<Landmarks> readLandmarkSidecar(const std::string& niftiPath);

} // namespace teesim::anatomy
