// The evaluation protocol (blind and batched policies end where their one-at-a-time,
// looking twins do; the meter read at each episode's start and end; a stopped evaluation
// resumes from its journal), the goal-confidence calibration and the choice of the default
// guidance.

#include "common/error.h"
#include "env/navigation_env.h"
#include "env/patient_bank.h"
#include "eval/evaluator.h"
#include "eval/goal_confidence.h"
#include "eval/goal_reach.h"
#include "eval/guidance_choice.h"
#include "test_util.h"
#include "probe/probe_state.h"

#include <QtTest/QtTest>

#include <QTemporaryDir>

#include <opencv2/imgproc.hpp>

#include <algorithm>
#include <atomic>
#include <filesystem>
#include <fstream>
#include <limits>
#include <map>
#include <set>

using namespace teesim;
namespace fs = std::filesystem;

namespace {

std::string readText(const std::string& path) {
    std::ifstream in(path, std::ios::binary);
    return std::string((std::istreambuf_iterator<char>(in)), {});
}

} // namespace

class TestEval : public QObject {
    Q_OBJECT
private Q_SLOTS:
    void goalConfidenceCalibratesSeparatingBands() {
        // A score that knows the distance (a similarity of the images): the calibration must
        // order the thresholds, put most samples in their band and round-trip through JSON.
        eval::CalibrationConfig c;
        c.maxPatients = 1;
        c.samplesPerGoal = 12;
        c.goalViews = {"me_4ch", "me_2ch", "me_lax", "me_av_sax"};
        auto similarity = [](const cv::Mat& o, const cv::Mat& g) {
            cv::Mat a, b;
            cv::GaussianBlur(o, a, {0, 0}, 2.0);
            cv::GaussianBlur(g, b, {0, 0}, 2.0);
            return -cv::norm(a, b, cv::NORM_L1) / double(o.total());
        };
        const eval::GoalConfidence g = eval::calibrateGoalConfidence(c, similarity);
        QCOMPARE(g.samples, 4 * (12 + c.crossSamplesPerGoal));  // near each goal, and at the other views
        QVERIFY(g.closerScore <= g.atGoalScore);
        QVERIFY(g.unsureScore <= g.closerScore);
        int total = 0;
        for (const auto& row : g.confusion)
            for (int n : row) total += n;
        QCOMPARE(total, g.samples);
        for (int b = 0; b < 3; ++b) QVERIFY2(g.confusion[size_t(b)][0] + g.confusion[size_t(b)][1] + g.confusion[size_t(b)][2] > 0, eval::bandName(eval::GoalBand(b)));
        QVERIFY2(g.accuracy() > 0.5, g.markdown().c_str());
        QCOMPARE(g.band(g.atGoalScore), eval::GoalBand::AtGoal);
        QCOMPARE(g.band(g.closerScore - 1e-9), eval::GoalBand::Far);
        const eval::GoalConfidence back = eval::GoalConfidence::fromJson(g.toJson(), "t");
        QCOMPARE(back.atGoalScore, g.atGoalScore);
        QCOMPARE(back.confusion, g.confusion);
        QCOMPARE(eval::bandOfError({4, 9}), eval::GoalBand::AtGoal);
        QCOMPARE(eval::bandOfError({12, 9}), eval::GoalBand::Closer);
        QCOMPARE(eval::bandOfError({4, 40}), eval::GoalBand::Far);
        Json bad = g.toJson();
        bad["closer_score"] = g.atGoalScore + 1;
        QVERIFY_THROWS_EXCEPTION(Error, eval::GoalConfidence::fromJson(bad, "t"));
        bad = g.toJson();
        bad.erase("unsure_score");
        QVERIFY_THROWS_EXCEPTION(Error, eval::GoalConfidence::fromJson(bad, "t"));
    }

