#include "common/error.h"
#include "common/rng.h"
#include "common/resources.h"
#include "rl/agent.h"
#include "rl/crl_agent.h"
#include "rl/losses.h"
#include "rl/model_file.h"
#include "rl/networks.h"
#include "rl/replay_buffer.h"
#include "rl/torch_state.h"
#include "test_util.h"
#include "probe/probe_state.h"

#include <QtTest/QtTest>
#include <zlib.h>

#include <cmath>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <limits>
#include <set>

using namespace teesim;
using namespace teesim::rl;
using teesim::testing::errorOf;
namespace fs = std::filesystem;

namespace {
AgentConfig smallConfig() {
    AgentConfig c = AgentConfig::fromPreset("crl-ba");
    c.batchSize = 16;
    c.encoderChannels = 8;
    c.featureDim = 32;
    c.hiddenDim = 32;
    c.reprDim = 16;
    return c;
}

ReplayBatch randomBatch(const AgentConfig& c, uint64_t seed) { return syntheticBatch(c, seed); }

std::string tempPath(const char* name) { return (testing::processTempDir() / name).string(); }

} // namespace

class TestCrl : public QObject {
    Q_OBJECT
private Q_SLOTS:
    void initTestCase() { torch::set_num_threads(1); }

    void infoNceOnAHandBuiltMatrix() {
        // rows: CE([1,2], 0) = log(1+e), CE([0,3], 1) = log(1+e^-3);
        // cols: CE([1,0], 0) = log(1+e^-1), CE([2,3], 1) = log(1+e^-1).
        const auto logits = torch::tensor({{1.0f, 2.0f}, {0.0f, 3.0f}});
        const double rows = 0.5 * (std::log(1 + std::exp(1.0)) + std::log(1 + std::exp(-3.0)));
        const double cols = std::log(1 + std::exp(-1.0));
        QVERIFY(std::abs(infoNceLoss(logits).item<double>() - 0.5 * (rows + cols)) < 1e-5);
        // A confident diagonal gives a small loss, and the accuracy counts diagonal argmaxes.
        const auto good = 10.0 * torch::eye(4);
        QVERIFY(infoNceLoss(good).item<double>() < 1e-3);
        QCOMPARE(criticAccuracy(good), 1.0);
        QCOMPARE(criticAccuracy(logits), 0.5);
    }

    void augmentedLogitsAverageTheKSquaredMatrices() {
        torch::manual_seed(1);
        std::vector<torch::Tensor> phis, psis;
        for (int k = 0; k < 3; ++k) {
            phis.push_back(torch::randn({5, 4}));
            psis.push_back(torch::randn({5, 4}));
        }
        torch::Tensor expect = torch::zeros({5, 5});
        for (const auto& p : phis)
            for (const auto& q : psis) expect += torch::mm(p, q.t());
        expect /= 9.0;
        QVERIFY(torch::allclose(augmentedLogits(phis, psis), expect, 1e-5, 1e-5));
        // K = 1 is the plain product.
        QVERIFY(torch::allclose(augmentedLogits({phis[0]}, {psis[0]}), torch::mm(phis[0], psis[0].t())));
    }

    void randomShiftsAreCropsOfThePaddedImage() {
        auto gen = torch::make_generator<torch::CPUGeneratorImpl>(3);
        const auto img = torch::arange(2 * 8 * 8, torch::kFloat).view({2, 1, 8, 8});
        QVERIFY(torch::equal(randomShift(img, 0, gen), img));
        const auto out = randomShift(img, 2, gen);
        QCOMPARE(out.sizes(), img.sizes());
        const auto padded = torch::nn::functional::pad(img, torch::nn::functional::PadFuncOptions({2, 2, 2, 2}).mode(torch::kReplicate));
        for (int i = 0; i < 2; ++i) {
            bool found = false;
            for (int dy = 0; dy <= 4 && !found; ++dy)
                for (int dx = 0; dx <= 4 && !found; ++dx)
                    found = torch::equal(out[i], padded[i].slice(1, dy, dy + 8).slice(2, dx, dx + 8));
            QVERIFY(found);
        }
    }

