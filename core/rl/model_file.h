#pragma once
// The model-file container shared by every agent (internal to core/rl): "TEEMODEL" magic,
// format version, a JSON header and the torch archive bytes.

#include "common/json_util.h"

#include <string>

namespace teesim::rl {

// Header + archive bytes, written atomically to `path`.
void writeModelFile(const std::string& path, const Json& header, const std::string& archive);
// Splits a file into its validated header and (if `archive` is not null) the archive bytes.
// Throws teesim::Error for a missing, foreign, truncated or future-version file.
Json parseModelFile(const std::string& path, std::string* archive);

// The agent family of a preset: "crl" (crl-d, crl-b, crl-ba), "sac" or "rl-tee".
std::string agentFamily(const std::string& preset);

} // namespace teesim::rl
