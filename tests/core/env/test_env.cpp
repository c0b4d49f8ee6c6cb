#include "common/error.h"
#include "common/thread_pool.h"
#include "env/patient_rotation.h"
#include "env/vector_env.h"
#include "probe/expert.h"
#include "probe/probe_state.h"

#include <QtTest/QtTest>

#include <opencv2/imgproc.hpp>

#include <atomic>
#include <map>
#include <set>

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
    void lowResolutionRendersMatchTheDownsampledFullRender() {
        // Observations are rendered at their own size (scan lines and samples matched to it),
        // not at a fixed polar resolution shrunk afterwards. On the default patient's views,
        // the 64x64 and 128x128 renders must match the 256x256 render downsampled to their
        // size: the mean absolute difference of local means inside the sector at most
        // maxMeanAbsDiff grey levels (speckle differs between resolutions, the anatomy must
        // not), and the label image must show the same structures over similar areas.
        // Measured, with the full render sampled at the same plane points: 10.2-21.0 at 64 and
        // 4.2-11.4 at 128 over anatomy version 2's 22 views (with a plain resize, which shifts
        // the rows by the layouts' fixed pixel margin: 17.6-22.8 and 10.5-13.1 on version 1's six
        // views; the previous fixed 128-line polar grid 22.0-28.3 and 10.7-13.4). Most of it is
        // a brightness offset: coarse frames average fewer scatterers per pixel. A wrong plane
        // or structure gives 40 and more.
        auto maxMeanAbsDiff = [](int side) { return side <= 64 ? 25.0 : 15.0; };
        constexpr double kSmoothSigmaPx = 1.5;
        auto cohort = anatomy::Cohort::byName("default");
        const auto ctx = bank()->get(cohort->defaultPatientId());
        const usim::Simulator& sim = *ctx->simulator;
        for (const auto& [view, state] : ctx->viewStates) {
            const auto plane = ctx->kinematics->forward(state).plane;
            const auto full = sim.render(plane, 256, 256, 3);
            for (int side : {64, 128}) {
                const auto low = sim.render(plane, side, side, 3);
                cv::Mat down, downLabels, lowSmooth;
                const auto layout = usim::SectorLayout::make(sim.config().sector, side, side);
                // The full render at the same points of the plane (the layouts' top margin is a
                // fixed number of pixels, so a plain resize would shift the rows by a few mm).
                const auto fullLayout = usim::SectorLayout::make(sim.config().sector, 256, 256);
                cv::Mat mapX(side, side, CV_32F), mapY(side, side, CV_32F);
                for (int y = 0; y < side; ++y)
                    for (int x = 0; x < side; ++x) {
                        double xm, dm;
                        layout.pixelToPlane(x, y, xm, dm);
                        mapX.at<float>(y, x) = float(fullLayout.apexXPx + xm / fullLayout.mmPerPixel);
                        mapY.at<float>(y, x) = float(fullLayout.apexYPx + dm / fullLayout.mmPerPixel);
                    }
                // Averaged over each low-resolution pixel as intensities (the display is
                // log-compressed: averaging grey levels would dim every thin bright interface of
                // the full render).
                {
                    const double dbPerGrey = sim.config().echo.dynamicRangeDb / 255.0;
                    const int footprint = std::max(1, int(std::lround(layout.mmPerPixel / fullLayout.mmPerPixel)));
                    cv::Mat grey, linear;
                    full.bmode.convertTo(grey, CV_32F, dbPerGrey * std::log(10.0) / 10.0);
                    cv::exp(grey, linear);
                    cv::blur(linear, linear, {footprint, footprint});
                    cv::remap(linear, linear, mapX, mapY, cv::INTER_LINEAR, cv::BORDER_CONSTANT, cv::Scalar(1.0));
                    cv::log(linear, linear);
                    linear.convertTo(down, CV_8U, 10.0 / std::log(10.0) / dbPerGrey);
                }
                // Speckle is pixel-sized at every resolution, so compare local means (the
                // anatomy's brightness): both smoothed over ~3 pixels.
                cv::GaussianBlur(down, down, {0, 0}, kSmoothSigmaPx);
                cv::GaussianBlur(low.bmode, lowSmooth, {0, 0}, kSmoothSigmaPx);
                cv::remap(full.labels, downLabels, mapX, mapY, cv::INTER_NEAREST, cv::BORDER_CONSTANT, cv::Scalar(0));
                double sumDiff = 0, sumLow = 0, sumDown = 0;
                int inside = 0;
                std::map<int, int> areaLow, areaDown;
                for (int y = 1; y + 1 < side; ++y)
                    for (int x = 1; x + 1 < side; ++x) {
                        // Away from the sector's edge, where area downsampling mixes in the black outside.
                        if (!layout.insideSector(sim.config().sector, x - 1, y) || !layout.insideSector(sim.config().sector, x + 1, y) ||
                            !layout.insideSector(sim.config().sector, x, y + 1) || !layout.insideSector(sim.config().sector, x, y - 1))
                            continue;
                        ++inside;
                        sumLow += lowSmooth.at<uint8_t>(y, x);
                        sumDown += down.at<uint8_t>(y, x);
                        sumDiff += std::abs(int(lowSmooth.at<uint8_t>(y, x)) - int(down.at<uint8_t>(y, x)));
                        ++areaLow[low.labels.at<uint8_t>(y, x)];
                        ++areaDown[downLabels.at<uint8_t>(y, x)];
                    }
                const double mad = sumDiff / std::max(inside, 1);
                const QByteArray what = QByteArray::fromStdString(view + " at " + std::to_string(side) + ": mean abs diff " +
                                                                  std::to_string(mad) + " means " + std::to_string(sumLow / inside) + " " + std::to_string(sumDown / inside));
                qInfo("%s", what.constData());
                QVERIFY2(mad <= maxMeanAbsDiff(side), what);
                for (const auto& [label, n] : areaDown)
                    if (n >= inside / 100) {
                        QVERIFY2(areaLow[label] >= n / 2 && areaLow[label] <= 2 * n,
                                 what + " label " + QByteArray::number(label) + " " + QByteArray::number(areaLow[label]) + " vs " +
                                     QByteArray::number(n));
                    }
            }
        }
    }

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
            std::vector<probe::DofVector> acts(4);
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

    void goalMixtureCoversViewsAndReachablePosesButNotMe5ch() {
        // A third of the goals are another start view's pose, a third random reachable poses,
        // a third near the start; a quarter of the starts are random.
        EnvConfig cfg;
        cfg.crossViewGoalShare = 1.0 / 3;
        cfg.randomGoalShare = 1.0 / 3;
        cfg.randomStartShare = 0.25;
        NavigationEnv env(bank(), twoPatients(), cfg, 7);
        int crossGoals = 0, nearGoals = 0, otherGoals = 0, randomStarts = 0;
        const int n = 300;
        for (int i = 0; i < n; ++i) {
            const EpisodeSpec e = env.sampleEpisode();
            const auto ctx = bank()->get(e.patientId);
            QVERIFY(ctx->limits.contains(e.start) && ctx->limits.contains(e.goal));
            randomStarts += e.startView.empty();
            bool isView = false;
            for (const auto& v : cfg.startViews) isView |= ctx->viewStates.at(v) == e.goal && v != e.startView;
            const auto s = e.start.toArray(), g = e.goal.toArray(), gp = cfg.goalPerturbation.toArray();
            bool near = true;
            for (int d = 0; d < 5; ++d) near &= std::abs(g[d] - s[d]) <= gp[d] + 1e-9;
            crossGoals += isView;
            nearGoals += !isView && near;
            otherGoals += !isView && !near;
            // Random goals are never at the held-out ME 5CH (near goals around ME 4CH may be,
            // as in the seed's protocol).
            const auto err = probe::poseError(ctx->kinematics->forward(e.goal).plane,
                                              ctx->kinematics->forward(ctx->viewStates.at("me_5ch")).plane);
            if (!isView && !near) QVERIFY2(err.positionMm > 10.0 || err.angleDeg > 15.0, probe::toString(e.goal).c_str());
        }
        // Binomial shares: 100 +- 3 sigma (~24) of each kind; random starts 75 +- 23.
        QVERIFY2(crossGoals > 70 && crossGoals < 130, qPrintable(QString::number(crossGoals)));
        QVERIFY2(otherGoals > 60 && otherGoals < 130, qPrintable(QString::number(otherGoals)));  // random goals (a few fall near the start)
        QVERIFY2(nearGoals > 70 && nearGoals < 140, qPrintable(QString::number(nearGoals)));
        QVERIFY2(randomStarts > 50 && randomStarts < 100, qPrintable(QString::number(randomStarts)));
        EnvConfig bad;
        bad.crossViewGoalShare = 0.7;
        bad.randomGoalShare = 0.5;
        QVERIFY_THROWS_EXCEPTION(Error, NavigationEnv(bank(), twoPatients(), bad, 1));
        bad = EnvConfig{};
        bad.crossViewGoalShare = 0.5;
        bad.startViews = {"me_4ch"};
        QVERIFY_THROWS_EXCEPTION(Error, NavigationEnv(bank(), twoPatients(), bad, 1));
    }

    void crossGoalsAreViewsTheEpisodeCanReach() {
        // Start views from every station (mid-oesophageal, transgastric, deep transgastric,
        // upper oesophageal) are far apart: a view-to-view goal is only one the episode's steps
        // can reach from its start, and a start with none in reach gets a near goal.
        EnvConfig cfg;
        cfg.startViews = {"me_4ch", "me_2ch", "tg_mid_sax", "deep_tg_lax", "ue_aortic_arch_lax"};
        cfg.crossViewGoalShare = 1.0;
        cfg.episodeLength = 40;
        NavigationEnv env(bank(), twoPatients(), cfg, 11);
        std::set<std::pair<std::string, std::string>> pairs;
        for (int i = 0; i < 200; ++i) {
            const EpisodeSpec e = env.sampleEpisode();
            const auto ctx = bank()->get(e.patientId);
            std::string goalView;
            for (const auto& v : cfg.startViews)
                if (ctx->viewStates.at(v) == e.goal) goalView = v;
            if (goalView.empty()) continue;  // a near goal
            QVERIFY2(stepsBetween(e.start, e.goal, cfg.actionScale) <= cfg.episodeLength, (e.startView + " -> " + goalView).c_str());
            pairs.insert({e.startView, goalView});
        }
        QVERIFY(pairs.count({"me_4ch", "me_2ch"}) && pairs.count({"me_2ch", "me_4ch"}));
        // The arch is 60 mm and more above the mid-oesophageal views and 150 mm above the
        // stomach: never a goal from there in 40 steps of 2 mm.
        for (const auto& [from, to] : pairs) {
            QVERIFY2(!(from == "ue_aortic_arch_lax" && (to == "tg_mid_sax" || to == "deep_tg_lax")), (from + " -> " + to).c_str());
            QVERIFY2(!(from == "me_4ch" && to == "deep_tg_lax"), (from + " -> " + to).c_str());
        }
        // The step count: the slowest DOF sets it.
        probe::ProbeState a{100, 0, 0, 0, 0}, b{110, 12, 50, 0, 0};
        QCOMPARE(stepsBetween(a, b, cfg.actionScale), 10);  // omniplane 50 deg at 5 deg a step
        QCOMPARE(stepsBetween(b, a, cfg.actionScale), 10);
        QCOMPARE(stepsBetween(a, a, cfg.actionScale), 0);
    }

    void extraStartViewsTakeTheirShareOfTheStarts() {
        // Stations beyond the core start views: a quarter of the view-started episodes start
        // around an extra view, the rest around the core ones as before; view-to-view goals
        // may be extra views too. A curriculum moves the share during a run.
        EnvConfig cfg;
        cfg.startViews = {"me_4ch", "me_2ch"};
        cfg.extraStartViews = {"me_laa", "me_av_sax"};
        cfg.extraStartShare = 0.25;
        cfg.crossViewGoalShare = 0.5;
        cfg.episodeLength = 64;
        NavigationEnv env(bank(), twoPatients(), cfg, 5);
        std::map<std::string, int> starts;
        int extraGoals = 0;
        const int n = 400;
        for (int i = 0; i < n; ++i) {
            const EpisodeSpec e = env.sampleEpisode();
            ++starts[e.startView];
            const auto ctx = bank()->get(e.patientId);
            for (const auto& v : cfg.extraStartViews) extraGoals += ctx->viewStates.at(v) == e.goal && v != e.startView;
        }
        QCOMPARE(int(starts.size()), 4);
        const int extra = starts["me_laa"] + starts["me_av_sax"];
        // Binomial: 100 +- 3 sigma (~26).
        QVERIFY2(extra > 70 && extra < 130, qPrintable(QString::number(extra)));
        QVERIFY2(extraGoals > 20, qPrintable(QString::number(extraGoals)));
        env.setExtraStartShare(0.0);
        for (int i = 0; i < 100; ++i) {
            const std::string v = env.sampleEpisode().startView;
            QVERIFY2(v == "me_4ch" || v == "me_2ch", v.c_str());
        }
        env.setExtraStartShare(1.0);
        for (int i = 0; i < 100; ++i) {
            const std::string v = env.sampleEpisode().startView;
            QVERIFY2(v == "me_laa" || v == "me_av_sax", v.c_str());
        }
        QVERIFY_THROWS_EXCEPTION(Error, env.setExtraStartShare(1.5));
        QCOMPARE(env.config().extraStartShare, 1.0);  // a refused share leaves the env as it was
        // A share without views, or a view in both lists, is refused.
        EnvConfig bad = cfg;
        bad.extraStartViews.clear();
        QVERIFY_THROWS_EXCEPTION(Error, NavigationEnv(bank(), twoPatients(), bad, 1));
        bad = cfg;
        bad.extraStartViews = {"me_laa", "me_2ch"};
        QVERIFY_THROWS_EXCEPTION(Error, NavigationEnv(bank(), twoPatients(), bad, 1));
    }

    void twinImagesShowTheOtherPatientAtTheEquivalentPose() {
        // Cross-patient goals in training: every observation also shows the episode's twin
        // patient at this state's offset from the reference view, and takes nothing from the
        // episode's random stream.
        EnvConfig plain;
        plain.episodeLength = 4;
        EnvConfig cfg = plain;
        cfg.twinImages = true;
        const auto ids = twoPatients();
        const auto a = bank()->get(ids[0]), b = bank()->get(ids[1]);
        NavigationEnv twins(bank(), ids, cfg, 3), without(bank(), ids, plain, 3);
        const EpisodeSpec spec{ids[0], "me_4ch", a->viewStates.at("me_4ch"), a->viewStates.at("me_2ch"), {}};
        StepResult r = twins.reset(spec);
        const StepResult r0 = without.reset(spec);
        QCOMPARE(twins.twinPatient(), ids[1]);
        QCOMPARE(twins.twinReferenceView(), std::string("me_4ch"));
        QVERIFY(without.twinPatient().empty() && r0.observation.twin.empty());
        QCOMPARE(r.observation.twin.rows, cfg.observationSize);
        QCOMPARE(r.observation.twin.type(), CV_8UC1);
        // At the view itself the twin is the other patient's own plane of that view.
        auto samePlane = [](const probe::ImagePlane& x, const probe::ImagePlane& y) {
            const auto e = probe::poseError(x, y);
            return e.positionMm < 1e-6 && e.angleDeg < 1e-4;
        };
        QVERIFY(samePlane(r.observation.twinPlane, b->kinematics->forward(b->viewStates.at("me_4ch")).plane));
        // A step moves the twin by the same motion from its own view.
        r = twins.step({1, 0, 0, 0, 0});
        auto moved = b->viewStates.at("me_4ch");
        moved.advanceMm += cfg.actionScale.advanceMm;
        QVERIFY(samePlane(r.observation.twinPlane, b->kinematics->forward(b->limits.clamp(moved)).plane));
        // The twin image is the other patient's: closer to that patient's render of the plane
        // (another speckle draw) than to this patient's image (local means, 8x8 pixel cells).
        auto coarse = [](const cv::Mat& m) {
            cv::Mat c;
            cv::resize(m, c, {8, 8}, 0, 0, cv::INTER_AREA);
            return c;
        };
        const cv::Mat other = b->simulator->renderBmode(r.observation.twinPlane, cfg.observationSize, cfg.observationSize, 12345);
        const double toOther = cv::norm(coarse(r.observation.twin), coarse(other), cv::NORM_L1);
        const double toOwn = cv::norm(coarse(r.observation.twin), coarse(r.observation.image), cv::NORM_L1);
        QVERIFY2(toOther < toOwn, qPrintable(QString("%1 vs %2").arg(toOther).arg(toOwn)));
        // The episode is the same as without twins: states, images and the next episodes.
        const StepResult r1 = without.step({1, 0, 0, 0, 0});
        QCOMPARE(cv::norm(r.observation.image, r1.observation.image, cv::NORM_L1), 0.0);
        for (int i = 0; i < 3; ++i) {
            const StepResult x = twins.reset(), y = without.reset();
            QVERIFY(x.observation.state == y.observation.state);
            QCOMPARE(cv::norm(x.observation.image, y.observation.image, cv::NORM_L1), 0.0);
            QVERIFY(twins.twinPatient() != twins.episode().patientId);
        }
        // Random starts take the nearest start view as the reference.
        for (const char* v : {"me_lax", "me_av_sax"}) {
            twins.reset({ids[0], "", a->viewStates.at(v), a->viewStates.at("me_2ch"), {}});
            QCOMPARE(twins.twinReferenceView(), std::string(v));
        }
        // One patient has no twin.
        QVERIFY_THROWS_EXCEPTION(Error, NavigationEnv(bank(), {ids[0]}, cfg, 1));
        QVERIFY_THROWS_EXCEPTION(Error, twins.setPatients({ids[1], ids[1]}));
    }

    void patientRotationSlidesThroughEveryPatient() {
        const std::vector<std::string> ids = {"a", "b", "c", "d", "e", "f", "g"};
        const PatientRotation r(ids, 3, 11);
        QVERIFY(r.rotates());
        std::set<std::string> seen;
        for (int64_t k = 0; k < 20; ++k) {
            const auto now = r.active(k), next = r.active(k + 1);
            QCOMPARE(int(now.size()), 3);
            QCOMPARE(int(std::set<std::string>(now.begin(), now.end()).size()), 3);
            seen.insert(now.begin(), now.end());
            // One in, one out: the entering patient is the one the next window adds.
            std::vector<std::string> added;
            for (const auto& id : next)
                if (std::find(now.begin(), now.end(), id) == now.end()) added.push_back(id);
            QCOMPARE(int(added.size()), 1);
            QCOMPARE(added.front(), r.entering(k));
        }
        QCOMPARE(seen.size(), ids.size());  // every patient takes its turn
        // The window depends on the seed and the index only (a resumed run sees the same).
        QVERIFY(PatientRotation(ids, 3, 11).active(5) == r.active(5));
        QVERIFY(PatientRotation(ids, 3, 12).active(0) != r.active(0) || PatientRotation(ids, 3, 12).active(1) != r.active(1));
        // A window of 0 or of all patients is no rotation: every patient, in the given order.
        QVERIFY(!PatientRotation(ids, 0, 11).rotates());
        QVERIFY(PatientRotation(ids, 0, 11).active(9) == ids);
        QVERIFY(PatientRotation(ids, 7, 11).active(3) == ids);
        QVERIFY_THROWS_EXCEPTION(Error, PatientRotation({}, 2, 1));
        QVERIFY_THROWS_EXCEPTION(Error, PatientRotation(ids, -1, 1));
        QVERIFY_THROWS_EXCEPTION(Error, r.active(-1));

        // An environment draws later episodes from the patients it is given.
        const auto two = twoPatients();
        NavigationEnv env(bank(), two, EnvConfig{}, 3);
        env.setPatients({two[1]});
        for (int i = 0; i < 20; ++i) QCOMPARE(env.sampleEpisode().patientId, two[1]);
        QVERIFY_THROWS_EXCEPTION(Error, env.setPatients({}));
        QVERIFY_THROWS_EXCEPTION(Error, env.setPatients({"P99999"}));
        QVERIFY(env.patients() == std::vector<std::string>{two[1]});  // a refused list changes nothing
    }

    void episodesLastAsLongAsTheirManoeuvreAndCarryTheExpertsLabel() {
        // With a horizon factor, view-to-view goals between stations are all reachable goals and
        // an episode lasts the factor times the expert's moves (at least --episode-length);
        // every step's result carries the expert's action from its state towards the goal.
        EnvConfig cfg;
        cfg.startViews = {"me_4ch", "tg_mid_sax", "ue_aortic_arch_lax"};
        cfg.crossViewGoalShare = 1.0;
        cfg.episodeLength = 20;
        cfg.horizonFactor = 1.5;
        NavigationEnv env(bank(), twoPatients(), cfg, 5);
        int lengthened = 0, between = 0;
        for (int ep = 0; ep < 12; ++ep) {
            StepResult r = env.reset();
            const auto& e = env.episode();
            const auto ctx = bank()->get(e.patientId);
            const int moves = probe::expertPath(*ctx->kinematics, ctx->limits, e.start, e.goal, cfg.actionScale).moves();
            QCOMPARE(env.neededLength(), std::max(cfg.episodeLength, int(std::ceil(1.5 * moves))));
            QCOMPARE(env.episodeLength(), env.neededLength());
            lengthened += env.episodeLength() > cfg.episodeLength;
            between += e.goal == ctx->viewStates.at("tg_mid_sax") && e.startView != "tg_mid_sax";
            // The expert's label, followed, reaches the goal within the episode.
            while (!r.truncated) {
                const auto want = probe::expertAction(r.observation.state, e.goal, cfg.actionScale);
                for (int d = 0; d < probe::kDof; ++d) QCOMPARE(r.expertAction[size_t(d)], want[size_t(d)]);
                r = env.step(r.expertAction);
            }
            QCOMPARE(r.step, env.episodeLength());
            QVERIFY2(r.reached, qPrintable(QString("%1 -> goal: %2 mm").arg(e.startView.c_str()).arg(r.error.positionMm)));
        }
        QVERIFY(lengthened > 0 && between > 0);
        // A trainer may lengthen an episode, never shorten it below its need.
        env.reset();
        QVERIFY_THROWS_EXCEPTION(Error, env.setEpisodeLength(env.neededLength() - 1));
        env.setEpisodeLength(env.neededLength() + 7);
        QCOMPARE(env.episodeLength(), env.neededLength() + 7);
    }

    void templateGoalsShowAnotherPatientsView() {
        // A Template goal: one of this patient's start views as its pose, shown as another
        // patient's image of it; with rendering off the episodes are the same.
        EnvConfig cfg;
        cfg.startViews = {"me_4ch", "me_2ch", "me_lax"};
        cfg.templateGoalShare = 1.0;
        NavigationEnv env(bank(), twoPatients(), cfg, 8), quiet(bank(), twoPatients(), cfg, 8);
        quiet.setRendering(false);
        for (int ep = 0; ep < 6; ++ep) {
            const EpisodeSpec e = env.sampleEpisode(), q = quiet.sampleEpisode();
            QVERIFY(e.goal == q.goal && e.start == q.start && e.patientId == q.patientId);
            QVERIFY(q.goalImageOverride.empty());
            const auto ctx = bank()->get(e.patientId);
            std::string view;
            for (const auto& v : cfg.startViews)
                if (ctx->viewStates.at(v) == e.goal) view = v;
            QVERIFY2(!view.empty() && view != e.startView, e.startView.c_str());
            QCOMPARE(e.goalImageOverride.rows, cfg.observationSize);
            // The other patient's image of the view.
            QVERIFY(e.goalImagePatient != e.patientId && e.goalImagePatient == q.goalImagePatient);
            QVERIFY(e.goalImagePatient == twoPatients()[0] || e.goalImagePatient == twoPatients()[1]);
            env.reset(e);
            quiet.reset(q);
            QVERIFY(cv::norm(env.goalImage(), e.goalImageOverride, cv::NORM_L1) == 0);
        }
        EnvConfig bad = cfg;
        bad.templateGoalShare = 0.6;
        bad.crossViewGoalShare = 0.6;
        QVERIFY_THROWS_EXCEPTION(Error, NavigationEnv(bank(), twoPatients(), bad, 1));
    }

    void aBeatingHeartShowsEachEpisodeAndStepAtItsPhase() {
        // Patients whose hearts beat (4 keyframes keep the build short): the episodes' poses and
        // noise are a still heart's; only the phase of the images comes from the mode.
        const std::vector<std::string> views = {"me_4ch", "me_2ch"};
        auto cohort = anatomy::Cohort::byName("default");
        const auto beating = std::make_shared<const PatientBank>(cohort, usim::SimulatorConfig{}, 2, views, 4);
        const auto still = std::make_shared<const PatientBank>(cohort, usim::SimulatorConfig{}, 2, views);
        const std::vector<std::string> one = {twoPatients()[0]};
        EnvConfig cfg;
        cfg.startViews = views;
        NavigationEnv stillEnv(still, one, cfg, 11);
        const auto ctx = beating->get(one[0]);
        QVERIFY(ctx->heart != nullptr && still->get(one[0])->heart == nullptr);
        auto imageAt = [&](const StepResult& r, double phase) {
            return ctx->simulatorAt(phase).renderBmode(r.observation.plane, cfg.observationSize, cfg.observationSize, 0);
        };

        cfg.cardiacPhase = "episode";
        NavigationEnv env(beating, one, cfg, 11);
        std::set<double> phases;
        for (int ep = 0; ep < 4; ++ep) {
            const StepResult s = stillEnv.reset(), r = env.reset();
            QVERIFY(r.observation.state == s.observation.state && env.episode().goal == stillEnv.episode().goal);
            QCOMPARE(stillEnv.phase(), -1.0);
            const double phase = env.phase();
            QVERIFY(phase >= 0 && phase < 1 && env.episode().goalPhase >= 0 && env.episode().goalPhase < 1);
            QVERIFY(env.episode().goalPhase != phase);  // the goal's phase is its own
            phases.insert(phase);
            // The observation is the heart's image at the episode's phase, at every step.
            for (int k = 0; k < 2; ++k) {
                const StepResult t = env.step({1, 0, 0, 0, 0});
                QCOMPARE(env.phase(), phase);
                QVERIFY(cv::norm(t.observation.image, imageAt(t, phase), cv::NORM_L1) <
                        cv::norm(t.observation.image, imageAt(t, ctx->heart->keyframePhase((ctx->heart->keyframeAt(phase) + 2) % 4)), cv::NORM_L1));
                stillEnv.step({1, 0, 0, 0, 0});
            }
        }
        QCOMPARE(int(phases.size()), 4);

        // "step": a new phase at every step.
        cfg.cardiacPhase = "step";
        NavigationEnv stepping(beating, one, cfg, 11);
        stepping.reset();
        std::set<double> stepPhases = {stepping.phase()};
        for (int k = 0; k < 4; ++k) stepping.step({0, 0, 0, 0, 0}), stepPhases.insert(stepping.phase());
        QCOMPARE(int(stepPhases.size()), 5);

        // A set phase: end-diastole is the still patient's image, bit for bit; end-systole is not.
        for (const char* set : {"ed", "es"}) {
            cfg.cardiacPhase = set;
            NavigationEnv fixed(beating, one, cfg, 12), ref(still, one, EnvConfig{cfg.observationSize, cfg.episodeLength, views}, 12);
            const StepResult r = fixed.reset(), s = ref.reset();
            QCOMPARE(fixed.phase(), ctx->heart->cycle().phaseOfText(set));
            QCOMPARE(fixed.episode().goalPhase, fixed.phase());
            const double diff = cv::norm(r.observation.image, s.observation.image, cv::NORM_L1);
            QVERIFY2(std::string(set) == "ed" ? diff == 0 : diff > 0, set);
        }
        // The spec's phases win (an evaluation's episodes).
        EpisodeSpec spec = env.sampleEpisode();
        spec.phase = 0.3;
        spec.goalPhase = 0.6;
        env.reset(spec);
        QCOMPARE(env.phase(), 0.3);
        QCOMPARE(env.episode().goalPhase, 0.6);

        // Template goals: the other patient's image at a phase of its own, the poses still a still heart's.
        EnvConfig templ;
        templ.startViews = views;
        templ.templateGoalShare = 1.0;
        NavigationEnv stillTemplates(still, twoPatients(), templ, 21);
        templ.cardiacPhase = "episode";
        NavigationEnv templates(beating, twoPatients(), templ, 21);
        for (int ep = 0; ep < 3; ++ep) {
            const EpisodeSpec a = templates.sampleEpisode(), b = stillTemplates.sampleEpisode();
            QVERIFY(a.goal == b.goal && a.start == b.start && a.goalImagePatient == b.goalImagePatient);
            QVERIFY(a.goalPhase >= 0 && a.goalPhase < 1 && b.goalPhase == -1);
        }

        // A beating mode on still patients, and a phase no one can read, are refused.
        cfg.cardiacPhase = "episode";
        NavigationEnv noHeart(still, one, cfg, 1);
        QVERIFY_THROWS_EXCEPTION(Error, noHeart.reset());
        cfg.cardiacPhase = "systole";
        QVERIFY_THROWS_EXCEPTION(Error, NavigationEnv(beating, one, cfg, 1));
        QVERIFY_THROWS_EXCEPTION(Error, PatientBank(cohort, usim::SimulatorConfig{}, 2, views, 1));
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
