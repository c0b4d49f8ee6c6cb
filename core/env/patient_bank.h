#pragma once
// What an environment needs per patient, built once and shared by every environment that
// visits the patient: the patient, its simulator (ray-tracing scene), its kinematics and the
// probe states of its standard views. Thread-safe, with a bounded LRU of built patients.

#include "anatomy/cohort.h"
#include "common/lru_cache.h"
#include "probe/kinematics.h"
#include "usim/beating_heart.h"
#include "usim/simulator.h"

#include <map>
#include <memory>
#include <mutex>
#include <string>
#include <vector>

namespace teesim::env {

struct PatientContext {
    anatomy::PatientPtr patient;
    std::shared_ptr<const usim::Simulator> simulator;  // the static (end-diastolic) patient's
    std::shared_ptr<const usim::BeatingHeart> heart;   // its beating heart (a bank with heart keyframes), or null
    std::unique_ptr<probe::Kinematics> kinematics;
    probe::ProbeLimits limits;
    std::map<std::string, probe::ProbeState> viewStates;  // view id -> planned state (views the patient can show)
    std::map<std::string, std::string> viewProblems;      // view id -> why it is unreachable (closest pose in viewStates)
                                                          // or unavailable (absent from viewStates)
    // The simulator that renders a phase: the heart's keyframe, or the static patient's for a
    // negative phase or a context without a heart.
    const usim::Simulator& simulatorAt(double phase) const { return heart && phase >= 0 ? heart->at(phase) : *simulator; }
};
using PatientContextPtr = std::shared_ptr<const PatientContext>;

// Builds a context for any patient (a cohort's or one loaded from a label map): simulator,
// kinematics and the planned views: those named (with the views their manoeuvres start
// from), or the whole library when none are named.
PatientContextPtr buildContext(anatomy::PatientPtr patient, const usim::SimulatorConfig& simConfig = {},
                               const std::vector<std::string>& viewIds = {});

class PatientBank {
public:
    // `views`: the views each context plans (all when empty). Planning the whole library costs
    // about as much as generating the patient; training needs only its start views.
    // `heartKeyframes` > 0: every context's heart beats (the cohort's cardiac parameters, that
    // many keyframes; about 2.3 s and 230 MB more per patient); 0: still patients.
    PatientBank(std::shared_ptr<anatomy::Cohort> cohort, usim::SimulatorConfig simConfig = {}, size_t capacity = 16,
                std::vector<std::string> viewIds = {}, int heartKeyframes = 0);

    // Builds (or returns the cached) context; throws teesim::Error for an unknown patient.
    PatientContextPtr get(const std::string& patientId) const;
    const anatomy::Cohort& cohort() const { return *m_cohort; }
    const usim::SimulatorConfig& simulatorConfig() const { return m_simConfig; }
    int heartKeyframes() const { return m_heartKeyframes; }

private:
    std::shared_ptr<anatomy::Cohort> m_cohort;
    usim::SimulatorConfig m_simConfig;
    std::vector<std::string> m_views;
    int m_heartKeyframes = 0;
    mutable LruCache<PatientContextPtr> m_cache;
};

} // namespace teesim::env
