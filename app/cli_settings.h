#pragma once
// The command-line side of the declared settings (common/settings.h): a table's flags, applied
// to a config with the table's ranges (out of range: a usage error naming the flag, its JSON key
// and the range), their names for the parser, and their usage lines (the default from the config).

#include "cli_args.h"
#include "common/settings.h"

#include <algorithm>
#include <climits>
#include <functional>
#include <cmath>
#include <set>
#include <string>
#include <type_traits>

namespace teesim::app {

// The flag names a table declares, added to `names`.
template <class C>
void addFlagNames(const settings::Table<C>& table, std::set<std::string>& names) {
    for (const auto& f : table)
        if (f.flag) names.insert(f.flag);
}

// The flags given in `args` applied to `c`; a flag not given keeps c's value.
template <class C>
void applyFlags(const Args& args, const settings::Table<C>& table, C& c) {
    for (const auto& f : table) {
        if (!f.flag || !args.has(f.flag)) continue;
        std::visit(
            [&](auto m) {
                using T = std::decay_t<decltype(c.*m)>;
                if constexpr (std::is_same_v<T, std::string>) {
                    c.*m = args.get(f.flag);
                } else if constexpr (std::is_same_v<T, std::vector<std::string>>) {
                    c.*m = args.getList(f.flag);
                } else if constexpr (std::is_same_v<T, bool>) {
                    throw UsageError(std::string("option --") + f.flag + " is a switch");
                } else {
                    // Parsed once, as the field's kind of number; out of range the error names the
                    // flag, the JSON key it sets and the range.
                    constexpr bool integer = !std::is_same_v<T, double>;
                    auto checked = [&](auto v) {
                        if (!f.range.contains(double(v)))
                            throw UsageError(std::string("option --") + f.flag + " (" + f.key + "): " + args.get(f.flag) +
                                             " is outside " + f.range.text(integer));
                        return T(v);
                    };
                    if constexpr (integer) c.*m = checked(args.getInt(f.flag, 0, LONG_MIN, LONG_MAX));
                    else c.*m = checked(args.getDouble(f.flag, 0));
                }
            },
            f.member);
    }
}

// The usage line of field `f` ("  --envs N            parallel environments [8]"): the flag and
// its value in 22 columns, the help (continuation lines indented as far), the default from
// `defaults` (or the field's default text; none for an empty one).
template <class C>
std::string usageLine(const settings::Field<C>& f, const C& defaults) {
    constexpr size_t kHelpColumn = 22;
    std::string line = std::string("  --") + f.flag + " " + f.metavar;
    line += line.size() < kHelpColumn ? std::string(kHelpColumn - line.size(), ' ') : std::string(" ");
    for (const char* p = f.help; *p; ++p) line += *p == '\n' ? "\n" + std::string(kHelpColumn, ' ') : std::string(1, *p);
    constexpr size_t kLineWidth = 100;
    const std::string shown = f.defaultText ? f.defaultText : settings::valueText(defaults, f);
    if (!shown.empty()) {
        const size_t lastLine = line.size() - (line.rfind('\n') == std::string::npos ? 0 : line.rfind('\n') + 1);
        // A default that would run past the line goes on a line of its own.
        line += lastLine + shown.size() + 3 > kLineWidth ? "\n" + std::string(kHelpColumn, ' ') + "[" + shown + "]" : " [" + shown + "]";
    }
    return line + "\n";
}

// The usage line of `flag` if `table` declares it (else "").
template <class C>
std::string usageLineOf(const settings::Table<C>& table, const std::string& flag, const C& defaults) {
    for (const auto& f : table)
        if (f.flag && flag == f.flag) return usageLine(f, defaults);
    return "";
}

// A usage text whose lines "@<flag>" become that declared option's usage line, lineOf(flag);
// lineOf returns "" for a flag no table declares, which is refused (a usage names what exists).
inline std::string withDeclaredOptions(const std::string& text, const std::function<std::string(const std::string&)>& lineOf) {
    std::string out;
    size_t at = 0;
    while (at < text.size()) {
        const size_t end = std::min(text.find('\n', at), text.size());
        const std::string line = text.substr(at, end - at);
        if (!line.empty() && line[0] == '@') {
            const std::string declared = lineOf(line.substr(1));
            if (declared.empty()) throw Error("usage text: --" + line.substr(1) + " is not a declared option");
            out += declared;
        } else {
            out += line + (end < text.size() ? "\n" : "");
        }
        at = end + 1;
    }
    return out;
}

} // namespace teesim::app
