#include "env/patient_bank.h"

#include "views/view_planner.h"

namespace teesim::env {

PatientContextPtr buildContext(anatomy::PatientPtr patient, const usim::SimulatorConfig& simConfig,
                               const std::vector<std::string>& viewIds) {
    auto ctx = std::make_shared<PatientContext>();
    ctx->patient = std::move(patient);
    ctx->simulator = std::make_unique<usim::Simulator>(ctx->patient, simConfig);
    ctx->kinematics = std::make_unique<probe::Kinematics>(ctx->patient->oesophagus());
    ctx->limits = ctx->kinematics->limits();
    const views::ViewPlanner planner(*ctx->patient);
    std::vector<views::PlannedView> planned;
    if (viewIds.empty()) planned = planner.planAll();
    for (const auto& id : viewIds) planned.push_back(planner.plan(id));
    for (const auto& pv : planned) {
        if (pv.available()) ctx->viewStates[pv.viewId] = pv.state;
        if (!pv.ok()) ctx->viewProblems[pv.viewId] = std::string(views::toString(pv.status)) + ": " + pv.reason;
    }
    return ctx;
}

PatientBank::PatientBank(std::shared_ptr<anatomy::Cohort> cohort, usim::SimulatorConfig simConfig, size_t capacity,
                         std::vector<std::string> viewIds)
    : m_cohort(std::move(cohort)), m_simConfig(simConfig), m_views(std::move(viewIds)), m_cache(capacity) {
    m_simConfig.validate();
    for (const auto& v : m_views) views::ViewCatalogue::defaultCatalogue().find(v);  // throws for an unknown view
}

PatientContextPtr PatientBank::get(const std::string& patientId) const {
    return m_cache.get(patientId, [&] { return buildContext(m_cohort->patient(patientId), m_simConfig, m_views); });
}

} // namespace teesim::env
