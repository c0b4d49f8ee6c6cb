#pragma once
// Patients from segmentations: this project's label maps, TotalSegmentator mask folders and
// multilabel maps read with a class map, and optionally the CT they were segmented from.
// Nothing is guessed: a label map whose values do not fit this project's table is refused
// with what to give instead, and every structure records where it came from.

#include "anatomy/label_volume.h"
#include "anatomy/landmarks.h"

#include <cstdint>
#include <map>
#include <optional>
#include <string>
#include <vector>

namespace teesim::anatomy {

// Label value -> structure name, as a segmentation tool writes it.
struct ClassMap {
    std::string name;                  // "total", "heartchambers_highres" or the JSON file's path
    std::map<int, std::string> classes;
    // "total" or "heartchambers_highres" (TotalSegmentator v2, resources/class_maps/), or a JSON
    // file: {"1": "heart", "2": "aorta", ...} or {"format": "tee-class-map", "classes": {...}}.
    // Throws teesim::Error naming the file and the bad entry.
    static ClassMap load(const std::string& nameOrPath);
    static ClassMap parse(const std::string& text, const std::string& context);
};

// The grid imported segmentations are resampled onto: isotropic, the procedural patients'
// voxel size, on which the simulator, the planner and the policy were tuned.
inline constexpr double kImportVoxelMm = 1.5;

struct ImportOptions {
    std::vector<std::string> paths;  // one label map file, or mask folders (several TotalSegmentator tasks)
    std::string labels;              // class map of a multilabel file: total, heartchambers_highres or PATH.json; empty: this project's table
    std::string ctPath;              // the CT: .nii/.nii.gz, or a folder holding its DICOM series; empty: none
    double voxelMm = kImportVoxelMm; // voxel size of the grid masks and multilabel maps are resampled onto
    void validate() const;
};

// Where one structure of an imported patient came from.
struct StructureSource {
    uint8_t label = 0;
    std::string origin;  // e.g. "file heart_atrium_left.nii.gz", "label 15 of seg.nii.gz (esophagus)", "derived: ..."
};

struct ImportedSegmentation {
    std::string format;                   // what was read, in words
    LabelVolume volume;                   // this project's labels, RAS
    std::optional<Landmarks> landmarks;   // a label map's landmark sidecar, when it has one
    std::vector<StructureSource> sources; // one per label present, in label order
    std::vector<int16_t> huVoxels;        // the CT on the volume's grid (HU); empty without --ct
    std::vector<std::string> warnings;    // resampling, empty masks, files not used
};

// Reads what the user gave. Throws teesim::Error, one line naming the file and the problem:
// a foreign label map without a class map (naming the labels found), a CT given as labels, a
// single mask, a heart-only segmentation (naming the TotalSegmentator task that gives what is
// missing), mismatched grids without orientation, empty or truncated masks of structures the
// trainer needs, overlaps the priority cannot settle, a CT without labels.
ImportedSegmentation importSegmentation(const ImportOptions& options);

// This project's label of a structure name (TotalSegmentator's names, this table's names,
// lung lobes, vertebrae); -1 for a structure the trainer does not use.
int projectLabelOfStructure(const std::string& name);

// The overlap priority of the project's labels, highest first (documented in the README):
// a voxel claimed by several masks takes the structure that comes first here. Structures of
// one rank group (the four chambers; the great vessels and the oesophagus; the organs below
// the heart) may touch but must not overlap by more than kMaxSameRankOverlap of the smaller.
const std::vector<std::vector<uint8_t>>& overlapPriority();
inline constexpr double kMaxSameRankOverlap = 0.05;

} // namespace teesim::anatomy
