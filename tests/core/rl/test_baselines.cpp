// The per-view baselines: their reward, RL-TEE's discrete 3-DOF actions, model files, the
// actors' policy copies, and a learning test on a small task (a blob that must reach a fixed
// target, the analogue of one standard view): SAC and the RL-TEE-style DQN must end clearly
// closer to the target than a random policy.

#include "common/error.h"
#include "common/rng.h"
#include "rl/baselines.h"
#include "rl/crl_agent.h"
#include "rl/replay_buffer.h"
#include "rl/rewards.h"
#include "blob_task.h"
#include "test_util.h"
#include "probe/probe_state.h"

#include <QtTest/QtTest>

#include <cmath>
#include <filesystem>

using namespace teesim;
using namespace teesim::rl;
namespace fs = std::filesystem;

namespace {
constexpr int kSide = testing::kBlobSide;
const auto& render = testing::renderBlob;
const auto& move = testing::moveBlob;
constexpr double kMmPerUnit = 50.0;  // pose scale: the square is 50 mm wide
constexpr double kTargetX = 0.5, kTargetY = 0.5;

void poseOf(double x, double y, float pose[kPoseDim]) {
    std::fill(pose, pose + kPoseDim, 0.0f);
    pose[0] = float(x * kMmPerUnit), pose[1] = float(y * kMmPerUnit);
    pose[3] = pose[7] = pose[11] = 1.0f;  // identity rotation
}
AgentConfig smallConfig(const std::string& preset) {
    AgentConfig c = testing::blobConfig(preset);
    c.targetEntropy = -2.0;
    return c;
}

// Exploration data: random walks with persistent actions from random starts, towards the
// fixed target pose. `draw` gives a fresh exploratory action.
void collect(ReplayBuffer& replay, Rng& rng, const std::function<std::array<float, probe::kDof>()>& draw) {
    std::vector<uint8_t> img;
    float goal[kPoseDim], pose[kPoseDim];
    poseOf(kTargetX, kTargetY, goal);
    render(kTargetX, kTargetY, img);
    for (int ep = 0; ep < 300; ++ep) {
        double x = rng.uniform(), y = rng.uniform();
        const uint64_t id = replay.beginTrajectory(0, img.data(), goal);
        std::array<float, probe::kDof> a = draw();
        for (int t = 0; t < 20; ++t) {
            if (rng.uniform() < 0.3) a = draw();
            render(x, y, img);
            poseOf(x, y, pose);
            replay.addStep(id, img.data(), a.data(), pose);
            move(x, y, a);
        }
        render(x, y, img);
        poseOf(x, y, pose);
        const float zero[5] = {0, 0, 0, 0, 0};
        replay.addStep(id, img.data(), zero, pose);
        replay.endTrajectory(id);
    }
}

// Mean final distance to the target of the agent and of random actions, same starts.
std::pair<double, double> reachTarget(Agent& agent, Rng& rng) {
    std::vector<uint8_t> img, goal;
    render(kTargetX, kTargetY, goal);
    double policyDist = 0, randomDist = 0;
    const int episodes = 60;
    for (int ep = 0; ep < episodes; ++ep) {
        const double sx = rng.uniform(0.05, 0.95), sy = rng.uniform(0.05, 0.95);
        for (int policy = 0; policy < 2; ++policy) {
            double x = sx, y = sy;
            for (int t = 0; t < 15; ++t) {
                render(x, y, img);
                move(x, y, policy == 0 ? agent.act(img.data(), goal.data(), true) : agent.randomAction(rng));
            }
            (policy == 0 ? policyDist : randomDist) += std::hypot(x - kTargetX, y - kTargetY);
        }
    }
    return {policyDist / episodes, randomDist / episodes};
}

std::string tempFile(const char* name) { return (testing::processTempDir() / name).string(); }
} // namespace

class TestBaselines : public QObject {
    Q_OBJECT
private Q_SLOTS:
    void initTestCase() { setTorchThreads(1); }

    void rewardIsTheNormalisedDistanceImprovement() {
        float goal[kPoseDim], a[kPoseDim], b[kPoseDim];
        poseOf(0.5, 0.5, goal);
        poseOf(0.5 + 10.0 / kMmPerUnit, 0.5, a);  // 10 mm away: distance 2 units
        poseOf(0.5 + 5.0 / kMmPerUnit, 0.5, b);   // 5 mm away: 1 unit
        QVERIFY(std::abs(poseDistance(a, goal) - 2.0) < 1e-5);
        QVERIFY(std::abs(improvementReward(a, b, goal) - 1.0) < 1e-5);
        QVERIFY(std::abs(improvementReward(b, a, goal) + 1.0) < 1e-5);
        // A 20 degree turn of the image plane about its normal costs 2 units.
        float turned[kPoseDim];
        poseOf(0.5, 0.5, turned);
        const double t = 20.0 * M_PI / 180.0;
        turned[3] = float(std::cos(t)), turned[4] = float(-std::sin(t));
        turned[6] = float(std::sin(t)), turned[7] = float(std::cos(t));
        QVERIFY(std::abs(poseDistance(turned, goal) - 2.0) < 1e-3);
        QCOMPARE(improvementReward(goal, goal, goal), 0.0);
    }

