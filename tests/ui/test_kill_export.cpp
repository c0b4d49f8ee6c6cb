// Kill safety of session exports: a child exports sessions of growing size again and again
// (.csv and .json) and is killed with SIGKILL at random times and, every other time, blocked
// in the middle of a write (mid_write_kill.h); every time, the file is the previous or the
// next complete export, never a partial one. TEE_KILL_SEED replays the random kills.

#include "common/json_util.h"
#include "common/rng.h"
#include "ui/trainer_window.h"

#include "mid_write_kill.h"

#include <QCoreApplication>
#include <QProcess>
#include <QTemporaryDir>
#include <QtTest/QtTest>

#include <chrono>
#include <filesystem>
#include <fstream>
#include <iterator>

using namespace teesim;
namespace fs = std::filesystem;

namespace {
// Export k: 4000 + k attempts, every one of them naming k.
std::vector<ui::Attempt> session(int64_t k) {
    std::vector<ui::Attempt> a(size_t(4000 + k));
    for (size_t i = 0; i < a.size(); ++i) {
        a[i].patient = QString("test-%1").arg(k);
        a[i].goal = "me_4ch";
        a[i].seconds = double(i);
        a[i].moves = int(i % 17);
    }
    return a;
}

int childExport(const std::string& path, int64_t first, bool waitForGo) {
    if (waitForGo) testing::waitForGo();
    for (int64_t k = first;; ++k) ui::writeSessionFile(QString::fromStdString(path), session(k));
}

std::string readAll(const std::string& p) {
    std::ifstream in(p, std::ios::binary);
    return std::string((std::istreambuf_iterator<char>(in)), {});
}

// The export number of a complete file; -1 for a partial or malformed one.
int64_t exportNumber(const std::string& path) {
    const std::string text = readAll(path);
    if (path.size() > 5 && path.substr(path.size() - 5) == ".json") {
        try {
            const Json j = Json::parse(text);
            const auto& rows = j.at("attempts");
            const std::string patient = rows.at(0).at("patient").get<std::string>();
            const int64_t k = std::stoll(patient.substr(5));
            return int64_t(rows.size()) == 4000 + k ? k : -1;
        } catch (const std::exception&) {
            return -1;
        }
    }
    std::istringstream in(text);
    std::string line;
    std::getline(in, line);
    if (line.rfind("patient,goal,", 0) != 0 || text.back() != '\n') return -1;
    int64_t rows = 0, k = -1;
    while (std::getline(in, line)) {
        if (std::count(line.begin(), line.end(), ',') != 8) return -1;
        const int64_t mine = std::stoll(line.substr(5, line.find(',') - 5));
        if (k >= 0 && mine != k) return -1;
        k = mine;
        ++rows;
    }
    return rows == 4000 + k ? k : -1;
}

} // namespace

class TestKillExport : public QObject {
    Q_OBJECT
private Q_SLOTS:
    void exportKilledMidWriteLeavesACompleteFile_data() {
        QTest::addColumn<QString>("name");
        QTest::newRow("csv") << "session.csv";
        QTest::newRow("json") << "session.json";
    }

    void exportKilledMidWriteLeavesACompleteFile() {
        QFETCH(QString, name);
        QTemporaryDir tmp;
        QVERIFY(tmp.isValid());
        const fs::path dir = tmp.path().toStdString();
        const std::string path = (dir / name.toStdString()).string();
        ui::writeSessionFile(QString::fromStdString(path), session(0));
        const char* s = std::getenv("TEE_KILL_SEED");
        const uint64_t seed = s ? std::strtoull(s, nullptr, 10) : uint64_t(std::chrono::system_clock::now().time_since_epoch().count());
        std::printf("kill sequence seed %llu\n", (unsigned long long)seed);
        Rng rng(seed);
        int64_t last = 0;
        int midWrite = 0;
        for (int cycle = 0; cycle < 16; ++cycle) {
            QProcess child;
            const bool blockMidWrite = cycle % 2;
            QStringList args{"--child-export", QString::fromStdString(path), QString::number(last + 1)};
            if (blockMidWrite) args << "--wait-for-go";
            child.start(QCoreApplication::applicationFilePath(), args);
            QVERIFY(child.waitForStarted(10000));
            testing::MidWriteBlock block;  // held until after the kill
            if (blockMidWrite) QVERIFY2(testing::blockChildMidWrite(child, path, block), "the child did not start writing its export");
            else child.waitForFinished(int(20 + rng.nextU64() % 400));
            child.kill();  // SIGKILL
            QVERIFY(child.waitForFinished(30000));
            for (const auto& e : fs::directory_iterator(dir))
                if (e.path().filename().string().find(".tmp.") != std::string::npos) ++midWrite, fs::remove(e.path());
            QVERIFY2(!fs::is_fifo(path), "a write completed into the FIFO");
            const int64_t k = exportNumber(path);
            QVERIFY2(k >= last, qPrintable(QString("cycle %1: the export is partial or older (%2 after %3)").arg(cycle).arg(k).arg(last)));
            // Killed in its first write: the file is still the export before.
            if (blockMidWrite) QCOMPARE(k, last);
            last = k;
        }
        QVERIFY(midWrite >= 8);
    }
};

int main(int argc, char** argv) {
    if (argc >= 4 && std::string(argv[1]) == "--child-export") {
        QCoreApplication app(argc, argv);
        return childExport(argv[2], std::atoll(argv[3]), argc >= 5 && std::string(argv[4]) == "--wait-for-go");
    }
    QCoreApplication app(argc, argv);
    TestKillExport t;
    return QTest::qExec(&t, argc, argv);
}

#include "test_kill_export.moc"
