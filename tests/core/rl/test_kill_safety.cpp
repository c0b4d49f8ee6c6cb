// Kill safety: a training run killed with SIGKILL at random points (also while it writes a
// checkpoint, its replay buffer or its model) always resumes, its checkpoint at every kill
// equals the uninterrupted run's at the same step, and it ends where the uninterrupted run
// ends; a model file killed mid-write is the previous or the next complete file, never a
// broken one. The children are this executable in a child mode, started and killed by
// QProcess (fork, exec, SIGKILL). TEE_KILL_SEED replays a sequence of kills.

#include "common/error.h"
#include "common/json_util.h"
#include "common/rng.h"
#include "rl/crl_agent.h"
#include "rl/model_file.h"
#include "rl/trainer.h"

#include "mid_write_kill.h"
#include "test_util.h"
#include "tiny_training.h"

#include <QCoreApplication>
#include <QProcess>
#include <QtTest/QtTest>

#include <chrono>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <map>
#include <poll.h>
#include <sys/inotify.h>
#include <sys/stat.h>
#include <unistd.h>

using namespace teesim;
using namespace teesim::rl;
namespace fs = std::filesystem;

namespace {
TrainConfig killConfig() {
    TrainConfig c = testing::tinyTrainConfig();
    c.totalSteps = 320;
    c.checkpointEverySteps = 32;  // a checkpoint every second episode boundary
    return c;
}

std::string readAll(const fs::path& p) {
    std::ifstream in(p, std::ios::binary);
    return std::string((std::istreambuf_iterator<char>(in)), {});
}

std::string freshDir(const char* name) {
    const fs::path d = testing::processTempDir() / name;
    fs::remove_all(d);
    fs::create_directories(d);
    return d.string();
}

// Child modes.
int childTrain(const std::string& dir, bool resume, bool waitForGo) {
    if (waitForGo) testing::waitForGo();
    try {
        if (resume) Trainer::resume(dir).run();
        else Trainer(killConfig(), dir).run();
        return 0;
    } catch (const std::exception& e) {
        std::fprintf(stderr, "child: %s\n", e.what());
        return 1;
    }
}

// The model file's versions: sequence number k in the header, an archive of 4 MB of (k % 251).
std::string modelArchive(int64_t k) { return std::string(size_t(4) << 20, char(k % 251)); }

int childWriteModels(const std::string& path, int64_t first, bool waitForGo) {
    if (waitForGo) testing::waitForGo();
    for (int64_t k = first;; ++k)
        writeModelFile(path, Json{{"kind", "model"}, {"config", Json::object()}, {"seq", k}}, modelArchive(k));
}

// Waits for the creation of a file in `dir` whose name contains `pattern` (an atomic
// write's temp file), up to `timeoutMs`; true when one appeared.
bool waitForCreation(const std::string& dir, const std::string& pattern, int timeoutMs) {
    const int fd = inotify_init1(IN_NONBLOCK);
    if (fd < 0) return false;
    inotify_add_watch(fd, dir.c_str(), IN_CREATE);
    bool seen = false;
    const auto end = std::chrono::steady_clock::now() + std::chrono::milliseconds(timeoutMs);
    alignas(inotify_event) char buf[4096];
    while (!seen && std::chrono::steady_clock::now() < end) {
        pollfd p{fd, POLLIN, 0};
        if (poll(&p, 1, 20) <= 0) continue;
        const ssize_t n = read(fd, buf, sizeof buf);
        for (ssize_t at = 0; at < n;) {
            const auto* e = reinterpret_cast<const inotify_event*>(buf + at);
            if (e->len > 0 && std::string(e->name).find(pattern) != std::string::npos) seen = true;
            at += ssize_t(sizeof(inotify_event) + e->len);
        }
    }
    close(fd);
    return seen;
}

// Waits until `child` has replaced the checkpoint at `path` `commits` times, or for at most
// `timeoutMs`, or until it ends. A random-time kill thus lands within the next two commits
// however fast the machine runs the child (a fast one could otherwise finish the whole run
// inside the random delay and leave too few kills).
void waitForCommitsOrTime(QProcess& child, const std::string& path, int commits, int timeoutMs) {
    auto inode = [&] {
        struct stat st {};
        return ::stat(path.c_str(), &st) == 0 ? st.st_ino : ino_t(0);
    };
    ino_t last = inode();
    int seen = 0;
    const auto end = std::chrono::steady_clock::now() + std::chrono::milliseconds(timeoutMs);
    while (seen < commits && std::chrono::steady_clock::now() < end && !child.waitForFinished(5)) {
        const ino_t now = inode();
        if (now != last && now != 0) ++seen;  // an atomic rename puts a new inode in place
        last = now;
    }
}

bool hasTempFile(const std::string& dir) {
    for (const auto& e : fs::directory_iterator(dir))
        if (e.path().filename().string().find(".tmp.") != std::string::npos) return true;
    return false;
}

uint64_t killSeed() {
    const char* s = std::getenv("TEE_KILL_SEED");
    return s ? std::strtoull(s, nullptr, 10) : uint64_t(std::chrono::system_clock::now().time_since_epoch().count());
}
} // namespace

