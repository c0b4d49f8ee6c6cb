#include "common/error.h"
#include "rl/replay_buffer.h"

#include <QtTest/QtTest>

#include <array>
#include <atomic>
#include <cmath>
#include <cstring>
#include <functional>
#include <map>
#include <set>
#include <sstream>
#include <thread>

using namespace teesim;
using namespace teesim::rl;

namespace {

// Every stored image carries its trajectory id (bytes 0..7) and step (bytes 8..11), so a
// batch row can be traced back to exactly where its pixels came from.
struct Marker {
    uint64_t id = 0;
    uint32_t step = 0;
};
Marker decode(const uint8_t* image) {
    Marker m;
    std::memcpy(&m.id, image, 8);
    std::memcpy(&m.step, image + 8, 4);
    return m;
}

struct Writer {
    int side = 8;
    std::map<uint64_t, int> lengths;   // id -> steps, of every trajectory written
    std::map<uint64_t, int> patients;  // id -> patient

    std::vector<uint8_t> image(uint64_t id, uint32_t step) const {
        std::vector<uint8_t> img(size_t(side * side), uint8_t(id * 31 + step));
        img[12] = 0;
        std::memcpy(img.data(), &id, 8);
        std::memcpy(img.data() + 8, &step, 4);
        return img;
    }
    // The twin image of a step: its image with byte 12 set (plain images have 0 there).
    std::vector<uint8_t> twin(uint64_t id, uint32_t step) const {
        auto img = image(id, step);
        img[12] = 1;
        return img;
    }
    // The expert label of a step: its step and id, scaled into [-1, 1].
    std::array<float, kActionDim> expert(uint64_t id, uint32_t step) const {
        return {float(step % 50) / 50.0f, -float(id % 20) / 20.0f, 0.5f, 0, -1};
    }
    // Writes a trajectory; returns its id. end = false leaves it open.
    uint64_t add(ReplayBuffer& rb, int patient, int length, bool end = true) {
        const std::vector<uint8_t> goal(size_t(side * side), uint8_t(patient));
        float goalPose[kPoseDim] = {};
        goalPose[0] = float(patient);
        goalPose[1] = float(length);
        const uint64_t id = rb.beginTrajectory(patient, goal.data(), goalPose);
        for (int s = 0; s < length; ++s) {
            const auto img = image(id, uint32_t(s));
            const float action[kActionDim] = {float(s % 100) / 100.0f, -float(patient % 10) / 10.0f, 0, 0, 1};
            float pose[kPoseDim] = {};
            pose[0] = float(s);
            pose[1] = float(id);
            const auto label = expert(id, uint32_t(s));
            rb.addStep(id, img.data(), action, pose, rb.config().twinImages ? twin(id, uint32_t(s)).data() : nullptr,
                       rb.config().expertLabels ? label.data() : nullptr);
        }
        if (end) rb.endTrajectory(id);
        lengths[id] = length;
        patients[id] = patient;
        return id;
    }
};

// Empty if row i of b is consistent with what Writer stored; otherwise what is wrong.
QString checkRow(const ReplayBatch& b, int i, const Writer* w) {
    const size_t px = size_t(b.imageSide * b.imageSide), r = size_t(i);
    const Marker o = decode(b.observations.data() + r * px), g = decode(b.goals.data() + r * px);
    const uint64_t id = b.trajectory[r];
    const int t = b.t[r], T = b.T[r];
    auto fail = [&](const char* what) { return QString("row %1 (traj %2, t %3, T %4): %5").arg(i).arg(id).arg(t).arg(T).arg(what); };
    if (o.id != id || int(o.step) != t) return fail("observation is not o_t of its trajectory");
    if (g.id != id) return fail("goal comes from another trajectory");
    if (int(g.step) != T) return fail("goal is not o_T");
    if (!(T > t)) return fail("T <= t");
    if (b.poses[r * kPoseDim] != float(t) || b.poses[r * kPoseDim + 1] != float(id)) return fail("pose is not o_t's");
    if (b.nextPoses[r * kPoseDim] != float(t + 1) || b.nextPoses[r * kPoseDim + 1] != float(id))
        return fail("next pose is not o_{t+1}'s");
    if (b.actions[r * kActionDim] != float(t % 100) / 100.0f ||
        b.actions[r * kActionDim + 1] != -float(b.patient[r] % 10) / 10.0f)
        return fail("action is not a_t");
    if (b.goalPoses[r * kPoseDim] != float(b.patient[r])) return fail("goal pose is not the trajectory's");
    if (w) {
        auto it = w->lengths.find(id);
        if (it == w->lengths.end()) return fail("unknown trajectory");
        if (T > it->second - 1) return fail("T beyond the last step");
        if (w->patients.at(id) != b.patient[r]) return fail("wrong patient");
        if (b.goalPoses[r * kPoseDim + 1] != float(it->second)) return fail("goal pose is not the trajectory's");
    }
    return {};
}

bool sameBatch(const ReplayBatch& a, const ReplayBatch& b) {
    return a.size == b.size && a.imageSide == b.imageSide && a.observations == b.observations && a.goals == b.goals &&
           a.actions == b.actions && a.poses == b.poses && a.nextPoses == b.nextPoses && a.goalPoses == b.goalPoses &&
           a.patient == b.patient && a.trajectory == b.trajectory && a.t == b.t && a.T == b.T && a.twinGoal == b.twinGoal &&
           a.commandGoals == b.commandGoals && a.expertActions == b.expertActions;
}

ReplayConfig smallConfig(size_t capacity, int side = 8) {
    ReplayConfig c;
    c.observationSize = side;
    c.capacitySteps = capacity;
    return c;
}

QString errorMessage(const std::function<void()>& fn) {
    try {
        fn();
    } catch (const Error& e) {
        return QString::fromStdString(e.what());
    }
    return {};
}

} // namespace

