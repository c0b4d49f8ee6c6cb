// The declared settings (common/settings.h) of the training run, the environment, the agent, the
// simulator, the evaluation and the calibration (its settings and the model file's record): for
// every declared field, the JSON, the validation, the command-line flag and the usage text agree,
// so that adding a field is its one declaration plus its use.

#include "cli_args.h"
#include "cli_settings.h"
#include "common/error.h"
#include "eval/evaluator.h"
#include "eval/goal_confidence.h"
#include "rl/model_info.h"
#include "rl/train_config.h"
#include "test_util.h"

#include <QProcess>
#include <QtTest/QtTest>

#include <cmath>
#include <functional>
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
    if (x == v && !integer && std::isfinite(r.hi)) x = (v + r.hi) / 2;  // 0 in the middle of a symmetric range
    return x;
}

// A configuration as its tests see it: a value every field can be changed on alone, its JSON both
// ways (the reader validates, errors naming the context) and its validation.
template <class Root>
struct Subject {
    std::function<Root()> base;
    std::function<Json(const Root&)> toJson;
    std::function<Root(const Json&, const std::string&)> fromJson;
    std::function<void(const Root&)> validate;
};

// A configuration no file records (the calibration's, the evaluation's): its table's own JSON,
// read and then validated as a reader would.
template <class C>
Subject<C> tableSubject(std::function<C()> base) {
    return {base,
            [](const C& c) {
                Json j = Json::object();
                settings::write(c, C::fields(), j);
                return j;
            },
            [](const Json& j, const std::string& ctx) {
                C c;
                settings::read(c, C::fields(), j, ctx);
                try {
                    c.validate();
                } catch (const Error& e) {
                    throw Error(ctx + ": " + e.what());
                }
                return c;
            },
            [](const C& c) { c.validate(); }};
}

Subject<rl::TrainConfig> trainSubject() {
    return {baseConfig, [](const rl::TrainConfig& c) { return c.toJson(); }, &rl::TrainConfig::fromJson,
            [](const rl::TrainConfig& c) { c.validate(); }};
}

Subject<usim::SimulatorConfig> simulatorSubject() {
    return {[] { return usim::SimulatorConfig{}; }, [](const usim::SimulatorConfig& c) { return c.toJson(); },
            &usim::SimulatorConfig::fromJson, [](const usim::SimulatorConfig& c) { c.validate(); }};
}

// A calibration record whose thresholds every field can be changed on alone, with an unsure rule.
eval::GoalConfidence baseCalibration() {
    eval::GoalConfidence g;
    g.closerScore = 0.2, g.atGoalScore = 0.5, g.unsureScore = -1;
    g.cohort = "default", g.split = "val", g.patients = 3, g.samples = 60, g.seed = 7;
    g.confusion = {{{10, 5, 1}, {4, 20, 2}, {0, 3, 15}}};
    eval::UnsureRule r;
    r.feature = eval::UnsureFeature::SearchMargin;
    r.threshold = 1.25, r.reachedStarts = 90, r.missedStarts = 30, r.reachedUnsureShare = 0.04, r.missedUnsureShare = 0.6;
    g.unsureRule = r;
    return g;
}

Subject<eval::GoalConfidence> calibrationRecordSubject() {
    return {baseCalibration, [](const eval::GoalConfidence& g) { return g.toJson(); }, &eval::GoalConfidence::fromJson,
            [](const eval::GoalConfidence& g) { g.validate(); }};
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

// `j` with only the keys `shape` has, at every level of objects.
Json restrictedTo(const Json& j, const Json& shape) {
    if (!j.is_object() || !shape.is_object()) return j;
    Json out = Json::object();
    for (const auto& [key, value] : shape.items())
        if (j.contains(key)) out[key] = restrictedTo(j.at(key), value);
    return out;
}

std::string usageOf(const QString& command) {
    QProcess p;
    p.start(TEE_CLI_PATH, {command, "--help"});
    if (!p.waitForFinished(60000)) return "";
    return p.readAllStandardOutput().toStdString();
}

} // namespace

