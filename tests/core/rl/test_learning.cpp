// Learning tests on a small task: a point moves in the unit square, observations and goals
// are 32x32 images of a blob at its position, and actions 0-1 move it (the other three are
// ignored). After training on exploratory data, CRL must reach goals clearly better than a
// random policy; trained by DAgger on an expert's labels, the imitation presets must beat
// staying still.

#include "common/rng.h"
#include "rl/crl_agent.h"
#include "rl/distributed.h"
#include "rl/replay_buffer.h"
#include "blob_task.h"
#include "test_util.h"
#include "probe/probe_state.h"

#include <QtTest/QtTest>

#include <QTemporaryDir>

#include <cmath>
#include <exception>
#include <thread>

using namespace teesim;
using namespace teesim::rl;

namespace {
constexpr int kSide = testing::kBlobSide;
const auto& render = testing::renderBlob;
const auto& move = testing::moveBlob;

AgentConfig blobConfig() {
    AgentConfig c = testing::blobConfig("crl-d");
    c.shiftPixels = 2;
    c.reprDim = 32;
    return c;
}

// Exploration data: random walks with persistent actions (so trajectories travel).
void explore(ReplayBuffer& replay, Rng& rng, int episodes) {
    std::vector<uint8_t> img;
    const float pose[kPoseDim] = {};
    for (int ep = 0; ep < episodes; ++ep) {
        double x = rng.uniform(), y = rng.uniform();
        render(x, y, img);
        const uint64_t id = replay.beginTrajectory(0, img.data(), pose);
        std::array<float, probe::kDof> a{float(rng.uniform(-1, 1)), float(rng.uniform(-1, 1)), 0, 0, 0};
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
}

// Mean final distance to random goals after 15 steps: the actor, random actions, critic search.
struct Reach {
    double start = 0, policy = 0, random = 0, search = 0;
};
Reach reachGoals(CrlAgent& agent, Rng& rng) {
    Reach d;
    std::vector<uint8_t> img;
    const int episodes = 60;
    for (int ep = 0; ep < episodes; ++ep) {
        const double sx = rng.uniform(0.1, 0.9), sy = rng.uniform(0.1, 0.9);
        const double gx = rng.uniform(0.1, 0.9), gy = rng.uniform(0.1, 0.9);
        std::vector<uint8_t> goal;
        render(gx, gy, goal);
        d.start += std::hypot(sx - gx, sy - gy);
        for (int policy = 0; policy < 3; ++policy) {
            double x = sx, y = sy;
            for (int t = 0; t < 15; ++t) {
                render(x, y, img);
                std::array<float, probe::kDof> a =
                    policy == 0   ? agent.act(img.data(), goal.data(), true)
                    : policy == 1 ? std::array<float, probe::kDof>{float(rng.uniform(-1, 1)), float(rng.uniform(-1, 1)), 0, 0, 0}
                                  : agent.actBySearch(img.data(), goal.data());
                move(x, y, a);
            }
            (policy == 0 ? d.policy : policy == 1 ? d.random : d.search) += std::hypot(x - gx, y - gy);
        }
    }
    d.policy /= episodes, d.random /= episodes, d.start /= episodes, d.search /= episodes;
    return d;
}

// The task's expert: straight towards the goal, one step at most per axis.
std::array<float, probe::kDof> blobExpert(double x, double y, double gx, double gy) {
    auto toward = [](double d) { return float(std::clamp(d / testing::kBlobStep, -1.0, 1.0)); };
    return {toward(gx - x), toward(gy - y), 0, 0, 0};
}

// One DAgger round: episodes towards random goals driven by the agent's own (sampled) actions,
// or by the expert's with probability `expertShare`, every step labelled with the expert's action.
void daggerRound(CrlAgent& agent, ReplayBuffer& replay, Rng& rng, int episodes, double expertShare) {
    std::vector<uint8_t> img, goal;
    const float pose[kPoseDim] = {};
    for (int ep = 0; ep < episodes; ++ep) {
        double x = rng.uniform(), y = rng.uniform();
        const double gx = rng.uniform(0.1, 0.9), gy = rng.uniform(0.1, 0.9);
        render(gx, gy, goal);
        const uint64_t id = replay.beginTrajectory(0, goal.data(), pose);
        for (int t = 0; t <= 15; ++t) {
            render(x, y, img);
            const auto expert = blobExpert(x, y, gx, gy);
            std::array<float, probe::kDof> a{};
            if (t < 15) a = rng.uniform() < expertShare ? expert : agent.act(img.data(), goal.data(), false);
            replay.addStep(id, img.data(), a.data(), pose, nullptr, expert.data());
            move(x, y, a);
        }
        replay.endTrajectory(id);
    }
}

} // namespace

class TestLearning : public QObject {
    Q_OBJECT
private Q_SLOTS:
    void crlReachesGoalsBetterThanChance() {
        CrlAgent::setThreads(1);
        const AgentConfig c = blobConfig();
        CrlAgent agent(c, "cpu", 3);
        ReplayBuffer replay(ReplayConfig{kSide, 100000});
        Rng rng(11);
        explore(replay, rng, 300);
        Metrics m;
        for (int u = 0; u < 1500; ++u) m = agent.update(replay.sample(c.batchSize, 0, c.gamma, rng));
        QVERIFY2(m.at("critic/accuracy") > 0.2, qPrintable(QString("critic accuracy %1").arg(m.at("critic/accuracy"))));

        // Goal reaching: the policy against uniformly random actions on the same episodes.
        const Reach d = reachGoals(agent, rng);
        qInfo("mean distance to the goal: start %.3f, random %.3f, CRL %.3f, CRL critic search %.3f", d.start, d.random, d.policy,
              d.search);
        QVERIFY2(d.policy < 0.5 * d.random, qPrintable(QString("CRL %1 vs random %2").arg(d.policy).arg(d.random)));
        // The critic alone (greedy search over single-axis moves) also steers to the goals.
        QVERIFY2(d.search < 0.5 * d.random, qPrintable(QString("search %1 vs random %2").arg(d.search).arg(d.random)));
    }

