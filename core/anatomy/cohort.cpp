#include "anatomy/cohort.h"

#include "common/error.h"
#include "common/rng.h"

#include <algorithm>
#include <cstdio>
#include <numeric>

namespace teesim::anatomy {

const char* toString(Split s) {
    switch (s) {
    case Split::Train: return "train";
    case Split::Validation: return "val";
    case Split::Test: return "test";
    }
    return "?";
}

Split parseSplit(const std::string& s) {
    if (s == "train") return Split::Train;
    if (s == "val" || s == "validation") return Split::Validation;
    if (s == "test") return Split::Test;
    throw Error("unknown split '" + s + "' (expected train, val or test)");
}

void CohortConfig::validate() const {
    if (trainCount < 0 || validationCount < 0 || testCount < 0 || trainCount + validationCount + testCount == 0)
        throw Error("CohortConfig: split counts must be >= 0 and not all zero");
    if (testCount < 1) throw Error("CohortConfig: field 'testCount' must be >= 1");
    if (cacheCapacity < 1) throw Error("CohortConfig: field 'cacheCapacity' must be >= 1");
    phantom.validate();
}

Cohort::Cohort(CohortConfig config) : m_config(std::move(config)), m_cache(m_config.cacheCapacity) {
    m_config.validate();
    const int n = m_config.trainCount + m_config.validationCount + m_config.testCount;
    const int digits = n > 1000 ? 4 : (n > 100 ? 3 : 2);
    std::vector<int> order(n);
    std::iota(order.begin(), order.end(), 0);
    Rng rng(m_config.seed);
    for (int i = n - 1; i > 0; --i) std::swap(order[i], order[rng.below(uint64_t(i) + 1)]);
    std::vector<Split> splitOf(n);
    for (int r = 0; r < n; ++r)
        splitOf[order[r]] = r < m_config.trainCount ? Split::Train
                            : r < m_config.trainCount + m_config.validationCount ? Split::Validation
                                                                                 : Split::Test;
    for (int i = 0; i < n; ++i) {
        char buf[32];
        std::snprintf(buf, sizeof buf, "%s%0*d", m_config.idPrefix.c_str(), digits, i);
        CohortEntry e{buf, splitOf[i], rng.nextU64()};
        m_index[e.id] = m_entries.size();
        m_entries.push_back(e);
    }
    for (const auto& e : m_entries)
        if (e.split == Split::Test) {
            m_defaultId = e.id;
            break;
        }
}

std::shared_ptr<Cohort> Cohort::byName(const std::string& name) {
    CohortConfig c;
    if (name == "default") {
        c.name = "default";
    } else if (name == "laa") {
        c.name = "laa";
        c.idPrefix = "LAA";
        c.trainCount = 21;
        c.validationCount = 0;
        c.testCount = 5;
        c.seed = 2025;
        c.phantom.labelAppendage = true;
    } else {
        throw Error("unknown cohort '" + name + "' (expected default or laa)");
    }
    return std::make_shared<Cohort>(c);
}

std::vector<CohortEntry> Cohort::split(Split s) const {
    std::vector<CohortEntry> out;
    for (const auto& e : m_entries)
        if (e.split == s) out.push_back(e);
    return out;
}

std::vector<std::string> Cohort::splitIds(Split s, int first) const {
    std::vector<std::string> out;
    for (const auto& e : m_entries)
        if (e.split == s && (first <= 0 || int(out.size()) < first)) out.push_back(e.id);
    return out;
}

const CohortEntry& Cohort::entry(const std::string& id) const {
    auto it = m_index.find(id);
    if (it == m_index.end())
        throw Error("unknown patient '" + id + "' in cohort '" + m_config.name + "' (IDs " + m_entries.front().id +
                    " .. " + m_entries.back().id + ")");
    return m_entries[it->second];
}

const std::string& Cohort::defaultPatientId() const { return m_defaultId; }

Phantom Cohort::phantom(const std::string& id) const {
    return PhantomGenerator(entry(id).seed, m_config.phantom).generate();
}

PatientPtr Cohort::patient(const std::string& id) const {
    const CohortEntry& e = entry(id);
    return m_cache.get(id, [&] {
        Phantom ph = PhantomGenerator(e.seed, m_config.phantom).generate();
        return Patient::fromLabelVolume(e.id, std::move(ph.volume), ph.landmarks);
    });
}

CardiacParameters Cohort::cardiacParameters(const std::string& id) const { return cohortCardiacParameters(entry(id).seed); }

} // namespace teesim::anatomy
