#pragma once
// tee-cli's command line, read by Qt's parser (QCommandLineParser, as tee-trainer's): "--key value"
// or "--key=value" options and "--flag" switches, typed and range-checked here. Unknown options,
// missing values and malformed numbers raise teesim::UsageError.

#include "common/error.h"

#include <map>
#include <set>
#include <string>
#include <vector>

namespace teesim::app {

class Args {
public:
    // `options` take a value, `flags` do not.
    Args(const std::vector<std::string>& argv, const std::set<std::string>& options, const std::set<std::string>& flags);

    bool has(const std::string& key) const { return m_values.count(key) > 0 || m_flags.count(key) > 0; }
    std::string get(const std::string& key, const std::string& fallback = "") const;
    double getDouble(const std::string& key, double fallback) const;
    long getInt(const std::string& key, long fallback, long lo, long hi) const;
    // A comma-separated value as its items, empty items skipped ("a,,b," -> a, b); none when unset.
    std::vector<std::string> getList(const std::string& key) const;
    const std::vector<std::string>& positional() const { return m_positional; }

private:
    std::map<std::string, std::string> m_values;
    std::set<std::string> m_flags;
    std::vector<std::string> m_positional;
};

// Parses "WxH" (e.g. 256x256) with each side in [lo, hi].
void parseSize(const std::string& text, int& width, int& height, int lo, int hi);

} // namespace teesim::app
