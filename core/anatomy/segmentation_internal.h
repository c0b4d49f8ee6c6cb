#pragma once
// Private to anatomy: what the segmentation import (segmentation_import.cpp) and its
// derivations (segmentation_derive.cpp) share.

#include "anatomy/label_volume.h"

#include <cstdint>
#include <map>
#include <string>
#include <vector>

namespace teesim::anatomy::import_detail {

// Internal label of TotalSegmentator's whole-heart mask: the heart's voxels that no chamber,
// myocardium, vessel or valve claims (its walls and septa); heart_wall in the end.
inline constexpr uint8_t kHeartRemainder = 254;

// A label's structure name in messages ("heart" for kHeartRemainder).
const std::string& nameOfLabel(int label);

// What a CT segmentation lacks, derived on `v` and recorded in `originOf` (label -> where it
// comes from): the valves not given, where their two blood pools meet (a valve whose pools do
// not meet is a warning); the atrial and RV walls, when no wall is given; the heart's voxels
// no structure claims, as wall.
void deriveMissingStructures(LabelVolume& v, std::map<int, std::string>& originOf, std::vector<std::string>& warnings);

} // namespace teesim::anatomy::import_detail
