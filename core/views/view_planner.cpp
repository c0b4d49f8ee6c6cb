#include "views/view_planner.h"

#include "anatomy/tissue_table.h"
#include "common/error.h"

#include <algorithm>
#include <cmath>
#include <limits>

namespace teesim::views {

using anatomy::TissueTable;
using probe::ProbeState;

void PlannerConfig::validate() const {
    if (!(sectorAngleDeg > 10 && sectorAngleDeg <= 120)) throw Error("PlannerConfig: field 'sectorAngleDeg' must be in (10, 120]");
    if (!(depthMm >= 40 && depthMm <= 250)) throw Error("PlannerConfig: field 'depthMm' must be in [40, 250]");
    if (!(advanceWindowMm > 0)) throw Error("PlannerConfig: field 'advanceWindowMm' must be > 0");
    if (refineStarts < 1 || refineIterations < 0) throw Error("PlannerConfig: refinement counts must be positive");
}

Coverage sectorCoverage(const anatomy::LabelVolume& volume, const probe::ImagePlane& plane, double sectorAngleDeg,
                        double depthMm, double depthStepMm, double angleStepDeg) {
    Coverage c{};
    double total = 0;
    const double half = 0.5 * sectorAngleDeg;
    for (double r = 0.5 * depthStepMm; r < depthMm; r += depthStepMm)
        for (double a = -half + 0.5 * angleStepDeg; a < half; a += angleStepDeg) {
            const double th = degToRad(a);
            const Vec3 p = plane.worldOf(r * std::sin(th), r * std::cos(th));
            c[volume.atWorld(p)] += r;  // polar area element
            total += r;
        }
    for (auto& x : c) x /= total;
    return c;
}

uint8_t firstStructureOnCentralLine(const anatomy::LabelVolume& volume, const probe::ImagePlane& plane, double depthMm) {
    using namespace anatomy::labels;
    for (double d = 0; d < depthMm; d += 0.5) {
        const uint8_t l = volume.atWorld(plane.worldOf(0, d));
        if (l != kEsophagus && l != kSoftTissue && l != kHeartWall && l != kBackground) return l;
    }
    return 0;
}

Vec3 sectorCentreOf(const ViewDefinition& view, const anatomy::Landmarks& lm) {
    Vec3 sum = Vec3::Zero();
    for (const auto& name : view.sectorCentre) sum += lm.byName(name);
    return sum / double(view.sectorCentre.size());
}

const char* toString(PlanStatus s) {
    switch (s) {
    case PlanStatus::Ok: return "ok";
    case PlanStatus::Unreachable: return "unreachable";
    case PlanStatus::Unavailable: return "unavailable";
    }
    return "?";
}

namespace {

// Regulariser weights (per unit squared): a trainee changes depth, rotation and the omniplane
// before flexing the tip, and flexes sideways least of all.
constexpr double kDeltaAdvanceWeight = 0.01;     // per mm^2 of change from the neighbouring view
constexpr double kDeltaRotationWeight = 0.01;    // per deg^2
constexpr double kDeltaAnteflexWeight = 0.02;    // per deg^2
constexpr double kDeltaLateralWeight = 0.04;     // per deg^2
constexpr double kAnteflexWeight = 0.0005;       // per deg^2 of absolute flexion
constexpr double kLateralWeight = 0.004;         // per deg^2 of absolute lateral flexion
constexpr double kCoarseAdvanceStepMm = 4.0;
constexpr double kSectorSideMarginDeg = 10.0;    // landmarks kept this far inside the sector's edges
constexpr double kNearFieldMm = 15.0;            // ... and at least this deep
constexpr double kFarFieldMarginMm = 4.0;        // ... and this far above the image's bottom (the apex may sit low)
constexpr double kStructurePenalty = 40.0;       // cost of a required structure absent from the sector
constexpr double kStructureMargin = 1.5;         // asks for this multiple of min_fraction
constexpr size_t kRepairCandidates = 60;         // coarse candidates the structure search considers
constexpr double kCoarseDepthStepMm = 2.0;       // sampling of the structure search's coverage
constexpr double kCoarseAngleStepDeg = 2.0;
constexpr size_t kRepairStarts = 5;              // Nelder-Mead starts of the structure search

} // namespace

struct ViewPlanner::Resolved {
    std::vector<std::pair<Vec3, double>> inPlane;
    Vec3 centre = Vec3::Zero();
    bool hasNormal = false, hasAxis = false;
    Vec3 normal = Vec3::UnitZ(), axis = Vec3::UnitZ();
    std::vector<std::pair<Vec3, double>> away, level, near;
    std::vector<std::pair<probe::DofVector, bool>> refs;  // reference states (and whether from `from`)
};

ViewPlanner::ViewPlanner(const anatomy::Patient& patient, probe::KinematicsConfig kinematics, PlannerConfig config,
                         const ViewCatalogue& catalogue)
    : m_patient(patient), m_kinematics(patient.oesophagus(), kinematics), m_config(config), m_catalogue(catalogue) {
    m_config.validate();
}

double ViewPlanner::cost(const Resolved& r, const ProbeState& s) const {
    const probe::ProbePose pose = m_kinematics.forward(s);
    const probe::ImagePlane& pl = pose.plane;
    const double half = 0.5 * m_config.sectorAngleDeg;
    auto hinge = [](double x) { return x > 0 ? x * x : 0.0; };
    auto inSector = [&](const Vec3& p) {
        const Vec3 q = p - pl.originMm;
        const double x = q.dot(pl.lateral()), y = q.dot(pl.axial());
        const double th = radToDeg(std::atan2(x, y));
        return hinge(std::abs(th) - (half - kSectorSideMarginDeg)) + hinge(kNearFieldMm - y) + hinge(y - (m_config.depthMm - kFarFieldMarginMm));
    };
    double c = 0, wsum = 0;
    for (const auto& [p, w] : r.inPlane) {
        const double d = (p - pl.originMm).dot(pl.elevation());
        c += w * d * d;
        wsum += w;
    }
    c /= wsum;
    for (const auto& [p, w] : r.inPlane) c += inSector(p);
    {
        const Vec3 q = r.centre - pl.originMm;
        const double th = radToDeg(std::atan2(q.dot(pl.lateral()), q.dot(pl.axial())));
        c += (th / 10.0) * (th / 10.0) + inSector(r.centre);
    }
    if (r.hasNormal) {
        const double a = radToDeg(std::acos(std::clamp(std::abs(pl.elevation().dot(r.normal)), 0.0, 1.0)));
        c += (a / 2.0) * (a / 2.0);
    }
    if (r.hasAxis) {
        const double a = radToDeg(std::asin(std::clamp(std::abs(pl.elevation().dot(r.axis)), 0.0, 1.0)));
        c += (a / 2.0) * (a / 2.0);
    }
    for (const auto& [p, minMm] : r.away) c += hinge(minMm - std::abs((p - pl.originMm).dot(pl.elevation())));
    for (const auto& [p, maxMm] : r.level) c += hinge(std::abs(p.z() - pl.originMm.z()) - maxMm);
    for (const auto& [p, maxMm] : r.near) c += hinge((p - pl.originMm).norm() - maxMm);
    c += kAnteflexWeight * s.anteflexDeg * s.anteflexDeg + kLateralWeight * s.lateralFlexDeg * s.lateralFlexDeg;
    for (const auto& [ref, isFrom] : r.refs) {
        if (!isFrom) continue;
        const double da = s[0] - ref[0], dr = s[1] - ref[1], df = s[3] - ref[3], dl = s[4] - ref[4];
        c += kDeltaAdvanceWeight * da * da + kDeltaRotationWeight * dr * dr + kDeltaAnteflexWeight * df * df +
             kDeltaLateralWeight * dl * dl;
    }
    return c;
}

ViewPlanner::Resolved ViewPlanner::resolve(const ViewDefinition& view) const {
    const auto& lm = m_patient.landmarks();
    Resolved r;
    for (const auto& [name, w] : view.inPlane) r.inPlane.push_back({lm.byName(name), w});
    r.centre = sectorCentreOf(view, lm);
    if ((r.hasNormal = !view.normalAlong.empty())) r.normal = lm.byName(view.normalAlong).normalized();
    if ((r.hasAxis = !view.inPlaneAxis.empty())) r.axis = lm.byName(view.inPlaneAxis).normalized();
    for (const auto& [name, mm] : view.away) r.away.push_back({lm.byName(name), mm});
    for (const auto& [name, mm] : view.level) r.level.push_back({lm.byName(name), mm});
    for (const auto& [name, mm] : view.near) r.near.push_back({lm.byName(name), mm});
    for (const auto& c : view.relativeTo) r.refs.push_back({plan(c.viewId).state.toArray(), c.viewId == view.from});
    return r;
}

double ViewPlanner::cost(const ViewDefinition& view, const ProbeState& s) const { return cost(resolve(view), s); }

std::string ViewPlanner::unavailableReason(const ViewDefinition& view) const {
    const auto& tissues = TissueTable::defaultTable();
    std::string why;
    auto add = [&](const std::string& s) { why += (why.empty() ? "" : "; ") + s; };
    for (const auto& name : view.mustShow) {
        const std::string standIn = m_catalogue.standInFor(name);
        const bool labelled = m_patient.hasStructure(uint8_t(tissues.idOf(name))) ||
                              (!standIn.empty() && m_patient.hasStructure(uint8_t(tissues.idOf(standIn))));
        if (!labelled) add("no " + name + " label");
    }
    for (const auto& name : view.requiresLabels)
        if (!m_patient.hasStructure(uint8_t(tissues.idOf(name)))) add("no " + name + " label (the probe cannot get there)");
    for (const auto& name : view.landmarks())
        if (!m_patient.landmarks().has(name)) add("no " + name + " landmark");
    for (const auto& c : view.relativeTo) {
        const PlannedView ref = plan(c.viewId);
        if (!ref.available()) add("starts from " + c.viewId + ", which is unavailable");
    }
    return why;
}

probe::ProbeLimits ViewPlanner::searchBox(const ViewDefinition& view, std::string& conflict) const {
    probe::ProbeLimits box = m_kinematics.limits();
    box.omniplaneMinDeg = view.omniplaneMinDeg;
    box.omniplaneMaxDeg = view.omniplaneMaxDeg;
    auto lo = box.lower(), hi = box.upper();
    auto intersect = [&](int d, double a, double b) {
        lo[size_t(d)] = std::max(lo[size_t(d)], a);
        hi[size_t(d)] = std::min(hi[size_t(d)], b);
    };
    for (int d = 0; d < ProbeState::kDof; ++d)
        if (const auto& r = view.bounds.range[size_t(d)]) intersect(d, (*r)[0], (*r)[1]);
    bool advanceSet = view.bounds.range[0].has_value();
    for (const auto& c : view.relativeTo) {
        const auto ref = plan(c.viewId).state.toArray();
        for (int d = 0; d < ProbeState::kDof; ++d)
            if (const auto& r = c.deltas.range[size_t(d)]) {
                intersect(d, ref[size_t(d)] + (*r)[0], ref[size_t(d)] + (*r)[1]);
                advanceSet |= d == 0;
            }
    }
    if (!advanceSet) {
        // A starting view: the advance where the tip is level with the view's centre landmark.
        const auto& cl = m_patient.oesophagus();
        const double targetZ = sectorCentreOf(view, m_patient.landmarks()).z();
        const double tip = m_kinematics.config().tipLengthMm;
        double a0 = hi[0], a1 = lo[0];
        for (double adv = lo[0]; adv <= hi[0]; adv += 1.0)
            if (std::abs(cl.pointAt(adv + tip).z() - targetZ) <= m_config.advanceWindowMm) {
                a0 = std::min(a0, adv);
                a1 = std::max(a1, adv);
            }
        if (a0 <= a1) intersect(0, a0, a1);
        else conflict = "no probe position reaches the level of " + view.name;
    }
    for (int d = 0; d < ProbeState::kDof; ++d)
        if (lo[size_t(d)] > hi[size_t(d)]) {
            if (conflict.empty())
                conflict = std::string("the manoeuvre takes the ") + probe::dofNames()[size_t(d)] + " outside the probe's range";
            hi[size_t(d)] = lo[size_t(d)] = std::clamp(lo[size_t(d)], box.lower()[size_t(d)], box.upper()[size_t(d)]);
        }
    box.advanceMinMm = lo[0], box.advanceMaxMm = hi[0];
    box.rotationMinDeg = lo[1], box.rotationMaxDeg = hi[1];
    box.anteflexMinDeg = lo[3], box.anteflexMaxDeg = hi[3];
    box.lateralFlexMinDeg = lo[4], box.lateralFlexMaxDeg = hi[4];
    return box;
}

namespace {

using V = probe::DofVector;

// Nelder-Mead minimisation of f from `start` with initial simplex steps `step`.
template <class F>
ProbeState nelderMead(F&& f, const ProbeState& start, const V& step, int iterations, double& fBest) {
    std::vector<V> simplex(ProbeState::kDof + 1, start.toArray());
    for (int i = 0; i < ProbeState::kDof; ++i) simplex[i + 1][i] += step[i];
    std::vector<double> fv(simplex.size());
    for (size_t i = 0; i < simplex.size(); ++i) fv[i] = f(simplex[i]);
    for (int it = 0; it < iterations; ++it) {
        std::vector<size_t> order(simplex.size());
        for (size_t i = 0; i < order.size(); ++i) order[i] = i;
        std::sort(order.begin(), order.end(), [&](size_t a, size_t b) { return fv[a] < fv[b]; });
        const size_t worst = order.back();
        V centroid{};
        for (size_t i = 0; i + 1 < order.size(); ++i)
            for (int d = 0; d < ProbeState::kDof; ++d) centroid[d] += simplex[order[i]][d] / ProbeState::kDof;
        auto lerp = [&](double t) {
            V x;
            for (int d = 0; d < ProbeState::kDof; ++d) x[d] = centroid[d] + t * (simplex[worst][d] - centroid[d]);
            return x;
        };
        const V xr = lerp(-1.0);
        const double fr = f(xr);
        if (fr < fv[order[0]]) {
            const V xe = lerp(-2.0);
            const double fe = f(xe);
            if (fe < fr) simplex[worst] = xe, fv[worst] = fe;
            else simplex[worst] = xr, fv[worst] = fr;
        } else if (fr < fv[order[order.size() - 2]]) {
            simplex[worst] = xr, fv[worst] = fr;
        } else {
            const V xc = lerp(0.5);
            const double fc = f(xc);
            if (fc < fv[worst]) {
                simplex[worst] = xc, fv[worst] = fc;
            } else {
                const V& b = simplex[order[0]];
                for (size_t i = 1; i < order.size(); ++i) {
                    V& x = simplex[order[i]];
                    for (int d = 0; d < ProbeState::kDof; ++d) x[d] = b[d] + 0.5 * (x[d] - b[d]);
                    fv[order[i]] = f(x);
                }
            }
        }
    }
    const size_t bi = size_t(std::min_element(fv.begin(), fv.end()) - fv.begin());
    fBest = fv[bi];
    return ProbeState::fromArray(simplex[bi]);
}

} // namespace

ProbeState ViewPlanner::search(const Resolved& r, const probe::ProbeLimits& box, double& bestCost,
                               std::vector<ProbeState>* coarseBest) const {
    // Coarse grid over the box.
    struct Candidate {
        double cost;
        ProbeState s;
    };
    const auto lo = box.lower(), hi = box.upper();
    auto grid = [&](int d, double step, int maxCount) {
        const double width = hi[size_t(d)] - lo[size_t(d)];
        const int n = std::clamp(int(std::floor(width / step)) + 1, 1, maxCount);
        std::vector<double> v;
        for (int i = 0; i < n; ++i) v.push_back(n == 1 ? 0.5 * (lo[size_t(d)] + hi[size_t(d)]) : lo[size_t(d)] + width * i / (n - 1));
        return v;
    };
    std::vector<Candidate> cands;
    for (double adv : grid(0, kCoarseAdvanceStepMm, 31))
        for (double rot : grid(1, 10.0, 13))
            for (double omni : grid(2, 5.0, 9))
                for (double ante : grid(3, 15.0, 7))
                    for (double lat : grid(4, 10.0, 3)) {
                        const ProbeState s{adv, rot, omni, ante, lat};
                        cands.push_back({cost(r, s), s});
                    }
    std::sort(cands.begin(), cands.end(), [](const Candidate& a, const Candidate& b) { return a.cost < b.cost; });
    if (coarseBest)
        for (size_t i = 0; i < std::min(cands.size(), kRepairCandidates); ++i) coarseBest->push_back(cands[i].s);

    // Nelder-Mead from the best few distinct candidates, clamped to the box.
    const V step = {4.0, 6.0, 4.0, 6.0, 6.0};
    auto f = [&](const V& x) { return cost(r, box.clamp(ProbeState::fromArray(x))); };
    std::vector<ProbeState> starts;
    for (const auto& c : cands) {
        bool distinct = true;
        for (const auto& s : starts)
            if (std::abs(s.advanceMm - c.s.advanceMm) < 10 && std::abs(s.rotationDeg - c.s.rotationDeg) < 20) distinct = false;
        if (distinct) starts.push_back(c.s);
        if (int(starts.size()) >= m_config.refineStarts) break;
    }
    Candidate best{cands.front().cost, cands.front().s};
    for (const ProbeState& start : starts) {
        double fBest = 0;
        const ProbeState s = nelderMead(f, start, step, m_config.refineIterations, fBest);
        if (fBest < best.cost) best = {fBest, box.clamp(s)};
    }
    bestCost = best.cost;
    return best.s;
}

void ViewPlanner::assess(const ViewDefinition& view, PlannedView& out) const {
    const auto& lm = m_patient.landmarks();
    double c = 0, wsum = 0;
    for (const auto& [name, w] : view.inPlane) {
        const double d = (lm.byName(name) - out.plane.originMm).dot(out.plane.elevation());
        c += w * d * d;
        wsum += w;
    }
    out.residualMm = std::sqrt(c / wsum);
    if (!view.normalAlong.empty())
        out.normalResidualDeg =
            radToDeg(std::acos(std::clamp(std::abs(out.plane.elevation().dot(lm.byName(view.normalAlong).normalized())), 0.0, 1.0)));
    out.coverage = sectorCoverage(m_patient.labels(), out.plane, m_config.sectorAngleDeg, m_config.depthMm);
    const auto& tissues = TissueTable::defaultTable();
    for (const auto& name : view.mustShow)
        if (!m_patient.hasStructure(uint8_t(tissues.idOf(name)))) out.unlabelled.push_back(name);
    out.missing = missingStructures(view, out.coverage);
    for (const auto& name : view.mustNotShow) {
        const int id = tissues.idOf(name);
        if (out.coverage[size_t(id)] > view.maxFraction) out.unexpected.push_back(name);
    }
    out.topStructure = firstStructureOnCentralLine(m_patient.labels(), out.plane, m_config.depthMm);
    if (!out.showsRequired() && out.status == PlanStatus::Ok) {
        out.status = PlanStatus::Unreachable;
        std::string why;
        for (const auto& m : out.missing) why += (why.empty() ? "" : ", ") + m;
        if (!why.empty()) why = "does not show " + why;
        for (const auto& m : out.unexpected) why += (why.empty() ? "" : "; ") + ("shows " + m);
        out.reason = why + " within the manoeuvre's range";
    }
}

std::vector<std::string> ViewPlanner::missingStructures(const ViewDefinition& view, const Coverage& coverage) const {
    const auto& tissues = TissueTable::defaultTable();
    std::vector<std::string> missing;
    for (const auto& name : view.mustShow) {
        int id = tissues.idOf(name);
        if (!m_patient.hasStructure(uint8_t(id))) id = tissues.idOf(m_catalogue.standInFor(name));  // e.g. the LAA inside the LA label
        if (coverage[size_t(id)] < view.minFractionOf(name)) missing.push_back(name);
    }
    return missing;
}

PlannedView ViewPlanner::planUncached(const ViewDefinition& view) const {
    PlannedView out;
    out.viewId = view.id;
    out.reason = unavailableReason(view);
    if (!out.reason.empty()) {
        out.status = PlanStatus::Unavailable;
        return out;
    }
    std::string conflict;
    const probe::ProbeLimits box = searchBox(view, conflict);
    std::vector<ProbeState> coarseBest;
    out.state = search(resolve(view), box, out.cost, &coarseBest);
    out.plane = m_kinematics.forward(out.state).plane;
    if (!conflict.empty()) {
        out.status = PlanStatus::Unreachable;
        out.reason = conflict;
    }
    assess(view, out);
    if (out.status == PlanStatus::Unreachable && conflict.empty()) repair(view, box, coarseBest, out);
    return out;
}

void ViewPlanner::repair(const ViewDefinition& view, const probe::ProbeLimits& box, const std::vector<ProbeState>& coarseBest,
                         PlannedView& out) const {
    // The landmark optimum misses a required structure: search on from it with a term that
    // asks for the view's structures in the sector (and keeps excluded ones out).
    const auto& tissues = TissueTable::defaultTable();
    std::vector<std::pair<int, double>> shown;  // label, least share
    std::vector<int> excluded;
    for (const auto& name : view.mustShow) {
        const int id = tissues.idOf(name);
        shown.push_back({m_patient.hasStructure(uint8_t(id)) ? id : tissues.idOf(m_catalogue.standInFor(name)), view.minFractionOf(name)});
    }
    for (const auto& name : view.mustNotShow) excluded.push_back(tissues.idOf(name));
    const Resolved r = resolve(view);
    auto f = [&](const V& x) {
        const ProbeState s = box.clamp(ProbeState::fromArray(x));
        const Coverage cov = sectorCoverage(m_patient.labels(), m_kinematics.forward(s).plane, m_config.sectorAngleDeg, m_config.depthMm,
                                            kCoarseDepthStepMm, kCoarseAngleStepDeg);
        double penalty = 0;
        for (const auto& [id, least] : shown) penalty += kStructurePenalty * std::max(0.0, 1.0 - cov[size_t(id)] / (kStructureMargin * least));
        for (int id : excluded) penalty += kStructurePenalty * std::max(0.0, cov[size_t(id)] / (view.maxFraction / kStructureMargin) - 1.0);
        return cost(r, s) + penalty;
    };
    // From the landmark optimum and the best coarse candidates under the structure term.
    std::vector<std::pair<double, ProbeState>> starts = {{f(out.state.toArray()), out.state}};
    for (const ProbeState& c : coarseBest) starts.push_back({f(c.toArray()), c});
    std::sort(starts.begin(), starts.end(), [](const auto& a, const auto& b) { return a.first < b.first; });
    const V step = {6.0, 10.0, 8.0, 8.0, 6.0};
    double best = std::numeric_limits<double>::max();
    ProbeState s = out.state;
    for (size_t i = 0; i < std::min(starts.size(), kRepairStarts); ++i) {
        double fBest = 0;
        const ProbeState x = box.clamp(nelderMead(f, starts[i].second, step, m_config.refineIterations, fBest));
        if (fBest < best) best = fBest, s = x;
    }
    PlannedView again;
    again.viewId = view.id;
    again.state = s;
    again.cost = cost(r, s);
    again.plane = m_kinematics.forward(s).plane;
    assess(view, again);
    if (again.ok()) out = again;
}

PlannedView ViewPlanner::plan(const ViewDefinition& view) const {
    std::lock_guard<std::recursive_mutex> lock(m_mutex);
    const auto it = m_planned.find(view.id);
    if (it != m_planned.end()) return it->second;
    PlannedView pv = planUncached(view);
    m_planned[view.id] = pv;
    return pv;
}

std::vector<PlannedView> ViewPlanner::planAll() const {
    std::vector<PlannedView> out;
    for (const auto& v : m_catalogue.views()) out.push_back(plan(v));
    return out;
}

} // namespace teesim::views
