// The training benchmark on a tiny run: its figures are consistent with each other (never its
// speed), it cleans up its scratch run, and a run stopped before learning gives no figures.

#include "rl/train_bench.h"

#include "test_util.h"
#include "tiny_training.h"

#include <QtTest/QtTest>

#include <cmath>
#include <filesystem>

using namespace teesim;
using namespace teesim::rl;
namespace fs = std::filesystem;

class TestTrainBench : public QObject {
    Q_OBJECT
private Q_SLOTS:
    void benchConfigIsTheDocumentedRun() {
        const TrainConfig c = trainBenchConfig();
        c.validate();
        QCOMPARE(c.crl.preset, std::string("crl-ba"));
        QCOMPARE(c.maxPatients, 8);
        QCOMPARE(c.updatesPerStep, 0.1);
        QVERIFY(c.totalSteps >= int64_t(1) << 40);  // stopped by time, not by a budget
    }

    void tinyRunGivesConsistentFigures() {
        const TrainConfig c = testing::tinyTrainConfig();  // 150 steps: ends at 160 by itself
        const std::string dir = (testing::processTempDir() / "bench").string();
        const auto f = benchmarkTraining(c, 3600, {}, dir);
        QVERIFY(f.has_value());
        QVERIFY(!fs::exists(dir));
        QVERIFY(f->envSteps > 0 && f->envSteps < 160);
        QVERIFY(f->updates > 0 && f->updates <= f->envSteps);
        QVERIFY(f->learningSeconds > 0 && f->totalSeconds >= f->learningSeconds);
        QVERIFY(std::isfinite(f->envStepsPerSec) && std::isfinite(f->updatesPerSec));
        QCOMPARE(f->envStepsPerSec, double(f->envSteps) / f->learningSeconds);
        QCOMPARE(f->updatesPerSec, double(f->updates) / f->learningSeconds);
    }

    void runStoppedBeforeLearningGivesNoFigures() {
        const std::string dir = (testing::processTempDir() / "stopped").string();
        QVERIFY(!benchmarkTraining(testing::tinyTrainConfig(), 3600, [] { return true; }, dir).has_value());
        QVERIFY(!fs::exists(dir));
    }

    void invalidConfigIsRefused() {
        TrainConfig c = testing::tinyTrainConfig();
        c.numEnvs = 0;
        QVERIFY_THROWS_EXCEPTION(Error, benchmarkTraining(c, 3600));
    }
};

QTEST_APPLESS_MAIN(TestTrainBench)
#include "test_train_bench.moc"
