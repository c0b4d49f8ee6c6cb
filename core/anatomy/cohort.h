#pragma once
// Cohorts of procedural patients with stable IDs and the seed paper's splits; patients are
// generated on demand and kept in a small thread-safe cache.

#include "anatomy/cardiac_cycle.h"
#include "anatomy/patient.h"
#include "anatomy/phantom_generator.h"
#include "common/lru_cache.h"

#include <cstdint>
#include <map>
#include <memory>
#include <mutex>
#include <string>
#include <vector>

namespace teesim::anatomy {

enum class Split { Train, Validation, Test };
const char* toString(Split s);
// "train", "val"/"validation", "test"; throws teesim::Error otherwise.
Split parseSplit(const std::string& s);

struct CohortEntry {
    std::string id;
    Split split = Split::Train;
    uint64_t seed = 0;
};

struct CohortConfig {
    std::string name = "default";   // "default" (929 patients) or "laa" (26, LAA labelled)
    std::string idPrefix = "P";      // patient IDs are prefix + zero-padded index
    int trainCount = 653;
    int validationCount = 136;
    int testCount = 140;
    uint64_t seed = 2024;            // drives the split and every patient's seed
    PhantomConfig phantom;           // voxel size, LAA labelling
    size_t cacheCapacity = 6;        // patients kept in memory
    void validate() const;
};

class Cohort {
public:
    explicit Cohort(CohortConfig config);
    // The default cohort (653 / 136 / 140, LAA not labelled) and the LAA cohort (21 / 5).
    static std::shared_ptr<Cohort> byName(const std::string& name);

    const CohortConfig& config() const { return m_config; }
    const std::vector<CohortEntry>& entries() const { return m_entries; }
    std::vector<CohortEntry> split(Split s) const;
    // The IDs of a split's patients in order, the first `first` of them (0: all).
    std::vector<std::string> splitIds(Split s, int first = 0) const;
    // Throws teesim::Error for an unknown ID.
    const CohortEntry& entry(const std::string& id) const;
    // The first test patient: the one demos and benchmarks use.
    const std::string& defaultPatientId() const;

    // The phantom (label map + exact landmarks) of a patient, generated afresh.
    Phantom phantom(const std::string& id) const;
    // The patient, from the cache or generated (thread-safe).
    PatientPtr patient(const std::string& id) const;
    // The patient's heart: its rate, EF, MAPSE, TAPSE and thickening (cohortCardiacParameters of its seed).
    CardiacParameters cardiacParameters(const std::string& id) const;

private:
    CohortConfig m_config;
    std::vector<CohortEntry> m_entries;
    std::map<std::string, size_t> m_index;
    std::string m_defaultId;
    mutable LruCache<PatientPtr> m_cache;
};

} // namespace teesim::anatomy
