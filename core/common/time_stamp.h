#pragma once
// Timestamps as stored in the project's files and databases.

#include <string>

namespace teesim {

// Now, in UTC, as ISO 8601 to the second: "2026-12-15T15:32:33Z".
std::string utcTimestamp();

} // namespace teesim
