#pragma once
// Where two recorded configurations differ, for messages that refuse a mismatch.

#include "common/json_util.h"

#include <string>
#include <vector>

namespace teesim {

// The fields (dotted paths) in which `a` and `b` differ: "total_steps 64 -> 128" for a changed
// value, the bare path for a field only one of them has.
std::vector<std::string> differingFields(const Json& a, const Json& b);

// The same fields joined with "; " for one message; empty when `a` equals `b`.
std::string describeDifferences(const Json& a, const Json& b);

} // namespace teesim
