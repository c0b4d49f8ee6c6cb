// Data-parallel training on localhost: tee-cli train with --world-size 2, one process per
// rank, as a user launches it.

#include "common/rng.h"
#include "rl/crl_agent.h"
#include "rl/replay_buffer.h"

#include <QtTest/QtTest>

#include <QProcess>
#include <QTemporaryDir>

#include <chrono>
#include <filesystem>
#include <fstream>
#include <thread>

using namespace teesim;
namespace fs = std::filesystem;

namespace {

// A small run: 2 patients per rank, 2 environments, 10-step episodes, a checkpoint every
// 160 run steps, one thread per rank (bit-reproducible).
QStringList smallRun(const QString& port) {
    return {"--patients", "4", "--steps", "800", "--envs", "2", "--threads", "1", "--learner-threads", "1",
            "--learning-starts", "80", "--batch", "16", "--episode-length", "10", "--checkpoint-every", "160",
            "--log-every", "160", "--updates-per-step", "0.25", "--world-size", "2", "--master", "127.0.0.1:" + port,
            "--dist-timeout", "20"};
}

struct Rank {
    std::unique_ptr<QProcess> p = std::make_unique<QProcess>();
    void start(const QStringList& args) {
        p->setProcessChannelMode(QProcess::MergedChannels);
        p->start(TEE_CLI_PATH, args);
        QVERIFY(p->waitForStarted());
    }
    int finish(int ms = 240000) {
        p->waitForFinished(ms);
        return p->exitStatus() == QProcess::NormalExit ? p->exitCode() : -1;
    }
    QString output() { return QString::fromUtf8(p->readAll()); }
};

// Both ranks of one run; returns each rank's exit code.
std::pair<int, int> runBoth(const QStringList& common, const QString& port, QString* out0 = nullptr, QString* out1 = nullptr) {
    Rank r0, r1;
    r1.start(common + smallRun(port) + QStringList{"--rank", "1"});
    r0.start(common + smallRun(port) + QStringList{"--rank", "0"});
    const int c0 = r0.finish(), c1 = r1.finish();
    if (out0) *out0 = r0.output();
    if (out1) *out1 = r1.output();
    return {c0, c1};
}

// The critic's loss and gradients on a fixed batch and the deterministic actions: equal
// bit for bit exactly when two agents hold the same weights.
std::pair<double, std::vector<float>> fingerprint(const std::string& checkpoint) {
    rl::AgentConfig c = rl::AgentConfig::fromPreset("crl-ba");
    c.batchSize = 16;
    rl::CrlAgent a(c);
    a.load(checkpoint, /*weightsOnly=*/true);
    a.reseed(9);
    auto [loss, grads] = a.criticLossAndGradients(rl::syntheticBatch(c, 4), false);
    const auto b = rl::syntheticBatch(c, 5);
    const auto act = a.act(b.observations.data(), b.goals.data(), true);
    grads.insert(grads.end(), act.begin(), act.end());
    return {loss, grads};
}

} // namespace

class TestDistributed : public QObject {
    Q_OBJECT
private Q_SLOTS:
    void initTestCase() { rl::setTorchThreads(1); }

    void twoRanksHoldTheSameWeights() {
        QTemporaryDir dir;
        const QString out = dir.path() + "/run";
        QString log0, log1;
        const auto [c0, c1] = runBoth({"train", "--out", out}, "29701", &log0, &log1);
        QVERIFY2(c0 == 0 && c1 == 0, qPrintable(log0 + log1));
        // Rank 0 writes the run's files; rank 1 its shard of the last checkpoint.
        const std::string d = out.toStdString();
        QVERIFY(fs::exists(d + "/checkpoint.teemodel") && fs::exists(d + "/model.teemodel"));
        QVERIFY(fs::exists(d + "/rank1-800.teemodel") && fs::exists(d + "/replay-r1-800.bin"));
        QVERIFY(log0.contains("(2 ranks)"));
        // 0.25 updates per rank step from step 80 of 400 per rank: 80 updates, each averaging
        // both ranks' gradients; the weights stay identical bit for bit.
        const Json h = rl::ModelInfo::read(d + "/checkpoint.teemodel").header;
        QVERIFY(h.at("extra").at("env_steps").get<int64_t>() == 800);
        const auto f0 = fingerprint(d + "/checkpoint.teemodel"), f1 = fingerprint(d + "/rank1-800.teemodel");
        QCOMPARE(f0.first, f1.first);
        QVERIFY(f0.second == f1.second);
        // And they are trained weights: a fresh agent differs.
        rl::AgentConfig c = rl::AgentConfig::fromPreset("crl-ba");
        c.batchSize = 16;
        rl::CrlAgent fresh(c);
        fresh.reseed(9);
        QVERIFY(std::abs(fresh.criticLossAndGradients(rl::syntheticBatch(c, 4), false).first - f0.first) > 1e-6);
    }