class TestReplay : public QObject {
    Q_OBJECT
private Q_SLOTS:
    void configAndArgumentsAreValidated() {
        QVERIFY_THROWS_EXCEPTION(Error, ReplayBuffer(smallConfig(100, 0)));
        QVERIFY_THROWS_EXCEPTION(Error, ReplayBuffer(smallConfig(1)));
        ReplayBuffer rb(smallConfig(100));
        Writer w;
        Rng rng(1);
        QVERIFY_THROWS_EXCEPTION(Error, rb.sample(8, 0, 0.9, rng));  // empty
        w.add(rb, 0, 5);
        QVERIFY_THROWS_EXCEPTION(Error, rb.sample(0, 0, 0.9, rng));
        QVERIFY_THROWS_EXCEPTION(Error, rb.sample(8, 0, 1.0, rng));
        QVERIFY_THROWS_EXCEPTION(Error, rb.sample(8, 0, -0.1, rng));
        QVERIFY_THROWS_EXCEPTION(Error, rb.sample(8, -1, 0.9, rng));
        const auto img = w.image(0, 0);
        const float pose[kPoseDim] = {};
        const float bad[kActionDim] = {0, 0, 1.5f, 0, 0};
        const float nan[kActionDim] = {0, std::nanf(""), 0, 0, 0};
        const float ok[kActionDim] = {0, 0, 0, 0, 0};
        QVERIFY_THROWS_EXCEPTION(Error, rb.addStep(12345, img.data(), ok, pose));  // never issued
        const uint64_t id = rb.beginTrajectory(0, img.data(), pose);
        QVERIFY_THROWS_EXCEPTION(Error, rb.addStep(id, img.data(), bad, pose));
        QVERIFY_THROWS_EXCEPTION(Error, rb.addStep(id, img.data(), nan, pose));
        rb.endTrajectory(id);
        QVERIFY_THROWS_EXCEPTION(Error, rb.endTrajectory(id));  // already ended
        QVERIFY_THROWS_EXCEPTION(Error, rb.addStep(id, img.data(), ok, pose));
        // A trajectory longer than the whole ring cannot be stored.
        ReplayBuffer tiny(smallConfig(4));
        const uint64_t t = tiny.beginTrajectory(0, img.data(), pose);
        for (int s = 0; s < 4; ++s) tiny.addStep(t, img.data(), ok, pose);
        QVERIFY_THROWS_EXCEPTION(Error, tiny.addStep(t, img.data(), ok, pose));
    }

    void idsIncreaseMonotonically() {
        ReplayBuffer rb(smallConfig(100));
        Writer w;
        const uint64_t a = w.add(rb, 0, 3, false), b = w.add(rb, 0, 3), c = w.add(rb, 1, 3);
        QVERIFY(a < b && b < c);
        rb.endTrajectory(a);
        QCOMPARE(rb.trajectoryCount(), size_t(3));
        QCOMPARE(rb.size(), size_t(9));
        uint8_t goal[64];
        float goalPose[kPoseDim];
        QVERIFY(rb.trajectoryGoal(c, goal, goalPose));
        QCOMPARE(goal[5], uint8_t(1));
        QCOMPARE(goalPose[0], 1.0f);
        QVERIFY(!rb.trajectoryGoal(c + 100, nullptr, nullptr));
    }

