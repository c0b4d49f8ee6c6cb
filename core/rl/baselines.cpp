#include "rl/baselines.h"

#include "rl/data_parallel.h"

#include "common/error.h"
#include "rl/crl_agent.h"
#include "rl/model_file.h"
#include "rl/networks.h"
#include "rl/replay_buffer.h"
#include "rl/rewards.h"
#include "rl/torch_state.h"
#include "rl/trainer.h"
#include "probe/probe_state.h"

#include <cstring>
#include <filesystem>
#include <typeinfo>

namespace teesim::rl {

namespace F = torch::nn::functional;

namespace {

constexpr double kTau = 0.01;  // Polyak rate of the target networks

torch::Device deviceOf(const std::string& device) {
    if (device == "cuda") {
        if (!torch::cuda::is_available()) throw Error("--device cuda: this libtorch build has no usable CUDA device");
        return torch::Device(torch::kCUDA);
    }
    if (device != "cpu") throw Error("unknown device '" + device + "' (expected cpu or cuda)");
    return torch::Device(torch::kCPU);
}

// Rewards of a batch of (o_t, a_t, o_t+1) rows (sampled with gamma = 0: the goal columns hold
// o_t+1), from the stored poses.
torch::Tensor batchRewards(const ReplayBatch& b, torch::Device device) {
    std::vector<float> r(static_cast<size_t>(b.size));
    for (int i = 0; i < b.size; ++i)
        r[size_t(i)] = float(improvementReward(&b.poses[size_t(i) * kPoseDim], &b.nextPoses[size_t(i) * kPoseDim],
                                               &b.goalPoses[size_t(i) * kPoseDim]));
    return torch::tensor(r).to(device);
}

// A batch's one-step transitions as tensors: o_t, o_t+1 (the goal columns of a batch sampled
// with gamma = 0) and the rewards. Throws for a batch of longer goal offsets.
struct Transitions {
    torch::Tensor obs, next, reward;
};
Transitions transitionsOf(const ReplayBatch& b, int64_t side, torch::Device device) {
    TEE_CHECK_GE(b.size, 2);
    for (int i = 0; i < b.size; ++i)
        if (b.T[size_t(i)] != b.t[size_t(i)] + 1)
            throw Error("baseline update: the batch must hold one-step transitions (sample with gamma = 0)");
    return {imagesToTensor(b.observations.data(), b.size, side, device), imagesToTensor(b.goals.data(), b.size, side, device),
            batchRewards(b, device)};
}

int64_t countParameters(torch::nn::Module& m) {
    int64_t n = 0;
    for (const auto& p : m.parameters()) n += p.numel();
    return n;
}

void copyAction(const torch::Tensor& a, std::array<float, probe::kDof>& out) {
    const auto c = a.to(torch::kCPU).contiguous();
    std::memcpy(out.data(), c.data_ptr<float>(), sizeof out);
}

} // namespace

// ---- Shared baseline plumbing --------------------------------------------------------------

struct BaselineAgent::State {
    virtual ~State() = default;
    torch::Device device{torch::kCPU};
    std::shared_ptr<torch::nn::Module> root = std::make_shared<torch::nn::Module>();
    torch::Generator gen;
    int64_t updates = 0;
    Encoder enc{nullptr}, encTarget{nullptr};
    virtual std::vector<std::pair<std::string, torch::optim::Optimizer*>> optimizers() = 0;
    // The critic's and actor's (Q learner's) rates: the config's times `scale`.
    virtual void setLearningRateScale(const AgentConfig& c, double scale) = 0;
    TorchState torchState() { return {root.get(), optimizers(), &updates, &gen}; }
};

BaselineAgent::BaselineAgent(AgentConfig config, std::unique_ptr<State> state, const std::string& preset, const std::string& device,
                             uint64_t seed)
    : Agent(std::move(config)), m_state(std::move(state)) {
    m_config.validate();
    if (m_config.preset != preset) throw Error("the " + preset + " agent got a '" + m_config.preset + "' config");
    State& m = *m_state;
    m.device = deviceOf(device);
    torch::manual_seed(seed);
    m.gen = torch::make_generator<torch::CPUGeneratorImpl>(seed);
    m.enc = m.root->register_module("enc", Encoder(m_config));
    m.encTarget = m.root->register_module("enc_target", Encoder(m_config));
}
BaselineAgent::~BaselineAgent() = default;

void BaselineAgent::saveCheckpoint(const std::string& path, const Json& extra) const {
    saveAgentFile(path, m_config, m_state->torchState(), extra, true);
}
void BaselineAgent::saveModel(const std::string& path, const Json& extra) const {
    saveAgentFile(path, m_config, m_state->torchState(), extra, false);
}
Json BaselineAgent::load(const ModelFile& file, bool weightsOnly) {
    TorchState st = m_state->torchState();
    return loadAgentFile(file, m_config, st, m_state->device, weightsOnly);
}
void BaselineAgent::copyPolicyFrom(const Agent& other) {
    const auto* o = dynamic_cast<const BaselineAgent*>(&other);
    if (!o || typeid(*o) != typeid(*this) || o->m_config.toJson() != m_config.toJson())
        throw Error("copyPolicyFrom: not an agent of the same kind and config");
    hardCopy(*o->m_state->root, *m_state->root);
    m_state->updates = o->m_state->updates;  // schedules that follow the learner (epsilon)
}
void BaselineAgent::averageOf(const std::vector<const Agent*>& agents) {
    std::vector<const torch::nn::Module*> roots;
    for (const Agent* a : agents) {
        const auto* o = dynamic_cast<const BaselineAgent*>(a);
        if (!o || typeid(*o) != typeid(*this) || o->m_config.toJson() != m_config.toJson())
            throw Error("averageOf: not an agent of the same kind and config");
        roots.push_back(o->m_state->root.get());
    }
    averageInto(roots, *m_state->root);
}
void BaselineAgent::synchroniseWeights() {
    if (m_dp) broadcastModule(*m_dp, *m_state->root);
}

void BaselineAgent::reseed(uint64_t seed) { m_state->gen.set_current_seed(seed); }
void BaselineAgent::setLearningRateScale(double scale) { m_state->setLearningRateScale(m_config, scale); }
int64_t BaselineAgent::updates() const { return m_state->updates; }
int64_t BaselineAgent::parameterCount() const { return countParameters(*m_state->root); }

// ---- SAC ---------------------------------------------------------------------------------

struct SacAgent::Impl : BaselineAgent::State {
    torch::nn::Sequential q1{nullptr}, q2{nullptr}, q1Target{nullptr}, q2Target{nullptr};
    Actor actor{nullptr};
    torch::Tensor logAlpha;
    std::unique_ptr<torch::optim::Adam> criticOpt, actorOpt, alphaOpt;

