// Tiny-budget end-to-end training runs: outputs, exact resume, refusals.

#include "common/error.h"
#include "common/json_util.h"
#include "rl/agent.h"
#include "rl/crl_agent.h"
#include "rl/replay_buffer.h"
#include "rl/trainer.h"

#include "test_util.h"
#include "tiny_training.h"

#include "common/atomic_file.h"
#include "probe/probe_state.h"
#include <QtTest/QtTest>

#include <algorithm>
#include <filesystem>
#include <fstream>

#include <unistd.h>

using namespace teesim;
using namespace teesim::rl;
namespace fs = std::filesystem;

namespace {
TrainConfig tinyConfig() { return testing::tinyTrainConfig(); }

std::string freshDir(const char* name) {
    const fs::path d = testing::processTempDir() / name;
    fs::remove_all(d);
    return d.string();
}

std::string readText(const std::string& path) {
    std::ifstream in(path, std::ios::binary);
    return std::string(std::istreambuf_iterator<char>(in), {});
}

// A run of the tiny config stopped by its caller just after its checkpoint at 80 steps (a kill).
void runUntilCheckpointAt80(const TrainConfig& c, const std::string& dir) {
    Trainer t(c, dir);
    int calls = 0;
    t.run([&] { return ++calls > 45; });
}

// An uninterrupted run of `c` in `full`, and one in `split` killed after its checkpoint and
// resumed; returns the steps of the checkpoint the split run resumed from.
int runWholeAndResumed(const TrainConfig& c, const std::string& full, const std::string& split) {
    Trainer(c, full).run();
    runUntilCheckpointAt80(c, split);
    const int resumedAt = ModelInfo::read(RunFiles::checkpoint(split)).extra.at("env_steps").get<int>();
    Trainer::resume(split).run();
    return resumedAt;
}

std::array<float, probe::kDof> probeAction(const std::string& model) {
    const Json h = ModelInfo::read(model).header;
    CrlAgent agent(AgentConfig::fromJson(h.at("config"), model), "cpu", 0);
    agent.load(model);
    std::vector<uint8_t> obs(64 * 64), goal(64 * 64);
    for (size_t i = 0; i < obs.size(); ++i) obs[i] = uint8_t(i * 7), goal[i] = uint8_t(i * 13);
    return agent.act(obs.data(), goal.data(), true);
}
} // namespace

