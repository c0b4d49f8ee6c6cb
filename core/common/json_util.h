#pragma once
// JSON loading with errors that name the file and field.

#include <nlohmann/json.hpp>

#include <string>

namespace teesim {

using Json = nlohmann::json;

// Parses a JSON file; throws teesim::Error naming the file on a missing file or a parse error.
Json loadJsonFile(const std::string& path);

// Reads a required field; throws teesim::Error "<context>: field '<key>' ..." when absent or of
// the wrong type.
template <typename T>
T requireField(const Json& j, const std::string& key, const std::string& context);

// Reads an optional field into `out` when present; throws on a wrong type.
template <typename T>
void optionalField(const Json& j, const std::string& key, T& out, const std::string& context);

[[noreturn]] void throwFieldError(const std::string& context, const std::string& key,
                                  const std::string& problem);

template <typename T>
T requireField(const Json& j, const std::string& key, const std::string& context) {
    if (!j.is_object() || !j.contains(key)) throwFieldError(context, key, "is missing");
    try {
        return j.at(key).get<T>();
    } catch (const nlohmann::json::exception& e) {
        throwFieldError(context, key, std::string("has the wrong type (") + e.what() + ")");
    }
}

template <typename T>
void optionalField(const Json& j, const std::string& key, T& out, const std::string& context) {
    if (!j.is_object() || !j.contains(key)) return;
    try {
        out = j.at(key).get<T>();
    } catch (const nlohmann::json::exception& e) {
        throwFieldError(context, key, std::string("has the wrong type (") + e.what() + ")");
    }
}

} // namespace teesim
