#pragma once
// JSON loading with errors that name the file and field.

#include <nlohmann/json.hpp>

#include <cmath>
#include <limits>
#include <set>
#include <string>
#include <type_traits>
#include <vector>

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

// Checks a versioned file's header: an object whose "format" is `format` and "version" is
// `version`; throws naming `source` ("<source>: not a <what> ...", "field 'version' is 2; this
// build reads version 1").
void requireFormatAndVersion(const Json& j, const std::string& format, int version, const std::string& what, const std::string& source);

// Throws "<context>: field '<key>' is not <what> (expected one of: ...)" for the first key of
// the object `j` that is not in `known`.
void refuseUnknownFields(const Json& j, const std::set<std::string>& known, const std::string& what, const std::string& context);

namespace detail {
template <typename T>
struct IsVector : std::false_type {};
template <typename T, typename A>
struct IsVector<std::vector<T, A>> : std::true_type {};

// nlohmann converts a float to an integer type with a plain cast, undefined beyond the type's
// range (1e91 into an int): integers are checked first, also inside arrays.
template <typename T>
void checkIntegers(const Json& v, const std::string& context, const std::string& key) {
    if constexpr (std::is_integral_v<T> && !std::is_same_v<T, bool>) {
        if (!v.is_number()) return;  // a type error follows from get()
        using Limits = std::numeric_limits<T>;
        bool inRange;
        if (v.is_number_float()) {
            const double d = v.get<double>();
            if (!(d == std::floor(d))) throwFieldError(context, key, "must be an integer");
            inRange = d >= double(Limits::lowest()) && d <= double(Limits::max());
        } else if (v.is_number_unsigned()) {
            inRange = v.get<unsigned long long>() <= static_cast<unsigned long long>(Limits::max());
        } else {
            const long long x = v.get<long long>();
            inRange = x >= static_cast<long long>(Limits::lowest()) &&
                      (x <= 0 || static_cast<unsigned long long>(x) <= static_cast<unsigned long long>(Limits::max()));
        }
        if (!inRange) throwFieldError(context, key, "is out of range");
    } else if constexpr (IsVector<T>::value) {
        if (v.is_array())
            for (const auto& e : v) checkIntegers<typename T::value_type>(e, context, key);
    }
}
} // namespace detail

template <typename T>
T requireField(const Json& j, const std::string& key, const std::string& context) {
    if (!j.is_object() || !j.contains(key)) throwFieldError(context, key, "is missing");
    detail::checkIntegers<T>(j.at(key), context, key);
    try {
        return j.at(key).get<T>();
    } catch (const nlohmann::json::exception& e) {
        throwFieldError(context, key, std::string("has the wrong type (") + e.what() + ")");
    }
}

template <typename T>
void optionalField(const Json& j, const std::string& key, T& out, const std::string& context) {
    if (!j.is_object() || !j.contains(key)) return;
    detail::checkIntegers<T>(j.at(key), context, key);
    try {
        out = j.at(key).get<T>();
    } catch (const nlohmann::json::exception& e) {
        throwFieldError(context, key, std::string("has the wrong type (") + e.what() + ")");
    }
}

} // namespace teesim