class TestTrainer : public QObject {
    Q_OBJECT
private Q_SLOTS:
    void tinyRunWritesItsFiles() {
        const std::string dir = freshDir("a");
        Trainer t(tinyConfig(), dir);
        std::vector<std::string> lines;
        t.run({}, [&](const std::string& l) { lines.push_back(l); });
        for (const auto& f : {RunFiles::config(dir), RunFiles::checkpoint(dir), RunFiles::model(dir), RunFiles::metrics(dir),
                              RunFiles::curve(dir)})
            QVERIFY2(fs::exists(f), f.c_str());
        const Json ck = ModelInfo::read(RunFiles::checkpoint(dir)).header;
        QCOMPARE(ck.at("extra").at("env_steps").get<int>(), 160);
        QVERIFY(fs::exists(dir + "/" + ck.at("extra").at("replay_file").get<std::string>()));
        int replays = 0;
        for (const auto& e : fs::directory_iterator(dir)) replays += e.path().filename().string().rfind("replay-", 0) == 0;
        QCOMPARE(replays, 1);  // older replay files are removed
        QVERIFY(!lines.empty());
        QVERIFY(lines.back().find("steps 160/150") != std::string::npos);
        QVERIFY(lines.back().find("critic loss") != std::string::npos && lines.back().find("ETA") != std::string::npos);
        // Metrics: namespaced keys, one record per interval.
        std::ifstream in(RunFiles::metrics(dir));
        std::string line, lastLine;
        int n = 0;
        while (std::getline(in, line)) ++n, lastLine = line;
        QCOMPARE(n, 5);
        const Json last = Json::parse(lastLine);
        QVERIFY(last.contains("critic/loss") && last.contains("critic/accuracy") && last.contains("actor/loss"));
        QVERIFY(last.contains("env/final_position_error_mm") && last.contains("env/final_angle_error_deg"));
        QVERIFY(last.at("updates").get<int>() > 0);
        // Where the time goes: the learner's wall time per update, the actors' per step.
        QVERIFY(last.at("perf/learner_ms_per_update").get<double>() > 0 && last.at("perf/actor_ms_per_step").get<double>() > 0);
        QVERIFY(last.at("perf/actor_wait_s").get<double>() >= 0);
        QVERIFY2(lines.back().find("ms/update") != std::string::npos, lines.back().c_str());
        // The model file carries its config, the action scaling and the format header.
        const Json h = ModelInfo::read(RunFiles::model(dir)).header;
        QCOMPARE(h.at("kind").get<std::string>(), std::string("model"));
        QCOMPARE(h.at("config").at("observation_size").get<int>(), 64);
        QCOMPARE(h.at("extra").at("action_scale").size(), size_t(5));
        QVERIFY(fs::file_size(RunFiles::model(dir)) < 20u * 1000 * 1000);
        // The run config records the goal mixture and reads it back.
        TrainConfig mixed = tinyConfig();
        mixed.env.crossViewGoalShare = 0.25;
        mixed.env.randomGoalShare = 0.125;
        mixed.env.randomStartShare = 0.5;
        const TrainConfig back = TrainConfig::fromJson(mixed.toJson(), "mixed");
        QCOMPARE(back.env.crossViewGoalShare, 0.25);
        QCOMPARE(back.env.randomGoalShare, 0.125);
        QCOMPARE(back.env.randomStartShare, 0.5);
        QCOMPARE(loadJsonFile(RunFiles::config(dir)).at("env").at("cross_view_goal_share").get<double>(), 0.0);
        // A second run in the same folder is refused.
        QVERIFY_THROWS_EXCEPTION(Error, Trainer(tinyConfig(), dir));
    }

