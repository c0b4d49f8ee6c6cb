#pragma once
// The model-file container shared by every agent (internal to core/rl; read it with ModelInfo): "TEEMODEL" magic,
// format version, a JSON header and the torch archive bytes.

#include "common/json_util.h"

#include <cstdint>
#include <string>

namespace teesim::rl {

// Header + archive bytes, written atomically to `path`.
void writeModelFile(const std::string& path, const Json& header, const std::string& archive);
// Splits a file into its validated header and (if `archive` is not null) the archive bytes.
// Throws teesim::Error for a missing, foreign, truncated or future-version file.
// `version` (if not null) receives the file's format version.
Json parseModelFile(const std::string& path, std::string* archive, uint32_t* version = nullptr);

// Model file format: "TEEMODEL" magic, format version, a JSON header (kind, config, extra),
// the weights archive and (from version 2) a CRC-32 of everything before it. Versions 1 and
// 2 hold libtorch's serialised module; version 3 the validated tensor table of
// tensor_archive.h. Version 1 files (no checksum) still load, with a warning. Read through
// rl/model_info.h (ModelInfo::read) only.
constexpr uint32_t kModelFormatVersion = 3;

// The first format whose archive is the tensor table of tensor_archive.h (1 and 2 hold
// libtorch's serialised module).
constexpr uint32_t kFirstTensorTableVersion = 3;


} // namespace teesim::rl
