#include "views/view_planner.h"

#include "anatomy/tissue_table.h"
#include "common/error.h"

#include <algorithm>
#include <cmath>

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
                        double depthMm) {
    Coverage c{};
    double total = 0;
    const double half = 0.5 * sectorAngleDeg;
    for (double r = 0.5; r < depthMm; r += 1.0)
        for (double a = -half + 0.5; a < half; a += 1.0) {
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

ViewPlanner::ViewPlanner(const anatomy::Patient& patient, probe::KinematicsConfig kinematics, PlannerConfig config)
    : m_patient(patient), m_kinematics(patient.oesophagus(), kinematics), m_config(config) {
    m_config.validate();
}

double ViewPlanner::cost(const ViewDefinition& view, const ProbeState& s) const {
    const probe::ProbePose pose = m_kinematics.forward(s);
    const probe::ImagePlane& pl = pose.plane;
    const auto& lm = m_patient.landmarks();
    const double half = 0.5 * m_config.sectorAngleDeg;
    auto hinge = [](double x) { return x > 0 ? x * x : 0.0; };
    auto inSector = [&](const Vec3& p) {
        const Vec3 q = p - pl.originMm;
        const double x = q.dot(pl.lateral()), y = q.dot(pl.axial());
        const double th = radToDeg(std::atan2(x, y));
        return hinge(std::abs(th) - (half - 10.0)) + hinge(15.0 - y) + hinge(y - (m_config.depthMm - 10.0));
    };
    double c = 0, wsum = 0;
    for (const auto& [name, w] : view.inPlane) {
        const Vec3 p = lm.byName(name);
        const double d = (p - pl.originMm).dot(pl.elevation());
        c += w * d * d;
        wsum += w;
    }
    c /= wsum;
    for (const auto& [name, w] : view.inPlane) c += inSector(lm.byName(name));
    {
        const Vec3 centre = sectorCentreOf(view, lm);
        const Vec3 q = centre - pl.originMm;
        const double th = radToDeg(std::atan2(q.dot(pl.lateral()), q.dot(pl.axial())));
        c += (th / 10.0) * (th / 10.0) + inSector(centre);
    }
    if (!view.normalAlong.empty()) {
        const double cosA = std::clamp(std::abs(pl.elevation().dot(lm.byName(view.normalAlong).normalized())), 0.0, 1.0);
        const double a = radToDeg(std::acos(cosA));
        c += (a / 2.0) * (a / 2.0);
    }
    for (const auto& [name, minMm] : view.away) {
        const double d = std::abs((lm.byName(name) - pl.originMm).dot(pl.elevation()));
        c += hinge(minMm - d);
    }
    for (const auto& [name, maxMm] : view.level) c += hinge(std::abs(lm.byName(name).z() - pl.originMm.z()) - maxMm);
    for (const auto& [name, maxMm] : view.near) c += hinge((lm.byName(name) - pl.originMm).norm() - maxMm);
    // Sonographers flex sideways least of all: lateral flexion costs the most.
    c += 0.002 * s.anteflexDeg * s.anteflexDeg + 0.008 * s.lateralFlexDeg * s.lateralFlexDeg + 0.001 * s.rotationDeg * s.rotationDeg;
    return c;
}

PlannedView ViewPlanner::plan(const ViewDefinition& view) const {
    probe::ProbeLimits limits = m_kinematics.limits();
    limits.omniplaneMinDeg = view.omniplaneMinDeg;
    limits.omniplaneMaxDeg = view.omniplaneMaxDeg;
    const auto& cl = m_patient.oesophagus();
    const double targetZ = sectorCentreOf(view, m_patient.landmarks()).z();
    const double tip = m_kinematics.config().tipLengthMm;

    // Coarse search.
    struct Candidate {
        double cost;
        ProbeState s;
    };
    std::vector<Candidate> cands;
    for (double adv = limits.advanceMinMm; adv <= limits.advanceMaxMm; adv += 4.0) {
        if (std::abs(cl.pointAt(adv + tip).z() - targetZ) > m_config.advanceWindowMm) continue;
        for (double rot = -60; rot <= 60; rot += 10)
            for (double omni = view.omniplaneMinDeg; omni <= view.omniplaneMaxDeg + 1e-9; omni += 5)
                for (double ante = -45; ante <= 45; ante += 15)
                    for (double lat = -15; lat <= 15; lat += 15) {
                        const ProbeState s{adv, rot, omni, ante, lat};
                        cands.push_back({cost(view, s), s});
                    }
    }
    if (cands.empty()) throw Error(m_patient.id() + ": no probe position reaches the level of " + view.name);
    std::sort(cands.begin(), cands.end(), [](const Candidate& a, const Candidate& b) { return a.cost < b.cost; });

    // Nelder-Mead from the best few distinct candidates.
    using V = std::array<double, ProbeState::kDof>;
    const V step = {4.0, 6.0, 4.0, 6.0, 6.0};
    auto f = [&](const V& x) { return cost(view, limits.clamp(ProbeState::fromArray(x))); };
    Candidate best = cands.front();
    std::vector<ProbeState> starts;
    for (const auto& c : cands) {
        bool distinct = true;
        for (const auto& s : starts)
            if (std::abs(s.advanceMm - c.s.advanceMm) < 10 && std::abs(s.rotationDeg - c.s.rotationDeg) < 20) distinct = false;
        if (distinct) starts.push_back(c.s);
        if (int(starts.size()) >= m_config.refineStarts) break;
    }
    for (const ProbeState& start : starts) {
        std::vector<V> simplex(ProbeState::kDof + 1, start.toArray());
        for (int i = 0; i < ProbeState::kDof; ++i) simplex[i + 1][i] += step[i];
        std::vector<double> fv(simplex.size());
        for (size_t i = 0; i < simplex.size(); ++i) fv[i] = f(simplex[i]);
        for (int it = 0; it < m_config.refineIterations; ++it) {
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
        if (fv[bi] < best.cost) best = {fv[bi], limits.clamp(ProbeState::fromArray(simplex[bi]))};
    }

    PlannedView out;
    out.viewId = view.id;
    out.state = best.s;
    out.cost = best.cost;
    out.plane = m_kinematics.forward(best.s).plane;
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
    for (const auto& name : view.mustShow) {
        const int id = tissues.idOf(name);
        if (!m_patient.hasStructure(uint8_t(id))) out.unlabelled.push_back(name);
        else if (out.coverage[id] < view.minFraction) out.missing.push_back(name);
    }
    for (const auto& name : view.mustNotShow) {
        const int id = tissues.idOf(name);
        if (out.coverage[id] > view.maxFraction) out.unexpected.push_back(name);
    }
    out.topStructure = firstStructureOnCentralLine(m_patient.labels(), out.plane, m_config.depthMm);
    return out;
}

std::vector<PlannedView> ViewPlanner::planAll(const ViewCatalogue& catalogue) const {
    std::vector<PlannedView> out;
    for (const auto& v : catalogue.views()) out.push_back(plan(v));
    return out;
}

} // namespace teesim::views