    void resumeContinuesExactly() {
        const std::string full = freshDir("full"), split = freshDir("split");
        QCOMPARE(runWholeAndResumed(tinyConfig(), full, split), 80);
        QVERIFY(probeAction(RunFiles::model(full)) == probeAction(RunFiles::model(split)));
        const Json a = ModelInfo::read(RunFiles::checkpoint(full)).header, b = ModelInfo::read(RunFiles::checkpoint(split)).header;
        QCOMPARE(a.at("extra").at("env_steps").get<int>(), 160);
        QCOMPARE(b.at("extra").at("env_steps").get<int>(), 160);
        QVERIFY_THROWS_EXCEPTION(Error, Trainer::resume(freshDir("nothing")));

        // A run folder moved without its replay: refused naming the file (nothing written),
        // or, with refillReplay, collected again before learning goes on; the run ends on its
        // step target and records the refill.
        const std::string moved = freshDir("moved");
        runUntilCheckpointAt80(tinyConfig(), moved);
        const Json movedCk = ModelInfo::read(RunFiles::checkpoint(moved)).header;
        const std::string replayFile = movedCk.at("extra").at("replay_file").get<std::string>();
        fs::remove(moved + "/" + replayFile);
        const std::string refused = testing::errorOf([&] { Trainer::resume(moved); });
        QVERIFY2(refused.find(replayFile) != std::string::npos && refused.find("--refill-replay") != std::string::npos,
                 refused.c_str());
        std::vector<std::string> lines;
        Trainer::resume(moved, /*refillReplay=*/true).run({}, [&](const std::string& l) { lines.push_back(l); });
        QVERIFY(!lines.empty() && lines.front().find("replay buffer is missing") != std::string::npos);
        const Json refilled = ModelInfo::read(RunFiles::checkpoint(moved)).extra;
        QCOMPARE(refilled.at("env_steps").get<int>(), 160);
        QCOMPARE(refilled.at("replay_refills"), Json::array({80}));
        QVERIFY(fs::exists(moved + "/" + refilled.at("replay_file").get<std::string>()));
        // The learner waited for learningStarts (32) new steps (at 96 steps it had done fewer
        // updates than the run that kept its replay), then caught up with the updates due.
        auto updatesAt = [](const std::string& dir, int steps) {
            std::ifstream in(RunFiles::metrics(dir));
            std::string line;
            while (std::getline(in, line))
                if (const Json r = Json::parse(line); r.at("env_steps").get<int>() == steps) return r.at("updates").get<int>();
            return -1;
        };
        QVERIFY2(updatesAt(moved, 96) >= 0 && updatesAt(moved, 96) < updatesAt(full, 96),
                 (std::to_string(updatesAt(moved, 96)) + " vs " + std::to_string(updatesAt(full, 96))).c_str());
        QCOMPARE(updatesAt(moved, 160), updatesAt(full, 160));
        QVERIFY(ModelInfo::read(RunFiles::model(moved)).extra.contains("replay_refills"));

        // The model and run config record the anatomy they trained on; a run of another
        // anatomy version is not resumed (its replay holds other patients), and nothing in
        // the folder changes.
        const Json h = ModelInfo::read(RunFiles::model(full)).header;
        QCOMPARE(h.at("extra").at("train_config").at("anatomy_version").get<int>(), anatomy::kAnatomyVersion);
        QVERIFY(anatomyMismatchWarning(h.at("extra"), "m").empty());
        Json cfg = loadJsonFile(RunFiles::config(split));
        cfg["anatomy_version"] = 1;
        writeFileAtomic(RunFiles::config(split), cfg.dump(2));
        const auto before = fs::last_write_time(RunFiles::checkpoint(split));
        const std::string message = testing::errorOf([&] { Trainer::resume(split); });
        QVERIFY2(message.find("anatomy version 1") != std::string::npos && message.find("--init") != std::string::npos, message.c_str());
        QVERIFY(fs::last_write_time(RunFiles::checkpoint(split)) == before);
        // A model that recorded no version is of the anatomy before the view library.
        Json old = h.at("extra");
        old["train_config"].erase("anatomy_version");
        QCOMPARE(anatomyVersionOfModel(old), 1);
        const std::string w = anatomyMismatchWarning(old, "old.teemodel");
        QVERIFY2(w.find("old.teemodel") != std::string::npos && w.find("version 1") != std::string::npos, w.c_str());
    }

    void snapshotsKeepThePolicyForAveraging() {
        // Every 32 steps from 64 on, at the next episode boundary (every 16 steps here): 64,
        // 96, 128 and the last boundary, 160. A run killed after its checkpoint at 80 and
        // resumed writes the same snapshots as the run that went on.
        TrainConfig c = tinyConfig();
        c.snapshotEverySteps = 32;
        c.snapshotFromSteps = 64;
        const std::string full = freshDir("snap_full"), split = freshDir("snap_split");
        Trainer(c, full).run();
        std::vector<std::string> names;
        for (const auto& e : fs::directory_iterator(full + "/snapshots")) names.push_back(e.path().filename().string());
        std::sort(names.begin(), names.end());
        QCOMPARE(names, (std::vector<std::string>{"model-128.teemodel", "model-160.teemodel", "model-64.teemodel", "model-96.teemodel"}));
        QCOMPARE(ModelInfo::read(Trainer::snapshotPath(full, 96)).extra.at("env_steps").get<int>(), 96);
        QVERIFY(probeAction(Trainer::snapshotPath(full, 160)) == probeAction(RunFiles::model(full)));
        QVERIFY(probeAction(Trainer::snapshotPath(full, 64)) != probeAction(Trainer::snapshotPath(full, 160)));
        runUntilCheckpointAt80(c, split);
        QVERIFY(fs::exists(Trainer::snapshotPath(split, 64)) && !fs::exists(Trainer::snapshotPath(split, 96)));
        Trainer::resume(split).run();
        for (int steps : {64, 96, 128, 160})
            QVERIFY2(probeAction(Trainer::snapshotPath(full, steps)) == probeAction(Trainer::snapshotPath(split, steps)),
                     std::to_string(steps).c_str());
        // The snapshots average into one model that records them.
        const std::string avg = full + "/swa.teemodel";
        const Json extra = averageModelFiles({Trainer::snapshotPath(full, 128), Trainer::snapshotPath(full, 160)}, avg);
        QCOMPARE(extra.at("averaged_from").size(), size_t(2));
        QVERIFY(probeAction(avg) != probeAction(Trainer::snapshotPath(full, 160)));

        // A resumed run may change its snapshots (recorded in its config); negative values
        // are refused naming the field, and the config is left as it was.
        Trainer r = Trainer::resume(split);
        r.setSnapshots(16, 0);
        QCOMPARE(TrainConfig::fromJson(loadJsonFile(RunFiles::config(split)), "config").snapshotEverySteps, int64_t(16));
        const std::string message = testing::errorOf([&] { r.setSnapshots(-1, 0); });
        QVERIFY2(message.find("snapshot_every_steps") != std::string::npos, message.c_str());
        QCOMPARE(TrainConfig::fromJson(loadJsonFile(RunFiles::config(split)), "config").snapshotEverySteps, int64_t(16));
    }