    void patientBatchingComposition() {
        ReplayBuffer rb(smallConfig(10000));
        Writer w;
        for (int p = 0; p < 5; ++p)
            for (int k = 0; k < 4; ++k) w.add(rb, 10 + p, 20 + 3 * k);
        QCOMPARE(rb.patientCount(), size_t(5));
        Rng rng(3);
        std::set<int> everChosen;
        for (int rep = 0; rep < 40; ++rep) {
            const ReplayBatch b = rb.sample(256, 2, 0.9, rng);
            QCOMPARE(b.size, 256);
            QCOMPARE(int(b.patient.size()), 256);
            const int first = b.patient[0], second = b.patient[128];
            QVERIFY(first != second);
            for (int i = 0; i < 128; ++i) QCOMPARE(b.patient[size_t(i)], first);
            for (int i = 128; i < 256; ++i) QCOMPARE(b.patient[size_t(i)], second);
            for (int i = 0; i < 256; ++i) {
                const QString err = checkRow(b, i, &w);
                QVERIFY2(err.isEmpty(), qPrintable(err));
            }
            everChosen.insert(first);
            everChosen.insert(second);
        }
        QCOMPARE(everChosen.size(), size_t(5));  // every patient gets drawn

        const ReplayBatch b4 = rb.sample(256, 4, 0.9, rng);
        std::set<int> distinct4(b4.patient.begin(), b4.patient.end());
        QCOMPARE(distinct4.size(), size_t(4));
        for (int g = 0; g < 4; ++g)
            for (int i = 0; i < 64; ++i) QCOMPARE(b4.patient[size_t(g * 64 + i)], b4.patient[size_t(g * 64)]);

        const ReplayBatch b0 = rb.sample(256, 0, 0.9, rng);
        std::set<int> distinct0(b0.patient.begin(), b0.patient.end());
        QCOMPARE(distinct0.size(), size_t(5));

        const QString notDivisible = errorMessage([&] { rb.sample(256, 3, 0.9, rng); });
        QVERIFY(notDivisible.contains("256") && notDivisible.contains("3"));
        const QString tooMany = errorMessage([&] { rb.sample(300, 6, 0.9, rng); });
        QVERIFY2(tooMany.contains("6") && tooMany.contains("5"), qPrintable(tooMany));
        rb.sample(250, 5, 0.9, rng);  // exactly as many as stored is fine
    }

    void uniformSamplingIsOverTransitionsNotTrajectories() {
        // Patient 0: one trajectory with 300 transitions; patient 1: 100 trajectories with 1.
        ReplayBuffer rb(smallConfig(10000));
        Writer w;
        w.add(rb, 0, 301);
        for (int k = 0; k < 100; ++k) w.add(rb, 1, 2);
        Rng rng(4);
        int zero = 0, rows = 0;
        for (int rep = 0; rep < 40; ++rep) {
            const ReplayBatch b = rb.sample(256, 0, 0.5, rng);
            for (int p : b.patient) zero += p == 0;
            rows += 256;
        }
        QVERIFY2(std::abs(double(zero) / rows - 0.75) < 0.02, qPrintable(QString::number(double(zero) / rows)));
        // CPB with P = 1 is uniform within the drawn patient: t over patient 0's single
        // trajectory (mean 149.5), or t = 0 in each of patient 1's.
        int seen[2] = {0, 0};
        for (int rep = 0; rep < 12; ++rep) {
            const ReplayBatch b = rb.sample(4096, 1, 0.5, rng);
            const int p = b.patient[0];
            ++seen[p];
            double meanT = 0;
            for (int i = 0; i < 4096; ++i) {
                QCOMPARE(b.patient[size_t(i)], p);
                meanT += b.t[size_t(i)];
            }
            meanT /= 4096;
            if (p == 0) QVERIFY2(std::abs(meanT - 149.5) < 6.0, qPrintable(QString::number(meanT)));
            else QCOMPARE(meanT, 0.0);
        }
        QVERIFY(seen[0] > 0 && seen[1] > 0);
    }

