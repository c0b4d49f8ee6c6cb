#include "env/patient_bank.h"

#include "views/view_planner.h"

namespace teesim::env {

PatientContextPtr buildContext(anatomy::PatientPtr patient, const usim::SimulatorConfig& simConfig) {
    auto ctx = std::make_shared<PatientContext>();
    ctx->patient = std::move(patient);
    ctx->simulator = std::make_unique<usim::Simulator>(ctx->patient, simConfig);
    ctx->kinematics = std::make_unique<probe::Kinematics>(ctx->patient->oesophagus());
    ctx->limits = ctx->kinematics->limits();
    const views::ViewPlanner planner(*ctx->patient);
    for (const auto& v : views::ViewCatalogue::defaultCatalogue().views()) ctx->viewStates[v.id] = planner.plan(v).state;
    return ctx;
}

PatientBank::PatientBank(std::shared_ptr<anatomy::Cohort> cohort, usim::SimulatorConfig simConfig, size_t capacity)
    : m_cohort(std::move(cohort)), m_simConfig(simConfig), m_capacity(std::max<size_t>(1, capacity)) {
    m_simConfig.validate();
}

PatientContextPtr PatientBank::get(const std::string& patientId) const {
    std::shared_ptr<std::mutex> building;
    {
        std::lock_guard lock(m_mutex);
        for (size_t i = 0; i < m_lru.size(); ++i)
            if (m_lru[i].first == patientId) {
                auto hit = m_lru[i];
                m_lru.erase(m_lru.begin() + long(i));
                m_lru.push_back(hit);
                return hit.second;
            }
        auto& slot = m_building[patientId];
        if (!slot) slot = std::make_shared<std::mutex>();
        building = slot;
    }
    // One builder per patient; others wait for it, then find it in the cache.
    std::lock_guard buildLock(*building);
    {
        std::lock_guard lock(m_mutex);
        for (const auto& e : m_lru)
            if (e.first == patientId) return e.second;
    }
    PatientContextPtr ctx = buildContext(m_cohort->patient(patientId), m_simConfig);
    std::lock_guard lock(m_mutex);
    m_lru.emplace_back(patientId, ctx);
    if (m_lru.size() > m_capacity) m_lru.erase(m_lru.begin());
    m_building.erase(patientId);
    return ctx;
}

} // namespace teesim::env