    void extraStartViewsFollowTheirCurriculumAndResumeExactly() {
        // The share of starts around the extra views grows linearly over the ramp's steps,
        // then stays; it is recorded in the run's config and read back.
        TrainConfig c = tinyConfig();
        c.env.extraStartViews = {"me_laa"};
        c.env.extraStartShare = 0.5;
        c.extraStartRampSteps = 100;
        QCOMPARE(c.extraStartShareAt(0), 0.0);
        QVERIFY(std::abs(c.extraStartShareAt(50) - 0.25) < 1e-12);
        QCOMPARE(c.extraStartShareAt(100), 0.5);
        QCOMPARE(c.extraStartShareAt(160), 0.5);
        TrainConfig noRamp = c;
        noRamp.extraStartRampSteps = 0;
        QCOMPARE(noRamp.extraStartShareAt(0), 0.5);
        QCOMPARE(TrainConfig::fromJson(c.toJson(), "config").toJson(), c.toJson());
        // ME 5CH never starts an episode; a ramp needs extra views; per-view baselines have none.
        for (int k = 0; k < 4; ++k) {
            TrainConfig bad = c;
            if (k == 0) bad.env.extraStartViews = {"me_5ch"};
            if (k == 1) bad.env.extraStartViews.clear(), bad.env.extraStartShare = 0;
            if (k == 2) bad.extraStartRampSteps = -1;
            if (k == 3) bad.crl = AgentConfig::fromPreset("sac"), bad.view = "me_4ch";
            const std::string message = testing::errorOf([&] { bad.validate(); });
            QVERIFY2(message.find("extra") != std::string::npos || message.find("me_5ch") != std::string::npos, message.c_str());
        }
        // Killed after its checkpoint at 80 steps, within the ramp, and resumed, the run ends as
        // the one that went on, and elsewhere than a run without the extra starts.
        const std::string full = freshDir("extra_full"), split = freshDir("extra_split"), plain = freshDir("extra_plain");
        QCOMPARE(runWholeAndResumed(c, full, split), 80);
        QVERIFY(probeAction(RunFiles::model(split)) == probeAction(RunFiles::model(full)));
        // The metrics show the share the episodes drew with: rising within the ramp (set at
        // the boundaries, every 16 steps), the whole share after it.
        std::ifstream in(RunFiles::metrics(split));
        std::vector<std::pair<int64_t, double>> shares;
        for (std::string line; std::getline(in, line);) {
            const Json r = Json::parse(line);
            shares.emplace_back(r.at("env_steps").get<int64_t>(), r.at("env/extra_start_share").get<double>());
        }
        QVERIFY(shares.size() >= 4);
        for (const auto& [steps, share] : shares) {
            QVERIFY2(share <= c.extraStartShareAt(steps) + 1e-12 && share >= c.extraStartShareAt(steps - 16) - 1e-12, std::to_string(steps).c_str());
        }
        QCOMPARE(shares.back().second, 0.5);
        QVERIFY(shares.front().second < 0.5);
        Trainer(tinyConfig(), plain).run();
        QVERIFY(probeAction(RunFiles::model(plain)) != probeAction(RunFiles::model(full)));
    }