    void blindPoliciesEndWhereTheyWouldWithImages() {
        // Stay still and random are stepped without rendering; the same policies told to
        // look end every episode at the same errors.
        eval::EvalConfig c;
        c.maxPatients = 1;
        c.runs = 2;
        c.goalTypes = {"patient", "5ch"};
        c.env.episodeLength = 12;
        auto looking = [](eval::NamedPolicy p) {
            p.name += " (looking)";
            p.blind = false;
            return p;
        };
        QVERIFY(eval::stayStillPolicy().blind && eval::randomPolicy().blind);
        const eval::EvalResult r = eval::evaluate(c, {eval::stayStillPolicy(), eval::randomPolicy(), looking(eval::stayStillPolicy()),
                                                      looking(eval::randomPolicy())});
        std::map<std::string, std::vector<const eval::EpisodeRecord*>> byPolicy;
        for (const auto& e : r.episodes) byPolicy[e.policy].push_back(&e);
        QCOMPARE(byPolicy.size(), size_t(4));
        for (const std::string name : {"stay still", "random"}) {
            const auto& blind = byPolicy.at(name);
            const auto& seeing = byPolicy.at(name + " (looking)");
            QCOMPARE(blind.size(), size_t(10));
            QCOMPARE(blind.size(), seeing.size());
            for (size_t i = 0; i < blind.size(); ++i) {
                QCOMPARE(blind[i]->view, seeing[i]->view);
                QCOMPARE(blind[i]->positionMm, seeing[i]->positionMm);
                QCOMPARE(blind[i]->angleDeg, seeing[i]->angleDeg);
                QCOMPARE(blind[i]->reached, seeing[i]->reached);
            }
        }
        // Random moves: its episodes end elsewhere than they start.
        QVERIFY(byPolicy.at("random")[0]->positionMm != byPolicy.at("random")[0]->startPositionMm);
        // Without rendering an environment still steps the poses and measures the errors.
        auto bank = std::make_shared<const env::PatientBank>(anatomy::Cohort::byName("default"), usim::SimulatorConfig{}, 2,
                                                             std::vector<std::string>{"me_4ch"});
        env::EnvConfig ec;
        ec.startViews = {"me_4ch"};
        env::NavigationEnv blindEnv(bank, {"P006"}, ec, 3), seeingEnv(bank, {"P006"}, ec, 3);
        blindEnv.setRendering(false);
        env::StepResult a = blindEnv.reset(), b = seeingEnv.reset();
        QVERIFY(a.observation.image.empty() && blindEnv.goalImage().empty() && !b.observation.image.empty());
        a = blindEnv.step({1, 0, 0, 0, 0});
        b = seeingEnv.step({1, 0, 0, 0, 0});
        QCOMPARE(a.error.positionMm, b.error.positionMm);
    }

    void everyKindOfGoalIsTabledWithItsHarmAndHorizon() {
        // Bookmarks at every library view, random reachable poses and view to view between
        // groups (as long as the expert needs plus half again): the expert reaches them all,
        // staying still harms none, and the reach table the trainer gates its arrows on counts
        // each kind of goal.
        eval::EvalConfig c;
        c.maxPatients = 1;
        c.runs = 1;
        c.goalTypes = {"bookmarks", "random", "cross"};
        c.crossViews = {"me_4ch", "tg_mid_sax"};
        c.crossGoalOnly = {};
        const eval::EvalResult r = eval::evaluate(c, {eval::expertPolicy(c.env.actionScale), eval::stayStillPolicy()});
        std::set<std::string> bookmarked;
        int random = 0, between = 0, harmedStill = 0;
        for (const auto& e : r.episodes) {
            if (e.policy == "stay still") {
                harmedStill += e.harmed();
                continue;
            }
            QVERIFY2(e.everReached(), qPrintable(QString::fromStdString(e.goalType + " " + e.view + " from " + e.startView)));
            if (e.goalType == "bookmarks") bookmarked.insert(e.view);
            random += e.goalType == "random";
            between += e.goalType == "cross" && eval::betweenGroups(e.startView, e.view);
        }
        QVERIFY2(bookmarked.size() >= 20, qPrintable(QString::number(bookmarked.size())));  // the library's 22 views, as planned on the patient
        QCOMPARE(random, 1);
        QCOMPARE(between, 2);  // me_4ch <-> tg_mid_sax, 100 mm apart: reached within 1.5 x the expert's moves
        QCOMPARE(harmedStill, 0);
        const std::string md = r.markdown();
        QVERIFY(md.find("### View to view between groups") != std::string::npos && md.find("### Bookmarks at every library view") != std::string::npos &&
                md.find("### Random reachable goals") != std::string::npos);
        const eval::GoalReach reach = eval::GoalReach::fromEpisodes(r, "expert (exact hint)");
        QCOMPARE(reach.goals.size(), bookmarked.size() + 1);
        QCOMPARE(*reach.share("me_4ch"), 1.0);
        QVERIFY(reach.available(eval::kRandomGoalKey) && reach.available("not measured"));
        const eval::GoalReach still = eval::GoalReach::fromEpisodes(r, "stay still");
        QVERIFY(!still.available(eval::kRandomGoalKey));
        // The record round-trips and a bad one is refused, naming the field.
        eval::GoalReach back = eval::GoalReach::fromJson(still.toJson(), "reach");
        QCOMPARE(back.toJson().dump(), still.toJson().dump());
        Json bad = still.toJson();
        bad["goals"]["me_4ch"]["reached"] = 1.5;
        const std::string e = testing::errorOf([&] { eval::GoalReach::fromJson(bad, "reach"); });
        QVERIFY2(e.find("'goals'") != std::string::npos && e.find("me_4ch") != std::string::npos, e.c_str());
    }

