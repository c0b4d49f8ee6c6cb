#include "env/patient_rotation.h"

#include "common/error.h"
#include "common/rng.h"

#include <algorithm>
#include <utility>

namespace teesim::env {

PatientRotation::PatientRotation(std::vector<std::string> ids, int window, uint64_t seed) : m_order(std::move(ids)) {
    if (m_order.empty()) throw Error("PatientRotation: no patients");
    if (window < 0) throw Error("PatientRotation: the window must be >= 0 patients (0: all)");
    m_window = window == 0 ? int(m_order.size()) : std::min(window, int(m_order.size()));
    if (!rotates()) return;  // all active: keep the given order
    Rng rng(seed);
    for (size_t i = m_order.size() - 1; i > 0; --i) std::swap(m_order[i], m_order[rng.below(i + 1)]);
}

std::vector<std::string> PatientRotation::active(int64_t index) const {
    if (index < 0) throw Error("PatientRotation: negative rotation index");
    if (!rotates()) return m_order;
    std::vector<std::string> out;
    out.reserve(size_t(m_window));
    const size_t n = m_order.size();
    for (int j = 0; j < m_window; ++j) out.push_back(m_order[(size_t(index % int64_t(n)) + size_t(j)) % n]);
    return out;
}

const std::string& PatientRotation::entering(int64_t index) const {
    if (index < 0) throw Error("PatientRotation: negative rotation index");
    const size_t n = m_order.size();
    return m_order[(size_t(index % int64_t(n)) + size_t(m_window)) % n];
}

} // namespace teesim::env
