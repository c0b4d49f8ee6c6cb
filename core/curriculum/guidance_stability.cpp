#include "curriculum/guidance_stability.h"
#include "probe/probe_state.h"

#include <cmath>
#include <utility>

namespace teesim::curriculum {

namespace {
// The strongest component's DOF and sign (0 when no component reaches kReversalMinAction).
std::pair<int, int> dominant(const probe::DofVector& a) {
    int best = -1;
    for (int d = 0; d < probe::kDof; ++d)
        if (std::abs(a[size_t(d)]) >= kReversalMinAction && (best < 0 || std::abs(a[size_t(d)]) > std::abs(a[size_t(best)]))) best = d;
    if (best < 0) return {-1, 0};
    return {best, a[size_t(best)] > 0 ? 1 : -1};
}
} // namespace

void GuidanceStability::add(const probe::DofVector& action) {
    m_history.push_back(action);
    while (int(m_history.size()) > kReversalWindow) m_history.pop_front();
}

int GuidanceStability::reversals() const {
    int n = 0;
    for (size_t i = 1; i < m_history.size(); ++i) {
        const auto [d0, s0] = dominant(m_history[i - 1]);
        const auto [d1, s1] = dominant(m_history[i]);
        n += d0 >= 0 && d0 == d1 && s0 == -s1;
    }
    return n;
}

} // namespace teesim::curriculum
