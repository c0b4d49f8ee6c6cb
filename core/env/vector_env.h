#pragma once
// Many navigation environments stepped in parallel on worker threads. Each environment has
// its own seed (derived from the base seed and its index), so results do not depend on the
// number of threads or on scheduling.

#include "common/thread_pool.h"
#include "env/navigation_env.h"

#include <memory>
#include <vector>

namespace teesim::env {

class VectorEnv {
public:
    VectorEnv(std::shared_ptr<const PatientBank> bank, std::vector<std::string> patientIds, EnvConfig config,
              int count, uint64_t seed, int threads);

    int size() const { return int(m_envs.size()); }
    NavigationEnv& env(int i) { return *m_envs[size_t(i)]; }
    std::vector<StepResult> resetAll();
    // actions.size() == size(); environments whose episode ended are reset automatically
    // after their final result is returned (the next call starts a new episode).
    // Resets the environments flagged in `which` (in parallel) and returns their first
    // results in place of the given ones; clears their pending automatic reset.
    void resetSome(const std::vector<bool>& which, std::vector<StepResult>& results);
    // The patients every environment's later episodes draw from (see NavigationEnv::setPatients).
    void setPatients(const std::vector<std::string>& patientIds);
    // Every environment's share of starts around an extra start view (NavigationEnv::setExtraStartShare).
    void setExtraStartShare(double share);
    std::vector<StepResult> stepAll(const std::vector<probe::DofVector>& actions);

private:
    std::vector<std::unique_ptr<NavigationEnv>> m_envs;
    std::vector<bool> m_needsReset;
    ThreadPool m_pool;
};

} // namespace teesim::env