    void fastCriticPassEqualsTheReferenceImplementation() {
        // The fused shift / patch-row input, the batched K augmentations and the copy-free
        // patch merges compute the same loss and gradients as the previous implementation,
        // for every encoder and with and without the augmented loss; at the shipped size
        // (64x64, 32 channels) too.
        // With 2 threads the critic's two branches run concurrently (forward and backward).
        for (int threads : {1, 2})
        for (const std::string encoder : {"cnn", "conv3x3"})
            for (const std::string preset : {"crl-ba", "crl-b"})
                for (int size : {32, 64}) {
                    setTorchThreads(threads);
                    AgentConfig c = AgentConfig::fromPreset(preset);
                    c.encoder = encoder;
                    c.observationSize = size;
                    c.batchSize = 24;
                    c.encoderChannels = size == 64 ? 32 : 8;
                    const ReplayBatch b = randomBatch(c, 11);
                    CrlAgent agent(c, "cpu", 5);
                    agent.reseed(77);
                    const auto [lossRef, gradRef] = agent.criticLossAndGradients(b, true);
                    agent.reseed(77);
                    const auto [lossFast, gradFast] = agent.criticLossAndGradients(b, false);
                    const QByteArray what = QByteArray::fromStdString(encoder + " " + preset + " " + std::to_string(size) + ", " +
                                                                      std::to_string(threads) + " thread(s)");
                    QVERIFY2(std::abs(lossRef - lossFast) < 1e-5 * std::max(1.0, std::abs(lossRef)), what);
                    QCOMPARE(gradFast.size(), gradRef.size());
                    double maxDiff = 0, maxRef = 0;
                    for (size_t i = 0; i < gradRef.size(); ++i) {
                        maxDiff = std::max(maxDiff, double(std::abs(gradFast[i] - gradRef[i])));
                        maxRef = std::max(maxRef, double(std::abs(gradRef[i])));
                    }
                    QVERIFY2(maxRef > 0, what);
                    QVERIFY2(maxDiff <= 1e-4 * maxRef, (what + " max grad diff " + QByteArray::number(maxDiff) + " of " +
                                                        QByteArray::number(maxRef)));
                    // Another shift draw changes the gradients: the test compares like with like.
                    agent.reseed(78);
                    if (c.augmentations > 1) {
                        const auto other = agent.criticLossAndGradients(b, false).second;
                        double otherDiff = 0;
                        for (size_t i = 0; i < gradRef.size(); ++i) otherDiff = std::max(otherDiff, double(std::abs(other[i] - gradRef[i])));
                        QVERIFY2(otherDiff > 100 * maxDiff, what);
                    }
                }
        setTorchThreads(1);
    }

    void encoderForwardEqualsTheReference() {
        // Inference and the baselines call forward() on image tensors: the same function as the
        // previous implementation, at 32 and 64 pixels.
        for (int size : {32, 64}) {
            AgentConfig c = AgentConfig::fromPreset("crl-ba");
            c.observationSize = size;
            Encoder enc(c);
            const auto x = torch::rand({5, 1, size, size});
            const auto a = enc->forward(x), b = enc->forwardReference(x);
            QVERIFY(torch::allclose(a, b, 1e-5, 1e-6));
            QVERIFY(a.abs().max().item<double>() > 0.1);
        }
    }