    void batchedPoliciesEndWhereTheyWouldOneEpisodeAtATime() {
        // A policy given as a batch (the models: one call for the lockstep episodes) ends
        // every episode where the same policy acting for one episode at a time does, with
        // episodes of two lengths side by side and a view it has no model for left out.
        eval::EvalConfig c;
        c.maxPatients = 1;
        c.runs = 3;
        c.goalTypes = {"patient", "cross"};
        c.crossViews = {"me_4ch", "me_2ch"};
        c.env.episodeLength = 6;
        c.crossSteps = 9;
        // Steered by the images: brightness of the observation's halves against the goal's.
        auto act = [](const cv::Mat& o, const cv::Mat& g) {
            const int h = o.cols / 2;
            const double l = (cv::mean(o.colRange(0, h))[0] - cv::mean(g.colRange(0, h))[0]) / 40.0;
            const double r = (cv::mean(o.colRange(h, o.cols))[0] - cv::mean(g.colRange(h, g.cols))[0]) / 40.0;
            return probe::DofVector{std::clamp(l, -1.0, 1.0), std::clamp(r, -1.0, 1.0), std::clamp(l - r, -1.0, 1.0), 0.3,
                                    std::clamp(-l, -1.0, 1.0)};
        };
        eval::NamedPolicy one{"one at a time", [act](uint64_t, const std::string& view) {
                                  return view == "me_lax" ? eval::PolicyFn() : eval::PolicyFn(act);
                              },
                              false, {}};
        eval::NamedPolicy batched = one;
        batched.name = "batched";
        size_t calls = 0, largest = 0;
        bool uncovered = false;
        batched.batch = [&](const std::vector<std::string>& views, const std::vector<cv::Mat>& obs, const std::vector<cv::Mat>& goals) {
            ++calls;
            largest = std::max(largest, views.size());
            std::vector<probe::DofVector> a;
            for (size_t i = 0; i < views.size(); ++i) {
                uncovered = uncovered || views[i] == "me_lax";
                a.push_back(act(obs[i], goals[i]));
            }
            return a;
        };
        const eval::EvalResult r = eval::evaluate(c, {one, batched});
        std::map<std::string, std::vector<const eval::EpisodeRecord*>> byPolicy;
        for (const auto& e : r.episodes) byPolicy[e.policy].push_back(&e);
        const auto& a = byPolicy.at("one at a time");
        const auto& b = byPolicy.at("batched");
        QCOMPARE(a.size(), size_t(3 * 3 + 4 * 3));  // patient goals but ME LAX; the four cross pairs
        QCOMPARE(b.size(), a.size());
        bool moved = false;
        for (size_t i = 0; i < a.size(); ++i) {
            QCOMPARE(b[i]->view, a[i]->view);
            QCOMPARE(b[i]->startView, a[i]->startView);
            QCOMPARE(b[i]->run, a[i]->run);
            QCOMPARE(b[i]->positionMm, a[i]->positionMm);
            QCOMPARE(b[i]->angleDeg, a[i]->angleDeg);
            QCOMPARE(b[i]->reached, a[i]->reached);
            moved = moved || a[i]->positionMm != a[i]->startPositionMm;
        }
        QVERIFY(moved);
        QVERIFY(!uncovered);
        QVERIFY(largest > 1);
        QCOMPARE(calls, size_t(c.crossSteps));  // one chunk: a call per step of its longest episodes
    }

