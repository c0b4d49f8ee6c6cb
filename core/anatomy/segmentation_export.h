#pragma once
// A patient written as the segmentation tools write one: TotalSegmentator mask folders (so a
// real patient's path through the importer can be exercised without real data), and a
// synthetic CT of tissue-typical HU.

#include "anatomy/label_volume.h"
#include "anatomy/nifti_io.h"

#include <cstdint>
#include <string>
#include <vector>

namespace teesim::anatomy {

struct TotalSegmentatorExportOptions {
    // Also write DIR/tee_extras/: the structures TotalSegmentator does not segment (soft tissue,
    // atrial and RV walls, valves, diaphragm) under this project's names, so that importing all
    // three folders gives back the same label image. Without them the importer derives walls
    // and valves, as it does for a real CT.
    bool extras = true;
    NiftiOrientation orientation = NiftiOrientation::Lps;  // as a CT scanner stores it
};

// Writes DIR/total/<class>.nii.gz for every class of TotalSegmentator's 'total' task (empty
// masks for structures the patient lacks, as TotalSegmentator writes them) and
// DIR/heartchambers_highres/<class>.nii.gz; lung lobes and vertebrae are split from the
// lungs and the spine by height. Returns the folders written.
std::vector<std::string> exportTotalSegmentator(const LabelVolume& volume, const std::string& dir,
                                                const TotalSegmentatorExportOptions& options = {});

// A synthetic CT on the label map's grid: each tissue's typical HU (resources/tissues.json)
// plus Gaussian noise of kSyntheticCtNoiseHu; deterministic per seed.
inline constexpr double kSyntheticCtNoiseHu = 12.0;
std::vector<int16_t> syntheticCt(const LabelVolume& volume, uint64_t seed);

} // namespace teesim::anatomy