    void patchRowsAreTheShiftedImagesIn4x4Patches() {
        // cnnPatchRows == shiftedImages cut into 4x4 patches in hierarchical order.
        const int64_t n = 3, side = 32;
        std::vector<uint8_t> bytes(size_t(n * side * side));
        Rng rng(3);
        for (auto& x : bytes) x = uint8_t(rng.below(256));
        const std::vector<int64_t> dy = {0, 4, 8}, dx = {8, 4, 1};
        const auto rows = cnnPatchRows(bytes.data(), n, side, dy.data(), dx.data(), 4);
        const auto img = shiftedImages(bytes.data(), n, side, dy.data(), dx.data(), 4);
        QCOMPARE(rows.size(0), n * 64);
        // Image 2, the patch at (Y, X) = (5, 2) of the 8x8 grid of 4x4 patches: Y = 4 Y3 + 2 y2 + y1
        // gives Y3 1, y2 0, y1 1; X = 2 gives X3 0, x2 1, x1 0; with side / 16 = 2 the row is
        // ((((Y3 2 + X3) 2 + y2) 2 + x2) 2 + y1) 2 + x1 = 38.
        const auto expect = img[2][0].slice(0, 20, 24).slice(1, 8, 12).reshape({16});
        QVERIFY(torch::equal(rows[2 * 64 + 38], expect));
        // The first four rows are the 2x2 block that the second stage merges.
        QVERIFY(torch::equal(rows[1], img[0][0].slice(0, 0, 4).slice(1, 4, 8).reshape({16})));
        QVERIFY(torch::equal(rows[2], img[0][0].slice(0, 4, 8).slice(1, 0, 4).reshape({16})));
        // Output (y, x) reads source (y + dy - pad, x + dx - pad), edge replicated: image 0 reads
        // 4 rows up (clamped at the top) and 4 columns right (clamped at the right edge).
        QCOMPARE(img[0][0][0][0].item<float>(), float(bytes[4]) / 255.0f);
        QCOMPARE(img[0][0][31][31].item<float>(), float(bytes[size_t(27 * side + 31)]) / 255.0f);
    }

    void actorActionsStayInsideTheBounds() {
        Actor actor(6, 16, 5);
        auto gen = torch::make_generator<torch::CPUGeneratorImpl>(4);
        for (double scale : {1.0, 1e3, -1e3}) {
            const auto f = scale * torch::randn({64, 6});
            for (bool det : {false, true}) {
                auto [a, logp] = actor->sample(f, det, gen);
                QVERIFY(a.abs().max().item<double>() <= 1.0);
                QVERIFY(torch::isfinite(logp).all().item<bool>());
            }
        }
    }

    void batchedActionsEqualOneAtATime() {
        // The evaluator's lockstep episodes act through actBatch and actBySearchBatch: each
        // row is the action the agent gives that observation and goal alone.
        AgentConfig c = smallConfig();
        CrlAgent agent(c, "cpu", 3);
        for (int i = 0; i < 3; ++i) agent.update(randomBatch(c, 10 + i));  // away from the initial weights
        const ReplayBatch b = randomBatch(c, 7);
        const size_t side2 = size_t(c.observationSize) * c.observationSize;
        std::vector<const uint8_t*> obs, goals;
        for (int i = 0; i < 9; ++i) {
            obs.push_back(b.observations.data() + size_t(i) * side2);
            goals.push_back(b.goals.data() + size_t((i * 5) % 9) * side2);
        }
        const auto actor = agent.actBatch(obs, goals, true), search = agent.actBySearchBatch(obs, goals);
        QCOMPARE(actor.size(), obs.size());
        QCOMPARE(search.size(), obs.size());
        std::set<std::array<float, probe::kDof>> distinct;
        for (size_t i = 0; i < obs.size(); ++i) {
            const auto one = agent.act(obs[i], goals[i], true);
            for (int d = 0; d < 5; ++d) QVERIFY2(std::abs(actor[i][size_t(d)] - one[size_t(d)]) < 1e-5f, qPrintable(QString::number(i)));
            QCOMPARE(search[i], agent.actBySearch(obs[i], goals[i]));
            distinct.insert(actor[i]);
        }
        QVERIFY(distinct.size() > 1);  // the rows are the rows' own actions, not one repeated
        // The hybrid: the search's move where the row's goal score reaches the threshold, the
        // actor's elsewhere; a threshold between the rows' scores splits them.
        std::vector<double> scores;
        for (size_t i = 0; i < obs.size(); ++i) scores.push_back(agent.guide(obs[i], goals[i], true).goalScore);
        std::vector<double> sorted = scores;
        std::sort(sorted.begin(), sorted.end());
        const double mid = 0.5 * (sorted[3] + sorted[4]);
        QVERIFY(sorted[3] < sorted[4]);
        const auto hybrid = agent.actHybridBatch(obs, goals, mid);
        int searched = 0;
        for (size_t i = 0; i < obs.size(); ++i) {
            const CrlAgent::Guidance g = agent.guideHybrid(obs[i], goals[i], mid);
            QCOMPARE(g.searched, scores[i] >= mid);
            QCOMPARE(g.goalScore, scores[i]);
            searched += g.searched;
            const auto& expected = g.searched ? search[i] : actor[i];
            for (int d = 0; d < 5; ++d) {
                QVERIFY(std::abs(hybrid[i][size_t(d)] - expected[size_t(d)]) < 1e-5f);
                QVERIFY(std::abs(g.action[size_t(d)] - expected[size_t(d)]) < 1e-5);
            }
        }
        QCOMPARE(searched, 5);
        const double inf = std::numeric_limits<double>::infinity();
        QVERIFY(agent.actHybridBatch(obs, goals, -inf) == search);
        const auto never = agent.actHybridBatch(obs, goals, inf);
        for (size_t i = 0; i < obs.size(); ++i)
            for (int d = 0; d < 5; ++d) QVERIFY(std::abs(never[i][size_t(d)] - actor[i][size_t(d)]) < 1e-5f);
    }

