// Data-parallel training on localhost: tee-cli train with --world-size 2, one process per
// rank, as a user launches it. Every run's master listens on a port the system picks
// (--master 127.0.0.1:0) and tells the other rank through --master-port-file.

#include "common/rng.h"
#include "rl/crl_agent.h"
#include "rl/replay_buffer.h"
#include "test_util.h"

#include <QtTest/QtTest>

#include <QFile>
#include <QProcess>
#include <QRegularExpression>
#include <QTcpServer>
#include <QTemporaryDir>

#include <chrono>
#include <filesystem>
#include <fstream>

using namespace teesim;
namespace fs = std::filesystem;

namespace {

// A small run: 2 patients per rank, 2 environments, 10-step episodes, a checkpoint every
// 160 run steps, one thread per rank (bit-reproducible); rank 0 writes its port to portFile.
QStringList smallRun(const QString& portFile) {
    return {"--patients", "4", "--steps", "800", "--envs", "2", "--threads", "1", "--learner-threads", "1",
            "--learning-starts", "80", "--batch", "16", "--episode-length", "10", "--checkpoint-every", "160",
            "--log-every", "160", "--updates-per-step", "0.25", "--world-size", "2", "--master", "127.0.0.1:0",
            "--master-port-file", portFile, "--dist-timeout", "20"};
}

// A port no process listens on (the system's pick, released again).
quint16 freePort() {
    QTcpServer s;
    if (!s.listen(QHostAddress::LocalHost, 0)) return 0;
    return s.serverPort();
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

// Both ranks of one run (rank 1 started first); returns each rank's exit code.
std::pair<int, int> runBoth(const QStringList& common, const QString& portFile, QString* out0 = nullptr, QString* out1 = nullptr) {
    Rank r0, r1;
    r1.start(common + smallRun(portFile) + QStringList{"--rank", "1"});
    r0.start(common + smallRun(portFile) + QStringList{"--rank", "0"});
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
        QVERIFY(dir.isValid());
        const QString out = dir.path() + "/run", portFile = dir.filePath("master-port");
        // A port file an earlier run left behind, naming a port no one listens on: rank 1
        // (started first) reads it, cannot connect, and reads again until rank 0 replaced it.
        const quint16 stale = freePort();
        QVERIFY(stale != 0);
        {
            QFile f(portFile);
            QVERIFY(f.open(QIODevice::WriteOnly));
            f.write(QByteArray::number(stale) + "\n");
        }
        QString log0, log1;
        const auto [c0, c1] = runBoth({"train", "--out", out}, portFile, &log0, &log1);
        QVERIFY2(c0 == 0 && c1 == 0, qPrintable(log0 + log1));
        QVERIFY2(!QFile::exists(portFile), "rank 0 removes its port file when it leaves the run");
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
        auto [a0, a1] = runBoth({"train", "--out", straight}, dir.filePath("port-straight"), &log0, &log1);
        QVERIFY2(a0 == 0 && a1 == 0, qPrintable(log0 + log1));

        // The same run, rank 1 killed once the first checkpoint is committed.
        Rank r0, r1;
        const QString portFile = dir.filePath("port-killed");
        r1.start(QStringList{"train", "--out", killed} + smallRun(portFile) + QStringList{"--rank", "1"});
        r0.start(QStringList{"train", "--out", killed} + smallRun(portFile) + QStringList{"--rank", "0"});
        const std::string k = killed.toStdString();
        // A hang guard only: the wait ends when the checkpoint is there.
        const auto deadline = std::chrono::steady_clock::now() + std::chrono::milliseconds(testing::kAsyncWaitMs);
        while (!fs::exists(k + "/rank1-160.teemodel") || !fs::exists(k + "/checkpoint.teemodel")) {
            QVERIFY2(std::chrono::steady_clock::now() < deadline, "no checkpoint");
            const bool ended = r0.p->waitForFinished(10) || r1.p->waitForFinished(10);
            QVERIFY2(!ended, qPrintable("a rank ended before the first checkpoint:\n" + r0.output() + r1.output()));
        }
        r1.p->kill();
        r1.finish();
        // Rank 0 stops by itself, with an error naming the rank that died (not on its own
        // timeout: --dist-timeout 20 s; the wait is a hang guard, not a measure of speed).
        const int code0 = r0.finish(testing::kAsyncWaitMs);
        const QString out0 = r0.output();
        QVERIFY2(code0 == 1, qPrintable(out0));
        QVERIFY2(out0.contains("rank 0: rank 1 stopped or became unreachable"), qPrintable(out0));
        // ... because it saw the connection to rank 1 go, not because a collective timed out.
        QVERIFY2(!out0.contains("Timed out") && !out0.contains("timed out"), qPrintable(out0));
        // The committed checkpoint is valid: both ranks resume and finish the run, and end
        // with the uninterrupted run's weights.
        auto [b0, b1] = runBoth({"train", "--resume", killed}, dir.filePath("port-resumed"), &log0, &log1);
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
        auto [a0, a1] = runBoth({"train", "--out", out}, dir.filePath("master-port"), &log0, &log1);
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
        QVERIFY(dir.isValid());
        auto run = [&](const QStringList& args) {
            QProcess p;
            p.setProcessChannelMode(QProcess::MergedChannels);
            p.start(TEE_CLI_PATH, args);
            if (!p.waitForFinished(testing::kAsyncWaitMs)) return std::make_pair(-1, QString("did not finish: ") + args.join(' '));
            return std::make_pair(p.exitStatus() == QProcess::NormalExit ? p.exitCode() : -1, QString::fromUtf8(p.readAll()));
        };
        const QStringList base = {"train", "--out", dir.path() + "/r", "--patients", "4", "--steps", "100", "--envs", "2"};
        const QString portFile = dir.filePath("master-port");
        // Rank 1 never starts: rank 0 names it and the port it listened on once the timeout
        // has passed, writes no checkpoint and removes its port file.
        auto [code, out] = run(base + QStringList{"--world-size", "2", "--rank", "0", "--master", "127.0.0.1:0", "--master-port-file",
                                                  portFile, "--dist-timeout", "3"});
        QCOMPARE(code, 1);
        const auto where = QRegularExpression("rank 1 did not join the run at 127\\.0\\.0\\.1:(\\d+) within 3 s").match(out);
        QVERIFY2(where.hasMatch() && where.captured(1).toInt() > 0, qPrintable(out));
        QVERIFY(!fs::exists(dir.path().toStdString() + "/r/checkpoint.teemodel"));
        QVERIFY(!QFile::exists(portFile));
        // Rank 0 never starts: rank 1 says it found no port in the file.
        std::tie(code, out) = run(base + QStringList{"--world-size", "2", "--rank", "1", "--master", "127.0.0.1:0", "--master-port-file",
                                                     portFile, "--dist-timeout", "2"});
        QCOMPARE(code, 1);
        QVERIFY2(out.contains("rank 1 of 2: rank 0 wrote no port to " + portFile + " within 2 s"), qPrintable(out));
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
        std::tie(code, out) = run(base + QStringList{"--world-size", "2", "--master", "127.0.0.1:0"});
        QCOMPARE(code, 2);
        QVERIFY2(out.contains("--master HOST:0") && out.contains("needs --master-port-file"), qPrintable(out));
        // The master's port taken by another listener.
        QTcpServer holder;
        QVERIFY(holder.listen(QHostAddress::Any, 0));
        const QString taken = "127.0.0.1:" + QString::number(holder.serverPort());
        std::tie(code, out) = run({"train", "--out", dir.path() + "/q", "--patients", "4", "--steps", "100", "--world-size", "2",
                                   "--rank", "0", "--master", taken, "--dist-timeout", "3"});
        QCOMPARE(code, 1);
        QVERIFY2(out.contains("cannot listen on " + taken), qPrintable(out));
    }
};

QTEST_GUILESS_MAIN(TestDistributed)
#include "test_distributed.moc"
