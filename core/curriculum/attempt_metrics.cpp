#include "curriculum/attempt_metrics.h"

#include "common/error.h"

#include <algorithm>
#include <cmath>
#include <cstdio>

namespace teesim::curriculum {

namespace {

bool isInput(const TrajectorySample& s) { return s.inputDof >= 0; }

int countMovements(const std::vector<TrajectorySample>& samples) {
    int movements = 0;
    int lastDof = -1;
    double lastT = -1e9;
    for (const auto& s : samples) {
        if (!isInput(s)) continue;
        if (s.inputDof != lastDof || s.tS - lastT >= kMovementGapS) ++movements;
        lastDof = s.inputDof;
        lastT = s.tS;
    }
    return movements;
}

double idleSeconds(const std::vector<TrajectorySample>& samples, double endS) {
    double idle = 0, last = 0;
    auto pause = [&](double until) {
        if (until - last > kIdleGapS) idle += until - last;
    };
    for (const auto& s : samples) {
        if (!isInput(s)) continue;
        pause(s.tS);
        last = s.tS;
    }
    pause(endS);
    return idle;
}

int countPeakMovements(const std::vector<TrajectorySample>& samples, double endS) {
    if (samples.empty()) return 0;
    const double dt = 1.0 / kTrajectorySampleHz;
    const int intervals = int(std::ceil(endS * kTrajectorySampleHz - 1e-9));
    size_t next = 0;
    // The tip at grid time t: the last sample at or before t (the first sample before any).
    auto tipAt = [&](double t) {
        while (next + 1 < samples.size() && samples[next + 1].tS <= t + 1e-9) ++next;
        return samples[next].tipMm;
    };
    int peaks = 0;
    bool inPeak = false;
    Vec3 previous = tipAt(0);
    for (int k = 1; k <= intervals; ++k) {
        const Vec3 tip = tipAt(std::min(k * dt, endS));
        const bool fast = (tip - previous).norm() / dt > kPeakSpeedMmPerS;
        if (fast && !inPeak) ++peaks;
        inPeak = fast;
        previous = tip;
    }
    return peaks;
}

std::string fixed1(double v) {
    char b[32];
    std::snprintf(b, sizeof b, "%.1f", v);
    return b;
}

std::string number(double v) {
    char b[32];
    std::snprintf(b, sizeof b, "%g", v);
    return b;
}

} // namespace

KinematicMetrics kinematicMetrics(const std::vector<TrajectorySample>& samples, double endS) {
    KinematicMetrics m;
    m.seconds = endS;
    for (size_t i = 1; i < samples.size(); ++i) m.pathMm += (samples[i].tipMm - samples[i - 1].tipMm).norm();
    m.movements = countMovements(samples);
    m.peakMovements = countPeakMovements(samples, endS);
    m.idleS = idleSeconds(samples, endS);
    return m;
}

const char* toString(AttemptEnd e) {
    switch (e) {
    case AttemptEnd::Submitted: return "submitted";
    case AttemptEnd::Reached: return "reached";
    case AttemptEnd::TimedOut: return "timed_out";
    case AttemptEnd::Abandoned: return "abandoned";
    }
    return "?";
}

AttemptEnd parseAttemptEnd(const std::string& s) {
    for (AttemptEnd e : {AttemptEnd::Submitted, AttemptEnd::Reached, AttemptEnd::TimedOut, AttemptEnd::Abandoned})
        if (s == toString(e)) return e;
    throw Error("unknown attempt end '" + s + "' (expected submitted, reached, timed_out or abandoned)");
}

AttemptScore scoreAttempt(const CurriculumTask& task, const KinematicMetrics& metrics, const probe::PoseError& finalError,
                          AttemptEnd end) {
    AttemptScore s;
    s.metrics = metrics;
    s.finalError = finalError;
    s.end = end;
    std::string why;
    auto add = [&](const std::string& reason) { why += (why.empty() ? "" : "; ") + reason; };
    if (end == AttemptEnd::TimedOut || metrics.seconds > task.timeLimitS) add("time limit of " + number(task.timeLimitS) + " s reached");
    if (end == AttemptEnd::Abandoned) add("abandoned");
    if (finalError.positionMm > task.pass.positionMm)
        add("position " + fixed1(finalError.positionMm) + " mm > " + number(task.pass.positionMm) + " mm");
    if (finalError.angleDeg > task.pass.angleDeg) add("angle " + fixed1(finalError.angleDeg) + "° > " + number(task.pass.angleDeg) + "°");
    s.passed = why.empty();
    s.verdict = s.passed ? "passed" : why;
    return s;
}

bool betterScore(const AttemptScore& a, const AttemptScore& b) {
    if (a.passed != b.passed) return a.passed;
    return a.finalError.positionMm + a.finalError.angleDeg < b.finalError.positionMm + b.finalError.angleDeg;
}

} // namespace teesim::curriculum