    void presetsDiffer() {
        QCOMPARE(AgentConfig::fromPreset("crl-d").patientsPerBatch, 0);
        QCOMPARE(AgentConfig::fromPreset("crl-b").patientsPerBatch, 2);
        QCOMPARE(AgentConfig::fromPreset("crl-b").augmentations, 1);
        QCOMPARE(AgentConfig::fromPreset("crl-ba").augmentations, 2);
        QVERIFY_THROWS_EXCEPTION(Error, AgentConfig::fromPreset("crl-x"));
    }

    void updateReducesTheLossOnAFixedBatch() {
        AgentConfig c = smallConfig();
        c.augmentations = 1;
        c.criticLr = 1e-3;
        CrlAgent agent(c, "cpu", 1);
        const ReplayBatch b = randomBatch(c, 2);
        const double first = agent.update(b).at("critic/loss");
        Metrics m;
        for (int i = 0; i < 150; ++i) m = agent.update(b);
        QVERIFY2(m.at("critic/loss") < 0.5 * first, qPrintable(QString("%1 -> %2").arg(first).arg(m.at("critic/loss"))));
        QVERIFY(m.at("critic/accuracy") > 0.8);
        for (const auto& [k, v] : m) QVERIFY2(std::isfinite(v), k.c_str());
        QCOMPARE(agent.updates(), int64_t(151));
    }

    void checkpointResumesExactly() {
        const AgentConfig c = smallConfig();
        CrlAgent a(c, "cpu", 7);
        a.update(randomBatch(c, 1));
        a.update(randomBatch(c, 2));
        const std::string path = tempPath("ckpt.teemodel");
        a.saveCheckpoint(path, {{"env_steps", 123}});
        CrlAgent b(c, "cpu", 99);
        const Json extra = b.load(path);
        QCOMPARE(extra.at("env_steps").get<int>(), 123);
        QCOMPARE(b.updates(), a.updates());
        const ReplayBatch next = randomBatch(c, 3);
        const Metrics ma = a.update(next), mb = b.update(next);
        for (const auto& [k, v] : ma) QVERIFY2(v == mb.at(k), k.c_str());
        const auto& obs = next.observations;
        const auto actA = a.act(obs.data(), next.goals.data(), false), actB = b.act(obs.data(), next.goals.data(), false);
        QVERIFY(actA == actB);
    }

