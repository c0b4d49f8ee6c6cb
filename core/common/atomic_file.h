#pragma once
// Atomic writes: write to a temporary file beside the target, flush, then rename, so a
// crash or kill never leaves a half-written result behind.

#include <string>
#include <vector>

namespace teesim {

void writeFileAtomic(const std::string& path, const std::string& bytes);
void writeFileAtomic(const std::string& path, const std::vector<unsigned char>& bytes);

// The temporary path used by writeFileAtomic and by writers that produce files themselves
// (write there, then call commitAtomic).
std::string atomicTempPath(const std::string& path);
void commitAtomic(const std::string& tempPath, const std::string& path);

// Removes the temporary files in `dir` left by writers that were killed mid-write (those of
// processes that no longer run); returns how many.
int removeStaleTempFiles(const std::string& dir);

} // namespace teesim