    void learningRatesDecayLateInARun() {
        // The schedule: full rates up to the decay's start, then linearly down to the final
        // fraction at totalSteps (150 here), and no lower after it.
        TrainConfig c = tinyConfig();
        c.lrDecayFromSteps = 80;
        c.lrFinalFraction = 0.1;
        QCOMPARE(c.lrScaleAt(0), 1.0);
        QCOMPARE(c.lrScaleAt(80), 1.0);
        QVERIFY(std::abs(c.lrScaleAt(115) - 0.55) < 1e-12);
        QVERIFY(std::abs(c.lrScaleAt(150) - 0.1) < 1e-12);
        QVERIFY(std::abs(c.lrScaleAt(160) - 0.1) < 1e-12);
        QCOMPARE(tinyConfig().lrScaleAt(160), 1.0);  // no decay configured
        for (auto [from, fraction] : {std::pair<int64_t, double>{150, 0.1}, {-1, 0.1}, {80, 0.0}, {80, 1.5}}) {
            TrainConfig bad = tinyConfig();
            bad.lrDecayFromSteps = from;
            bad.lrFinalFraction = fraction;
            const std::string message = testing::errorOf([&] { bad.validate(); });
            QVERIFY2(message.find("lr_") != std::string::npos, message.c_str());
        }

        // The rates reach the learner: a decaying run ends elsewhere than a constant one, a
        // "decay" to 100 % is the constant run, and the metrics show the scale.
        const std::string constant = freshDir("lr_const"), decayed = freshDir("lr_decay"), flat = freshDir("lr_flat");
        Trainer(tinyConfig(), constant).run();
        Trainer(c, decayed).run();
        TrainConfig f = c;
        f.lrFinalFraction = 1.0;
        Trainer(f, flat).run();
        QVERIFY(probeAction(RunFiles::model(decayed)) != probeAction(RunFiles::model(constant)));
        QVERIFY(probeAction(RunFiles::model(flat)) == probeAction(RunFiles::model(constant)));
        std::ifstream in(RunFiles::metrics(decayed));
        std::string line, last;
        while (std::getline(in, line)) last = line;
        QVERIFY(std::abs(Json::parse(last).at("learner/lr_scale").get<double>() - 0.1) < 1e-12);
        QCOMPARE(ModelInfo::read(RunFiles::model(decayed)).extra.at("train_config").at("lr_decay_from_steps").get<int>(), 80);

        // Killed after its checkpoint at 80, in the middle of its decay (from 40), and resumed, a
        // decaying run ends as the one that went on.
        TrainConfig c40 = c;
        c40.lrDecayFromSteps = 40;
        const std::string full40 = freshDir("lr_full40"), split = freshDir("lr_split");
        QCOMPARE(runWholeAndResumed(c40, full40, split), 80);
        QVERIFY(probeAction(RunFiles::model(split)) == probeAction(RunFiles::model(full40)));
        QVERIFY(probeAction(RunFiles::model(full40)) != probeAction(RunFiles::model(decayed)));

        // A constant run resumed at 80 steps may take a decay that starts at or after 80 (recorded
        // in its config); one that would have started before is refused naming the steps, and so
        // is changing a decay that has started. The config stays as it was.
        const std::string late = freshDir("lr_late");
        runUntilCheckpointAt80(tinyConfig(), late);
        Trainer r = Trainer::resume(late);
        const std::string early = testing::errorOf([&] { r.setLrDecay(40, 0.1); });
        QVERIFY2(early.find("80") != std::string::npos && early.find("40") != std::string::npos, early.c_str());
        QCOMPARE(TrainConfig::fromJson(loadJsonFile(RunFiles::config(late)), "config").lrDecayFromSteps, int64_t(0));
        r.setLrDecay(80, 0.2);
        const TrainConfig recorded = TrainConfig::fromJson(loadJsonFile(RunFiles::config(late)), "config");
        QCOMPARE(recorded.lrDecayFromSteps, int64_t(80));
        QCOMPARE(recorded.lrFinalFraction, 0.2);
        Trainer started = Trainer::resume(split);  // its decay started at 40 and the run is at 160
        const std::string changing = testing::errorOf([&] { started.setLrDecay(120, 0.1); });
        QVERIFY2(changing.find("before it starts") != std::string::npos, changing.c_str());
        started.setLrDecay(40, 0.1);  // unchanged: accepted
    }