    void weightAveragingTakesTheMean() {
        torch::nn::Linear x(3, 2), y(3, 2), avg(3, 2);
        averageInto({x.get(), y.get()}, *avg);
        QVERIFY(torch::allclose(avg->weight, (x->weight + y->weight) / 2));
        QVERIFY(torch::allclose(avg->bias, (x->bias + y->bias) / 2));

        const AgentConfig c = smallConfig();
        CrlAgent a(c, "cpu", 1), b(c, "cpu", 2);
        const std::string pa = tempPath("avg_a.teemodel"), pb = tempPath("avg_b.teemodel"), out = tempPath("avg.teemodel");
        a.saveModel(pa, {{"env_steps", 100}, {"view", ""}});
        b.saveModel(pb, {{"env_steps", 200}, {"view", ""}});
        const ReplayBatch probe = randomBatch(c, 5);
        const uint8_t *o = probe.observations.data(), *g = probe.goals.data();
        // The mean of a model with itself is that model.
        averageModelFiles({pa, pa}, out);
        QVERIFY(loadAgent(out)->act(o, g) == a.act(o, g));
        // Two different models: a third policy, and the header lists both inputs.
        const Json extra = averageModelFiles({pa, pb}, out);
        QCOMPARE(extra.at("averaged_from").size(), size_t(2));
        QCOMPARE(extra.at("averaged_from")[1].at("env_steps").get<int>(), 200);
        QCOMPARE(extra.at("env_steps").get<int>(), 200);
        const auto mixed = loadAgent(out)->act(o, g);
        QVERIFY(mixed != a.act(o, g) && mixed != b.act(o, g));
        // Models of another config or view are refused by name, and the output is untouched.
        const auto before = fs::last_write_time(out);
        AgentConfig other = c;
        other.featureDim = 48;
        const std::string po = tempPath("avg_other.teemodel");
        CrlAgent(other, "cpu", 3).saveModel(po, {{"view", ""}});
        QVERIFY(errorOf([&] { averageModelFiles({pa, po}, out); }).find("avg_other.teemodel: its config differs") != std::string::npos);
        const std::string pv = tempPath("avg_view.teemodel");
        a.saveModel(pv, {{"view", "me_4ch"}});
        QVERIFY(errorOf([&] { averageModelFiles({pa, pv}, out); }).find("avg_view.teemodel: its view differs") != std::string::npos);
        QVERIFY(fs::last_write_time(out) == before);
        // An input without the run's description (an older checkpoint) takes it from the others.
        const std::string pc = tempPath("avg_ckpt.teemodel");
        b.saveCheckpoint(pc, {{"env_steps", 300}});
        const Json merged = averageModelFiles({pc, pa}, out);
        QCOMPARE(merged.at("env_steps").get<int>(), 300);
        QCOMPARE(merged.at("view").get<std::string>(), std::string());
        // ... or from a model of the same run named for that.
        const Json described = averageModelFiles({pc}, out, pa);
        QCOMPARE(described.at("view").get<std::string>(), std::string());
        QVERIFY(!averageModelFiles({pc}, out).contains("view"));
        QVERIFY(errorOf([&] { averageModelFiles({pc}, out, po); }).find("avg_other.teemodel: its config differs") != std::string::npos);
    }

