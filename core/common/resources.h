#pragma once
// Locating the read-only resources/ folder (tissue table, view catalogue, configs).

#include <string>

namespace teesim {

// Search order: $TEE_RESOURCE_DIR; <exe>/../share/tee-trainer/resources (installed);
// the source tree's resources/ (build tree). Throws teesim::Error when none exists.
std::string resourceDir();
std::string resourcePath(const std::string& relative);

// The shipped guidance policy: models/crl-ba.teemodel beside resources/ (source tree and
// installed layout alike). The file may be missing; callers check.
std::string shippedModelPath();

} // namespace teesim
