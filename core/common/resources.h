#pragma once
// Locating the read-only resources/ folder (tissue table, view catalogue, configs).

#include <string>

namespace teesim {

// Search order: $TEE_RESOURCE_DIR; <exe>/../share/tee-trainer/resources (installed);
// the source tree's resources/ (build tree). Throws teesim::Error when none exists.
std::string resourceDir();
std::string resourcePath(const std::string& relative);

// The shipped guidance policy for a cohort, in models/ beside resources/ (source tree and
// installed layout alike): crl-ba-laa.teemodel (fine-tuned on the LAA cohort) for "laa" when
// it exists, else crl-ba.teemodel. The file may be missing; callers check.
std::string shippedModelPath(const std::string& cohort = "default");

} // namespace teesim