    std::vector<std::pair<std::string, torch::optim::Optimizer*>> optimizers() override {
        return {{"opt_critic", criticOpt.get()}, {"opt_actor", actorOpt.get()}, {"opt_alpha", alphaOpt.get()}};
    }
    void setLearningRateScale(const AgentConfig& c, double scale) override {
        setAdamLearningRate(*criticOpt, c.criticLr * scale);
        setAdamLearningRate(*actorOpt, c.actorLr * scale);
    }
    torch::Tensor q(torch::nn::Sequential& net, const torch::Tensor& f, const torch::Tensor& a) {
        return net->forward(torch::cat({f, a}, 1)).squeeze(1);
    }
};

SacAgent::SacAgent(AgentConfig config, const std::string& device, uint64_t seed)
    : BaselineAgent(std::move(config), std::make_unique<Impl>(), "sac", device, seed) {
    Impl& m = static_cast<Impl&>(*m_state);
    const auto& c = m_config;
    m.q1 = m.root->register_module("q1", mlp(c.featureDim + 5, c.hiddenDim, 1));
    m.q2 = m.root->register_module("q2", mlp(c.featureDim + 5, c.hiddenDim, 1));
    m.q1Target = m.root->register_module("q1_target", mlp(c.featureDim + 5, c.hiddenDim, 1));
    m.q2Target = m.root->register_module("q2_target", mlp(c.featureDim + 5, c.hiddenDim, 1));
    m.actor = m.root->register_module("actor", Actor(c.featureDim, c.hiddenDim, 5));
    m.logAlpha = m.root->register_parameter("log_alpha", torch::full({1}, std::log(0.1)));
    m.root->to(m.device);
    hardCopy(*m.enc, *m.encTarget);
    hardCopy(*m.q1, *m.q1Target);
    hardCopy(*m.q2, *m.q2Target);
    std::vector<torch::Tensor> criticParams;
    for (auto* mod : {static_cast<torch::nn::Module*>(m.enc.get()), static_cast<torch::nn::Module*>(m.q1.get()),
                      static_cast<torch::nn::Module*>(m.q2.get())})
        for (auto& p : mod->parameters()) criticParams.push_back(p);
    m.criticOpt = std::make_unique<torch::optim::Adam>(criticParams, torch::optim::AdamOptions(c.criticLr));
    m.actorOpt = std::make_unique<torch::optim::Adam>(m.actor->parameters(), torch::optim::AdamOptions(c.actorLr));
    m.alphaOpt = std::make_unique<torch::optim::Adam>(std::vector<torch::Tensor>{m.logAlpha}, torch::optim::AdamOptions(c.alphaLr));
}

Metrics SacAgent::update(const ReplayBatch& batch) {
    Impl& m = static_cast<Impl&>(*m_state);
    const auto& c = m_config;
    const auto [obs, next, reward] = transitionsOf(batch, c.observationSize, m.device);
    m.root->train();
    const int64_t n = batch.size;
    const auto acts = torch::from_blob(const_cast<float*>(batch.actions.data()), {n, 5}, torch::kFloat).to(m.device);
    const auto alpha = m.logAlpha.exp().detach();

    // Critic: soft TD targets from the target networks (truncated episodes: always bootstrap).
    torch::Tensor target;
    {
        torch::NoGradGuard ng;
        const auto fNext = m.encTarget->forward(next);
        auto [aNext, logpNext] = m.actor->sample(fNext, false, m.gen);
        const auto qNext = torch::min(m.q(m.q1Target, fNext, aNext), m.q(m.q2Target, fNext, aNext));
        target = reward + c.gamma * (qNext - alpha * logpNext);
    }
    const auto feat = m.enc->forward(obs);
    const auto q1 = m.q(m.q1, feat, acts), q2 = m.q(m.q2, feat, acts);
    const auto criticLoss = F::mse_loss(q1, target) + F::mse_loss(q2, target);
    minimise(*m.criticOpt, criticLoss, m_dp.get());

    // Actor on detached features; its backward reaches q1/q2 too, whose grads the critic
    // optimiser clears before its next step.
    const auto fd = feat.detach();
    auto [a, logp] = m.actor->sample(fd, false, m.gen);
    const auto qPi = torch::min(m.q(m.q1, fd, a), m.q(m.q2, fd, a));
    const auto actorLoss = (alpha * logp - qPi).mean();
    minimise(*m.actorOpt, actorLoss, m_dp.get());

    const auto alphaLoss = -(m.logAlpha * (logp.detach() + c.targetEntropy)).mean();
    minimise(*m.alphaOpt, alphaLoss, m_dp.get());

    polyakUpdate(*m.enc, *m.encTarget, kTau);
    polyakUpdate(*m.q1, *m.q1Target, kTau);
    polyakUpdate(*m.q2, *m.q2Target, kTau);
    ++m.updates;
    return {{"critic/loss", criticLoss.item<double>()},
            {"critic/q_mean", q1.mean().item<double>()},
            {"critic/reward_mean", reward.mean().item<double>()},
            {"actor/loss", actorLoss.item<double>()},
            {"actor/entropy", -logp.mean().item<double>()},
            {"actor/alpha", m.logAlpha.exp().item<double>()}};
}

std::array<float, probe::kDof> SacAgent::act(const uint8_t* observation, const uint8_t*, bool deterministic) {
    Impl& m = static_cast<Impl&>(*m_state);
    torch::NoGradGuard ng;
    m.root->eval();
    const auto f = m.enc->forward(imagesToTensor(observation, 1, m_config.observationSize, m.device));
    std::array<float, probe::kDof> out;
    copyAction(m.actor->sample(f, deterministic, m.gen).first, out);
    return out;
}

// ---- RL-TEE style (dueling double DQN, 3 DOF) --------------------------------------------

std::array<float, probe::kDof> RlTeeAgent::actionVector(int index) {
    TEE_CHECK(index >= 0 && index < kActions);
    std::array<float, probe::kDof> a{0, 0, 0, 0, 0};
    if (index > 0) a[size_t((index - 1) / 2)] = (index % 2 == 1) ? 1.0f : -1.0f;  // DOF 0 advance, 1 rotation, 2 omniplane
    return a;
}

int RlTeeAgent::actionIndex(const float* action) {
    int best = 0;
    double bestD = 1e300;
    for (int k = 0; k < kActions; ++k) {
        const auto v = actionVector(k);
        double d = 0;
        for (int i = 0; i < probe::kDof; ++i) d += (double(action[i]) - v[size_t(i)]) * (double(action[i]) - v[size_t(i)]);
        if (d < bestD) bestD = d, best = k;
    }
    return best;
}

struct RlTeeAgent::Impl : BaselineAgent::State {
    torch::nn::Sequential head{nullptr}, headTarget{nullptr};  // -> [value, advantages]
    std::unique_ptr<torch::optim::Adam> opt;