    void killedRankStopsTheOtherAndTheRunResumesExactly() {
        QTemporaryDir dir;
        const QString straight = dir.path() + "/straight", killed = dir.path() + "/killed";
        QString log0, log1;
        auto [a0, a1] = runBoth({"train", "--out", straight}, "29702", &log0, &log1);
        QVERIFY2(a0 == 0 && a1 == 0, qPrintable(log0 + log1));

        // The same run, rank 1 killed once the first checkpoint is committed.
        Rank r0, r1;
        r1.start(QStringList{"train", "--out", killed} + smallRun("29703") + QStringList{"--rank", "1"});
        r0.start(QStringList{"train", "--out", killed} + smallRun("29703") + QStringList{"--rank", "0"});
        const std::string k = killed.toStdString();
        const auto deadline = std::chrono::steady_clock::now() + std::chrono::seconds(180);
        while (!fs::exists(k + "/rank1-160.teemodel") || !fs::exists(k + "/checkpoint.teemodel")) {
            QVERIFY2(std::chrono::steady_clock::now() < deadline, "no checkpoint");
            std::this_thread::sleep_for(std::chrono::milliseconds(20));
        }
        r1.p->kill();
        r1.finish();
        // Rank 0 stops by itself (well within --dist-timeout) and names the rank.
        const auto t0 = std::chrono::steady_clock::now();
        const int code0 = r0.finish(60000);
        const double secs = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
        const QString out0 = r0.output();
        QVERIFY2(code0 == 1, qPrintable(out0));
        QVERIFY2(out0.contains("rank 1") && out0.contains("stopped"), qPrintable(out0));
        QVERIFY2(secs < 25, qPrintable(QString::number(secs)));
        // The committed checkpoint is valid: both ranks resume and finish the run, and end
        // with the uninterrupted run's weights.
        auto [b0, b1] = runBoth({"train", "--resume", killed}, "29704", &log0, &log1);
        QVERIFY2(b0 == 0 && b1 == 0, qPrintable(log0 + log1));
        const auto fs0 = fingerprint(straight.toStdString() + "/checkpoint.teemodel");
        const auto fk0 = fingerprint(k + "/checkpoint.teemodel");
        QCOMPARE(fk0.first, fs0.first);
        QVERIFY(fk0.second == fs0.second);
        // The replay shards of both ranks are the uninterrupted run's too.
        auto bytes = [](const std::string& p) {
            std::ifstream in(p, std::ios::binary);
            return std::string(std::istreambuf_iterator<char>(in), {});
        };
        QVERIFY(bytes(k + "/replay-r1-800.bin") == bytes(straight.toStdString() + "/replay-r1-800.bin"));
        QVERIFY(!fs::exists(k + "/rank1-160.teemodel"));  // superseded shards are removed
    }

    void resumingWithAnotherWorldSizeIsRefused() {
        QTemporaryDir dir;
        const QString out = dir.path() + "/run";
        QString log0, log1;
        auto [a0, a1] = runBoth({"train", "--out", out}, "29705", &log0, &log1);
        QVERIFY2(a0 == 0 && a1 == 0, qPrintable(log0 + log1));
        QProcess p;
        p.setProcessChannelMode(QProcess::MergedChannels);
        p.start(TEE_CLI_PATH, {"train", "--resume", out});
        QVERIFY(p.waitForFinished(60000));
        QCOMPARE(p.exitCode(), 1);
        QVERIFY2(QString::fromUtf8(p.readAll()).contains("--world-size 2"), "message names the world size");
    }

    void missingRankAndBadOptionsGiveClearErrors() {
        QTemporaryDir dir;
        auto run = [&](const QStringList& args, int ms = 60000) {
            QProcess p;
            p.setProcessChannelMode(QProcess::MergedChannels);
            p.start(TEE_CLI_PATH, args);
            p.waitForFinished(ms);
            return std::make_pair(p.exitCode(), QString::fromUtf8(p.readAll()));
        };
        const QStringList base = {"train", "--out", dir.path() + "/r", "--patients", "4", "--steps", "100", "--envs", "2"};
        // Rank 1 never starts: rank 0 names it within the timeout, writes no checkpoint.
        const auto t0 = std::chrono::steady_clock::now();
        auto [code, out] = run(base + QStringList{"--world-size", "2", "--rank", "0", "--master", "127.0.0.1:29706", "--dist-timeout", "3"});
        QCOMPARE(code, 1);
        QVERIFY2(out.contains("rank 1 did not join") && out.contains("127.0.0.1:29706"), qPrintable(out));
        QVERIFY(std::chrono::steady_clock::now() - t0 < std::chrono::seconds(30));
        QVERIFY(!fs::exists(dir.path().toStdString() + "/r/checkpoint.teemodel"));
        // Usage errors: exit 2 with the option named.
        std::tie(code, out) = run(base + QStringList{"--world-size", "0"});
        QCOMPARE(code, 2);
        QVERIFY(out.contains("--world-size"));
        std::tie(code, out) = run(base + QStringList{"--world-size", "2", "--rank", "2"});
        QCOMPARE(code, 2);
        QVERIFY(out.contains("--rank must be in 0..1"));
        std::tie(code, out) = run(base + QStringList{"--world-size", "2", "--master", "nohostport"});
        QCOMPARE(code, 2);
        QVERIFY(out.contains("HOST:PORT"));
        // The master's port taken by another process.
        QProcess holder;
        holder.start(TEE_CLI_PATH, base + QStringList{"--world-size", "2", "--rank", "0", "--master", "127.0.0.1:29707", "--dist-timeout", "20"});
        QVERIFY(holder.waitForStarted());
        std::this_thread::sleep_for(std::chrono::seconds(2));
        std::tie(code, out) =
            run({"train", "--out", dir.path() + "/q", "--patients", "4", "--steps", "100", "--world-size", "2", "--rank", "0",
                 "--master", "127.0.0.1:29707", "--dist-timeout", "3"});
        holder.kill();
        holder.waitForFinished();
        QCOMPARE(code, 1);
        QVERIFY2(out.contains("cannot listen on 127.0.0.1:29707"), qPrintable(out));
    }
};

QTEST_GUILESS_MAIN(TestDistributed)
#include "test_distributed.moc"
