#include "cli_args.h"

#include <cerrno>
#include <cmath>
#include <cstdlib>
#include <sstream>

namespace teesim::app {

Args::Args(const std::vector<std::string>& argv, const std::set<std::string>& options, const std::set<std::string>& flags) {
    for (size_t i = 0; i < argv.size(); ++i) {
        const std::string& a = argv[i];
        if (a.rfind("--", 0) == 0) {
            std::string key = a.substr(2), value;
            const auto eq = key.find('=');
            const bool inlineValue = eq != std::string::npos;
            if (inlineValue) {
                value = key.substr(eq + 1);
                key = key.substr(0, eq);
            }
            if (flags.count(key)) {
                if (inlineValue) throw UsageError("option --" + key + " takes no value");
                m_flags.insert(key);
            } else if (options.count(key)) {
                if (!inlineValue) {
                    if (i + 1 >= argv.size()) throw UsageError("option --" + key + " needs a value");
                    value = argv[++i];
                }
                m_values[key] = value;
            } else {
                throw UsageError("unknown option --" + key);
            }
        } else {
            m_positional.push_back(a);
        }
    }
}

std::string Args::get(const std::string& key, const std::string& fallback) const {
    auto it = m_values.find(key);
    return it == m_values.end() ? fallback : it->second;
}

std::vector<std::string> Args::getList(const std::string& key) const {
    std::vector<std::string> items;
    std::stringstream ss(get(key));
    for (std::string item; std::getline(ss, item, ',');)
        if (!item.empty()) items.push_back(item);
    return items;
}

double Args::getDouble(const std::string& key, double fallback) const {
    auto it = m_values.find(key);
    if (it == m_values.end()) return fallback;
    char* end = nullptr;
    errno = 0;
    const double v = std::strtod(it->second.c_str(), &end);
    if (end == it->second.c_str() || *end != '\0' || errno != 0 || !std::isfinite(v))
        throw UsageError("option --" + key + ": '" + it->second + "' is not a number");
    return v;
}

long Args::getInt(const std::string& key, long fallback, long lo, long hi) const {
    auto it = m_values.find(key);
    if (it == m_values.end()) return fallback;
    char* end = nullptr;
    errno = 0;
    const long v = std::strtol(it->second.c_str(), &end, 10);
    if (end == it->second.c_str() || *end != '\0' || errno != 0)
        throw UsageError("option --" + key + ": '" + it->second + "' is not an integer");
    if (v < lo || v > hi)
        throw UsageError("option --" + key + ": " + std::to_string(v) + " is outside " + std::to_string(lo) + ".." + std::to_string(hi));
    return v;
}

void parseSize(const std::string& text, int& width, int& height, int lo, int hi) {
    const auto x = text.find('x');
    if (x == std::string::npos) throw UsageError("size '" + text + "' must look like WIDTHxHEIGHT, e.g. 256x256");
    // The parts outlive the parse: `end` points into them.
    const std::string wText = text.substr(0, x), hText = text.substr(x + 1);
    char* end = nullptr;
    const long w = std::strtol(wText.c_str(), &end, 10);
    const bool wOk = *end == '\0' && x > 0;
    const long h = std::strtol(hText.c_str(), &end, 10);
    const bool hOk = *end == '\0' && x + 1 < text.size();
    if (!wOk || !hOk) throw UsageError("size '" + text + "' must look like WIDTHxHEIGHT, e.g. 256x256");
    if (w < lo || w > hi || h < lo || h > hi)
        throw UsageError("size '" + text + "': each side must be in " + std::to_string(lo) + ".." + std::to_string(hi));
    width = int(w);
    height = int(h);
}

} // namespace teesim::app