    void geometricGoalsStayInTheirTrajectory() {
        ReplayBuffer rb(smallConfig(20000));
        Writer w;
        for (int k = 0; k < 5; ++k) w.add(rb, k % 2, 2000);
        Rng rng(5);
        double sum = 0;
        int ones = 0, rows = 0;
        for (int rep = 0; rep < 100; ++rep) {
            const ReplayBatch b = rb.sample(256, 0, 0.9, rng);
            for (int i = 0; i < 256; ++i) {
                const QString err = checkRow(b, i, &w);
                QVERIFY2(err.isEmpty(), qPrintable(err));
                const int k = b.T[size_t(i)] - b.t[size_t(i)];
                sum += k;
                ones += k == 1;
                ++rows;
            }
        }
        // Geometric(0.1): mean 10, P(k = 1) = 0.1. Clipping at the end of 2000-step
        // trajectories lowers the mean by under 1%.
        const double mean = sum / rows;
        QVERIFY2(std::abs(mean - 10.0) < 0.5, qPrintable(QString::number(mean)));
        QVERIFY2(std::abs(double(ones) / rows - 0.1) < 0.01, qPrintable(QString::number(double(ones) / rows)));

        // Short trajectories and a long horizon: clipping must keep T inside, at the last step.
        ReplayBuffer shortRb(smallConfig(1000));
        Writer ws;
        for (int k = 0; k < 30; ++k) ws.add(shortRb, k % 3, 2 + k % 4);
        int atLast = 0;
        for (int rep = 0; rep < 20; ++rep) {
            const ReplayBatch b = shortRb.sample(120, 3, 0.99, rng);
            for (int i = 0; i < 120; ++i) {
                const QString err = checkRow(b, i, &ws);
                QVERIFY2(err.isEmpty(), qPrintable(err));
                atLast += b.T[size_t(i)] == ws.lengths.at(b.trajectory[size_t(i)]) - 1;
            }
        }
        QVERIFY(atLast > 20 * 120 * 9 / 10);
        // gamma = 0: the goal is always the next step.
        const ReplayBatch b0 = rb.sample(256, 0, 0.0, rng);
        for (int i = 0; i < 256; ++i) QCOMPARE(b0.T[size_t(i)], b0.t[size_t(i)] + 1);
    }

    void evictionDropsWholeOldestTrajectories() {
        ReplayBuffer rb(smallConfig(100));
        Writer w;
        const uint64_t a = w.add(rb, 0, 40), b = w.add(rb, 1, 30), c = w.add(rb, 2, 20);
        QCOMPARE(rb.size(), size_t(90));
        QCOMPARE(rb.patientCount(), size_t(3));
        const uint64_t d = w.add(rb, 3, 25);  // needs 15 more slots: drops a (40) only
        QCOMPARE(rb.size(), size_t(75));
        QCOMPARE(rb.trajectoryCount(), size_t(3));
        QCOMPARE(rb.patientCount(), size_t(3));  // patient 0 left with its trajectory
        QVERIFY(!rb.trajectoryGoal(a, nullptr, nullptr));
        QVERIFY(rb.trajectoryGoal(b, nullptr, nullptr) && rb.trajectoryGoal(c, nullptr, nullptr) &&
                rb.trajectoryGoal(d, nullptr, nullptr));
        Rng rng(6);
        // d wraps around the end of the ring: its rows must still be intact.
        for (int rep = 0; rep < 20; ++rep) {
            const ReplayBatch s = rb.sample(64, 0, 0.8, rng);
            for (int i = 0; i < 64; ++i) {
                QVERIFY(s.trajectory[size_t(i)] != a);
                const QString err = checkRow(s, i, &w);
                QVERIFY2(err.isEmpty(), qPrintable(err));
            }
        }
        QVERIFY_THROWS_EXCEPTION(Error, rb.sample(64, 4, 0.8, rng));
        // A 100-step trajectory takes the whole ring.
        const uint64_t e = w.add(rb, 4, 100);
        QCOMPARE(rb.size(), size_t(100));
        QCOMPARE(rb.trajectoryCount(), size_t(1));
        const ReplayBatch s = rb.sample(32, 1, 0.9, rng);
        for (int i = 0; i < 32; ++i) {
            QCOMPARE(s.trajectory[size_t(i)], e);
            QVERIFY(checkRow(s, i, &w).isEmpty());
        }
    }