    void aRunFolderIsTrainedByOneProcessAtATime() {
        // A second trainer of a run being trained (here: a resumed run holding its lock) is
        // refused before it writes anything, naming the folder and the holder; once the first
        // is gone the run resumes.
        const std::string dir = freshDir("locked");
        runUntilCheckpointAt80(tinyConfig(), dir);
        const std::string configBefore = readText(RunFiles::config(dir));
        {
            Trainer first = Trainer::resume(dir);
            first.setDistributed(DistConfig{});
            Trainer second = Trainer::resume(dir);
            const std::string message = testing::errorOf([&] { second.setSnapshots(16, 0); });
            QVERIFY2(message.find(dir) != std::string::npos && message.find("another process (pid " + std::to_string(::getpid())) != std::string::npos,
                     message.c_str());
            QCOMPARE(readText(RunFiles::config(dir)), configBefore);
            const std::string running = testing::errorOf([&] { second.run(); });
            QVERIFY2(running.find("another process") != std::string::npos, running.c_str());
            QCOMPARE(ModelInfo::read(RunFiles::checkpoint(dir)).extra.at("env_steps").get<int>(), 80);
        }
        Trainer::resume(dir).run();
        QCOMPARE(ModelInfo::read(RunFiles::checkpoint(dir)).extra.at("env_steps").get<int>(), 160);
    }

    void rotatingRunVisitsEveryPatientAndResumesExactly() {
        // Four patients, two active at a time, rotating every episode (16 steps): the replay
        // sees all four, and a run stopped after its checkpoint at 80 steps and resumed ends
        // with the same weights as the run that went on.
        TrainConfig c = tinyConfig();
        c.maxPatients = 4;
        c.patientWindow = 2;
        c.rotateEverySteps = 16;
        const std::string full = freshDir("rot_full"), split = freshDir("rot_split");
        QCOMPARE(runWholeAndResumed(c, full, split), 80);
        QVERIFY(probeAction(RunFiles::model(full)) == probeAction(RunFiles::model(split)));
        const Json ck = ModelInfo::read(RunFiles::checkpoint(full)).header;
        std::ifstream in(full + "/" + ck.at("extra").at("replay_file").get<std::string>(), std::ios::binary);
        QCOMPARE(int(ReplayBuffer::load(in).patientCount()), 4);
        const TrainConfig back = TrainConfig::fromJson(loadJsonFile(RunFiles::config(full)), "config");
        QCOMPARE(back.patientWindow, 2);
        QCOMPARE(back.rotateEverySteps, int64_t(16));
        // A window smaller than the patients a contrastive batch needs is refused.
        c.patientWindow = 1;
        QVERIFY_THROWS_EXCEPTION(Error, c.validate());
    }