    void badModelFilesAreRefused() {
        const AgentConfig c = smallConfig();
        CrlAgent a(c, "cpu", 1);
        const std::string good = tempPath("model.teemodel");
        a.saveModel(good);
        std::string bytes;
        {
            std::ifstream in(good, std::ios::binary);
            bytes.assign((std::istreambuf_iterator<char>(in)), {});
        }
        auto writeBytes = [&](const char* name, const std::string& b) {
            const std::string p = tempPath(name);
            std::ofstream(p, std::ios::binary) << b;
            return p;
        };
        CrlAgent b(c, "cpu", 2);
        const std::string truncated = writeBytes("truncated.teemodel", bytes.substr(0, bytes.size() / 2));
        QVERIFY(errorOf([&] { b.load(truncated); }).find("truncated") != std::string::npos);
        const std::string foreign = writeBytes("foreign.teemodel", std::string(4096, 'q'));
        QVERIFY(errorOf([&] { b.load(foreign); }).find("not a TEE trainer model") != std::string::npos);
        std::string versioned = bytes;
        versioned[8] = char(42);
        const std::string future = writeBytes("future.teemodel", versioned);
        QVERIFY(errorOf([&] { b.load(future); }).find("version 42") != std::string::npos);
        AgentConfig other = c;
        other.featureDim = 48;
        CrlAgent mismatched(other, "cpu", 3);
        QVERIFY(errorOf([&] { mismatched.load(good); }).find("feature_dim") != std::string::npos);
        QVERIFY(!errorOf([&] { b.load(tempPath("does_not_exist.teemodel")); }).empty());
        // One flipped bit in the middle of the weights, or bytes appended: checksum mismatch.
        std::string flipped = bytes;
        flipped[flipped.size() / 2] = char(flipped[flipped.size() / 2] ^ 0x10);
        const std::string flippedPath = writeBytes("flipped.teemodel", flipped);
        QVERIFY2(errorOf([&] { b.load(flippedPath); }).find("checksum mismatch") != std::string::npos,
                 errorOf([&] { b.load(flippedPath); }).c_str());
        const std::string appended = writeBytes("appended.teemodel", bytes + std::string(700, 'g'));
        const std::string why = errorOf([&] { b.load(appended); });
        QVERIFY2(why.find("checksum mismatch") != std::string::npos && why.find("700 unexpected bytes") != std::string::npos, why.c_str());
        QVERIFY(why.find(appended) != std::string::npos);
        // This build writes format 3: the weights as a validated tensor table. A table that
        // passes the checksum but is wrong inside (a tensor renamed, its bytes otherwise
        // intact) is refused by name.
        QCOMPARE(int(uint8_t(bytes[8])), int(kModelFormatVersion));
        QCOMPARE(kModelFormatVersion, uint32_t(3));
        std::string renamed = bytes;
        const auto at = renamed.find("module/");
        QVERIFY(at != std::string::npos);
        renamed[at] = 'M';
        const uint32_t crc = uint32_t(crc32(0L, reinterpret_cast<const Bytef*>(renamed.data()), uInt(renamed.size() - 4)));
        std::memcpy(renamed.data() + renamed.size() - 4, &crc, 4);
        const std::string renamedPath = writeBytes("renamed.teemodel", renamed);
        const std::string refused = errorOf([&] { b.load(renamedPath); });
        QVERIFY2(refused.find("corrupt model weights") != std::string::npos && refused.find("Module/") != std::string::npos, refused.c_str());
        // Models of earlier releases hold libtorch's archive: format 2 (a model an earlier
        // release shipped, kept as a test file), and format 1 (no archive length, no checksum)
        // still load, with the same weights.
        const std::string shipped = (std::filesystem::path(resourceDir()).parent_path() / "tests" / "data" / "model-format2.teemodel").string();
        QVERIFY2(std::filesystem::exists(shipped), shipped.c_str());
        std::string v2;
        {
            std::ifstream in(shipped, std::ios::binary);
            v2.assign((std::istreambuf_iterator<char>(in)), {});
        }
        QCOMPARE(int(uint8_t(v2[8])), 2);
        uint32_t headerLen;
        std::memcpy(&headerLen, v2.data() + 12, 4);
        std::string v1 = v2.substr(0, 16 + headerLen) + v2.substr(16 + headerLen + 8, v2.size() - 16 - headerLen - 8 - 4);
        v1[8] = char(1);
        const std::string v1Path = writeBytes("v1.teemodel", v1);
        auto fromV2 = loadAgent(shipped);
        auto fromV1 = loadAgent(v1Path);
        std::vector<uint8_t> obs(64 * 64), goal(64 * 64);
        for (size_t i = 0; i < obs.size(); ++i) obs[i] = uint8_t(i * 7), goal[i] = uint8_t(i * 13);
        QVERIFY(fromV1->act(obs.data(), goal.data(), true) == fromV2->act(obs.data(), goal.data(), true));
        // Re-saved by this build, the shipped model becomes format 3 with the same policy.
        const std::string resaved = tempPath("resaved.teemodel");
        fromV2->saveModel(resaved);
        QVERIFY(loadAgent(resaved)->act(obs.data(), goal.data(), true) == fromV2->act(obs.data(), goal.data(), true));
        // A failed load leaves the agent usable and the good file loads.
        b.load(good);
    }
};

QTEST_APPLESS_MAIN(TestCrl)
#include "test_crl.moc"