    void theMeterIsReadAtEachEpisodesStartAndEndAndTabled() {
        // A policy with a meter (the trainer's goal-confidence meter of a calibrated model) has
        // it read at the first and the last observation of each of its episodes; the table says
        // what it showed, and how often it said "at the goal" at the end of a miss; the journal
        // keeps the readings, so a resumed evaluation has them without reading again.
        eval::EvalConfig c;
        c.maxPatients = 1;
        c.runs = 2;
        c.goalTypes = {"patient"};
        c.env.episodeLength = 4;
        auto metered = [](const std::string& name, eval::MeterFn meter) {
            eval::NamedPolicy p = eval::randomPolicy();
            p.name = name;
            p.blind = false;
            p.meter = std::move(meter);
            return p;
        };
        std::atomic<int> reads = 0;
        const std::vector<eval::NamedPolicy> policies = {
            metered("bright", [&reads](const cv::Mat& o, const cv::Mat&) { return ++reads, eval::MeterReading(int(cv::mean(o)[0]) % 4); }),
            metered("sure", [](const cv::Mat&, const cv::Mat&) { return eval::MeterReading::AtGoal; }), eval::stayStillPolicy()};
        QTemporaryDir tmp;
        QVERIFY(tmp.isValid());
        const fs::path dir = tmp.path().toStdString();
        eval::EvalJournal journal{(dir / "journal.jsonl").string(), Json::object(), false};
        const eval::EvalResult r = eval::evaluate(c, policies, {}, &journal);
        QCOMPARE(int(reads), 2 * 4 * 2);  // two reads in each of 4 views x 2 runs
        int sureMisses = 0, sureFar = 0;
        std::set<int> brightReadings;
        for (const auto& e : r.episodes) {
            if (e.policy == "stay still") {
                QVERIFY(e.startMeter == eval::MeterReading::None && e.endMeter == eval::MeterReading::None);
                continue;
            }
            QVERIFY(e.startMeter != eval::MeterReading::None && e.endMeter != eval::MeterReading::None);
            if (e.policy == "sure") sureMisses += !e.reached, sureFar += e.positionMm > 15.0 || e.angleDeg > 30.0;
            if (e.policy == "bright") brightReadings.insert(int(e.startMeter)), brightReadings.insert(int(e.endMeter));
        }
        QVERIFY(brightReadings.size() > 1);  // the readings are the meter's, not one constant
        const std::string md = r.markdown();
        QVERIFY2(md.find("### Goal-confidence meter") != std::string::npos, md.c_str());
        auto allOf = [](int n) { return n ? "100 % of " + std::to_string(n) : std::string("–"); };
        const std::string sureRow = "| patient | sure | 0 / 0 / 100 / 0 % | 0 / 0 / 100 / 0 % | " + allOf(sureMisses) + " | " + allOf(sureFar) + " | 8 |";
        QVERIFY2(md.find(sureRow) != std::string::npos, md.c_str());
        QVERIFY(md.find("| patient | bright | ") != std::string::npos);
        QVERIFY(md.find("| patient | stay still | ") == std::string::npos);  // no meter: no row
        QVERIFY(r.csv().find(",at the goal,at the goal,") != std::string::npos);
        // Resumed from the finished journal: the same readings, none read again.
        journal.resume = true;
        reads = 0;
        const eval::EvalResult again = eval::evaluate(c, policies, {}, &journal);
        QCOMPARE(int(reads), 0);
        QCOMPARE(again.episodes.size(), r.episodes.size());
        for (size_t i = 0; i < r.episodes.size(); ++i)
            QVERIFY(again.episodes[i].startMeter == r.episodes[i].startMeter && again.episodes[i].endMeter == r.episodes[i].endMeter);
        // Without a meter the journal is another evaluation's.
        const std::vector<eval::NamedPolicy> unmetered = {metered("bright", {}), metered("sure", {}), eval::stayStillPolicy()};
        const std::string refused = testing::errorOf([&] { eval::evaluate(c, unmetered, {}, &journal); });
        QVERIFY2(refused.find("meters") != std::string::npos, refused.c_str());
    }