    void evictionAcrossLargeBlocks() {
        // 64x64 images: the ring is split into several blocks; many wraps with uneven lengths.
        ReplayBuffer rb(smallConfig(5000, 64));
        Writer w;
        w.side = 64;
        Rng lengths(7);
        size_t total = 0;
        for (int k = 0; k < 40; ++k) {
            const int len = 300 + int(lengths.below(700));
            w.add(rb, k % 4, len);
            total += size_t(len);
            QVERIFY(rb.size() <= 5000);
        }
        QVERIFY(total > 3 * 5000);
        // The stored ones are the newest whose lengths fit.
        size_t expect = 0, count = 0;
        for (auto it = w.lengths.rbegin(); it != w.lengths.rend() && expect + size_t(it->second) <= 5000; ++it) {
            expect += size_t(it->second);
            ++count;
        }
        QCOMPARE(rb.size(), expect);
        QCOMPARE(rb.trajectoryCount(), count);
        Rng rng(8);
        for (int rep = 0; rep < 10; ++rep) {
            const ReplayBatch b = rb.sample(128, 2, 0.95, rng);
            for (int i = 0; i < 128; ++i) {
                const QString err = checkRow(b, i, &w);
                QVERIFY2(err.isEmpty(), qPrintable(err));
            }
        }
    }

    void unendedAndShortTrajectoriesAreNotSampled() {
        ReplayBuffer rb(smallConfig(1000));
        Writer w;
        w.add(rb, 0, 10);
        const uint64_t open = w.add(rb, 99, 50, false);
        const uint64_t one = w.add(rb, 7, 1);
        QCOMPARE(rb.trajectoryCount(), size_t(1));
        QCOMPARE(rb.size(), size_t(10));
        QCOMPARE(rb.patientCount(), size_t(1));
        QCOMPARE(rb.openTrajectoryCount(), size_t(1));
        QVERIFY(!rb.trajectoryGoal(one, nullptr, nullptr));
        Rng rng(9);
        QVERIFY_THROWS_EXCEPTION(Error, rb.sample(16, 2, 0.9, rng));
        for (int rep = 0; rep < 20; ++rep) {
            const ReplayBatch b = rb.sample(64, 0, 0.9, rng);
            for (int i = 0; i < 64; ++i) {
                QVERIFY(b.trajectory[size_t(i)] != open && b.patient[size_t(i)] == 0);
                QVERIFY(checkRow(b, i, &w).isEmpty());
            }
        }
        rb.endTrajectory(open);
        QCOMPARE(rb.trajectoryCount(), size_t(2));
        QCOMPARE(rb.patientCount(), size_t(2));
        QCOMPARE(rb.size(), size_t(60));
    }

    void concurrentActorsAndLearner_data() {
        QTest::addColumn<int>("capacity");
        QTest::newRow("no eviction") << 100000;
        QTest::newRow("eviction") << 1500;
    }
    void concurrentActorsAndLearner() {
        QFETCH(int, capacity);
        ReplayBuffer rb(smallConfig(size_t(capacity)));
        constexpr int kActors = 4, kPerActor = 60;
        std::vector<Writer> writers(kActors);  // one each: Writer is not thread-safe
        std::atomic<bool> done{false};
        std::atomic<int> badRows{0}, samples{0}, actorErrors{0};
        std::vector<std::thread> actors;
        for (int a = 0; a < kActors; ++a)
            actors.emplace_back([&, a] {
                try {
                    Rng r(100 + uint64_t(a));
                    for (int j = 0; j < kPerActor; ++j) writers[size_t(a)].add(rb, 2 * a + j % 2, 5 + int(r.below(30)));
                } catch (...) {
                    ++actorErrors;
                }
            });
        std::thread learner([&] {
            Rng r(200);
            while (!done.load() || samples.load() < 20) {
                if (rb.trajectoryCount() == 0) {
                    std::this_thread::yield();
                    continue;
                }
                try {
                    const ReplayBatch b = rb.sample(64, samples.load() % 2 == 0 ? 0 : 2, 0.9, r);
                    for (int i = 0; i < b.size; ++i)
                        if (!checkRow(b, i, nullptr).isEmpty()) ++badRows;
                    ++samples;
                } catch (const Error&) {
                    // Fewer than 2 patients stored yet: allowed, try again.
                }
            }
        });
        for (auto& t : actors) t.join();
        done = true;
        learner.join();
        QCOMPARE(actorErrors.load(), 0);
        QCOMPARE(badRows.load(), 0);
        QVERIFY(samples.load() >= 20);
        QCOMPARE(rb.openTrajectoryCount(), size_t(0));
        size_t stored = 0, steps = 0, all = 0;
        for (const auto& w : writers)
            for (const auto& [id, len] : w.lengths) {
                all += size_t(len);
                if (rb.trajectoryGoal(id, nullptr, nullptr)) {
                    ++stored;
                    steps += size_t(len);
                }
            }
        QCOMPARE(rb.trajectoryCount(), stored);
        QCOMPARE(rb.size(), steps);
        QVERIFY(rb.size() <= size_t(capacity));
        if (capacity == 100000) {
            QCOMPARE(stored, size_t(kActors * kPerActor));
            QCOMPARE(steps, all);
            QCOMPARE(rb.patientCount(), size_t(2 * kActors));
        } else {
            QVERIFY(stored < size_t(kActors * kPerActor));
            QVERIFY(rb.size() + 35 > size_t(capacity));  // eviction frees no more than it must
        }
    }