    void imitationByDaggerBeatsStayingStill() {
        // DAgger on the task's expert: rounds of the policy's own episodes (the expert driving a
        // share that falls from all to none), every state labelled, the data aggregated, the
        // actor retrained. Imitation alone and the CRL objective with an imitation term both
        // learn to steer to goal images, far better than staying still.
        CrlAgent::setThreads(1);
        for (const char* preset : {"crl-il", "crl-bc"}) {
            AgentConfig c = testing::blobConfig(preset);
            c.shiftPixels = 2;
            c.reprDim = 32;
            c.patientsPerBatch = 0;  // one "patient"
            CrlAgent agent(c, "cpu", 3);
            ReplayBuffer replay(ReplayConfig{kSide, 100000, false, /*expertLabels=*/true});
            Rng rng(21);
            Metrics m;
            const double shares[] = {1.0, 0.5, 0.25, 0.0};
            for (double share : shares) {
                daggerRound(agent, replay, rng, 60, share);
                for (int u = 0; u < 300; ++u) m = agent.update(replay.sample(c.batchSize, 0, c.gamma, rng));
            }
            QVERIFY(m.count("actor/imitation"));
            const Reach d = reachGoals(agent, rng);
            qInfo("%s: mean distance to the goal: staying still %.3f, policy %.3f, imitation loss %.3f", preset, d.start, d.policy,
                  m.at("actor/imitation"));
            QVERIFY2(d.policy < 0.4 * d.start, qPrintable(QString("%1: policy %2 vs staying still %3").arg(preset).arg(d.policy).arg(d.start)));
        }
    }

    void imitationNeedsExpertLabels() {
        // A batch from a replay without labels is refused by the imitation presets, naming why.
        CrlAgent::setThreads(1);
        AgentConfig c = testing::blobConfig("crl-il");
        c.patientsPerBatch = 0;
        CrlAgent agent(c, "cpu", 3);
        ReplayBuffer replay(ReplayConfig{kSide, 10000});
        Rng rng(2);
        explore(replay, rng, 10);
        const std::string e = testing::errorOf([&] { agent.update(replay.sample(c.batchSize, 0, c.gamma, rng)); });
        QVERIFY2(e.find("expert labels") != std::string::npos, e.c_str());
    }

    void crlLearnsWithTwoDataParallelRanks() {
        // Two ranks (threads of this process, a c10d group on localhost), each with half the
        // exploration data in its own replay buffer: gradients averaged after every backward,
        // the same weights on both, and the policy reaches goals as the single process does.
        CrlAgent::setThreads(1);
        const AgentConfig c = blobConfig();
        std::unique_ptr<CrlAgent> agents[2];
        std::exception_ptr errors[2];
        double accuracy[2] = {0, 0};
        // Rank 0 listens on a port the system picks and tells rank 1 through a file.
        QTemporaryDir dir;
        QVERIFY(dir.isValid());
        const std::string portFile = dir.filePath("master-port").toStdString();
        auto rank = [&](int r) {
            try {
                DistConfig d;
                d.worldSize = 2;
                d.rank = r;
                d.masterPort = 0;
                d.portFile = portFile;
                d.timeoutS = 60;
                Distributed dist(d, "blob task");
                agents[r] = std::make_unique<CrlAgent>(c, "cpu", 3 + uint64_t(r));
                agents[r]->setDataParallel(dist.dataParallel());
                agents[r]->synchroniseWeights();
                ReplayBuffer replay(ReplayConfig{kSide, 100000});
                Rng rng(11 + uint64_t(r));
                explore(replay, rng, 150);
                Metrics m;
                for (int u = 0; u < 1500; ++u) m = agents[r]->update(replay.sample(c.batchSize, 0, c.gamma, rng));
                accuracy[r] = m.at("critic/accuracy");
                agents[r]->setDataParallel(nullptr);
                dist.barrier("the end of the test");
            } catch (...) {
                errors[r] = std::current_exception();
            }
        };
        std::thread r1(rank, 1);
        rank(0);
        r1.join();
        for (auto& e : errors)
            if (e) std::rethrow_exception(e);
        QVERIFY2(accuracy[0] > 0.2, qPrintable(QString("critic accuracy %1").arg(accuracy[0])));
        // Same weights: the same deterministic actions and critic scores.
        Rng probe(5);
        std::vector<uint8_t> o, g;
        for (int i = 0; i < 10; ++i) {
            render(probe.uniform(), probe.uniform(), o);
            render(probe.uniform(), probe.uniform(), g);
            QVERIFY(agents[0]->act(o.data(), g.data(), true) == agents[1]->act(o.data(), g.data(), true));
        }
        Rng rng(12);
        const Reach d = reachGoals(*agents[0], rng);
        qInfo("2 ranks, mean distance to the goal: start %.3f, random %.3f, CRL %.3f, CRL critic search %.3f", d.start, d.random,
              d.policy, d.search);
        QVERIFY2(d.policy < 0.5 * d.random, qPrintable(QString("CRL %1 vs random %2").arg(d.policy).arg(d.random)));
    }
};

QTEST_APPLESS_MAIN(TestLearning)
#include "test_learning.moc"
