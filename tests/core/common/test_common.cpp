#include "common/atomic_file.h"
#include "common/error.h"
#include "common/json_util.h"
#include "common/lru_cache.h"
#include "common/memory.h"
#include "common/resources.h"
#include "common/rng.h"

#include <QtTest/QtTest>

#include <QTemporaryDir>

#include <filesystem>
#include <fstream>
#include <map>
#include <mutex>
#include <thread>

using namespace teesim;
namespace fs = std::filesystem;

class TestCommon : public QObject {
    Q_OBJECT
private Q_SLOTS:
    void allocationsBeyondFreeMemoryAreRefusedByName() {
        const uint64_t free = availableMemoryBytes();
        QVERIFY(free > (uint64_t(64) << 20));  // /proc/meminfo is read
        requireMemory("small.nii", 1 << 20, "to read it");  // fits: no error
        try {
            requireMemory("huge.nii", free * 4, "to read this NIfTI image");
            QFAIL("no refusal");
        } catch (const Error& e) {
            const std::string m = e.what();
            QVERIFY2(m.rfind("huge.nii: needs ", 0) == 0 && m.find("MB of memory is available") != std::string::npos, m.c_str());
        }
    }

    void staleTempFilesOfKilledWritersAreRemoved() {
        QTemporaryDir tmp;
        QVERIFY(tmp.isValid());
        const fs::path d = tmp.path().toStdString();
        // pid 1 runs (init); a pid beyond the kernel's limit cannot.
        for (const char* name : {"a.json.tmp.1", "b.bin.tmp.99999999", "c.teemodel", "d.tmp.x"}) std::ofstream(d / name) << "x";
        QCOMPARE(removeStaleTempFiles(d.string()), 1);
        QVERIFY(fs::exists(d / "a.json.tmp.1") && !fs::exists(d / "b.bin.tmp.99999999"));
        QVERIFY(fs::exists(d / "c.teemodel") && fs::exists(d / "d.tmp.x"));
    }

    void rngIsDeterministicAndSeedSensitive() {
        Rng a(7), b(7), c(8);
        bool differs = false;
        for (int i = 0; i < 100; ++i) {
            const uint64_t x = a.nextU64();
            QCOMPARE(x, b.nextU64());
            differs |= x != c.nextU64();
        }
        QVERIFY(differs);
    }
    void rngNormalHasUnitMoments() {
        Rng r(3);
        double s = 0, s2 = 0;
        const int n = 200000;
        for (int i = 0; i < n; ++i) {
            const double x = r.normal();
            s += x;
            s2 += x * x;
        }
        QVERIFY(std::abs(s / n) < 0.01);
        QVERIFY(std::abs(s2 / n - 1.0) < 0.02);
    }
    void rngStateRoundTrips() {
        Rng a(11);
        a.normal();
        const auto st = a.state();
        const double expect = a.normal();
        Rng b(0);
        b.setState(st);
        QCOMPARE(b.normal(), expect);
    }
    void jsonErrorsNameFileAndField() {
        QTemporaryDir tmp;
        QVERIFY(tmp.isValid());
        const fs::path dir = tmp.path().toStdString();
        const std::string bad = (dir / "bad.json").string();
        std::ofstream(bad) << "{ \"a\": 1, ";
        try {
            loadJsonFile(bad);
            QFAIL("no error for malformed JSON");
        } catch (const Error& e) {
            QVERIFY(std::string(e.what()).find(bad) != std::string::npos);
        }
        const Json j = Json::parse(R"({"n": "text"})");
        try {
            requireField<int>(j, "n", "cfg.json");
            QFAIL("no error for wrong type");
        } catch (const Error& e) {
            QVERIFY(std::string(e.what()).find("'n'") != std::string::npos);
        }
        try {
            requireField<int>(j, "missing", "cfg.json");
            QFAIL("no error for a missing field");
        } catch (const Error& e) {
            QVERIFY(std::string(e.what()).find("missing") != std::string::npos);
        }
    }
    void atomicWriteReplacesWholeFile() {
        QTemporaryDir tmp;
        QVERIFY(tmp.isValid());
        const fs::path dir = tmp.path().toStdString();
        const std::string path = (dir / "out.txt").string();
        writeFileAtomic(path, std::string("first version, long"));
        writeFileAtomic(path, std::string("second"));
        std::ifstream in(path);
        std::string s((std::istreambuf_iterator<char>(in)), {});
        QCOMPARE(s, std::string("second"));
        for (const auto& e : fs::directory_iterator(dir))
            QVERIFY2(e.path().string().find(".tmp.") == std::string::npos, "temporary file left behind");
        QVERIFY_THROWS_EXCEPTION(Error, writeFileAtomic((dir / "no_such_dir" / "x.txt").string(), std::string("x")));
    }

    void shippedModelFollowsTheCohort() {
        // A resources/ folder with models/ beside it, as in the source tree and the package.
        QTemporaryDir tmp;
        QVERIFY(tmp.isValid());
        const std::filesystem::path root = tmp.path().toStdString();
        std::filesystem::create_directories(root / "resources");
        std::filesystem::create_directories(root / "models");
        qputenv("TEE_RESOURCE_DIR", (root / "resources").string().c_str());
        const std::string base = (root / "models" / "crl-ba.teemodel").string(), laa = (root / "models" / "crl-ba-laa.teemodel").string();
        QCOMPARE(teesim::shippedModelPath(), base);
        QCOMPARE(teesim::shippedModelPath("laa"), base);  // no LAA model: the general one
        std::ofstream(laa) << "x";
        QCOMPARE(teesim::shippedModelPath("laa"), laa);
        QCOMPARE(teesim::shippedModelPath("default"), base);
        qunsetenv("TEE_RESOURCE_DIR");
    }

    void lruCacheBuildsOnceAndEvictsTheLeastRecent() {
        teesim::LruCache<std::shared_ptr<int>> cache(2);
        std::map<std::string, int> builds;
        std::mutex m;
        auto get = [&](const std::string& k) {
            return cache.get(k, [&] {
                std::lock_guard lock(m);
                ++builds[k];
                return std::make_shared<int>(int(k[0]));
            });
        };
        QCOMPARE(*get("a"), int('a'));
        get("b");
        get("a");  // a is now the most recent
        get("c");  // evicts b
        QCOMPARE(cache.keys(), (std::vector<std::string>{"a", "c"}));
        get("b");
        QCOMPARE(builds["a"], 1);
        QCOMPARE(builds["b"], 2);
        // Concurrent requests for one key share one build.
        std::vector<std::thread> threads;
        std::vector<std::shared_ptr<int>> got(8);
        for (int t = 0; t < 8; ++t) threads.emplace_back([&, t] { got[size_t(t)] = get("d"); });
        for (auto& t : threads) t.join();
        QCOMPARE(builds["d"], 1);
        for (const auto& g : got) QVERIFY(g == got[0]);
        // A failed build caches nothing and the next request builds again.
        QVERIFY_THROWS_EXCEPTION(std::runtime_error, cache.get("e", []() -> std::shared_ptr<int> { throw std::runtime_error("x"); }));
        QCOMPARE(*cache.get("e", [] { return std::make_shared<int>(5); }), 5);
    }
};

QTEST_APPLESS_MAIN(TestCommon)
#include "test_common.moc"
