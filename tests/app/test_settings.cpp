// The declared settings (common/settings.h) of the training run, the environment and the agent:
// for every declared field, the JSON, the validation, the command-line flag and the usage text
// agree, so that adding a field is its one declaration plus its use.

#include "cli_args.h"
#include "cli_settings.h"
#include "common/error.h"
#include "rl/train_config.h"
#include "test_util.h"

#include <QProcess>
#include <QtTest/QtTest>

#include <cmath>
#include <set>
#include <string>
#include <type_traits>

using namespace teesim;

namespace {

// A run config every field can be changed on alone without breaking a rule between fields.
rl::TrainConfig baseConfig() {
    rl::TrainConfig c;
    c.env.extraStartViews = {"tg_mid_sax"};
    c.env.extraStartShare = 0.25;
    return c;
}

// Another admissible value of a number `v` in `r`: twice an integer, half a number, or inside the
// range for 0.
double otherValue(double v, const settings::Range& r, bool integer) {
    double x = v != 0 ? (integer ? v * 2 : v / 2) : (integer || !std::isfinite(r.hi) ? (std::isfinite(r.lo) ? r.lo : 0) + 2 : (r.lo + r.hi) / 2);
    if (integer) x = std::round(x);
    if (!r.contains(x)) x = integer ? v - 1 : (r.lo + v) / 2;
    return x;
}

// A value just outside the range at `lo` (or hi) of a field, if that end is bounded.
std::optional<double> outside(const settings::Range& r, bool lowEnd, bool integer) {
    const double end = lowEnd ? r.lo : r.hi;
    constexpr double kExactIntegers = 9007199254740992.0;  // 2^53: beyond it end + 1 is not a double
    if (!std::isfinite(end) || (integer && std::abs(end) >= kExactIntegers)) return std::nullopt;
    const bool open = lowEnd ? r.loOpen : r.hiOpen;
    if (open) return end;
    return lowEnd ? end - (integer ? 1 : 1e-3 * std::max(1.0, std::abs(end))) : end + (integer ? 1 : 1e-3 * std::max(1.0, std::abs(end)));
}

std::string usageOfTrain() {
    QProcess p;
    p.start(TEE_CLI_PATH, {"train", "--help"});
    if (!p.waitForFinished(60000)) return "";
    return p.readAllStandardOutput().toStdString();
}

} // namespace

// Each number of `table` (the fields of proj(config)) changed alone reads back from the JSON;
// out of its range it is refused by validation and by the JSON reader, with the JSON key and the
// range.
template <class C, class Proj>
void checkNumbers(const settings::Table<C>& table, Proj proj) {
    for (const auto& f : table)
        std::visit(
            [&](auto m) {
                using T = std::decay_t<decltype(std::declval<C&>().*m)>;
                if constexpr (settings::kIsInteger<T> || std::is_same_v<T, double>) {
                    constexpr bool integer = settings::kIsInteger<T>;
                    rl::TrainConfig c = baseConfig();
                    const double other = otherValue(double(proj(c).*m), f.range, integer);
                    proj(c).*m = T(other);
                    rl::TrainConfig back;
                    const std::string refused = testing::errorOf([&] { back = rl::TrainConfig::fromJson(c.toJson(), "c"); });
                    QVERIFY2(refused.empty(), (std::string(f.key) + ": " + refused).c_str());
                    QVERIFY2(double(proj(back).*m) == other, f.key);
                    for (bool low : {true, false}) {
                        const auto bad = outside(f.range, low, integer);
                        if (!bad || (integer && (*bad < double(std::numeric_limits<T>::lowest()) ||
                                                 *bad > double(std::numeric_limits<T>::max()))))
                            continue;  // not representable: the type itself is the bound
                        rl::TrainConfig b = baseConfig();
                        proj(b).*m = T(*bad);
                        const std::string msg = testing::errorOf([&] { b.validate(); });
                        const std::string what = std::string(f.key) + " = " + std::to_string(*bad) + ": " + msg;
                        QVERIFY2(msg.find(std::string("'") + f.key + "'") != std::string::npos, what.c_str());
                        QVERIFY2(msg.find(f.range.text(integer)) != std::string::npos, what.c_str());
                        const std::string read = testing::errorOf([&] { rl::TrainConfig::fromJson(b.toJson(), "run.json"); });
                        QVERIFY2(read.find("run.json") != std::string::npos && read.find(f.key) != std::string::npos, read.c_str());
                    }
                }
            },
            f.member);
}

