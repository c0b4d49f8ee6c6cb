#pragma once
// One declaration per setting (docs/ARCHITECTURE.md §9): a configuration struct declares each of
// its fields once, in a table: the JSON key, the member, the admissible range, the unit, one line
// of help, the command-line flag (if the CLI sets it) and whether a resumed run may change it. The
// JSON reading and writing, the range checks (errors name the JSON key and the range), the CLI's
// flags and their usage lines (app/cli_settings.h) and the resume comparison all come from it.
// The struct's default member initialisers are the defaults.

#include "common/error.h"
#include "common/json_util.h"

#include <cmath>
#include <cstdint>
#include <cstdio>
#include <limits>
#include <string>
#include <type_traits>
#include <variant>
#include <vector>

namespace teesim::settings {

// A number's admissible values: [lo, hi], either end open, either end unbounded.
struct Range {
    double lo = -std::numeric_limits<double>::infinity();
    double hi = std::numeric_limits<double>::infinity();
    bool loOpen = false, hiOpen = false;
    bool contains(double v) const {
        return !std::isnan(v) && (loOpen ? v > lo : v >= lo) && (hiOpen ? v < hi : v <= hi);
    }
    bool bounded() const { return std::isfinite(lo) || std::isfinite(hi); }
    // "1..256" (integers), "[0, 1]", "(0, 16]", ">= 0", "> 0".
    std::string text(bool integer) const;
};
inline Range any() { return {}; }
inline Range atLeast(double lo) { return {lo, std::numeric_limits<double>::infinity(), false, false}; }
inline Range above(double lo) { return {lo, std::numeric_limits<double>::infinity(), true, false}; }
inline Range between(double lo, double hi) { return {lo, hi, false, false}; }
inline Range aboveUpTo(double lo, double hi) { return {lo, hi, true, false}; }
inline Range strictlyBetween(double lo, double hi) { return {lo, hi, true, true}; }
// Any number but an infinity (a threshold, a score).
inline Range finite() { return {-std::numeric_limits<double>::infinity(), std::numeric_limits<double>::infinity(), true, true}; }

static_assert(std::is_same_v<size_t, uint64_t>, "a size_t setting needs its own alternative on this platform");

template <class C>
struct Field {
    // (size_t is uint64_t here: one alternative serves both.)
    using Member = std::variant<int C::*, int64_t C::*, uint64_t C::*, double C::*, bool C::*, std::string C::*,
                                std::vector<std::string> C::*>;
    const char* key;              // the JSON key
    Member member;
    Range range;                  // numbers only
    const char* unit;             // "steps", "mm", "" (none)
    const char* help;             // the usage line's text (continuation lines after '\n')
    const char* flag = nullptr;   // the command-line flag without "--"; nullptr: JSON only
    const char* metavar = "N";    // the flag's value in the usage line
    const char* defaultText = nullptr;  // the usage's "[...]" where the value alone would mislead ("all" for 0)
    bool resumable = false;       // a resumed run may change it (it changes nothing in the training)
    bool omitWhenDefault = false; // written only when it differs from the default (older files read as before)
    bool required = false;        // a JSON object without it is refused (else an absent field keeps its default)
};
template <class C>
using Table = std::vector<Field<C>>;

template <class T>
constexpr bool kIsInteger = std::is_integral_v<T> && !std::is_same_v<T, bool>;

// The field's value as JSON.
template <class C>
Json valueOf(const C& c, const Field<C>& f) {
    return std::visit([&](auto m) { return Json(c.*m); }, f.member);
}

// The field's value as the usage text shows it: integers plain, numbers as %g, lists joined by ','.
template <class C>
std::string valueText(const C& c, const Field<C>& f) {
    return std::visit(
        [&](auto m) -> std::string {
            using T = std::decay_t<decltype(c.*m)>;
            const T& v = c.*m;
            if constexpr (std::is_same_v<T, std::string>) {
                return v;
            } else if constexpr (std::is_same_v<T, std::vector<std::string>>) {
                std::string s;
                for (const auto& x : v) s += (s.empty() ? "" : ",") + x;
                return s;
            } else if constexpr (std::is_same_v<T, bool>) {
                return v ? "on" : "off";
            } else if constexpr (std::is_same_v<T, double>) {
                char b[32];
                std::snprintf(b, sizeof b, "%g", v);
                return b;
            } else {
                return std::to_string(v);
            }
        },
        f.member);
}

// "<context>: field '<key>' is <value>, outside <range>" when the value is out of range.
template <class C>
void checkRange(const C& c, const Field<C>& f, const std::string& context) {
    std::visit(
        [&](auto m) {
            using T = std::decay_t<decltype(c.*m)>;
            if constexpr (kIsInteger<T> || std::is_same_v<T, double>) {
                const double v = double(c.*m);
                if (!f.range.contains(v))
                    throwFieldError(context, f.key, "is " + valueText(c, f) + ", outside " + f.range.text(kIsInteger<T>));
            }
        },
        f.member);
}

// Every field's range.
template <class C>
void validate(const C& c, const Table<C>& table, const std::string& context) {
    for (const auto& f : table) checkRange(c, f, context);
}

// Every field of `c` into the object `j` (a field marked omitWhenDefault only when it differs
// from `defaults`).
template <class C>
void write(const C& c, const Table<C>& table, Json& j, const C& defaults = C{}) {
    for (const auto& f : table) {
        const Json v = valueOf(c, f);
        if (f.omitWhenDefault && v == valueOf(defaults, f)) continue;
        j[f.key] = v;
    }
}

// The fields present in `j` into `c` (an absent field keeps c's value; an absent required one is
// refused): types checked, errors naming `context` and the JSON key. The ranges are validate's:
// a reader reads, then validates what it read.
template <class C>
void read(C& c, const Table<C>& table, const Json& j, const std::string& context) {
    for (const auto& f : table) {
        if (f.required && !(j.is_object() && j.contains(f.key))) throwFieldError(context, f.key, "is missing");
        std::visit([&](auto m) { optionalField(j, f.key, c.*m, context); }, f.member);
    }
}

// The JSON keys a resumed run may change.
template <class C>
std::vector<std::string> resumableKeys(const Table<C>& table) {
    std::vector<std::string> keys;
    for (const auto& f : table)
        if (f.resumable) keys.push_back(f.key);
    return keys;
}

inline std::string Range::text(bool integer) const {
    auto num = [&](double x) {
        char b[32];
        if (integer) std::snprintf(b, sizeof b, "%.0f", x);
        else std::snprintf(b, sizeof b, "%g", x);
        return std::string(b);
    };
    if (std::isfinite(lo) && std::isfinite(hi)) {
        if (integer && !loOpen && !hiOpen) return num(lo) + ".." + num(hi);
        return std::string(loOpen ? "(" : "[") + num(lo) + ", " + num(hi) + (hiOpen ? ")" : "]");
    }
    if (std::isfinite(lo)) return (loOpen ? "> " : ">= ") + num(lo);
    if (std::isfinite(hi)) return (hiOpen ? "< " : "<= ") + num(hi);
    return loOpen && hiOpen ? "any finite value" : "any value";
}

} // namespace teesim::settings