// Each number of `table` (the fields of proj(config)) changed alone reads back from the JSON;
// out of its range it is refused by validation and by the JSON reader, with the JSON key and the
// range.
template <class Root, class C, class Proj>
void checkNumbers(const settings::Table<C>& table, Proj proj, const Subject<Root>& subject) {
    for (const auto& f : table)
        std::visit(
            [&](auto m) {
                using T = std::decay_t<decltype(std::declval<C&>().*m)>;
                if constexpr (settings::kIsInteger<T> || std::is_same_v<T, double>) {
                    constexpr bool integer = settings::kIsInteger<T>;
                    Root c = subject.base();
                    const double other = otherValue(double(proj(c).*m), f.range, integer);
                    proj(c).*m = T(other);
                    Root back;
                    const std::string refused = testing::errorOf([&] { back = subject.fromJson(subject.toJson(c), "c"); });
                    QVERIFY2(refused.empty(), (std::string(f.key) + ": " + refused).c_str());
                    QVERIFY2(double(proj(back).*m) == other, f.key);
                    for (bool low : {true, false}) {
                        const auto bad = outside(f.range, low, integer);
                        if (!bad || (integer && (*bad < double(std::numeric_limits<T>::lowest()) ||
                                                 *bad > double(std::numeric_limits<T>::max()))))
                            continue;  // not representable: the type itself is the bound
                        Root b = subject.base();
                        proj(b).*m = T(*bad);
                        const std::string msg = testing::errorOf([&] { subject.validate(b); });
                        const std::string what = std::string(f.key) + " = " + std::to_string(*bad) + ": " + msg;
                        QVERIFY2(msg.find(std::string("'") + f.key + "'") != std::string::npos, what.c_str());
                        QVERIFY2(msg.find(f.range.text(integer)) != std::string::npos, what.c_str());
                        const std::string read = testing::errorOf([&] { subject.fromJson(subject.toJson(b), "run.json"); });
                        QVERIFY2(read.find("run.json") != std::string::npos && read.find(f.key) != std::string::npos &&
                                     read.find(f.range.text(integer)) != std::string::npos,
                                 (what + " / read: " + read).c_str());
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

    // The keys of `j` are the table's and `others` (the sub-objects, the hand-written parts).
    template <class C>
    void checkNothingUndeclared(const settings::Table<C>& table, const Json& j, std::set<std::string> others) {
        for (const auto& f : table) others.insert(f.key);
        for (const auto& [key, value] : j.items()) QVERIFY2(others.count(key), key.c_str());
    }

private Q_SLOTS:
    void everyFieldIsInTheJsonOnce() {
        const rl::TrainConfig c = baseConfig();
        const Json j = c.toJson();
        std::set<std::string> flags;
        checkKeys(rl::TrainConfig::fields(), c, j, flags);
        checkKeys(env::EnvConfig::fields(), c.env, j.at("env"), flags);
        checkKeys(rl::AgentConfig::fields(), c.crl, j.at("crl"), flags);
        // The JSON holds nothing undeclared but the sub-configs and the per-DOF arrays.
        checkNothingUndeclared(rl::TrainConfig::fields(), j, {"crl", "env", "simulator"});
        checkNothingUndeclared(env::EnvConfig::fields(), j.at("env"), {"start_perturbation", "goal_perturbation", "action_scale"});
        checkNothingUndeclared(rl::AgentConfig::fields(), j.at("crl"), {"preset"});
        // The simulator: its two objects, in the run config as in the model file.
        std::set<std::string> simFlags;
        checkKeys(usim::SectorConfig::fields(), c.sim.sector, j.at("simulator").at("sector"), simFlags);
        checkKeys(usim::EchoConfig::fields(), c.sim.echo, j.at("simulator").at("echo"), simFlags);
        checkNothingUndeclared(usim::SectorConfig::fields(), j.at("simulator").at("sector"), {});
        checkNothingUndeclared(usim::EchoConfig::fields(), j.at("simulator").at("echo"), {});
        QCOMPARE(j.at("simulator").size(), size_t(2));
        // The model file's calibration record: the bands' definitions, the confusion matrix and
        // the feature and pose check of the unsure rule beside the tables.
        const eval::GoalConfidence g = baseCalibration();
        const Json gj = g.toJson();
        std::set<std::string> none;
        checkKeys(eval::GoalConfidence::fields(), g, gj, none);
        checkKeys(eval::UnsureRule::fields(), *g.unsureRule, gj.at("unsure_rule"), none);
        checkNothingUndeclared(eval::GoalConfidence::fields(), gj,
                               {"closer_position_mm", "closer_angle_deg", "at_goal_position_mm", "at_goal_angle_deg", "confusion", "unsure_rule"});
        checkNothingUndeclared(eval::UnsureRule::fields(), gj.at("unsure_rule"), {"feature", "pose_check"});
        // The evaluation's and the calibration's settings: one key and one flag each.
        std::set<std::string> evalFlags, calibrationFlags;
        const eval::EvalConfig e;
        Json ej = Json::object();
        settings::write(e, eval::EvalConfig::fields(), ej);
        checkKeys(eval::EvalConfig::fields(), e, ej, evalFlags);
        const eval::CalibrationConfig k;
        Json kj = Json::object();
        settings::write(k, eval::CalibrationConfig::fields(), kj);
        checkKeys(eval::CalibrationConfig::fields(), k, kj, calibrationFlags);
    }

    // A required field missing from a record is refused, naming it.
    void aRequiredFieldIsRefusedWhenMissing() {
        for (const auto& f : eval::GoalConfidence::fields()) {
            if (!f.required) continue;
            Json j = baseCalibration().toJson();
            j.erase(f.key);
            const std::string msg = testing::errorOf([&] { eval::GoalConfidence::fromJson(j, "model"); });
            QVERIFY2(msg.find(std::string("'") + f.key + "' is missing") != std::string::npos, msg.c_str());
        }
        Json j = baseCalibration().toJson();
        j["unsure_rule"].erase("threshold");
        const std::string msg = testing::errorOf([&] { eval::GoalConfidence::fromJson(j, "model"); });
        QVERIFY2(msg.find("unsure_rule: field 'threshold' is missing") != std::string::npos, msg.c_str());
    }

    void everyNumberRoundTripsAndIsRangeChecked() {
        checkNumbers(rl::TrainConfig::fields(), [](auto& c) -> auto& { return c; }, trainSubject());
        checkNumbers(env::EnvConfig::fields(), [](auto& c) -> auto& { return c.env; }, trainSubject());
        checkNumbers(rl::AgentConfig::fields(), [](auto& c) -> auto& { return c.crl; }, trainSubject());
        checkNumbers(usim::SectorConfig::fields(), [](auto& c) -> auto& { return c.sector; }, simulatorSubject());
        checkNumbers(usim::EchoConfig::fields(), [](auto& c) -> auto& { return c.echo; }, simulatorSubject());
        // The run config's simulator is the simulator's own.
        checkNumbers(usim::SectorConfig::fields(), [](auto& c) -> auto& { return c.sim.sector; }, trainSubject());
        checkNumbers(eval::GoalConfidence::fields(), [](auto& g) -> auto& { return g; }, calibrationRecordSubject());
        checkNumbers(eval::UnsureRule::fields(), [](auto& g) -> auto& { return *g.unsureRule; }, calibrationRecordSubject());
        checkNumbers(eval::CalibrationConfig::fields(), [](auto& c) -> auto& { return c; },
                     tableSubject<eval::CalibrationConfig>([] { return eval::CalibrationConfig{}; }));
        checkNumbers(eval::EvalConfig::fields(), [](auto& c) -> auto& { return c; },
                     tableSubject<eval::EvalConfig>([] { return eval::EvalConfig{}; }));
    }

    // The environment's per-DOF arrays and the observation size are checked beside the table,
    // their errors naming the JSON key and the range too.
    void theEnvironmentsOtherChecksNameTheKey() {
        env::EnvConfig e;
        e.startPerturbation.omniplaneDeg = -1;
        std::string msg = testing::errorOf([&] { e.validate(); });
        QVERIFY2(msg.find("'start_perturbation'") != std::string::npos && msg.find(">= 0") != std::string::npos, msg.c_str());
        e = {};
        e.actionScale.advanceMm = 0;
        msg = testing::errorOf([&] { e.validate("TrainConfig: env"); });
        QVERIFY2(msg.find("TrainConfig: env: field 'action_scale'") != std::string::npos && msg.find("> 0") != std::string::npos, msg.c_str());
        e = {};
        e.observationSize = 600;
        msg = testing::errorOf([&] { e.validate(); });
        QVERIFY2(msg.find("'observation_size'") != std::string::npos && msg.find("64..512") != std::string::npos, msg.c_str());
        e = {};
        e.crossViewGoalShare = e.randomGoalShare = 0.75;
        msg = testing::errorOf([&] { e.validate(); });
        QVERIFY2(msg.find("'cross_view_goal_share' + 'random_goal_share'") != std::string::npos, msg.c_str());
        usim::SimulatorConfig sim;
        sim.sector.polarGrid = "fine";
        msg = testing::errorOf([&] { usim::SimulatorConfig::fromJson(sim.toJson(), "model"); });
        QVERIFY2(msg.find("model: SimulatorConfig: sector: field 'polar_grid'") != std::string::npos, msg.c_str());
    }

    void everyFlagSetsItsFieldAndIsInTheUsage() {
        const std::string usage = usageOf("train");
        QVERIFY(!usage.empty());
        const rl::TrainConfig defaults;
        checkFlags(rl::TrainConfig::fields(), defaults, usage);
        checkFlags(env::EnvConfig::fields(), defaults.env, usage);
        checkFlags(rl::AgentConfig::fields(), defaults.crl, usage);
        const std::string evalUsage = usageOf("eval");
        QVERIFY(!evalUsage.empty());
        checkFlags(eval::EvalConfig::fields(), eval::EvalConfig{}, evalUsage);
        const std::string calibrateUsage = usageOf("calibrate");
        QVERIFY(!calibrateUsage.empty());
        checkFlags(eval::CalibrationConfig::fields(), eval::CalibrationConfig{}, calibrateUsage);
        // The simulator's one flag, bench's --polar-grid (its usage is bench's paragraph).
        QVERIFY(usageOf("bench").find("--polar-grid matched|fixed128") != std::string::npos);
        usim::SectorConfig sector;
        app::applyFlags(app::Args({"--polar-grid", "fixed128"}, {"polar-grid"}, {}), usim::SectorConfig::fields(), sector);
        QCOMPARE(sector.polarGrid, std::string("fixed128"));
    }

    // The records the shipped models hold (the run config with its simulator, the calibration)
    // write back byte for byte as they were read: the tables write what the files say.
    void theShippedModelsRecordsWriteBackAsRead() {
        for (const char* name : {"crl-ba.teemodel", "crl-ba-laa.teemodel"}) {
            const std::string path = std::string(TEE_MODELS_DIR) + "/" + name;
            const rl::ModelInfo m = rl::ModelInfo::read(path);
            const Json& run = m.extra.at("train_config");
            // (The run config also gains the fields declared since the model was trained.)
            QCOMPARE(restrictedTo(rl::TrainConfig::fromJson(run, path).toJson(), run).dump(), run.dump());
            QCOMPARE(m.simulator.toJson().dump(), run.at("simulator").dump());
            const Json& record = m.extra.at(eval::kGoalConfidenceKey);
            QCOMPARE(eval::GoalConfidence::fromJson(record, path).toJson().dump(), record.dump());
        }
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