    void aStoppedEvaluationResumesFromItsJournal() {
        // An evaluation stopped mid-way (its journal torn in the last line) and resumed runs
        // only the chunks the journal lacks and ends with the uninterrupted evaluation's
        // episodes; a journal of another evaluation, or no journal, is refused.
        eval::EvalConfig c;
        c.maxPatients = 1;
        c.runs = 10;
        c.goalTypes = {"patient", "cross"};
        c.crossViews = {"me_4ch", "me_2ch"};  // 40 + 40 episodes (ME 5CH a goal too): three chunks
        c.env.episodeLength = 6;
        c.crossSteps = 9;
        std::atomic<int> episodesRun = 0;  // make() runs on the evaluator's threads
        eval::NamedPolicy steered{"steered", [&episodesRun](uint64_t, const std::string&) {
                                      ++episodesRun;
                                      return eval::PolicyFn([](const cv::Mat& o, const cv::Mat& g) {
                                          const double d = (cv::mean(o)[0] - cv::mean(g)[0]) / 30.0;
                                          return probe::DofVector{std::clamp(d, -1.0, 1.0), 0.5, std::clamp(-d, -1.0, 1.0), 0, 0.2};
                                      });
                                  },
                                  false, {}};
        const std::vector<eval::NamedPolicy> policies = {steered, eval::stayStillPolicy()};
        QTemporaryDir tmp;
        QVERIFY(tmp.isValid());
        const fs::path dir = tmp.path().toStdString();
        const std::string path = (dir / "journal.jsonl").string();
        eval::EvalJournal journal{path, Json{{"model", "a"}}, false};
        const eval::EvalResult whole = eval::evaluate(c, policies, {}, &journal);
        QCOMPARE(episodesRun, 80);
        const std::string full = readText(path);
        QCOMPARE(int(std::count(full.begin(), full.end(), '\n')), 4);  // the header and three chunks

        auto sameEpisodes = [&](const eval::EvalResult& r) {
            QCOMPARE(r.episodes.size(), whole.episodes.size());
            for (size_t i = 0; i < r.episodes.size(); ++i) {
                const auto &a = r.episodes[i], &b = whole.episodes[i];
                QVERIFY(a.policy == b.policy && a.goalType == b.goalType && a.view == b.view && a.patient == b.patient &&
                        a.startView == b.startView && a.run == b.run);
                QCOMPARE(a.positionMm, b.positionMm);
                QCOMPARE(a.angleDeg, b.angleDeg);
                QCOMPARE(a.startPositionMm, b.startPositionMm);
                QCOMPARE(a.startAngleDeg, b.startAngleDeg);
                QCOMPARE(a.reached, b.reached);
            }
        };
        // Killed while appending the second chunk: half of its line was written.
        const size_t second = full.find('\n', full.find('\n') + 1) + 1, third = full.find('\n', second) + 1;
        std::ofstream(path, std::ios::binary | std::ios::trunc) << full.substr(0, second + (third - second) / 2);
        journal.resume = true;
        episodesRun = 0;
        sameEpisodes(eval::evaluate(c, policies, {}, &journal));
        QCOMPARE(episodesRun, 32 + 16);        // the second and third chunks only
        QVERIFY(readText(path) == full);       // the torn line replaced by the whole one
        episodesRun = 0;
        sameEpisodes(eval::evaluate(c, policies, {}, &journal));
        QCOMPARE(episodesRun, 0);              // finished: nothing to run

        // Another evaluation's journal: refused, naming what differs, and left as it is.
        eval::EvalConfig more = c;
        more.runs = 9;
        const std::string runs = testing::errorOf([&] { eval::evaluate(more, policies, {}, &journal); });
        QVERIFY2(runs.find("another evaluation") != std::string::npos && runs.find("runs 10 -> 9") != std::string::npos, runs.c_str());
        eval::EvalJournal otherModel{path, Json{{"model", "b"}}, true};
        const std::string model = testing::errorOf([&] { eval::evaluate(c, policies, {}, &otherModel); });
        QVERIFY2(model.find("caller.model \"a\" -> \"b\"") != std::string::npos, model.c_str());
        QVERIFY(readText(path) == full);
        bool mismatchType = false;
        try {
            eval::evaluate(more, policies, {}, &journal);
        } catch (const eval::JournalMismatchError&) {
            mismatchType = true;
        }
        QVERIFY(mismatchType);
        // A file that is no journal.
        std::ofstream(path, std::ios::binary | std::ios::trunc) << "{\"x\": 1}\n";
        const std::string notJournal = testing::errorOf([&] { eval::evaluate(c, policies, {}, &journal); });
        QVERIFY2(notJournal.find("not an evaluation journal") != std::string::npos, notJournal.c_str());
        // Not resumed: a new evaluation replaces the journal.
        journal.resume = false;
        episodesRun = 0;
        sameEpisodes(eval::evaluate(c, policies, {}, &journal));
        QCOMPARE(episodesRun, 80);
        QVERIFY(readText(path) == full);
    }

