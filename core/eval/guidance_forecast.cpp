#include "eval/guidance_forecast.h"

#include "probe/kinematics.h"

#include <algorithm>

namespace teesim::eval {

cv::Mat trainerObservation(const env::PatientContext& ctx, const probe::ProbeState& s, int side) {
    return ctx.simulator->renderBmode(ctx.kinematics->forward(s).plane, side, side, 0);
}

bool GuidanceForecast::covers(const probe::ProbeState& s) const { return std::find(path.begin(), path.end(), s) != path.end(); }

GuidanceForecast forecastGuidance(const env::PatientContext& ctx, const probe::ProbeState& start, const cv::Mat& goal,
                                  const ReadingFn& read, const probe::ActionScale& step, int side, int steps) {
    GuidanceForecast f;
    probe::ProbeState s = ctx.limits.clamp(start);
    f.path.push_back(s);
    for (int i = 0;; ++i) {
        const env::PolicyReading r = read(trainerObservation(ctx, s, side), goal);
        f.endScore = r.goalScore;
        if (i == steps) break;
        const probe::ProbeState next = probe::applyAction(s, r.action, step, ctx.limits);
        if (next == s) break;  // the suggestion holds still (or pushes against a limit)
        f.path.push_back(next);
        s = next;
    }
    return f;
}

} // namespace teesim::eval
