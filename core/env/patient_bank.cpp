#include "env/patient_bank.h"

#include "common/error.h"
#include "views/view_planner.h"

#include <string>

namespace teesim::env {

namespace {

std::shared_ptr<PatientContext> makeContext(anatomy::PatientPtr patient, const usim::SimulatorConfig& simConfig,
                                            const std::vector<std::string>& viewIds) {
    auto ctx = std::make_shared<PatientContext>();
    ctx->patient = std::move(patient);
    ctx->simulator = std::make_shared<const usim::Simulator>(ctx->patient, simConfig);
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

} // namespace

PatientContextPtr buildContext(anatomy::PatientPtr patient, const usim::SimulatorConfig& simConfig,
                               const std::vector<std::string>& viewIds) {
    return makeContext(std::move(patient), simConfig, viewIds);
}

PatientBank::PatientBank(std::shared_ptr<anatomy::Cohort> cohort, usim::SimulatorConfig simConfig, size_t capacity,
                         std::vector<std::string> viewIds, int heartKeyframes)
    : m_cohort(std::move(cohort)), m_simConfig(simConfig), m_views(std::move(viewIds)), m_heartKeyframes(heartKeyframes), m_cache(capacity) {
    m_simConfig.validate();
    if (heartKeyframes != 0 && (heartKeyframes < usim::kMinHeartKeyframes || heartKeyframes > usim::kMaxHeartKeyframes))
        throw Error("PatientBank: " + std::to_string(heartKeyframes) + " heart keyframes: give 0 (still patients) or " +
                    std::to_string(usim::kMinHeartKeyframes) + ".." + std::to_string(usim::kMaxHeartKeyframes));
    for (const auto& v : m_views) views::ViewCatalogue::defaultCatalogue().find(v);  // throws for an unknown view
}

PatientContextPtr PatientBank::get(const std::string& patientId) const {
    return m_cache.get(patientId, [&] {
        auto ctx = makeContext(m_cohort->patient(patientId), m_simConfig, m_views);
        if (m_heartKeyframes > 0)
            ctx->heart = std::make_shared<const usim::BeatingHeart>(ctx->simulator, m_cohort->cardiacParameters(patientId), m_heartKeyframes);
        return PatientContextPtr(std::move(ctx));
    });
}

} // namespace teesim::env
