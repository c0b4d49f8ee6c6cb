#include "common/json_util.h"

#include "common/error.h"

#include <fstream>
#include <sstream>

namespace teesim {

Json loadJsonFile(const std::string& path) {
    std::ifstream in(path);
    if (!in) throw Error(path + ": cannot open file");
    std::stringstream buffer;
    buffer << in.rdbuf();
    try {
        return Json::parse(buffer.str());
    } catch (const nlohmann::json::exception& e) {
        // parse_error, and out_of_range for a number beyond double (1e309).
        throw Error(path + ": malformed JSON (" + e.what() + ")");
    }
}

void throwFieldError(const std::string& context, const std::string& key, const std::string& problem) {
    throw Error(context + ": field '" + key + "' " + problem);
}

void refuseUnknownFields(const Json& j, const std::set<std::string>& known, const std::string& what, const std::string& context) {
    for (const auto& [key, value] : j.items())
        if (!known.count(key)) {
            std::string list;
            for (const auto& k : known) list += (list.empty() ? "" : ", ") + k;
            throwFieldError(context, key, "is not " + what + " (expected one of: " + list + ")");
        }
}

void requireFormatAndVersion(const Json& j, const std::string& format, int version, const std::string& what, const std::string& source) {
    if (!j.is_object()) throw Error(source + ": not a " + what + " (expected a JSON object with \"format\": \"" + format + "\")");
    const std::string f = requireField<std::string>(j, "format", source);
    if (f != format) throwFieldError(source, "format", "is '" + f + "', expected '" + format + "'");
    const int v = requireField<int>(j, "version", source);
    if (v != version)
        throwFieldError(source, "version", "is " + std::to_string(v) + "; this trainer reads version " + std::to_string(version));
}

} // namespace teesim
