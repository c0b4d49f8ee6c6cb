// tee-cli's command line through Qt's parser: both option forms, switches, positional
// arguments (also after "--"), the typed getters' range checks, and the usage errors for an
// unknown option, a missing value and a switch given a value.

#include "cli_args.h"
#include "test_util.h"

#include <QtTest/QtTest>

using namespace teesim;

class TestCliArgs : public QObject {
    Q_OBJECT
private Q_SLOTS:
    void bothOptionFormsAndSwitches() {
        const app::Args a({"--out=run", "--steps", "12", "model.teemodel", "--resume", "--ratio", "-0.5"}, {"out", "steps", "ratio"}, {"resume", "help"});
        QCOMPARE(a.get("out"), std::string("run"));
        QCOMPARE(a.getInt("steps", 0, 1, 100), 12L);
        QCOMPARE(a.getDouble("ratio", 0), -0.5);  // a value may start with a minus
        QVERIFY(a.has("resume") && !a.has("help"));
        QCOMPARE(a.positional(), std::vector<std::string>{"model.teemodel"});
        QCOMPARE(a.get("missing", "fallback"), std::string("fallback"));
        // The last of a repeated option wins; "--" ends the options.
        const app::Args b({"--out", "a", "--out", "b", "--", "--not-an-option"}, {"out"}, {});
        QCOMPARE(b.get("out"), std::string("b"));
        QCOMPARE(b.positional(), std::vector<std::string>{"--not-an-option"});
    }

    void typedValuesAreChecked() {
        const app::Args a({"--steps", "12x", "--size", "1e400", "--envs", "999"}, {"steps", "size", "envs"}, {});
        QVERIFY(testing::errorOf([&] { a.getInt("steps", 0, 1, 100); }).find("'12x' is not an integer") != std::string::npos);
        QVERIFY(testing::errorOf([&] { a.getDouble("size", 0); }).find("is not a number") != std::string::npos);
        QCOMPARE(testing::errorOf([&] { a.getInt("envs", 1, 1, 256); }), std::string("option --envs: 999 is outside 1..256"));
    }

    void usageErrorsNameTheOption() {
        QCOMPARE(testing::errorOf([] { app::Args({"--bogus", "1"}, {"out"}, {}); }), std::string("unknown option --bogus"));
        QVERIFY(testing::errorOf([] { app::Args({"--out"}, {"out"}, {}); }).find("'--out'") != std::string::npos);
        QVERIFY(testing::errorOf([] { app::Args({"--help=3"}, {}, {"help"}); }).find("'--help'") != std::string::npos);
    }
};

QTEST_GUILESS_MAIN(TestCliArgs)
#include "test_cli_args.moc"
