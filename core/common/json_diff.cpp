#include "common/json_diff.h"

namespace teesim {

namespace {
void collect(const Json& a, const Json& b, const std::string& prefix, std::vector<std::string>& out) {
    if (a.is_object() && b.is_object()) {
        for (const auto& [k, v] : a.items()) {
            if (b.contains(k)) collect(v, b[k], prefix + k + ".", out);
            else out.push_back(prefix + k);
        }
        for (const auto& [k, v] : b.items())
            if (!a.contains(k)) out.push_back(prefix + k);
    } else if (a != b) {
        out.push_back(prefix.substr(0, prefix.size() - 1) + " " + a.dump() + " -> " + b.dump());
    }
}
} // namespace

std::vector<std::string> differingFields(const Json& a, const Json& b) {
    std::vector<std::string> out;
    collect(a, b, "", out);
    return out;
}

std::string describeDifferences(const Json& a, const Json& b) {
    std::string list;
    for (const auto& f : differingFields(a, b)) list += (list.empty() ? "" : "; ") + f;
    return list;
}

} // namespace teesim