    void rlTeeActsOnThreeDofsInSteps() {
        QSet<QString> seen;
        for (int k = 0; k < RlTeeAgent::kActions; ++k) {
            const auto v = RlTeeAgent::actionVector(k);
            QCOMPARE(v[3], 0.0f);  // anteflex and lateral flex are never moved
            QCOMPARE(v[4], 0.0f);
            int moved = 0;
            for (float x : v) moved += x != 0.0f;
            QCOMPARE(moved, k == 0 ? 0 : 1);
            QCOMPARE(RlTeeAgent::actionIndex(v.data()), k);
            seen.insert(QString("%1 %2 %3").arg(v[0]).arg(v[1]).arg(v[2]));
        }
        QCOMPARE(seen.size(), RlTeeAgent::kActions);
        RlTeeAgent agent(smallConfig("rl-tee"));
        Rng rng(3);
        for (int i = 0; i < 50; ++i) {
            const auto a = agent.randomAction(rng);
            QCOMPARE(RlTeeAgent::actionVector(RlTeeAgent::actionIndex(a.data())), a);
        }
        QCOMPARE(agent.epsilon(), 1.0);  // untrained: explores fully
    }

    void modelFilesRoundTripAndRefuseOtherKinds() {
        std::vector<uint8_t> img;
        render(0.3, 0.7, img);
        for (const char* preset : {"sac", "rl-tee"}) {
            auto agent = makeAgent(smallConfig(preset), "cpu", 5);
            QVERIFY(!agent->goalConditioned());
            const std::string path = tempFile((std::string(preset) + ".teemodel").c_str());
            agent->saveModel(path, {{"view", "me_4ch"}});
            ModelInfo info;
            auto loaded = loadAgent(path, &info);
            QCOMPARE(loaded->config().preset, std::string(preset));
            QCOMPARE(info.view, std::string("me_4ch"));
            QVERIFY(!info.goalConditioned());
            QVERIFY(loaded->act(img.data(), img.data(), true) == agent->act(img.data(), img.data(), true));
            // The actors' copy acts exactly like the learner.
            auto copy = makeAgent(smallConfig(preset), "cpu", 99);
            copy->copyPolicyFrom(*agent);
            QVERIFY(copy->act(img.data(), img.data(), true) == agent->act(img.data(), img.data(), true));
            // A baseline model is not a goal-conditioned CRL model, and vice versa.
            CrlAgent crl(smallConfig("crl-ba"));
            const QString e = QString::fromStdString(testing::errorOf([&] { crl.load(path); }));
            QVERIFY2(e.contains(preset) && e.contains("expected"), qPrintable(e));
            const std::string crlPath = tempFile("crl.teemodel");
            crl.saveModel(crlPath);
            QVERIFY(QString::fromStdString(testing::errorOf([&] { agent->load(crlPath); })).contains("crl-ba"));
        }
        QVERIFY_THROWS_EXCEPTION(Error, SacAgent(smallConfig("crl-ba")));
        QVERIFY_THROWS_EXCEPTION(Error, AgentConfig::fromPreset("dqn"));
    }

    void sacReachesTheTargetBetterThanChance() {
        SacAgent agent(smallConfig("sac"), "cpu", 3);
        ReplayBuffer replay(ReplayConfig{kSide, 100000});
        Rng rng(11);
        collect(replay, rng, [&] { return agent.randomAction(rng); });
        Metrics m;
        for (int u = 0; u < 1500; ++u) m = agent.update(replay.sample(64, 0, 0.0, rng));
        const auto [policy, random] = reachTarget(agent, rng);
        qInfo("SAC: mean final distance %.3f, random %.3f (q %.3f)", policy, random, m.at("critic/q_mean"));
        QVERIFY2(policy < 0.5 * random, qPrintable(QString("SAC %1 vs random %2").arg(policy).arg(random)));
    }

    void rlTeeReachesTheTargetBetterThanChance() {
        RlTeeAgent agent(smallConfig("rl-tee"), "cpu", 3);
        ReplayBuffer replay(ReplayConfig{kSide, 100000});
        Rng rng(12);
        collect(replay, rng, [&] { return agent.randomAction(rng); });
        for (int u = 0; u < 1500; ++u) agent.update(replay.sample(64, 0, 0.0, rng));
        QVERIFY(agent.epsilon() < 1.0);
        const auto [policy, random] = reachTarget(agent, rng);
        qInfo("RL-TEE: mean final distance %.3f, random %.3f", policy, random);
        QVERIFY2(policy < 0.5 * random, qPrintable(QString("RL-TEE %1 vs random %2").arg(policy).arg(random)));
    }

    void updatesNeedOneStepTransitions() {
        SacAgent agent(smallConfig("sac"));
        ReplayBuffer replay(ReplayConfig{kSide, 10000});
        Rng rng(1);
        collect(replay, rng, [&] { return agent.randomAction(rng); });
        // Goals several steps ahead (a CRL batch) are refused with a clear message.
        const QString e = QString::fromStdString(testing::errorOf([&] { agent.update(replay.sample(64, 0, 0.9, rng)); }));
        QVERIFY2(e.contains("one-step"), qPrintable(e));
    }
};

QTEST_APPLESS_MAIN(TestBaselines)
#include "test_baselines.moc"