    void sameSeedSameBatch() {
        auto build = [] {
            auto rb = std::make_unique<ReplayBuffer>(smallConfig(2000));
            Writer w;
            for (int k = 0; k < 30; ++k) w.add(*rb, k % 5, 10 + k);
            return rb;
        };
        auto a = build(), b = build();
        for (int p : {0, 2, 5}) {
            Rng r1(42), r2(42), r3(43);
            const ReplayBatch x = a->sample(100, p, 0.9, r1), y = b->sample(100, p, 0.9, r2), z = a->sample(100, p, 0.9, r3);
            QVERIFY(sameBatch(x, y));
            QVERIFY(!sameBatch(x, z));
            QCOMPARE(r1.nextU64(), r2.nextU64());  // same number of draws
        }
    }

    void twinImagesReplaceGoalsAtTheirShare() {
        // Cross-patient goals: a buffer with twin images puts the twin of o_T in place of the
        // positive goal in the requested share of rows, and keeps the twins through a checkpoint.
        ReplayConfig twinConfig = smallConfig(400);
        twinConfig.twinImages = true;
        ReplayBuffer twins(twinConfig), plain(smallConfig(400));
        Writer wt, wp;
        for (int k = 0; k < 20; ++k) {
            wt.add(twins, k % 3, 6 + k % 9);
            wp.add(plain, k % 3, 6 + k % 9);
        }
        const size_t px = 64;
        auto twinRows = [&](const ReplayBatch& b) {
            int n = 0;
            for (int i = 0; i < b.size; ++i) {
                const bool isTwin = b.goals[size_t(i) * px + 12] == 1;
                if (isTwin != bool(b.twinGoal[size_t(i)])) return -1;  // the flag tells which
                n += isTwin;
            }
            return n;
        };
        for (int p : {0, 2}) {
            Rng r1(5), r2(5), r3(5);
            // Share 0: no draw for it, the batches of a buffer without twins.
            const ReplayBatch none = twins.sample(240, p, 0.9, r1), same = plain.sample(240, p, 0.9, r2);
            QVERIFY(sameBatch(none, same));
            QCOMPARE(twinRows(none), 0);
            // Share 1: every goal is the twin of the row's own o_T.
            const ReplayBatch all = twins.sample(240, p, 0.9, r3, 1.0);
            QCOMPARE(twinRows(all), 240);
            for (int i = 0; i < 240; ++i) {
                const Marker g = decode(all.goals.data() + size_t(i) * px);
                QVERIFY(g.id == all.trajectory[size_t(i)] && int(g.step) == all.T[size_t(i)] && all.T[size_t(i)] > all.t[size_t(i)]);
            }
        }
        Rng r(6);
        const int half = twinRows(twins.sample(2000, 2, 0.9, r, 0.5));
        QVERIFY2(half > 900 && half < 1100, qPrintable(QString::number(half)));  // 1000 +- 4.5 sigma
        // The twins survive a checkpoint.
        std::stringstream ss;
        twins.save(ss);
        const ReplayBuffer back = ReplayBuffer::load(ss);
        QVERIFY(back.config().twinImages);
        Rng a(7), b(7);
        QVERIFY(sameBatch(twins.sample(128, 2, 0.9, a, 0.3), back.sample(128, 2, 0.9, b, 0.3)));
        // Misuse is refused, naming the problem.
        const auto img = wt.image(0, 0);
        const float action[kActionDim] = {}, pose[kPoseDim] = {};
        const uint64_t t1 = twins.beginTrajectory(0, img.data(), pose), t2 = plain.beginTrajectory(0, img.data(), pose);
        QVERIFY(errorMessage([&] { twins.addStep(t1, img.data(), action, pose); }).contains("twin images and none was given"));
        QVERIFY(errorMessage([&] { plain.addStep(t2, img.data(), action, pose, img.data()); }).contains("without twin images"));
        QVERIFY(errorMessage([&] { plain.sample(8, 0, 0.9, r, 0.5); }).contains("without twin images"));
        QVERIFY(errorMessage([&] { twins.sample(8, 0, 0.9, r, 1.5); }).contains("twin goal share"));
    }