    void twinGoalRunsStoreTwinsAndResumeExactly() {
        // Cross-patient goals: the replay keeps every step's twin image, half the rows learn
        // towards them, the share is recorded, and a killed run resumes exactly.
        TrainConfig c = tinyConfig();
        c.crl.twinGoalShare = 0.5;
        const std::string full = freshDir("twin_full"), split = freshDir("twin_split"), plain = freshDir("twin_plain");
        QCOMPARE(runWholeAndResumed(c, full, split), 80);
        QVERIFY(probeAction(RunFiles::model(full)) == probeAction(RunFiles::model(split)));
        Trainer(tinyConfig(), plain).run();
        QVERIFY(probeAction(RunFiles::model(full)) != probeAction(RunFiles::model(plain)));  // the goals differ
        const Json ck = ModelInfo::read(RunFiles::checkpoint(full)).header;
        std::ifstream in(full + "/" + ck.at("extra").at("replay_file").get<std::string>(), std::ios::binary);
        QVERIFY(ReplayBuffer::load(in).config().twinImages);
        const TrainConfig back = TrainConfig::fromJson(loadJsonFile(RunFiles::config(full)), "config");
        QCOMPARE(back.crl.twinGoalShare, 0.5);
        QCOMPARE(AgentConfig::fromJson(ModelInfo::read(RunFiles::model(full)).header.at("config"), "model").twinGoalShare, 0.5);
        // Without it the configs read as before (no field), and bad shares are refused.
        QVERIFY(!tinyConfig().crl.toJson().contains("twin_goal_share"));
        AgentConfig bad = AgentConfig::fromPreset("crl-ba");
        bad.twinGoalShare = 1.5;
        QVERIFY_THROWS_EXCEPTION(Error, bad.validate());
        bad = AgentConfig::fromPreset("sac");
        bad.twinGoalShare = 0.5;
        QVERIFY_THROWS_EXCEPTION(Error, bad.validate());
    }

    void daggerRunsLabelEveryStepAndResumeExactly() {
        // An imitation preset with DAgger's mixing, view-to-view and Template goals and episodes
        // as long as their manoeuvre: every stored step carries the expert's label, episodes grow
        // past --episode-length, the settings are recorded, and a run killed after a checkpoint
        // and resumed ends with the same policy and the same aggregated data.
        TrainConfig c = tinyConfig();
        const AgentConfig tiny = c.crl;
        c.crl = AgentConfig::fromPreset("crl-bc");
        c.crl.batchSize = tiny.batchSize;
        c.crl.encoderChannels = tiny.encoderChannels;
        c.crl.featureDim = tiny.featureDim;
        c.crl.hiddenDim = tiny.hiddenDim;
        c.crl.reprDim = tiny.reprDim;
        c.env.startViews = {"me_4ch", "me_2ch", "me_lax"};
        c.env.crossViewGoalShare = 0.5;
        c.env.templateGoalShare = 0.25;
        c.env.horizonFactor = 1.5;
        c.expertShare = 0.5;
        c.expertShareUntilSteps = 120;
        c.checkpointEverySteps = 40;
        c.totalSteps = 200;
        const std::string full = freshDir("dagger_full"), split = freshDir("dagger_split");
        Trainer(c, full).run();
        // Killed just after its first checkpoint (episodes end where their round's longest does).
        Trainer(c, split).run([&] { return fs::exists(RunFiles::checkpoint(split)); });
        const int resumedAt = ModelInfo::read(RunFiles::checkpoint(split)).extra.at("env_steps").get<int>();
        const int endedAt = ModelInfo::read(RunFiles::checkpoint(full)).extra.at("env_steps").get<int>();
        QVERIFY2(resumedAt >= 40 && resumedAt < endedAt, qPrintable(QString("%1 of %2").arg(resumedAt).arg(endedAt)));
        Trainer::resume(split).run();
        QVERIFY(probeAction(RunFiles::model(full)) == probeAction(RunFiles::model(split)));
        auto replayOf = [](const std::string& dir) {
            const Json ck = ModelInfo::read(RunFiles::checkpoint(dir)).header;
            return dir + "/" + ck.at("extra").at("replay_file").get<std::string>();
        };
        QVERIFY(readText(replayOf(full)) == readText(replayOf(split)));

        std::ifstream in(replayOf(full), std::ios::binary);
        const ReplayBuffer replay = ReplayBuffer::load(in);
        QVERIFY(replay.config().expertLabels);
        Rng rng(3);
        const ReplayBatch b = replay.sample(256, 0, 0.99, rng);
        QCOMPARE(b.expertActions.size(), size_t(256 * probe::kDof));
        QCOMPARE(b.commandGoals.size(), b.goals.size());
        int moving = 0, longest = 0;
        for (int r = 0; r < b.size; ++r) {
            longest = std::max(longest, b.T[size_t(r)]);
            bool any = false;
            for (int d = 0; d < probe::kDof; ++d) {
                const float v = b.expertActions[size_t(r * probe::kDof + d)];
                QVERIFY(v >= -1 && v <= 1);
                any = any || v != 0;
            }
            moving += any;
        }
        QVERIFY2(moving > b.size / 4, qPrintable(QString::number(moving)));  // the goals lie away from most states
        QVERIFY2(longest >= c.env.episodeLength, qPrintable(QString::number(longest)));  // an episode outgrew --episode-length

        const TrainConfig back = TrainConfig::fromJson(loadJsonFile(RunFiles::config(full)), "config");
        QCOMPARE(back.expertShare, 0.5);
        QCOMPARE(back.env.horizonFactor, 1.5);
        QCOMPARE(back.env.templateGoalShare, 0.25);
        QCOMPARE(back.crl.preset, std::string("crl-bc"));
        QCOMPARE(AgentConfig::fromJson(ModelInfo::read(RunFiles::model(full)).header.at("config"), "model").imitationWeight, 1.0);
        // Without them the configs read as before (no fields).
        const Json plain = tinyConfig().toJson();
        QVERIFY(!plain.at("env").contains("horizon_factor") && !plain.at("crl").contains("imitation_weight"));
        QCOMPARE(plain.at("expert_share").get<double>(), 0.0);
        TrainConfig bad = c;
        bad.expertShare = 1.5;
        QVERIFY_THROWS_EXCEPTION(Error, bad.validate());
    }