    std::vector<std::pair<std::string, torch::optim::Optimizer*>> optimizers() override { return {{"opt_q", opt.get()}}; }
    void setLearningRateScale(const AgentConfig& c, double scale) override { setAdamLearningRate(*opt, c.criticLr * scale); }
    static torch::Tensor dueling(const torch::Tensor& out) {
        const auto v = out.slice(1, 0, 1), adv = out.slice(1, 1, 1 + kActions);
        return v + adv - adv.mean(1, true);
    }
};

RlTeeAgent::RlTeeAgent(AgentConfig config, const std::string& device, uint64_t seed)
    : BaselineAgent(std::move(config), std::make_unique<Impl>(), "rl-tee", device, seed) {
    Impl& m = static_cast<Impl&>(*m_state);
    const auto& c = m_config;
    m.head = m.root->register_module("q", mlp(c.featureDim, c.hiddenDim, 1 + kActions));
    m.headTarget = m.root->register_module("q_target", mlp(c.featureDim, c.hiddenDim, 1 + kActions));
    m.root->to(m.device);
    hardCopy(*m.enc, *m.encTarget);
    hardCopy(*m.head, *m.headTarget);
    std::vector<torch::Tensor> params;
    for (auto& p : m.enc->parameters()) params.push_back(p);
    for (auto& p : m.head->parameters()) params.push_back(p);
    m.opt = std::make_unique<torch::optim::Adam>(params, torch::optim::AdamOptions(c.criticLr));
}

double RlTeeAgent::epsilon() const {
    const double f = std::min(1.0, double(m_state->updates) / kEpsilonUpdates);
    return 1.0 + f * (kFinalEpsilon - 1.0);
}

Metrics RlTeeAgent::update(const ReplayBatch& batch) {
    Impl& m = static_cast<Impl&>(*m_state);
    const auto& c = m_config;
    const auto [obs, next, reward] = transitionsOf(batch, c.observationSize, m.device);
    m.root->train();
    const int64_t n = batch.size;
    std::vector<int64_t> idx(static_cast<size_t>(n));
    for (int64_t i = 0; i < n; ++i) idx[size_t(i)] = actionIndex(&batch.actions[size_t(i) * 5]);
    const auto actions = torch::tensor(idx, torch::kLong).to(m.device).unsqueeze(1);

    torch::Tensor target;
    {
        // Double DQN: the online network picks the next action, the target network values it.
        torch::NoGradGuard ng;
        const auto best = Impl::dueling(m.head->forward(m.enc->forward(next))).argmax(1, true);
        const auto qNext = Impl::dueling(m.headTarget->forward(m.encTarget->forward(next))).gather(1, best).squeeze(1);
        target = reward + c.gamma * qNext;
    }
    const auto q = Impl::dueling(m.head->forward(m.enc->forward(obs)));
    const auto qa = q.gather(1, actions).squeeze(1);
    const auto loss = F::smooth_l1_loss(qa, target);
    minimise(*m.opt, loss, m_dp.get());
    polyakUpdate(*m.enc, *m.encTarget, kTau);
    polyakUpdate(*m.head, *m.headTarget, kTau);
    ++m.updates;
    return {{"critic/loss", loss.item<double>()},
            {"critic/q_mean", qa.mean().item<double>()},
            {"critic/reward_mean", reward.mean().item<double>()},
            {"actor/epsilon", epsilon()}};
}

std::array<float, probe::kDof> RlTeeAgent::act(const uint8_t* observation, const uint8_t*, bool deterministic) {
    Impl& m = static_cast<Impl&>(*m_state);
    torch::NoGradGuard ng;
    if (!deterministic) {
        const double u = torch::rand({1}, m.gen).item<double>();
        if (u < epsilon()) return actionVector(int(torch::randint(0, kActions, {1}, m.gen).item<int64_t>()));
    }
    m.root->eval();
    const auto f = m.enc->forward(imagesToTensor(observation, 1, m_config.observationSize, m.device));
    return actionVector(int(Impl::dueling(m.head->forward(f)).argmax(1).item<int64_t>()));
}

std::array<float, probe::kDof> RlTeeAgent::randomAction(Rng& rng) const { return actionVector(int(rng.below(kActions))); }

// ---- Factory -----------------------------------------------------------------------------


void setTorchThreads(int threads) {
    installCachingCpuAllocator();
    torch::set_num_threads(std::max(1, threads));
}

} // namespace teesim::rl