    void expertLabelsTravelWithTheirSteps() {
        // A buffer with expert labels returns each row's label of o_t and its trajectory's
        // commanded goal image, keeps both through a checkpoint, and refuses a step without a
        // label (or a label to a buffer without them, or one outside [-1, 1]).
        ReplayConfig cfg = smallConfig(400);
        cfg.expertLabels = true;
        ReplayBuffer rb(cfg);
        Writer w;
        for (int k = 0; k < 20; ++k) w.add(rb, k % 3, 5 + k % 7);
        Rng r(4);
        const ReplayBatch b = rb.sample(120, 3, 0.9, r);
        const size_t px = size_t(b.imageSide * b.imageSide);
        for (int i = 0; i < b.size; ++i) {
            QCOMPARE(checkRow(b, i, &w), QString());
            const auto want = w.expert(b.trajectory[size_t(i)], uint32_t(b.t[size_t(i)]));
            for (int d = 0; d < kActionDim; ++d) QCOMPARE(b.expertActions[size_t(i * kActionDim + d)], want[size_t(d)]);
            for (size_t p = 0; p < px; ++p) QCOMPARE(int(b.commandGoals[size_t(i) * px + p]), b.patient[size_t(i)]);
        }
        std::stringstream ss;
        rb.save(ss);
        const ReplayBuffer back = ReplayBuffer::load(ss);
        QVERIFY(back.config().expertLabels);
        Rng a(9), c(9);
        QVERIFY(sameBatch(rb.sample(64, 2, 0.9, a), back.sample(64, 2, 0.9, c)));

        ReplayBuffer plain(smallConfig(100));
        w.add(plain, 0, 4);
        QVERIFY(plain.sample(8, 0, 0.9, r).expertActions.empty());
        std::vector<uint8_t> img(64, 0);
        const float action[kActionDim] = {}, pose[kPoseDim] = {}, label[kActionDim] = {0, 0, 1.5f, 0, 0};
        const uint64_t t1 = rb.beginTrajectory(0, img.data(), pose), t2 = plain.beginTrajectory(0, img.data(), pose);
        QVERIFY(errorMessage([&] { rb.addStep(t1, img.data(), action, pose); }).contains("expert labels and none was given"));
        QVERIFY(errorMessage([&] { plain.addStep(t2, img.data(), action, pose, nullptr, action); }).contains("without expert labels"));
        QVERIFY(errorMessage([&] { rb.addStep(t1, img.data(), action, pose, nullptr, label); }).contains("expert action[2]"));
    }

    void saveLoadRoundTrip() {
        ReplayBuffer rb(smallConfig(300));
        Writer w;
        for (int k = 0; k < 25; ++k) w.add(rb, k % 4, 8 + (k * 7) % 20);  // wraps the ring
        const uint64_t open = w.add(rb, 3, 5, false);
        std::stringstream ss;
        rb.save(ss);
        ReplayBuffer back = ReplayBuffer::load(ss);
        QCOMPARE(back.config().observationSize, 8);
        QCOMPARE(back.config().capacitySteps, size_t(300));
        QCOMPARE(back.size(), rb.size());
        QCOMPARE(back.trajectoryCount(), rb.trajectoryCount());
        QCOMPARE(back.patientCount(), rb.patientCount());
        QCOMPARE(back.openTrajectoryCount(), size_t(0));  // open trajectories are not saved
        for (int p : {0, 1, 3}) {
            Rng r1(11), r2(11);
            const ReplayBatch x = rb.sample(120, p, 0.9, r1), y = back.sample(120, p, 0.9, r2);
            QVERIFY(sameBatch(x, y));
            for (int i = 0; i < 120; ++i) QVERIFY(checkRow(y, i, &w).isEmpty());
        }
        for (const auto& [id, len] : w.lengths) {
            uint8_t g1[64], g2[64];
            float p1[kPoseDim], p2[kPoseDim];
            const bool s1 = rb.trajectoryGoal(id, g1, p1), s2 = back.trajectoryGoal(id, g2, p2);
            QCOMPARE(s1, s2);
            if (s1) QVERIFY(std::memcmp(g1, g2, 64) == 0 && std::memcmp(p1, p2, sizeof p1) == 0);
        }
        // Ids keep increasing after a resume, past the one that was still open.
        const auto img = w.image(0, 0);
        const float pose[kPoseDim] = {};
        QVERIFY(back.beginTrajectory(0, img.data(), pose) > open);
        // Writing more after load evicts and samples correctly.
        Writer w2;
        for (int k = 0; k < 10; ++k) w2.add(back, 9, 30);
        QCOMPARE(back.size(), size_t(300));
        Rng r(12);
        const ReplayBatch b = back.sample(64, 1, 0.9, r);
        for (int i = 0; i < 64; ++i) QVERIFY(checkRow(b, i, &w2).isEmpty());

        // Empty buffers round-trip too.
        ReplayBuffer empty(smallConfig(50, 16));
        std::stringstream es;
        empty.save(es);
        const ReplayBuffer e2 = ReplayBuffer::load(es);
        QCOMPARE(e2.size(), size_t(0));
        QCOMPARE(e2.config().observationSize, 16);
    }

