#include "cli_args.h"

#include <QCommandLineParser>
#include <QStringList>

#include <cerrno>
#include <cmath>
#include <cstdlib>
#include <sstream>

namespace teesim::app {

Args::Args(const std::vector<std::string>& argv, const std::set<std::string>& options, const std::set<std::string>& flags) {
    // Qt's parser, as tee-trainer's: "--key value", "--key=value", "--flag"; "--" ends the options.
    QCommandLineParser parser;
    parser.setSingleDashWordOptionMode(QCommandLineParser::ParseAsLongOptions);
    for (const std::string& o : options) parser.addOption(QCommandLineOption(QString::fromStdString(o), QString(), QStringLiteral("value")));
    for (const std::string& f : flags) parser.addOption(QCommandLineOption(QString::fromStdString(f)));
    QStringList list{QStringLiteral("tee-cli")};  // the program's name first, as Qt expects
    for (const std::string& a : argv) list << QString::fromStdString(a);
    if (!parser.parse(list)) {
        const QStringList unknown = parser.unknownOptionNames();
        if (!unknown.isEmpty()) throw UsageError("unknown option --" + unknown.front().toStdString());
        throw UsageError(parser.errorText().toStdString());
    }
    for (const std::string& o : options)
        if (parser.isSet(QString::fromStdString(o))) m_values[o] = parser.value(QString::fromStdString(o)).toStdString();
    for (const std::string& f : flags)
        if (parser.isSet(QString::fromStdString(f))) m_flags.insert(f);
    for (const QString& p : parser.positionalArguments()) m_positional.push_back(p.toStdString());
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
