#pragma once
// Patient rotation for runs over more patients than fit in memory at once (a built patient
// holds its ray-tracing scene and takes about a second to build: the README's figures): a window of
// patients is active at a time and slides through a fixed shuffled order of all of them,
// one patient in and one out per rotation. The window is a function of the rotation index
// alone, so a run resumed at a step has the same patients active as the run that went on.

#include <cstdint>
#include <string>
#include <vector>

namespace teesim::env {

class PatientRotation {
public:
    // `window` patients active at a time (0, or at least ids.size(): all, no rotation);
    // `seed` fixes the order. Throws teesim::Error for no patients or a negative window.
    PatientRotation(std::vector<std::string> ids, int window, uint64_t seed);

    bool rotates() const { return m_window < int(m_order.size()); }
    int window() const { return m_window; }
    // The active patients at rotation `index` (>= 0), in the shuffled order.
    std::vector<std::string> active(int64_t index) const;
    // The patient that joins the window at rotation index + 1 (the one to build ahead).
    const std::string& entering(int64_t index) const;

private:
    std::vector<std::string> m_order;
    int m_window = 0;
};

} // namespace teesim::env
