#include "eval/guidance_forecast.h"

#include "probe/kinematics.h"

#include <algorithm>
#include <cmath>

#include <opencv2/core.hpp>

namespace teesim::eval {

cv::Mat trainerObservation(const env::PatientContext& ctx, const probe::ProbeState& s, int side) {
    return ctx.simulator->renderBmode(ctx.kinematics->forward(s).plane, side, side, 0);
}

bool GuidanceForecast::covers(const probe::ProbeState& s) const { return std::find(path.begin(), path.end(), s) != path.end(); }

double imageMatch(const cv::Mat& a, const cv::Mat& b) {
    cv::Mat fa, fb;
    a.convertTo(fa, CV_64F);
    b.convertTo(fb, CV_64F);
    cv::Scalar ma, sa, mb, sb;
    cv::meanStdDev(fa, ma, sa);
    cv::meanStdDev(fb, mb, sb);
    if (sa[0] <= 0 || sb[0] <= 0) return 0;
    return cv::mean((fa - ma[0]).mul(fb - mb[0]))[0] / (sa[0] * sb[0]);
}

GuidanceForecast forecastGuidance(const env::PatientContext& ctx, const probe::ProbeState& start, const cv::Mat& goal,
                                  const ReadingFn& read, const probe::ActionScale& step, int side, const probe::ImagePlane* goalPlane,
                                  int steps) {
    GuidanceForecast f;
    probe::ProbeState s = ctx.limits.clamp(start);
    f.path.push_back(s);
    std::vector<double> motion;  // each suggestion's largest component
    auto overThresholds = [](const probe::PoseError& e) {
        return std::max(e.positionMm / probe::kReachedPositionMm, e.angleDeg / probe::kReachedAngleDeg);
    };
    if (goalPlane) f.reachesGoal = false;
    for (int i = 0;; ++i) {
        const cv::Mat obs = trainerObservation(ctx, s, side);
        const env::PolicyReading r = read(obs, goal);
        f.endScore = r.goalScore;
        f.endImageMatch = imageMatch(obs, goal);
        if (goalPlane) {
            const probe::PoseError e = probe::poseError(ctx.kinematics->forward(s).plane, *goalPlane);
            if (overThresholds(e) < overThresholds(f.closest)) f.closest = e;
            if (probe::reached(e)) {
                f.reachesGoal = true;  // the autopilot stops here
                break;
            }
        }
        if (i == steps) break;
        double largest = 0;
        for (double v : r.action) largest = std::max(largest, std::abs(v));
        motion.push_back(largest);
        const probe::ProbeState next = probe::applyAction(s, r.action, step, ctx.limits);
        if (next == s) break;  // the suggestion holds still (or pushes against a limit)
        f.path.push_back(next);
        s = next;
    }
    const size_t n = std::min<size_t>(motion.size(), kForecastSettleSteps);
    for (size_t k = motion.size() - n; k < motion.size(); ++k) f.endMotion += motion[k] / double(n);
    return f;
}

TrainerReading readAsTrainer(const env::PatientContext& ctx, const probe::ProbeState& s, const cv::Mat& goal, const ReadingFn& read,
                             const probe::ActionScale& step, int side, const probe::ImagePlane* goalPlane,
                             std::shared_ptr<const GuidanceForecast> last) {
    TrainerReading out{read(trainerObservation(ctx, s, side), goal), std::move(last)};
    if (!out.forecast || !out.forecast->covers(s))
        out.forecast = std::make_shared<const GuidanceForecast>(forecastGuidance(ctx, s, goal, read, step, side, goalPlane));
    out.forecast->fill(out.reading);
    return out;
}

} // namespace teesim::eval