class TestKillSafety : public QObject {
    Q_OBJECT
private:
    // The uninterrupted run's checkpoint and replay files at each committed step.
    std::map<int64_t, std::pair<std::string, std::string>> m_reference;
    std::string m_referenceModel;

    void startChild(QProcess& p, const QStringList& args) {
        p.setProcessChannelMode(QProcess::ForwardedErrorChannel);
        p.start(QCoreApplication::applicationFilePath(), args);
        QVERIFY(p.waitForStarted(10000));
    }

    void kill(QProcess& p) {
        p.kill();  // SIGKILL
        QVERIFY(p.waitForFinished(30000));
    }

    // The run's committed state equals the uninterrupted run's at the same step.
    void verifyCommitted(const std::string& dir, int64_t* steps) {
        *steps = -1;
        if (!fs::exists(RunFiles::checkpoint(dir))) return;
        const Json extra = ModelInfo::read(RunFiles::checkpoint(dir)).extra;  // checksum verified
        *steps = extra.at("env_steps").get<int64_t>();
        QVERIFY2(m_reference.count(*steps), ("no reference checkpoint at step " + std::to_string(*steps)).c_str());
        const auto& [refCheckpoint, refReplay] = m_reference.at(*steps);
        QVERIFY2(readAll(RunFiles::checkpoint(dir)) == refCheckpoint, ("checkpoint differs at step " + std::to_string(*steps)).c_str());
        QVERIFY2(readAll(dir + "/" + extra.at("replay_file").get<std::string>()) == refReplay,
                 ("replay differs at step " + std::to_string(*steps)).c_str());
    }

private Q_SLOTS:
    void initTestCase() {
        // The uninterrupted run, keeping a copy of every commit.
        const std::string dir = freshDir("reference");
        Trainer t(killConfig(), dir);
        auto keep = [&] {
            if (!fs::exists(RunFiles::checkpoint(dir))) return;
            const Json extra = ModelInfo::read(RunFiles::checkpoint(dir)).extra;
            const int64_t steps = extra.at("env_steps").get<int64_t>();
            if (!m_reference.count(steps))
                m_reference[steps] = {readAll(RunFiles::checkpoint(dir)), readAll(dir + "/" + extra.at("replay_file").get<std::string>())};
        };
        t.run([&] {
            keep();
            return false;
        });
        keep();
        m_referenceModel = readAll(RunFiles::model(dir));
        QVERIFY(m_reference.size() >= 8);
        QCOMPARE(m_reference.rbegin()->first, int64_t(320));
    }

