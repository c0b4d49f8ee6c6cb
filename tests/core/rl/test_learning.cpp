// A learning test on a small task: a point moves in the unit square, observations and goals
// are 32x32 images of a blob at its position, and actions 0-1 move it (the other three are
// ignored). After training on exploratory data, CRL must reach goals clearly better than a
// random policy.

#include "common/rng.h"
#include "rl/crl_agent.h"
#include "rl/replay_buffer.h"

#include <QtTest/QtTest>

#include <cmath>

using namespace teesim;
using namespace teesim::rl;

namespace {
constexpr int kSide = 32;
constexpr double kStep = 0.08;  // largest move per step and axis

void render(double x, double y, std::vector<uint8_t>& img) {
    img.resize(kSide * kSide);
    for (int r = 0; r < kSide; ++r)
        for (int c = 0; c < kSide; ++c) {
            const double dx = (c + 0.5) / kSide - x, dy = (r + 0.5) / kSide - y;
            img[size_t(r * kSide + c)] = uint8_t(255.0 * std::exp(-(dx * dx + dy * dy) / (2 * 0.06 * 0.06)));
        }
}

void move(double& x, double& y, const std::array<float, 5>& a) {
    x = std::clamp(x + kStep * std::clamp(double(a[0]), -1.0, 1.0), 0.0, 1.0);
    y = std::clamp(y + kStep * std::clamp(double(a[1]), -1.0, 1.0), 0.0, 1.0);
}
} // namespace

class TestLearning : public QObject {
    Q_OBJECT
private Q_SLOTS:
    void crlReachesGoalsBetterThanChance() {
        CrlAgent::setThreads(1);
        CrlConfig c = CrlConfig::fromPreset("crl-d");
        c.observationSize = kSide;
        c.shiftPixels = 2;
        c.batchSize = 64;
        c.encoderChannels = 8;
        c.featureDim = 64;
        c.hiddenDim = 128;
        c.reprDim = 32;
        c.gamma = 0.9;
        c.criticLr = 1e-3;
        c.actorLr = 1e-3;
        CrlAgent agent(c, "cpu", 3);
        ReplayBuffer replay(ReplayConfig{kSide, 100000});
        Rng rng(11);
        std::vector<uint8_t> img;
        const float pose[kPoseDim] = {};

        // Exploration data: random walks with persistent actions (so trajectories travel).
        for (int ep = 0; ep < 300; ++ep) {
            double x = rng.uniform(), y = rng.uniform();
            render(x, y, img);
            const uint64_t id = replay.beginTrajectory(0, img.data(), pose);
            std::array<float, 5> a{float(rng.uniform(-1, 1)), float(rng.uniform(-1, 1)), 0, 0, 0};
            for (int t = 0; t < 20; ++t) {
                if (rng.uniform() < 0.3) a = {float(rng.uniform(-1, 1)), float(rng.uniform(-1, 1)), 0, 0, 0};
                render(x, y, img);
                replay.addStep(id, img.data(), a.data(), pose);
                move(x, y, a);
            }
            render(x, y, img);
            const float zero[5] = {0, 0, 0, 0, 0};
            replay.addStep(id, img.data(), zero, pose);
            replay.endTrajectory(id);
        }
        Metrics m;
        for (int u = 0; u < 1500; ++u) m = agent.update(replay.sample(c.batchSize, 0, c.gamma, rng));
        QVERIFY2(m.at("critic/accuracy") > 0.2, qPrintable(QString("critic accuracy %1").arg(m.at("critic/accuracy"))));

        // Goal reaching: the policy against uniformly random actions on the same episodes.
        double policyDist = 0, randomDist = 0, startDist = 0, searchDist = 0;
        const int episodes = 60;
        for (int ep = 0; ep < episodes; ++ep) {
            const double sx = rng.uniform(0.1, 0.9), sy = rng.uniform(0.1, 0.9);
            const double gx = rng.uniform(0.1, 0.9), gy = rng.uniform(0.1, 0.9);
            std::vector<uint8_t> goal;
            render(gx, gy, goal);
            startDist += std::hypot(sx - gx, sy - gy);
            for (int policy = 0; policy < 3; ++policy) {
                double x = sx, y = sy;
                for (int t = 0; t < 15; ++t) {
                    render(x, y, img);
                    std::array<float, 5> a =
                        policy == 0   ? agent.act(img.data(), goal.data(), true)
                        : policy == 1 ? std::array<float, 5>{float(rng.uniform(-1, 1)), float(rng.uniform(-1, 1)), 0, 0, 0}
                                      : agent.actBySearch(img.data(), goal.data());
                    move(x, y, a);
                }
                (policy == 0 ? policyDist : policy == 1 ? randomDist : searchDist) += std::hypot(x - gx, y - gy);
            }
        }
        policyDist /= episodes, randomDist /= episodes, startDist /= episodes, searchDist /= episodes;
        qInfo("mean distance to the goal: start %.3f, random %.3f, CRL %.3f, CRL critic search %.3f", startDist, randomDist,
              policyDist, searchDist);
        QVERIFY2(policyDist < 0.5 * randomDist, qPrintable(QString("CRL %1 vs random %2").arg(policyDist).arg(randomDist)));
        // The critic alone (greedy search over single-axis moves) also steers to the goals.
        QVERIFY2(searchDist < 0.5 * randomDist, qPrintable(QString("search %1 vs random %2").arg(searchDist).arg(randomDist)));
    }
};

QTEST_APPLESS_MAIN(TestLearning)
#include "test_learning.moc"
