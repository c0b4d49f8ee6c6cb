#include "common/error.h"
#include "common/thread_pool.h"
#include "env/vector_env.h"

#include <QtTest/QtTest>

#include <atomic>

using namespace teesim;
using namespace teesim::env;

namespace {
std::shared_ptr<const PatientBank> bank() {
    static auto b = std::make_shared<const PatientBank>(anatomy::Cohort::byName("default"));
    return b;
}
std::vector<std::string> twoPatients() {
    auto c = anatomy::Cohort::byName("default");
    const auto train = c->split(anatomy::Split::Train);
    return {train[0].id, train[1].id};
}
} // namespace

class TestEnv : public QObject {
    Q_OBJECT
private Q_SLOTS:
    void threadPoolRunsEveryIndexOnceAndRethrows() {
        ThreadPool pool(3);
        std::vector<std::atomic<int>> hits(1000);
        pool.parallelFor(1000, [&](int i) { hits[size_t(i)]++; });
        for (auto& h : hits) QCOMPARE(h.load(), 1);
        QVERIFY_THROWS_EXCEPTION(std::runtime_error, pool.parallelFor(10, [](int i) {
            if (i == 7) throw std::runtime_error("boom");
        }));
        pool.parallelFor(5, [&](int i) { hits[size_t(i)]++; });  // still usable
        QCOMPARE(hits[4].load(), 2);
    }

    void resetSamplesWithinTheConfiguredRanges() {
        EnvConfig cfg;
        NavigationEnv env(bank(), twoPatients(), cfg, 1);
        const auto ids = twoPatients();
        for (int i = 0; i < 40; ++i) {
            const EpisodeSpec e = env.sampleEpisode();
            QVERIFY(std::find(ids.begin(), ids.end(), e.patientId) != ids.end());
            QVERIFY(std::find(cfg.startViews.begin(), cfg.startViews.end(), e.startView) != cfg.startViews.end());
            QVERIFY(e.startView != "me_5ch");
            const auto ctx = bank()->get(e.patientId);
            const auto view = ctx->viewStates.at(e.startView).toArray();
            const auto s = e.start.toArray(), g = e.goal.toArray();
            const auto sp = cfg.startPerturbation.toArray(), gp = cfg.goalPerturbation.toArray();
            for (int d = 0; d < 5; ++d) {
                QVERIFY(std::abs(s[d] - view[d]) <= sp[d] + 1e-9);
                QVERIFY(std::abs(g[d] - s[d]) <= gp[d] + 1e-9);
            }
            QVERIFY(ctx->limits.contains(e.start) && ctx->limits.contains(e.goal));
        }
    }

    void stepMovesTheProbeAndReportsErrors() {
        EnvConfig cfg;
        cfg.episodeLength = 3;
        NavigationEnv env(bank(), twoPatients(), cfg, 2);
        const auto ids = twoPatients();
        const auto ctx = bank()->get(ids[0]);
        EpisodeSpec spec{ids[0], "me_4ch", ctx->viewStates.at("me_4ch"), ctx->viewStates.at("me_4ch"), {}};
        spec.start.advanceMm -= 4.0;
        StepResult r = env.reset(spec);
        QCOMPARE(r.observation.image.rows, cfg.observationSize);
        QCOMPARE(r.observation.image.type(), CV_8UC1);
        QCOMPARE(env.goalImage().cols, cfg.observationSize);
        QVERIFY(r.error.positionMm > 2.0);
        // Two advance steps of 2 mm close the gap.
        r = env.step({1, 0, 0, 0, 0});
        QCOMPARE(r.observation.state.advanceMm, spec.start.advanceMm + cfg.actionScale.advanceMm);
        r = env.step({1, 0, 0, 0, 0});
        QVERIFY(r.error.positionMm < 1e-6 && r.error.angleDeg < 1e-4);
        QVERIFY(r.reached);
        QVERIFY(!r.truncated);
        r = env.step({0, 0, 0, 0, 0});
        QVERIFY(r.truncated);
    }

    void parallelStepsMatchSequentialOnes() {
        EnvConfig cfg;
        cfg.episodeLength = 4;
        VectorEnv a(bank(), twoPatients(), cfg, 4, 99, 1);
        VectorEnv b(bank(), twoPatients(), cfg, 4, 99, 3);
        auto ra = a.resetAll(), rb = b.resetAll();
        Rng actions(5);
        for (int t = 0; t < 6; ++t) {
            std::vector<std::array<double, 5>> acts(4);
            for (auto& x : acts)
                for (auto& v : x) v = actions.uniform(-1, 1);
            ra = a.stepAll(acts);
            rb = b.stepAll(acts);
            for (int i = 0; i < 4; ++i) {
                QVERIFY(ra[size_t(i)].observation.state == rb[size_t(i)].observation.state);
                QCOMPARE(cv::norm(ra[size_t(i)].observation.image, rb[size_t(i)].observation.image, cv::NORM_L1), 0.0);
            }
        }
    }

    void badConfigIsRefused() {
        EnvConfig cfg;
        cfg.observationSize = 32;
        QVERIFY_THROWS_EXCEPTION(Error, NavigationEnv(bank(), twoPatients(), cfg, 1));
        QVERIFY_THROWS_EXCEPTION(Error, NavigationEnv(bank(), {"P99999"}, EnvConfig{}, 1));
        QVERIFY_THROWS_EXCEPTION(Error, NavigationEnv(bank(), {}, EnvConfig{}, 1));
    }
};

QTEST_APPLESS_MAIN(TestEnv)
#include "test_env.moc"
