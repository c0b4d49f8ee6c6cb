#include "rl/crl_agent.h"

#include "common/atomic_file.h"
#include "common/error.h"
#include "common/rng.h"
#include "rl/data_parallel.h"
#include "rl/losses.h"
#include "rl/model_file.h"
#include "rl/torch_state.h"
#include "rl/networks.h"
#include "rl/replay_buffer.h"
#include "probe/probe_state.h"

#include <chrono>
#include <cstring>
#include <limits>
#include <fstream>
#include <sstream>

namespace teesim::rl {

namespace F = torch::nn::functional;

struct CrlAgent::Impl {
    torch::Device device{torch::kCPU};
    Encoder encPhi{nullptr}, encPsi{nullptr};
    torch::nn::Sequential phiMlp{nullptr}, psiMlp{nullptr};
    Actor actor{nullptr};
    torch::Tensor logTemperature, logAlpha;
    std::unique_ptr<torch::optim::Adam> criticOpt, actorOpt, alphaOpt;
    torch::Generator gen;
    int64_t updates = 0;
    bool referenceCriticPass = false;  // benchmarks: time the previous implementation

    // All learnable parts under one module tree, for saving and counting.
    std::shared_ptr<torch::nn::Module> root = std::make_shared<torch::nn::Module>();

    torch::Tensor images(const std::vector<uint8_t>& bytes, int64_t n, int64_t side) const {
        TEE_CHECK_EQ(int64_t(bytes.size()), n * side * side);
        return imagesToTensor(bytes.data(), n, side, device);
    }
    torch::Tensor image(const uint8_t* bytes, int64_t side) const { return imagesToTensor(bytes, 1, side, device); }
    // Encoder features of one observation and one goal image, in eval mode (batch statistics
    // of one image are meaningless: ResNet's BatchNorm). Call under a NoGradGuard.
    std::pair<torch::Tensor, torch::Tensor> inferenceFeatures(const uint8_t* observation, const uint8_t* goal, int64_t side) {
        root->eval();
        return {encPhi->forward(image(observation, side)), encPsi->forward(image(goal, side))};
    }
    // The critic's forward pass on a batch: InfoNCE loss with L2 on phi, the logits, and the
    // first augmentation's encoder features (the actor's inputs). `reference`: the previous
    // implementation, for the equivalence test; both draw the same shifts.
    struct CriticPass {
        torch::Tensor loss, logits, temperature, featObs0, featGoal0;
        torch::Tensor phis, psis, phisLeaf, psisLeaf;  // fast pass: branch outputs and the loss's detached copies
    };
    CriticPass criticPass(const AgentConfig& c, const ReplayBatch& batch, bool reference);
    // Gradients of the critic's loss into every critic parameter.
    void backwardCritic(const CriticPass& cp);
    // The imitation term: the squared distance (summed over the DOFs, averaged over the rows)
    // between the actor's deterministic action from o towards the commanded goal and the
    // expert's; o's features are the actor's (detached), the goal's are encoded without a graph.
    torch::Tensor imitationLoss(const ReplayBatch& batch, const torch::Tensor& featObs) {
        if (batch.expertActions.size() != size_t(batch.size) * probe::kDof)
            throw Error("CrlAgent::update: the imitation term needs a batch with expert labels (a replay that stores them)");
        torch::Tensor fgc;
        {
            torch::NoGradGuard ng;
            fgc = encPsi->forward(images(batch.commandGoals, batch.size, batch.imageSide));
        }
        const auto expert = torch::from_blob(const_cast<float*>(batch.expertActions.data()), {batch.size, probe::kDof}).to(device);
        const auto a = actor->sample(torch::cat({featObs, fgc}, 1), true, gen).first;
        return (a - expert).pow(2).sum(1).mean();
    }
    torch::Tensor psi(const torch::Tensor& features) { return F::normalize(psiMlp->forward(features), F::NormalizeFuncOptions().dim(1)); }
    torch::Tensor phi(const torch::Tensor& features, const torch::Tensor& actions) {
        return phiMlp->forward(torch::cat({features, actions}, 1));
    }
};

CrlAgent::CrlAgent(AgentConfig config, const std::string& device, uint64_t seed) : Agent(std::move(config)), m_impl(std::make_unique<Impl>()) {
    m_config.validate();
    if (agentFamily(m_config.preset) != "crl") throw Error("CrlAgent: preset '" + m_config.preset + "' is not a CRL preset");
    Impl& m = *m_impl;
    if (device == "cuda") {
        if (!torch::cuda::is_available()) throw Error("--device cuda: this libtorch build has no usable CUDA device");
        m.device = torch::Device(torch::kCUDA);
    } else if (device != "cpu") {
        throw Error("unknown device '" + device + "' (expected cpu or cuda)");
    }
    torch::manual_seed(seed);
    m.gen = torch::make_generator<torch::CPUGeneratorImpl>(seed);
    const auto& c = m_config;
    m.encPhi = m.root->register_module("enc_phi", Encoder(c));
    m.encPsi = m.root->register_module("enc_psi", Encoder(c));
    m.phiMlp = m.root->register_module("phi", mlp(c.featureDim + 5, c.hiddenDim, c.reprDim));
    m.psiMlp = m.root->register_module("psi", mlp(c.featureDim, c.hiddenDim, c.reprDim));
    m.actor = m.root->register_module("actor", Actor(2 * c.featureDim, c.hiddenDim, 5));
    m.logTemperature = m.root->register_parameter("log_temperature", torch::full({1}, std::log(c.initialTemperature)));
    m.logAlpha = m.root->register_parameter("log_alpha", torch::full({1}, std::log(0.1)));
    m.root->to(m.device);

    std::vector<torch::Tensor> criticParams;
    for (auto* mod : {static_cast<torch::nn::Module*>(m.encPhi.get()), static_cast<torch::nn::Module*>(m.encPsi.get()),
                      static_cast<torch::nn::Module*>(m.phiMlp.get()), static_cast<torch::nn::Module*>(m.psiMlp.get())})
        for (auto& p : mod->parameters()) criticParams.push_back(p);
    criticParams.push_back(m.logTemperature);
    m.criticOpt = std::make_unique<torch::optim::Adam>(criticParams, torch::optim::AdamOptions(c.criticLr));
    m.actorOpt = std::make_unique<torch::optim::Adam>(m.actor->parameters(), torch::optim::AdamOptions(c.actorLr));
    m.alphaOpt = std::make_unique<torch::optim::Adam>(std::vector<torch::Tensor>{m.logAlpha}, torch::optim::AdamOptions(c.alphaLr));
}

CrlAgent::~CrlAgent() = default;

int64_t CrlAgent::updates() const { return m_impl->updates; }

void CrlAgent::setLearningRateScale(double scale) {
    setAdamLearningRate(*m_impl->criticOpt, m_config.criticLr * scale);
    setAdamLearningRate(*m_impl->actorOpt, m_config.actorLr * scale);
}

void CrlAgent::copyPolicyFrom(const Agent& other) {
    const auto* o = dynamic_cast<const CrlAgent*>(&other);
    if (!o) throw Error("CrlAgent::copyPolicyFrom: not a CRL agent");
    hardCopy(*o->m_impl->root, *m_impl->root);
}

void CrlAgent::averageOf(const std::vector<const Agent*>& agents) {
    std::vector<const torch::nn::Module*> roots;
    for (const Agent* a : agents) {
        const auto* o = dynamic_cast<const CrlAgent*>(a);
        if (!o || o->m_config.toJson() != m_config.toJson()) throw Error("averageOf: not a CRL agent of the same config");
        roots.push_back(o->m_impl->root.get());
    }
    averageInto(roots, *m_impl->root);
}

void CrlAgent::synchroniseWeights() {
    if (m_dp) broadcastModule(*m_dp, *m_impl->root);
}

void CrlAgent::reseed(uint64_t seed) { m_impl->gen.set_current_seed(seed); }


int64_t CrlAgent::parameterCount() const {
    int64_t n = 0;
    for (const auto& p : m_impl->root->parameters()) n += p.numel();
    return n;
}

namespace {
// f(0) and f(1) at once on two of libtorch's intra-op threads when it has them and
// `concurrent` (each runs its operations single-threaded inside the parallel region), else one
// after the other. Only for GEMM encoders: oneDNN's convolutions stalled inside the region.
template <class F>
void runBranches(bool concurrent, const F& f) {
    if (!concurrent) {
        f(0);
        f(1);
        return;
    }
    at::parallel_for(0, 2, 1, [&](int64_t begin, int64_t end) {
        for (int64_t i = begin; i < end; ++i) f(int(i));
    });
}

// Offsets of one random shift of n images, drawn as randomShift draws them (same generator
// calls, so the fast and the reference critic passes see the same shifts).
std::pair<torch::Tensor, torch::Tensor> shiftOffsets(int64_t n, int pad, torch::Generator& gen) {
    const auto cpuLong = torch::TensorOptions().dtype(torch::kLong);
    auto dy = torch::randint(0, 2 * pad + 1, {n}, gen, cpuLong);
    auto dx = torch::randint(0, 2 * pad + 1, {n}, gen, cpuLong);
    return {dy, dx};
}
} // namespace

void CrlAgent::Impl::backwardCritic(const CriticPass& cp) {
    cp.loss.backward();  // the reference pass: everything; the fast one: the loss's part
    if (!cp.phis.defined()) return;
    runBranches(encPhi->kind == "cnn", [&](int branch) {
        if (branch == 0)
            cp.phis.backward(cp.phisLeaf.grad());
        else
            cp.psis.backward(cp.psisLeaf.grad());
    });
}

CrlAgent::Impl::CriticPass CrlAgent::Impl::criticPass(const AgentConfig& c, const ReplayBatch& batch, bool reference) {
    const int64_t n = int64_t(batch.patient.size()), side = c.observationSize;
    TEE_CHECK_GE(n, 2);
    TEE_CHECK_EQ(int64_t(batch.observations.size()), n * side * side);
    TEE_CHECK_EQ(int64_t(batch.goals.size()), n * side * side);
    const auto acts = torch::from_blob(const_cast<float*>(batch.actions.data()), {n, 5}, torch::kFloat).to(device);
    const int K = c.augmentations;
    const bool shift = K > 1 && c.shiftPixels > 0;
    CriticPass out;
    torch::Tensor products, l2;  // [N, N] averaged inner products, L2 of phi
    if (reference) {
        // The previous implementation: per augmentation, shift the float images and run each
        // encoder on N images.
        const auto obs = images(batch.observations, n, side), goals = images(batch.goals, n, side);
        std::vector<torch::Tensor> phis, psis;
        for (int k = 0; k < K; ++k) {
            const auto o = K > 1 ? randomShift(obs, c.shiftPixels, gen) : obs;
            const auto g = K > 1 ? randomShift(goals, c.shiftPixels, gen) : goals;
            const auto fo = encPhi->forwardReference(o), fg = encPsi->forwardReference(g);  // [N, F]
            if (k == 0) out.featObs0 = fo, out.featGoal0 = fg;
            phis.push_back(phi(fo, acts));                                                   // [N, D]
            psis.push_back(psi(fg));                                                         // [N, D], unit rows
        }
        products = augmentedLogits(phis, psis);
        l2 = torch::zeros({}, products.options());
        for (const auto& p : phis) l2 = l2 + p.pow(2).sum(1).mean();
        l2 = l2 / double(K);
    } else {
        // All K shifted copies of the batch through each encoder at once ([K N] rows), the
        // shift, byte-to-float conversion and first patch cut fused into one pass.
        // Per copy and image, offsets in [0, 2 pad] (none without the augmented loss).
        std::vector<int64_t> dyO(static_cast<size_t>(K * n)), dxO(dyO), dyG(dyO), dxG(dyO);
        for (int k = 0; k < K && shift; ++k) {
            const auto [oy, ox] = shiftOffsets(n, c.shiftPixels, gen);
            const auto [gy, gx] = shiftOffsets(n, c.shiftPixels, gen);
            std::copy_n(oy.data_ptr<int64_t>(), n, dyO.begin() + k * n);
            std::copy_n(ox.data_ptr<int64_t>(), n, dxO.begin() + k * n);
            std::copy_n(gy.data_ptr<int64_t>(), n, dyG.begin() + k * n);
            std::copy_n(gx.data_ptr<int64_t>(), n, dxG.begin() + k * n);
        }
        auto encode = [&](Encoder& enc, const std::vector<uint8_t>& bytes, const std::vector<int64_t>& dy,
                          const std::vector<int64_t>& dx) {
            std::vector<uint8_t> all;  // the batch repeated K times (each copy gets its own shift)
            all.reserve(bytes.size() * size_t(K));
            for (int k = 0; k < K; ++k) all.insert(all.end(), bytes.begin(), bytes.end());
            const int64_t rows = int64_t(K) * n;
            const int64_t* y = shift ? dy.data() : nullptr;
            const int64_t* x = shift ? dx.data() : nullptr;
            if (enc->kind == "cnn") return enc->forwardPatchRows(cnnPatchRows(all.data(), rows, side, y, x, c.shiftPixels).to(device));
            return enc->forward(shiftedImages(all.data(), rows, side, y, x, c.shiftPixels).to(device));
        };
        // The two branches of the critic, phi(enc_phi(o), a) and psi(enc_psi(g)), share no
        // parameters: each runs on its own thread (one BLAS thread each, which beats two
        // threads per product on these mid-sized GEMMs), and the loss is built on detached
        // copies of their outputs so that backwardCritic can run their backward passes apart.
        torch::Tensor fo, fg;
        runBranches(encPhi->kind == "cnn", [&](int branch) {
            if (branch == 0) {
                fo = encode(encPhi, batch.observations, dyO, dxO);  // [K N, F]
                out.phis = phi(fo, acts.repeat({K, 1}));           // [K N, D]
            } else {
                fg = encode(encPsi, batch.goals, dyG, dxG);         // [K N, F]
                out.psis = psi(fg);                                 // [K N, D], unit rows
            }
        });
        out.featObs0 = fo.slice(0, 0, n);
        out.featGoal0 = fg.slice(0, 0, n);
        out.phisLeaf = out.phis.detach().requires_grad_(true);
        out.psisLeaf = out.psis.detach().requires_grad_(true);
        // Data-augmented logits: mean_k,l phi_k psi_l^T = (mean_k phi_k)(mean_l psi_l)^T
        // (bilinear), one product instead of K^2.
        products = torch::mm(out.phisLeaf.view({K, n, -1}).mean(0), out.psisLeaf.view({K, n, -1}).mean(0).t());
        l2 = out.phisLeaf.pow(2).sum(1).mean();  // = the mean over k of each copy's mean squared norm
    }
    out.temperature = logTemperature.exp();
    out.logits = products / out.temperature;  // [N, N], diagonal = positives
    out.loss = infoNceLoss(out.logits) + c.reprL2 * l2;
    return out;
}

Metrics CrlAgent::update(const ReplayBatch& batch) {
    Impl& m = *m_impl;
    m.root->train();
    const auto& c = m_config;
    const int64_t n = int64_t(batch.patient.size());

    // --- Critic: K random shifts of o and g; logits averaged over the K^2 pairs; InfoNCE.
    const Impl::CriticPass cp = m.criticPass(c, batch, m.referenceCriticPass);
    const auto& logits = cp.logits;
    const auto& criticLoss = cp.loss;
    const auto& temperature = cp.temperature;
    const auto& featObs0 = cp.featObs0;
    const auto& featGoal0 = cp.featGoal0;
    m.criticOpt->zero_grad();
    m.backwardCritic(cp);
    if (m_dp) m_dp->averageGradients(*m.criticOpt);
    m.criticOpt->step();

    // --- Actor: maximise f(o, pi(o, g'), g') on detached encoder features, with g' another
    // row's goal (random) for a share actorRandomGoals of the rows and the row's own future
    // goal for the rest; entropy bonus with the tuned alpha.
    const auto fo = featObs0.detach();
    // Rolling by s in [1, N-1] gives every row another row's goal (a permutation may keep some).
    const int64_t shift = torch::randint(1, n, {1}, m.gen, torch::TensorOptions().dtype(torch::kLong)).item<int64_t>();
    const auto own = featGoal0.detach();
    const auto randomRows = (torch::rand({n, 1}, m.gen) < c.actorRandomGoals).to(m.device);
    const auto fg = torch::where(randomRows, torch::roll(own, shift, 0), own);
    auto [a, logp] = m.actor->sample(torch::cat({fo, fg}, 1), false, m.gen);
    const auto psiG = m.psi(fg).detach();
    const auto q = (m.phi(fo, a) * psiG).sum(1) / temperature.detach();           // [N]
    const auto alpha = m.logAlpha.exp().detach();
    const AgentConfig::ActorTerms terms = c.actorTermsAt(m.updates);
    torch::Tensor actorLoss, imitation;
    if (terms.imitation == 0) {
        actorLoss = (alpha * logp - terms.critic * q).mean();  // the seed method at critic weight 1
    } else {
        // TD3+BC: the critic's term at a fixed scale against the imitation term.
        const auto qScale = kImitationCriticScale / q.abs().mean().detach().clamp_min(1e-6);
        imitation = m.imitationLoss(batch, fo);
        actorLoss = (alpha * logp - terms.critic * qScale * q).mean() + terms.imitation * imitation;
    }
    minimise(*m.actorOpt, actorLoss, m_dp.get());
    // The actor's backward also reached phi/psi parameters; their grads are cleared by the
    // critic optimiser's zero_grad before the next critic step.

    const auto alphaLoss = -(m.logAlpha * (logp.detach() + c.targetEntropy)).mean();
    minimise(*m.alphaOpt, alphaLoss, m_dp.get());
    ++m.updates;

    torch::NoGradGuard ng;
    const auto diag = logits.diagonal();
    const double offMean = ((logits.sum() - diag.sum()) / double(n * (n - 1))).item<double>();
    Metrics metrics = {{"critic/loss", criticLoss.item<double>()},
            {"critic/accuracy", criticAccuracy(logits)},
            {"critic/logits_pos", diag.mean().item<double>()},
            {"critic/logits_neg", offMean},
            {"critic/temperature", temperature.item<double>()},
            {"actor/loss", actorLoss.item<double>()},
            {"actor/entropy", -logp.mean().item<double>()},
            {"actor/alpha", m.logAlpha.exp().item<double>()}};
    if (imitation.defined()) metrics["actor/imitation"] = imitation.item<double>();
    return metrics;
}

void CrlAgent::useReferenceCriticPass(bool reference) { m_impl->referenceCriticPass = reference; }

std::pair<double, std::vector<float>> CrlAgent::criticLossAndGradients(const ReplayBatch& batch, bool reference) {
    Impl& m = *m_impl;
    m.root->train();
    m.criticOpt->zero_grad();
    const auto cp = m.criticPass(m_config, batch, reference);
    m.backwardCritic(cp);
    std::vector<float> grads;
    for (const auto& group : m.criticOpt->param_groups())
        for (const auto& p : group.params()) {
            const auto g = p.grad().defined() ? p.grad().to(torch::kCPU).contiguous() : torch::zeros_like(p).to(torch::kCPU);
            grads.insert(grads.end(), g.data_ptr<float>(), g.data_ptr<float>() + g.numel());
        }
    m.criticOpt->zero_grad();
    return {cp.loss.item<double>(), grads};
}

std::array<float, probe::kDof> CrlAgent::act(const uint8_t* observation, const uint8_t* goal, bool deterministic) {
    Impl& m = *m_impl;
    torch::NoGradGuard ng;
    const auto [fo, fg] = m.inferenceFeatures(observation, goal, m_config.observationSize);
    const auto a = m.actor->sample(torch::cat({fo, fg}, 1), deterministic, m.gen).first.to(torch::kCPU);
    std::array<float, probe::kDof> out;
    std::memcpy(out.data(), a.data_ptr<float>(), sizeof out);
    return out;
}

namespace {
// The encoders' features of several observations and goals (one forward pass each).
std::pair<torch::Tensor, torch::Tensor> batchFeatures(CrlAgent::Impl& m, const std::vector<const uint8_t*>& observations,
                                                      const std::vector<const uint8_t*>& goals, int64_t side) {
    TEE_CHECK_EQ(observations.size(), goals.size());
    const int64_t n = int64_t(observations.size());
    std::vector<uint8_t> o(static_cast<size_t>(n * side * side)), g(o.size());
    for (int64_t i = 0; i < n; ++i) {
        std::memcpy(o.data() + i * side * side, observations[size_t(i)], size_t(side * side));
        std::memcpy(g.data() + i * side * side, goals[size_t(i)], size_t(side * side));
    }
    m.root->eval();
    return {m.encPhi->forward(m.images(o, n, side)), m.encPsi->forward(m.images(g, n, side))};
}

std::vector<std::array<float, probe::kDof>> rowsOf(const torch::Tensor& actions) {
    const auto a = actions.to(torch::kCPU).contiguous();
    std::vector<std::array<float, probe::kDof>> out(static_cast<size_t>(a.size(0)));
    for (int64_t i = 0; i < a.size(0); ++i) std::memcpy(out[size_t(i)].data(), a.data_ptr<float>() + i * 5, sizeof(float) * 5);
    return out;
}
} // namespace

std::vector<std::array<float, probe::kDof>> CrlAgent::actBatch(const std::vector<const uint8_t*>& observations,
                                                      const std::vector<const uint8_t*>& goals, bool deterministic) {
    Impl& m = *m_impl;
    torch::NoGradGuard ng;
    const auto [fo, fg] = batchFeatures(m, observations, goals, m_config.observationSize);
    return rowsOf(m.actor->sample(torch::cat({fo, fg}, 1), deterministic, m.gen).first);
}

namespace {
// The search's candidates: holding still and single-DOF moves of +-1/4, +-1/2 and +-1.
// The actor's own action is not one: the actor maximises the critic, which overrates exactly
// those actions while it is still learning (measured: with it, the search ended 24 deg /
// 10 mm from the goals, without it 17 deg / 6 mm).
const std::vector<float>& searchCandidates() {
    static const std::vector<float> cand = [] {
        std::vector<float> c(5, 0.0f);
        for (int d = 0; d < probe::kDof; ++d)
            for (float v : {-1.0f, -0.5f, -0.25f, 0.25f, 0.5f, 1.0f}) {
                std::array<float, probe::kDof> a{0, 0, 0, 0, 0};
                a[size_t(d)] = v;
                c.insert(c.end(), a.begin(), a.end());
            }
        return c;
    }();
    return cand;
}
} // namespace

namespace {
// The critic's score f(o, a, g) of one action per row of features: [n].
torch::Tensor criticScores(CrlAgent::Impl& m, const torch::Tensor& fo, const torch::Tensor& fg, const torch::Tensor& actions) {
    return (m.phi(fo, actions) * m.psi(fg)).sum(1) / m.logTemperature.exp();
}

// The critic's score of every search candidate for n observations' and goals' features:
// [n, candidates], row i's candidates at the phi rows i * candidates + c.
torch::Tensor searchScores(CrlAgent::Impl& m, const torch::Tensor& fo, const torch::Tensor& fg) {
    const auto& cand = searchCandidates();
    const int64_t k = int64_t(cand.size() / 5), n = fo.size(0);
    const auto acts = torch::from_blob(const_cast<float*>(cand.data()), {k, 5}, torch::kFloat).to(m.device);
    const auto phis = m.phi(fo.repeat_interleave(k, 0), acts.repeat({n, 1}));
    const auto psis = m.psi(fg).repeat_interleave(k, 0);
    return ((phis * psis).sum(1) / m.logTemperature.exp()).view({n, k}).to(torch::kCPU);
}
} // namespace

CrlAgent::Guidance CrlAgent::guide(const uint8_t* observation, const uint8_t* goal, bool search) {
    return guideHybrid(observation, goal, search ? -std::numeric_limits<double>::infinity() : std::numeric_limits<double>::infinity());
}

CrlAgent::Guidance CrlAgent::guideHybrid(const uint8_t* observation, const uint8_t* goal, double nearScore) {
    Impl& m = *m_impl;
    torch::NoGradGuard ng;
    const auto [fo, fg] = m.inferenceFeatures(observation, goal, m_config.observationSize);
    const auto& cand = searchCandidates();
    const auto scores = searchScores(m, fo, fg)[0];  // [K], candidate 0 = holding still
    const int64_t best = scores.argmax().item<int64_t>();
    Guidance g;
    g.goalScore = scores[best].item<double>();
    g.holdScore = scores[0].item<double>();
    g.meanScore = scores.mean().item<double>();
    const auto a = m.actor->sample(torch::cat({fo, fg}, 1), true, m.gen).first;  // [1, 5]
    g.actorScore = criticScores(m, fo, fg, a).item<double>();
    const auto aCpu = a.to(torch::kCPU);
    for (int d = 0; d < probe::kDof; ++d) g.actorAction[size_t(d)] = aCpu[0][d].item<double>();
    g.searched = g.goalScore >= nearScore;
    if (g.searched) {
        for (int d = 0; d < probe::kDof; ++d) g.action[size_t(d)] = cand[size_t(best * probe::kDof + d)];
    } else {
        g.action = g.actorAction;
    }
    return g;
}

std::array<float, probe::kDof> CrlAgent::actBySearch(const uint8_t* observation, const uint8_t* goal) {
    const auto g = guide(observation, goal, true);
    return {float(g.action[0]), float(g.action[1]), float(g.action[2]), float(g.action[3]), float(g.action[4])};
}

std::vector<std::array<float, probe::kDof>> CrlAgent::actBySearchBatch(const std::vector<const uint8_t*>& observations,
                                                              const std::vector<const uint8_t*>& goals) {
    Impl& m = *m_impl;
    torch::NoGradGuard ng;
    const auto [fo, fg] = batchFeatures(m, observations, goals, m_config.observationSize);
    const auto best = searchScores(m, fo, fg).argmax(1).to(torch::kCPU).contiguous();
    const int64_t* bestRow = best.data_ptr<int64_t>();
    const auto& cand = searchCandidates();
    std::vector<std::array<float, probe::kDof>> out(observations.size());
    for (size_t i = 0; i < out.size(); ++i) std::memcpy(out[i].data(), cand.data() + bestRow[i] * 5, sizeof(float) * 5);
    return out;
}

std::vector<std::array<float, probe::kDof>> CrlAgent::actHybridBatch(const std::vector<const uint8_t*>& observations,
                                                             const std::vector<const uint8_t*>& goals, double nearScore) {
    Impl& m = *m_impl;
    torch::NoGradGuard ng;
    const auto [fo, fg] = batchFeatures(m, observations, goals, m_config.observationSize);
    const auto [bestScore, best] = searchScores(m, fo, fg).max(1);
    const auto scoreCpu = bestScore.to(torch::kCPU).contiguous(), bestCpu = best.to(torch::kCPU).contiguous();
    const float* s = scoreCpu.data_ptr<float>();
    const int64_t* bestRow = bestCpu.data_ptr<int64_t>();
    // The actor's actions for every row (one forward pass), kept where the goal is not near.
    std::vector<std::array<float, probe::kDof>> out = rowsOf(m.actor->sample(torch::cat({fo, fg}, 1), true, m.gen).first);
    const auto& cand = searchCandidates();
    for (size_t i = 0; i < out.size(); ++i)
        if (double(s[i]) >= nearScore) std::memcpy(out[i].data(), cand.data() + bestRow[i] * 5, sizeof(float) * 5);
    return out;
}

double CrlAgent::score(const uint8_t* observation, const std::array<float, probe::kDof>& action, const uint8_t* goal) {
    Impl& m = *m_impl;
    torch::NoGradGuard ng;
    const auto [fo, fg] = m.inferenceFeatures(observation, goal, m_config.observationSize);
    const auto a = torch::from_blob(const_cast<float*>(action.data()), {1, 5}, torch::kFloat).to(m.device);
    return criticScores(m, fo, fg, a).item<double>();
}

// ---- Files -------------------------------------------------------------------------------

namespace {
TorchState stateOf(CrlAgent::Impl& m) {
    return {m.root.get(), {{"opt_critic", m.criticOpt.get()}, {"opt_actor", m.actorOpt.get()}, {"opt_alpha", m.alphaOpt.get()}},
            &m.updates, &m.gen};
}
} // namespace

void CrlAgent::write(const std::string& path, const Json& extra, bool checkpoint) const {
    saveAgentFile(path, m_config, stateOf(*m_impl), extra, checkpoint);
}

void CrlAgent::saveCheckpoint(const std::string& path, const Json& extra) const { write(path, extra, true); }
void CrlAgent::saveModel(const std::string& path, const Json& extra) const { write(path, extra, false); }

Json CrlAgent::load(const ModelFile& file, bool weightsOnly) {
    TorchState st = stateOf(*m_impl);
    return loadAgentFile(file, m_config, st, m_impl->device, weightsOnly);
}

std::shared_ptr<CrlAgent> loadCrlAgent(const ModelFile& file) {
    const ModelInfo& info = file.info;
    if (!info.goalConditioned())
        throw Error(info.path + ": a per-view " + info.agent.preset + " baseline, not a goal-conditioned guidance policy");
    auto agent = std::make_shared<CrlAgent>(info.agent, "cpu", 0);
    agent->load(file, true);
    return agent;
}

LoadedPolicy loadGuidancePolicy(const ModelFile& file) { return {loadCrlAgent(file), file.info}; }

LoadedPolicy loadGuidancePolicy(const std::string& path) { return loadGuidancePolicy(ModelFile::read(path)); }

ReplayBatch syntheticBatch(const AgentConfig& config, uint64_t seed) {
    Rng rng(seed);
    ReplayBatch b;
    const int n = config.batchSize, s = config.observationSize;
    b.size = n;
    b.imageSide = s;
    b.observations.resize(size_t(n) * s * s);
    b.goals.resize(size_t(n) * s * s);
    for (auto& x : b.observations) x = uint8_t(rng.below(256));
    for (auto& x : b.goals) x = uint8_t(rng.below(256));
    b.actions.resize(size_t(n) * 5);
    for (auto& x : b.actions) x = float(rng.uniform(-1, 1));
    b.patient.assign(size_t(n), 0);
    b.trajectory.assign(size_t(n), 0);
    b.t.assign(size_t(n), 0);
    b.T.assign(size_t(n), 1);
    return b;
}

} // namespace teesim::rl