    void trainingKilledAnywhereResumesExactly() {
        const uint64_t seed = killSeed();
        std::printf("kill sequence seed %llu (TEE_KILL_SEED=%llu replays it)\n", (unsigned long long)seed, (unsigned long long)seed);
        Rng rng(seed);
        const std::string dir = freshDir("killed");
        int kills = 0, midWrite = 0, blocked = 0;
        int64_t lastSteps = -1;
        for (int cycle = 0; cycle < 12; ++cycle) {
            if (lastSteps == killConfig().totalSteps) break;  // killed after its last commit: finished
            QProcess child;
            const bool resume = fs::exists(RunFiles::checkpoint(dir));
            // A third of the kills at a random time, a third blocked in the middle of writing
            // the next checkpoint (mid_write_kill.h), a third as its replay buffer starts being
            // written.
            const int mode = cycle % 3;
            QStringList args{"--child-train", QString::fromStdString(dir), resume ? "--resume" : "--new"};
            if (mode == 1) args << "--wait-for-go";
            startChild(child, args);
            testing::MidWriteBlock block;  // held until after the kill
            if (mode == 0) {
                waitForCommitsOrTime(child, RunFiles::checkpoint(dir), 2, int(300 + rng.nextU64() % 4000));
            } else if (mode == 1) {
                QVERIFY2(testing::blockChildMidWrite(child, RunFiles::checkpoint(dir), block), "the child wrote no checkpoint");
                ++blocked;
            } else {
                waitForCreation(dir, "replay-", 60000);
            }
            if (child.state() == QProcess::NotRunning) {
                QCOMPARE(child.exitCode(), 0);  // finished before the kill
                break;
            }
            kill(child);
            ++kills;
            midWrite += hasTempFile(dir) ? 1 : 0;
            if (mode == 1) fs::remove(block.fifo);  // a later child of the same pid would write into it
            QVERIFY2(!fs::is_fifo(RunFiles::checkpoint(dir)), "a write completed into the FIFO");
            int64_t steps = -1;
            verifyCommitted(dir, &steps);
            if (QTest::currentTestFailed()) return;
            QVERIFY(steps >= lastSteps);  // a commit is never lost
            if (mode == 1) QCOMPARE(steps, lastSteps);  // killed in its first checkpoint write: the one before stands
            lastSteps = steps;
        }
        // The last resume, uninterrupted, ends where the uninterrupted run ended.
        QProcess last;
        const bool resume = fs::exists(RunFiles::checkpoint(dir));
        startChild(last, {"--child-train", QString::fromStdString(dir), resume ? "--resume" : "--new"});
        QVERIFY(last.waitForFinished(600000));
        QCOMPARE(last.exitCode(), 0);
        int64_t steps = -1;
        verifyCommitted(dir, &steps);
        QCOMPARE(steps, int64_t(320));
        QVERIFY(readAll(RunFiles::model(dir)) == m_referenceModel);
        QVERIFY2(!hasTempFile(dir), "a resumed run removes the temp files of the killed writes");
        std::printf("%d kills, %d of them during a write\n", kills, midWrite);
        QVERIFY(kills >= 6);
        QVERIFY(blocked >= 2 && midWrite >= blocked);
    }

    void modelWriteKilledLeavesACompleteFile() {
        const std::string dir = freshDir("model");
        const std::string path = dir + "/policy.teemodel";
        writeModelFile(path, Json{{"kind", "model"}, {"config", Json::object()}, {"seq", 0}}, modelArchive(0));
        Rng rng(killSeed());
        int midWrite = 0;
        int64_t last = 0;
        for (int cycle = 0; cycle < 20; ++cycle) {
            QProcess child;
            // Every other kill blocked in the first write (mid_write_kill.h), the others at random times.
            const bool blockMidWrite = cycle % 2;
            QStringList args{"--child-write-model", QString::fromStdString(path), QString::number(last + 1)};
            if (blockMidWrite) args << "--wait-for-go";
            startChild(child, args);
            testing::MidWriteBlock block;  // held until after the kill
            if (blockMidWrite) QVERIFY2(testing::blockChildMidWrite(child, path, block), "the child did not start writing its model");
            else child.waitForFinished(int(20 + rng.nextU64() % 300));
            kill(child);
            midWrite += hasTempFile(dir) ? 1 : 0;
            std::string archive;
            QVERIFY2(!fs::is_fifo(path), "a write completed into the FIFO");
            const Json header = parseModelFile(path, &archive);  // the container alone (its header is no agent): throws on a broken file
            const int64_t seq = header.at("seq").get<int64_t>();
            QVERIFY(seq >= last);
            if (blockMidWrite) QCOMPARE(seq, last);  // killed in its first write: still the model before
            QVERIFY(archive == modelArchive(seq));
            last = seq;
            for (const auto& e : fs::directory_iterator(dir))
                if (e.path().filename().string().find(".tmp.") != std::string::npos) fs::remove(e.path());
        }
        QVERIFY(midWrite >= 10);
    }
};

int main(int argc, char** argv) {
    if (argc >= 4 && std::string(argv[1]) == "--child-train")
        return childTrain(argv[2], std::string(argv[3]) == "--resume", argc >= 5 && std::string(argv[4]) == "--wait-for-go");
    if (argc >= 4 && std::string(argv[1]) == "--child-write-model") return childWriteModels(argv[2], std::atoll(argv[3]), argc >= 5 && std::string(argv[4]) == "--wait-for-go");
    QCoreApplication app(argc, argv);
    TestKillSafety t;
    return QTest::qExec(&t, argc, argv);
}

#include "test_kill_safety.moc"
