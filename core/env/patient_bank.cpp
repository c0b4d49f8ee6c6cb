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
    for (const auto& pv : planner.planAll()) {
        if (pv.available()) ctx->viewStates[pv.viewId] = pv.state;
        if (!pv.ok()) ctx->viewProblems[pv.viewId] = std::string(views::toString(pv.status)) + ": " + pv.reason;
    }
    return ctx;
}

PatientBank::PatientBank(std::shared_ptr<anatomy::Cohort> cohort, usim::SimulatorConfig simConfig, size_t capacity)
    : m_cohort(std::move(cohort)), m_simConfig(simConfig), m_cache(capacity) {
    m_simConfig.validate();
}

PatientContextPtr PatientBank::get(const std::string& patientId) const {
    return m_cache.get(patientId, [&] { return buildContext(m_cohort->patient(patientId), m_simConfig); });
}

} // namespace teesim::env
