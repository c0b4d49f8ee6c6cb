#include "env/vector_env.h"

#include "common/error.h"

namespace teesim::env {

VectorEnv::VectorEnv(std::shared_ptr<const PatientBank> bank, std::vector<std::string> patientIds, EnvConfig config,
                     int count, uint64_t seed, int threads)
    : m_pool(std::max(0, threads - 1)) {
    if (count < 1) throw Error("VectorEnv: need at least one environment");
    Rng seeds(seed);
    for (int i = 0; i < count; ++i)
        m_envs.push_back(std::make_unique<NavigationEnv>(bank, patientIds, config, seeds.nextU64()));
    m_needsReset.assign(size_t(count), true);
}

std::vector<StepResult> VectorEnv::resetAll() {
    std::vector<StepResult> out(m_envs.size());
    m_pool.parallelFor(size(), [&](int i) { out[size_t(i)] = m_envs[size_t(i)]->reset(); });
    m_needsReset.assign(m_envs.size(), false);
    return out;
}

void VectorEnv::resetSome(const std::vector<bool>& which, std::vector<StepResult>& results) {
    TEE_CHECK_EQ(which.size(), m_envs.size());
    TEE_CHECK_EQ(results.size(), m_envs.size());
    m_pool.parallelFor(size(), [&](int i) {
        if (which[size_t(i)]) results[size_t(i)] = m_envs[size_t(i)]->reset();
    });
    for (size_t k = 0; k < which.size(); ++k)
        if (which[k]) m_needsReset[k] = false;
}

void VectorEnv::setPatients(const std::vector<std::string>& patientIds) {
    for (auto& e : m_envs) e->setPatients(patientIds);
}

void VectorEnv::setExtraStartShare(double share) {
    for (auto& e : m_envs) e->setExtraStartShare(share);
}

std::vector<StepResult> VectorEnv::stepAll(const std::vector<probe::DofVector>& actions) {
    TEE_CHECK_EQ(actions.size(), m_envs.size());
    std::vector<StepResult> out(m_envs.size());
    m_pool.parallelFor(size(), [&](int i) {
        const size_t k = size_t(i);
        if (m_needsReset[k]) {
            out[k] = m_envs[k]->reset();
        } else {
            out[k] = m_envs[k]->step(actions[k]);
        }
    });
    for (size_t k = 0; k < out.size(); ++k) m_needsReset[k] = out[k].truncated;
    return out;
}

} // namespace teesim::env