    void theDefaultGuidanceIsTheOneThatReachesMoreGoals() {
        // Episodes of the two guidances: the one reaching more goals wins; within one in a
        // hundred, the lower mean angle error.
        auto episodes = [](const std::string& policy, int reached, int total, double angleDeg, const std::string& patient) {
            std::vector<eval::EpisodeRecord> v;
            for (int i = 0; i < total; ++i) {
                eval::EpisodeRecord e;
                e.policy = policy;
                e.goalType = i % 2 ? "cross" : "patient";
                e.patient = patient;
                e.angleDeg = angleDeg;
                e.positionMm = 3;
                e.reached = i < reached;
                v.push_back(e);
            }
            return v;
        };
        auto result = [&](int actorReached, double actorDeg, int searchReached, double searchDeg, int hybridReached = 0, double hybridDeg = 0) {
            eval::EvalResult r;
            for (auto part : {episodes("actor", actorReached, 100, actorDeg, "P1"), episodes("critic search", searchReached, 100, searchDeg, "P2"),
                              episodes("stay still", 100, 100, 0.0, "P3"), episodes("hybrid", hybridReached, 100, hybridDeg, "P4")})
                r.episodes.insert(r.episodes.end(), part.begin(), part.end());
            return r;
        };
        using eval::GuidanceMode;
        eval::GuidanceChoice c = eval::chooseGuidance(result(80, 9, 70, 5), "actor", "critic search");
        QVERIFY(c.mode == GuidanceMode::Actor && !c.hybrid);
        QCOMPARE(c.actor.reached, 0.8);
        QCOMPARE(c.critic.reached, 0.7);
        QCOMPARE(c.actor.episodes, 100);
        QCOMPARE(c.patients, 2);  // the other policies' episodes are not counted
        QVERIFY2(c.summary().find("actor") == 0 && c.summary().find("80 %") != std::string::npos, c.summary().c_str());
        QVERIFY(eval::chooseGuidance(result(70, 5, 80, 9), "actor", "critic search").mode == GuidanceMode::Search);
        // A tie in reached goals: the lower angle error.
        QVERIFY(eval::chooseGuidance(result(80, 5, 80, 9), "actor", "critic search").mode == GuidanceMode::Actor);
        QVERIFY(eval::chooseGuidance(result(80, 9, 80, 5), "actor", "critic search").mode == GuidanceMode::Search);
        QVERIFY_THROWS_EXCEPTION(Error, eval::chooseGuidance(result(80, 9, 80, 5), "actor", "crl-ba"));
        // With the hybrid: the most goals reached of the three, a tie to the lower angle error.
        const eval::GuidanceChoice h = eval::chooseGuidance(result(70, 9, 60, 5, 85, 7), "actor", "critic search", "hybrid");
        QVERIFY(h.mode == GuidanceMode::Hybrid && h.hybrid && h.hybrid->reached == 0.85);
        QCOMPARE(h.patients, 3);
        QVERIFY2(h.summary().find("hybrid (validation: 85 % of goals reached vs 70 % with the actor, 60 % with the critic search)") == 0,
                 h.summary().c_str());
        QVERIFY(h.markdown().find("| hybrid (default) | 85 % |") != std::string::npos);
        QVERIFY(eval::chooseGuidance(result(70, 9, 80, 5, 80, 6), "actor", "critic search", "hybrid").mode == GuidanceMode::Search);
        QVERIFY(eval::chooseGuidance(result(70, 9, 80, 7, 80, 6), "actor", "critic search", "hybrid").mode == GuidanceMode::Hybrid);
        QVERIFY(eval::chooseGuidance(result(90, 9, 80, 5, 85, 6), "actor", "critic search", "hybrid").mode == GuidanceMode::Actor);
        QVERIFY_THROWS_EXCEPTION(Error, eval::chooseGuidance(result(70, 9, 80, 7), "actor", "critic search", "hybrids"));
        // The guidances' thresholds for the agent's guideHybrid: the hybrid's is the calibration's "at the goal".
        eval::GoalConfidence cal;
        cal.closerScore = 12.5;
        cal.atGoalScore = 15;
        QCOMPARE(eval::searchFromScore(GuidanceMode::Hybrid, &cal), 15.0);
        QVERIFY(eval::searchFromScore(GuidanceMode::Actor, nullptr) == std::numeric_limits<double>::infinity());
        QVERIFY(eval::searchFromScore(GuidanceMode::Search, nullptr) == -std::numeric_limits<double>::infinity());
        QVERIFY_THROWS_EXCEPTION(Error, eval::searchFromScore(GuidanceMode::Hybrid, nullptr));
        QVERIFY(eval::guidanceModeFromKey("hybrid") == GuidanceMode::Hybrid);
        QVERIFY(testing::errorOf([] { eval::guidanceModeFromKey("both"); }).find("actor, search, hybrid") != std::string::npos);
        // Recorded in a model's extra and read back; a malformed record names the field.
        c.split = "val";
        c.runs = 2;
        const Json extra{{eval::kDefaultGuidanceKey, c.toJson()}};
        const std::optional<eval::GuidanceChoice> back = eval::recordedGuidance(extra, "m.teemodel");
        QVERIFY(back && back->mode == GuidanceMode::Actor && back->critic.reached == 0.7 && back->runs == 2 && back->split == "val");
        QVERIFY(!back->hybrid);  // records without the hybrid (models calibrated before it) still load
        const std::optional<eval::GuidanceChoice> hBack = eval::recordedGuidance(Json{{eval::kDefaultGuidanceKey, h.toJson()}}, "h.teemodel");
        QVERIFY(hBack && hBack->mode == GuidanceMode::Hybrid && hBack->hybrid && hBack->hybrid->reached == 0.85);
        Json noHybrid = h.toJson();
        noHybrid.erase("hybrid");
        QVERIFY(testing::errorOf([&] { eval::GuidanceChoice::fromJson(noHybrid, "h"); }).find("hybrid") != std::string::npos);
        QVERIFY(!eval::recordedGuidance(Json{{"env_steps", 5}}, "m.teemodel"));
        Json bad = extra;
        bad[eval::kDefaultGuidanceKey]["mode"] = "both";
        std::string message = testing::errorOf([&] { eval::recordedGuidance(bad, "m.teemodel"); });
        QVERIFY2(message.find("m.teemodel") != std::string::npos && message.find("mode") != std::string::npos, message.c_str());
        bad = extra;
        bad[eval::kDefaultGuidanceKey]["search"]["reached"] = 1.5;
        message = testing::errorOf([&] { eval::recordedGuidance(bad, "m.teemodel"); });
        QVERIFY2(message.find("reached") != std::string::npos, message.c_str());
    }
};

QTEST_GUILESS_MAIN(TestEval)
#include "test_eval.moc"
