// The learner's benchmark: updates per second, the FLOPs of one update counted from the
// layer shapes, the achieved GFLOP/s against this machine's measured GEMM peak, and a per-op
// profile (libtorch's autograd profiler) to find where an update's time goes.

#include "rl/crl_agent.h"
#include "rl/replay_buffer.h"

#include "common/error.h"

#include <torch/torch.h>
#include <torch/csrc/autograd/profiler_legacy.h>

#include <algorithm>
#include <chrono>
#include <functional>
#include <cstdio>
#include <map>
#include <sstream>

namespace teesim::rl {

namespace {

// One matrix product of a layer: [M, K] x [K, N], and which of its backward products an
// update computes.
struct Gemm {
    double m, k, n;
    bool backward;    // weight gradient computed
    bool inputGrad;   // input gradient computed (not for a layer whose input is data or detached)
    double flops() const { return 2.0 * m * k * n * (1.0 + (backward ? 1.0 : 0.0) + (inputGrad ? 1.0 : 0.0)); }
};

// The encoder's layers for `images` images: (rows, in, out) per layer, first layer first.
std::vector<Gemm> encoderGemms(const AgentConfig& c, double images, bool backward) {
    std::vector<Gemm> g;
    const double s = c.observationSize, ch = c.encoderChannels;
    if (c.encoder == "cnn") {
        const double side1 = s / 4, side2 = s / 8, side3 = s / 16;
        g.push_back({images * side1 * side1, 16, ch, backward, false});
        g.push_back({images * side2 * side2, 4 * ch, 2 * ch, backward, backward});
        g.push_back({images * side3 * side3, 8 * ch, 2 * ch, backward, backward});
        g.push_back({images, 2 * ch * side3 * side3, double(c.featureDim), backward, backward});
    } else if (c.encoder == "conv3x3") {
        double side = s, in = 1;
        const double outs[4] = {ch, ch, 2 * ch, 2 * ch};
        for (int i = 0; i < 4; ++i) {
            side = std::ceil(side / 2);
            g.push_back({images * side * side, 9 * in, outs[i], backward, backward && i > 0});
            in = outs[i];
        }
        g.push_back({images, in * side * side, double(c.featureDim), backward, backward});
    }
    return g;
}

// The three layers of an MLP (in -> hidden -> hidden -> out) on `rows` rows.
void addMlp(std::vector<Gemm>& g, double rows, double in, double hidden, double out, bool backward, bool inputGrad) {
    g.push_back({rows, in, hidden, backward, inputGrad});
    g.push_back({rows, hidden, hidden, backward, backward});
    g.push_back({rows, hidden, out, backward, backward});
}

// Every matrix product of one CRL update (CrlAgent::update): the critic's K augmented passes
// through both encoders and MLPs with the N x N logits, then the actor's pass (the actor
// network, phi on the sampled actions, psi forward only).
std::vector<Gemm> updateGemms(const AgentConfig& c) {
    std::vector<Gemm> g;
    const double n = c.batchSize, f = c.featureDim, h = c.hiddenDim, d = c.reprDim;
    for (int k = 0; k < c.augmentations; ++k) {
        for (const auto& e : encoderGemms(c, n, true)) g.push_back(e);  // phi's encoder on o
        for (const auto& e : encoderGemms(c, n, true)) g.push_back(e);  // psi's encoder on g
        addMlp(g, n, f + 5, h, d, true, true);
        addMlp(g, n, f, h, d, true, true);
    }
    g.push_back({n, d, n, true, true});                                // logits
    addMlp(g, n, 2 * f, h, 2 * 5, true, false);                        // actor on detached features
    addMlp(g, n, f + 5, h, d, true, true);                             // phi(o, pi(o, g))
    addMlp(g, n, f, h, d, false, false);                               // psi(g), detached
    return g;
}

// The encoder GEMM with the most FLOPs, the shape the roofline is measured on.
Gemm largestEncoderGemm(const AgentConfig& c) {
    const auto g = encoderGemms(c, c.batchSize * 2.0, false);
    if (g.empty()) return {0, 0, 0, false, false};
    return *std::max_element(g.begin(), g.end(), [](const Gemm& a, const Gemm& b) { return a.flops() < b.flops(); });
}

double secondsSince(std::chrono::steady_clock::time_point t0) {
    return std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
}

} // namespace

double updateFlops(const AgentConfig& config) {
    double total = 0;
    for (const auto& g : updateGemms(config)) total += g.flops();
    return total;
}

double measureGemmPeakGflops(const AgentConfig& config, int threads, double seconds) {
    setTorchThreads(threads);
    const Gemm g = largestEncoderGemm(config);
    if (g.m <= 0) return 0;
    // As the layer computes it: activations [M, K] times the transposed weight [N, K].
    const auto x = torch::rand({int64_t(g.m), int64_t(g.k)});
    const auto w = torch::rand({int64_t(g.n), int64_t(g.k)});
    torch::NoGradGuard ng;
    const double flops = 2.0 * g.m * g.k * g.n;
    auto rate = [&](const std::function<void()>& once, double perCall) {
        for (int i = 0; i < 3; ++i) once();
        const auto t0 = std::chrono::steady_clock::now();
        int reps = 0;
        while (secondsSince(t0) < seconds / 2 || reps < 5) {
            once();
            ++reps;
        }
        return perCall * reps / secondsSince(t0) / 1e9;
    };
    // One product on all threads, and one single-threaded product per thread at once (how the
    // critic's two branches run): the faster is the roofline.
    const double shared = rate([&] { torch::mm(x, w.t()); }, flops);
    const double apart = threads < 2 ? 0.0
                                     : rate([&] {
                                           at::parallel_for(0, threads, 1, [&](int64_t b, int64_t e) {
                                               for (int64_t i = b; i < e; ++i) torch::mm(x, w.t());
                                           });
                                       }, flops * threads);
    return std::max(shared, apart);
}

std::string largestGemmShape(const AgentConfig& config) {
    const Gemm g = largestEncoderGemm(config);
    char buf[96];
    std::snprintf(buf, sizeof buf, "[%.0f x %.0f] x [%.0f x %.0f]", g.m, g.k, g.k, g.n);
    return buf;
}

LearnerBenchFigures benchmarkLearner(const AgentConfig& config, int threads, double seconds, bool reference) {
    CrlAgent::setThreads(threads);
    CrlAgent agent(config, "cpu", 1);
    agent.useReferenceCriticPass(reference);
    const ReplayBatch b = syntheticBatch(config, 1);
    for (int i = 0; i < 2; ++i) agent.update(b);
    LearnerBenchFigures f;
    f.parameters = agent.parameterCount();
    const auto t0 = std::chrono::steady_clock::now();
    double elapsed = 0;
    while (elapsed < seconds || f.updates < 3) {
        agent.update(b);
        ++f.updates;
        elapsed = secondsSince(t0);
    }
    f.updatesPerSec = f.updates / elapsed;
    f.flopsPerUpdate = config.encoder == "resnet18" ? 0.0 : updateFlops(config);
    f.achievedGflops = f.flopsPerUpdate * f.updatesPerSec / 1e9;
    f.gemmShape = largestGemmShape(config);
    f.gemmPeakGflops = measureGemmPeakGflops(config, threads, std::min(seconds, 2.0));
    return f;
}

std::string profileLearner(const AgentConfig& config, int threads, int updates) {
    namespace prof = torch::autograd::profiler;
    CrlAgent::setThreads(threads);
    CrlAgent agent(config, "cpu", 1);
    const ReplayBatch b = syntheticBatch(config, 1);
    for (int i = 0; i < 2; ++i) agent.update(b);
    prof::enableProfilerLegacy(torch::profiler::impl::ProfilerConfig(torch::profiler::impl::ProfilerState::CPU, /*report_input_shapes=*/true));
    const auto t0 = std::chrono::steady_clock::now();
    for (int i = 0; i < updates; ++i) agent.update(b);
    const double wallMs = secondsSince(t0) * 1000.0 / updates;
    const auto lists = prof::disableProfilerLegacy();

    // Self time per op: each range's time minus its children's, matched push/pop per thread.
    struct Agg {
        double selfUs = 0, totalUs = 0;
        long calls = 0;
    };
    std::map<std::string, Agg> agg;
    for (const auto& events : lists) {
        struct Open {
            const prof::LegacyEvent* push;
            double childUs;
        };
        std::vector<Open> stack;
        for (const auto& e : events) {
            if (e.kind() == prof::EventKind::PushRange) {
                stack.push_back({&e, 0.0});
            } else if (e.kind() == prof::EventKind::PopRange && !stack.empty()) {
                const Open o = stack.back();
                stack.pop_back();
                const double us = o.push->cpuElapsedUs(e);
                // Matrix products are listed per shape: which GEMMs fall short of the peak.
                std::string key = o.push->name();
                if (key == "aten::mm" || key == "aten::addmm") {
                    for (const auto& shape : o.push->shapes()) {
                        if (shape.empty()) continue;
                        key += " [";
                        for (size_t d = 0; d < shape.size(); ++d) key += (d ? "x" : "") + std::to_string(shape[d]);
                        key += "]";
                    }
                }
                Agg& a = agg[key];
                a.totalUs += us;
                a.selfUs += us - o.childUs;
                ++a.calls;
                if (!stack.empty()) stack.back().childUs += us;
            }
        }
    }
    std::vector<std::pair<std::string, Agg>> rows(agg.begin(), agg.end());
    std::sort(rows.begin(), rows.end(), [](const auto& a, const auto& b) { return a.second.selfUs > b.second.selfUs; });
    std::ostringstream out;
    char buf[200];
    std::snprintf(buf, sizeof buf, "per-op profile, %d updates, %d thread(s): %.1f ms per update (profiler overhead included)\n",
                  updates, threads, wallMs);
    out << buf;
    std::snprintf(buf, sizeof buf, "%-60s %10s %10s %8s\n", "op", "self ms", "total ms", "calls");
    out << buf;
    for (size_t i = 0; i < std::min<size_t>(rows.size(), 30); ++i) {
        const auto& [name, a] = rows[i];
        std::snprintf(buf, sizeof buf, "%-60s %10.2f %10.2f %8.1f\n", name.substr(0, 60).c_str(), a.selfUs / 1000.0 / updates,
                      a.totalUs / 1000.0 / updates, double(a.calls) / updates);
        out << buf;
    }
    return out.str();
}

} // namespace teesim::rl