    void loadRejectsBadStreams() {
        ReplayBuffer rb(smallConfig(100));
        Writer w;
        w.add(rb, 0, 3);
        w.add(rb, 1, 4);
        std::stringstream ss;
        rb.save(ss);
        const std::string bytes = ss.str();
        {
            std::istringstream ok(bytes);
            QCOMPARE(ReplayBuffer::load(ok).size(), size_t(7));
        }
        // Every proper prefix is a truncated stream.
        for (size_t cut = 0; cut < bytes.size(); ++cut) {
            std::istringstream in(bytes.substr(0, cut));
            const QString err = errorMessage([&] { ReplayBuffer::load(in); });
            QVERIFY2(!err.isEmpty(), qPrintable(QString("prefix of %1 bytes loaded").arg(cut)));
        }
        std::string badMagic = bytes;
        badMagic[0] ^= 0x20;
        std::istringstream m(badMagic);
        QVERIFY(errorMessage([&] { ReplayBuffer::load(m); }).contains("magic"));
        std::string badVersion = bytes;
        badVersion[8] = 7;
        std::istringstream v(badVersion);
        QVERIFY(errorMessage([&] { ReplayBuffer::load(v); }).contains("version"));
        // A corrupt trajectory length (the first trajectory's, after the 42-byte header, its
        // id and patient) is rejected rather than read past.
        std::string badLength = bytes;
        const int32_t huge = 1 << 30;
        std::memcpy(badLength.data() + 42 + 8 + 4, &huge, 4);
        std::istringstream l(badLength);
        QVERIFY(!errorMessage([&] { ReplayBuffer::load(l); }).isEmpty());
        std::istringstream garbage(std::string(200, '\x5a'));
        QVERIFY(!errorMessage([&] { ReplayBuffer::load(garbage); }).isEmpty());
        // The file ends with a CRC-32 of everything before it: any flipped bit in an image,
        // action or pose is refused, and so are bytes appended after the end.
        for (size_t at : {size_t(60), bytes.size() / 2, bytes.size() - 5}) {
            std::string flipped = bytes;
            flipped[at] ^= 0x04;
            std::istringstream f(flipped);
            const QString err = errorMessage([&] { ReplayBuffer::load(f); });
            QVERIFY2(err.contains("checksum mismatch"), qPrintable(QString("byte %1: ").arg(at) + err));
        }
        std::istringstream appended(bytes + std::string(700, '\x11'));
        QVERIFY(errorMessage([&] { ReplayBuffer::load(appended); }).contains("trailing bytes"));
        // A twin-image flag other than 0 or 1 (byte 24, after the capacity) is refused.
        std::string badFlag = bytes;
        badFlag[24] = 2;
        std::istringstream bf(badFlag);
        QVERIFY(errorMessage([&] { ReplayBuffer::load(bf); }).contains("twin-image flag"));
        std::string badExpertFlag = bytes;
        badExpertFlag[25] = 3;
        std::istringstream bef(badExpertFlag);
        QVERIFY(errorMessage([&] { ReplayBuffer::load(bef); }).contains("expert-label flag"));
        // Format 1 (no twin-image or expert-label flag, no checksum) still loads.
        std::string v1 = bytes.substr(0, bytes.size() - 4);
        v1.erase(24, 2);
        v1[8] = 1;
        std::istringstream old(v1);
        QCOMPARE(ReplayBuffer::load(old).size(), size_t(7));
    }
};

QTEST_APPLESS_MAIN(TestReplay)
#include "test_replay.moc"
