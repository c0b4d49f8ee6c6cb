#pragma once
#include "probe/probe_state.h"
// Whether the guidance keeps reversing: the suggested move along a degree of freedom flips
// direction again and again while the trainee follows it (the policy oscillates around
// something it cannot resolve). The trainer then says the policy is unsure instead of
// drawing confident arrows.

#include <array>
#include <deque>

namespace teesim::curriculum {

// Recent guidance updates looked at, and the reversals among them that make it "reversing".
inline constexpr int kReversalWindow = 8;
inline constexpr int kReversalsUnsure = 3;
// Components smaller than this are "no move" (neither direction).
inline constexpr double kReversalMinAction = 0.2;

class GuidanceStability {
public:
    // A new suggestion (action units, [-1, 1] per DOF).
    void add(const probe::DofVector& action);
    // Forgets the history (a new goal, patient or guidance source).
    void reset() { m_history.clear(); }
    // Reversals in the window: consecutive suggestions whose strongest component is on the
    // same DOF with opposite signs (both at least kReversalMinAction).
    int reversals() const;
    bool reversing() const { return reversals() >= kReversalsUnsure; }

private:
    std::deque<probe::DofVector> m_history;
};

} // namespace teesim::curriculum
