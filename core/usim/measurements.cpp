#include "usim/measurements.h"

#include "common/error.h"

#include <algorithm>
#include <cmath>
#include <numbers>
#include <string>

namespace teesim::usim::measure {

namespace {
constexpr double kMm3PerMl = 1000.0;
constexpr double kParallelEps = 1e-12;  // an edge this parallel to a disc's line does not cross it
} // namespace

double outlineAreaMm2(const std::vector<PlanePoint>& outline) {
    if (outline.size() < 3) return 0;
    double twice = 0;  // the shoelace formula
    for (size_t i = 0; i < outline.size(); ++i) {
        const PlanePoint& a = outline[i];
        const PlanePoint& b = outline[(i + 1) % outline.size()];
        twice += a.x() * b.y() - b.x() * a.y();
    }
    return 0.5 * std::abs(twice);
}

LongAxis tracedLongAxis(const std::vector<PlanePoint>& trace) {
    if (trace.size() < 3) throw Error("a cavity's trace needs at least 3 points, from one annulus hinge round to the other");
    LongAxis axis;
    axis.baseMm = 0.5 * (trace.front() + trace.back());
    double farthest = -1;
    for (const PlanePoint& p : trace)
        if (const double d = (p - axis.baseMm).norm(); d > farthest) farthest = d, axis.apexMm = p;
    return axis;
}

// The length of the outline's inside along the line through `at` in direction `dir` (unit): the
// crossings of the outline's edges sorted along the line, summed in pairs (inside, outside, ...).
static double insideLengthMm(const std::vector<PlanePoint>& outline, const PlanePoint& at, const PlanePoint& dir) {
    const PlanePoint normal(-dir.y(), dir.x());
    std::vector<double> crossings;
    for (size_t i = 0; i < outline.size(); ++i) {
        const PlanePoint& a = outline[i];
        const PlanePoint& b = outline[(i + 1) % outline.size()];
        const double sa = (a - at).dot(normal), sb = (b - at).dot(normal);
        if ((sa > 0) == (sb > 0) || std::abs(sa - sb) < kParallelEps) continue;  // both on one side
        const PlanePoint hit = a + (sa / (sa - sb)) * (b - a);
        crossings.push_back((hit - at).dot(dir));
    }
    std::sort(crossings.begin(), crossings.end());
    double length = 0;
    for (size_t i = 0; i + 1 < crossings.size(); i += 2) length += crossings[i + 1] - crossings[i];
    return length;
}

DiscProfile discProfile(const std::vector<PlanePoint>& outline, const LongAxis& axis, int discs) {
    if (discs < 1) throw Error("the method of discs needs at least one disc, not " + std::to_string(discs));
    DiscProfile profile;
    profile.lengthMm = axis.lengthMm();
    if (outline.size() < 3 || profile.lengthMm <= 0) return profile;
    const PlanePoint along = (axis.apexMm - axis.baseMm) / profile.lengthMm;
    const PlanePoint across(-along.y(), along.x());
    for (int i = 0; i < discs; ++i) {
        const PlanePoint middle = axis.baseMm + ((i + 0.5) * profile.lengthMm / discs) * along;
        profile.diametersMm.push_back(insideLengthMm(outline, middle, across));
    }
    return profile;
}

double singlePlaneVolumeMl(const DiscProfile& plane) { return biplaneVolumeMl(plane, plane); }

double biplaneVolumeMl(const DiscProfile& a, const DiscProfile& b) {
    if (a.diametersMm.empty() || b.diametersMm.empty()) throw Error("a volume by the method of discs needs a traced cavity in each plane");
    if (a.diametersMm.size() != b.diametersMm.size())
        throw Error("the two planes' disc counts differ (" + std::to_string(a.diametersMm.size()) + " and " +
                    std::to_string(b.diametersMm.size()) + ")");
    const double heightMm = std::max(a.lengthMm, b.lengthMm) / double(a.diametersMm.size());
    double sum = 0;
    for (size_t i = 0; i < a.diametersMm.size(); ++i) sum += a.diametersMm[i] * b.diametersMm[i];
    return std::numbers::pi / 4 * sum * heightMm / kMm3PerMl;
}

double ejectionFractionPercent(double endDiastolicMl, double endSystolicMl) {
    if (!(endDiastolicMl > 0)) throw Error("the ejection fraction needs an end-diastolic volume above 0 ml");
    return 100.0 * (endDiastolicMl - endSystolicMl) / endDiastolicMl;
}

} // namespace teesim::usim::measure