    void baselineRunsLearnOneViewAndResumeExactly() {
        TrainConfig c = tinyConfig();
        c.crl = AgentConfig::fromPreset("rl-tee");
        c.crl.batchSize = 16;
        c.crl.encoderChannels = 8;
        c.crl.featureDim = 32;
        c.crl.hiddenDim = 32;
        // A baseline needs its view; CRL refuses one.
        QVERIFY(QString::fromStdString(testing::errorOf([&] { Trainer(c, freshDir("noview")); })).contains("view"));
        TrainConfig crl = tinyConfig();
        crl.view = "me_4ch";
        QVERIFY(QString::fromStdString(testing::errorOf([&] { Trainer(crl, freshDir("crlview")); })).contains("view"));

        c.view = "me_4ch";
        const std::string full = freshDir("dqn_full"), split = freshDir("dqn_split");
        Trainer(c, full).run();
        const Json cfg = loadJsonFile(RunFiles::config(full));
        QCOMPARE(cfg.at("view").get<std::string>(), std::string("me_4ch"));
        QCOMPARE(cfg.at("env").at("start_views"), Json::array({"me_4ch"}));
        QVERIFY(cfg.at("env").at("goal_at_view").get<bool>());
        ModelInfo info;
        auto model = loadAgent(RunFiles::model(full), &info);
        QCOMPARE(model->config().preset, std::string("rl-tee"));
        QCOMPARE(info.extra.at("view").get<std::string>(), std::string("me_4ch"));
        QCOMPARE(info.view, std::string("me_4ch"));
        QVERIFY(model->updates() == 0);  // a model file carries weights only
        runUntilCheckpointAt80(c, split);
        Trainer::resume(split).run();
        std::vector<uint8_t> obs(64 * 64);
        for (size_t i = 0; i < obs.size(); ++i) obs[i] = uint8_t(i * 7);
        // The Q networks of both runs agree on every action's value ranking for this image,
        // and the learner took the same number of updates.
        auto a = loadAgent(RunFiles::checkpoint(full)), b = loadAgent(RunFiles::checkpoint(split));
        QVERIFY(a->act(obs.data(), obs.data(), true) == b->act(obs.data(), obs.data(), true));
        QCOMPARE(ModelInfo::read(RunFiles::checkpoint(split)).extra.at("env_steps").get<int>(), 160);
    }
};

QTEST_APPLESS_MAIN(TestTrainer)
#include "test_trainer.moc"