// Each flag of `table` is in the usage with its default, sets its field, and out of its range is a
// usage error naming the flag and the range.
template <class C>
void checkFlags(const settings::Table<C>& table, const C& defaults, const std::string& usage) {
    for (const auto& f : table) {
        if (!f.flag) continue;
        const std::string line = app::usageLine(f, defaults);
        QVERIFY2(usage.find(line) != std::string::npos, line.c_str());
        const std::string shown = f.defaultText ? f.defaultText : settings::valueText(defaults, f);
        if (!shown.empty()) QVERIFY2(line.find("[" + shown + "]") != std::string::npos, line.c_str());
        std::visit(
            [&](auto m) {
                using T = std::decay_t<decltype(std::declval<C&>().*m)>;
                if constexpr (settings::kIsInteger<T> || std::is_same_v<T, double>) {
                    constexpr bool integer = settings::kIsInteger<T>;
                    const double other = otherValue(double(defaults.*m), f.range, integer);
                    char text[64];
                    std::snprintf(text, sizeof text, integer ? "%.0f" : "%.17g", other);
                    C set = defaults;
                    app::applyFlags(app::Args({std::string("--") + f.flag, text}, {f.flag}, {}), table, set);
                    QVERIFY2(double(set.*m) == other, f.flag);
                    for (bool low : {true, false}) {
                        const auto bad = outside(f.range, low, integer);
                        if (!bad || (integer && std::abs(*bad) > 9e18)) continue;
                        std::snprintf(text, sizeof text, integer ? "%.0f" : "%.17g", *bad);
                        C refused = defaults;
                        const std::string msg =
                            testing::errorOf([&] { app::applyFlags(app::Args({std::string("--") + f.flag, text}, {f.flag}, {}), table, refused); });
                        const std::string what = std::string(f.flag) + " " + text + ": " + msg;
                        QVERIFY2(msg.find(std::string("--") + f.flag) != std::string::npos, what.c_str());
                        QVERIFY2(msg.find(f.range.text(integer)) != std::string::npos, what.c_str());
                    }
                }
            },
            f.member);
    }
}

class TestSettings : public QObject {
    Q_OBJECT

    // Each table's fields: one key each, found in the config's JSON with the config's value.
    template <class C>
    void checkKeys(const settings::Table<C>& table, const C& c, const Json& j, std::set<std::string>& flags) {
        std::set<std::string> keys;
        for (const auto& f : table) {
            QVERIFY2(keys.insert(f.key).second, f.key);
            if (f.flag) QVERIFY2(flags.insert(f.flag).second, f.flag);
            QVERIFY2(f.help && *f.help, f.key);
            if (f.omitWhenDefault && settings::valueOf(c, f) == settings::valueOf(C{}, f)) {
                QVERIFY2(!j.contains(f.key), f.key);
                continue;
            }
            QVERIFY2(j.contains(f.key), f.key);
            QCOMPARE(j.at(f.key), settings::valueOf(c, f));
        }
    }

private Q_SLOTS:
    void everyFieldIsInTheJsonOnce() {
        const rl::TrainConfig c = baseConfig();
        const Json j = c.toJson();
        std::set<std::string> flags;
        checkKeys(rl::TrainConfig::fields(), c, j, flags);
        checkKeys(rl::envFields(), c.env, j.at("env"), flags);
        checkKeys(rl::AgentConfig::fields(), c.crl, j.at("crl"), flags);
        // The JSON holds nothing undeclared but the sub-configs and the per-DOF arrays.
        std::set<std::string> declared = {"crl", "env", "simulator"};
        for (const auto& f : rl::TrainConfig::fields()) declared.insert(f.key);
        for (const auto& [key, value] : j.items()) QVERIFY2(declared.count(key), key.c_str());
    }

    void everyNumberRoundTripsAndIsRangeChecked() {
        checkNumbers(rl::TrainConfig::fields(), [](auto& c) -> auto& { return c; });
        checkNumbers(rl::envFields(), [](auto& c) -> auto& { return c.env; });
        checkNumbers(rl::AgentConfig::fields(), [](auto& c) -> auto& { return c.crl; });
    }

    void everyFlagSetsItsFieldAndIsInTheUsage() {
        const std::string usage = usageOfTrain();
        QVERIFY(!usage.empty());
        const rl::TrainConfig defaults;
        checkFlags(rl::TrainConfig::fields(), defaults, usage);
        checkFlags(rl::envFields(), defaults.env, usage);
        checkFlags(rl::AgentConfig::fields(), defaults.crl, usage);
    }

    // What a resumed run may change is what its table says, and nothing else is dropped from the
    // comparison.
    void theResumeComparisonFollowsTheTable() {
        const Json all = baseConfig().toJson();
        const Json part = rl::TrainConfig::trainingPart(all);
        for (const auto& f : rl::TrainConfig::fields()) QCOMPARE(part.contains(f.key), !f.resumable);
        QCOMPARE(part.size() + settings::resumableKeys(rl::TrainConfig::fields()).size(), all.size());
    }
};

QTEST_GUILESS_MAIN(TestSettings)
#include "test_settings.moc"
