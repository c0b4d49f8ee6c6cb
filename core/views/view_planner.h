#pragma once
// Finds each standard view's probe state for a patient: a coarse search over the 5 DOF
// followed by Nelder-Mead refinement of a landmark cost, inside the box the view allows: its
// guideline omniplane range, its absolute bounds and its manoeuvre's deltas from the
// neighbouring views' planned states (views are planned after the views they start from).
// A view whose required structures do not appear is reported unreachable; one the patient
// lacks labels or landmarks for is reported unavailable, naming what is missing.

#include "anatomy/patient.h"
#include "probe/kinematics.h"
#include "views/view_catalogue.h"

#include <array>
#include <map>
#include <mutex>
#include <string>
#include <vector>

namespace teesim::views {

struct PlannerConfig {
    double sectorAngleDeg = 90.0;   // sector used for the in-sector terms and coverage
    double depthMm = 140.0;         // imaging depth
    double advanceWindowMm = 70.0;  // search the advance where the tip is within this height of the view's centre landmark
    int refineStarts = 4;           // Nelder-Mead starts from the best coarse candidates
    int refineIterations = 300;     // Nelder-Mead iterations per start
    void validate() const;
};

// Share of the sector's area covered by each label (index = label ID), sampled on a polar grid
// (by default every 1 mm of depth and 1 deg of angle).
using Coverage = std::array<double, 256>;
Coverage sectorCoverage(const anatomy::LabelVolume& volume, const probe::ImagePlane& plane, double sectorAngleDeg,
                        double depthMm, double depthStepMm = 1.0, double angleStepDeg = 1.0);
// The first heart structure (not oesophagus, soft tissue or wall) along the central scan line; 0 if none.
uint8_t firstStructureOnCentralLine(const anatomy::LabelVolume& volume, const probe::ImagePlane& plane, double depthMm);

// The point a view keeps near the central scan line (mean of its sector_centre landmarks).
Vec3 sectorCentreOf(const ViewDefinition& view, const anatomy::Landmarks& lm);

enum class PlanStatus { Ok, Unreachable, Unavailable };
const char* toString(PlanStatus s);  // "ok", "unreachable", "unavailable"

struct PlannedView {
    std::string viewId;
    PlanStatus status = PlanStatus::Ok;
    std::string reason;            // why a view is unreachable or unavailable ("" when ok)
    probe::ProbeState state;       // meaningless when unavailable
    probe::ImagePlane plane;
    double residualMm = 0;         // weighted RMS distance of the in-plane landmarks to the plane
    double normalResidualDeg = 0;  // angle between the plane normal and the view's axis (short-axis views)
    double cost = 0;
    Coverage coverage{};
    std::vector<std::string> missing;     // required structures below min_fraction
    std::vector<std::string> unexpected;  // excluded structures above max_fraction
    std::vector<std::string> unlabelled;  // required structures this patient has no label (nor stand-in) for
    uint8_t topStructure = 0;
    bool showsRequired() const { return missing.empty() && unexpected.empty(); }
    bool available() const { return status != PlanStatus::Unavailable; }
    bool ok() const { return status == PlanStatus::Ok; }
};

class ViewPlanner {
public:
    ViewPlanner(const anatomy::Patient& patient, probe::KinematicsConfig kinematics = {}, PlannerConfig config = {},
                const ViewCatalogue& catalogue = ViewCatalogue::defaultCatalogue());

    // Plans the view (and, first, the views its manoeuvre starts from); results are kept, so
    // each view is planned once per planner. Thread-safe.
    PlannedView plan(const ViewDefinition& view) const;
    PlannedView plan(const std::string& viewId) const { return plan(m_catalogue.find(viewId)); }
    // Every view of the catalogue, in its order.
    std::vector<PlannedView> planAll() const;
    // The view's required structures (this patient's stand-ins where it has no label of their
    // own) covering less than min_fraction of a sector: its plan's, or one at another cardiac
    // phase (sectorCoverage of the label map at that phase over the same plane).
    std::vector<std::string> missingStructures(const ViewDefinition& view, const Coverage& coverage) const;
    // The landmark cost of a state for a view (mm^2; lower is better), given the states of
    // the views it starts from (planned first).
    double cost(const ViewDefinition& view, const probe::ProbeState& s) const;
    const probe::Kinematics& kinematics() const { return m_kinematics; }
    const ViewCatalogue& catalogue() const { return m_catalogue; }

    struct Resolved;  // a view's landmarks and reference states, looked up once

private:
    PlannedView planUncached(const ViewDefinition& view) const;
    std::string unavailableReason(const ViewDefinition& view) const;
    Resolved resolve(const ViewDefinition& view) const;
    probe::ProbeLimits searchBox(const ViewDefinition& view, std::string& conflict) const;
    double cost(const Resolved& r, const probe::ProbeState& s) const;
    probe::ProbeState search(const Resolved& r, const probe::ProbeLimits& box, double& bestCost,
                             std::vector<probe::ProbeState>* coarseBest = nullptr) const;
    void assess(const ViewDefinition& view, PlannedView& out) const;
    void repair(const ViewDefinition& view, const probe::ProbeLimits& box, const std::vector<probe::ProbeState>& coarseBest,
                PlannedView& out) const;

    const anatomy::Patient& m_patient;
    probe::Kinematics m_kinematics;
    PlannerConfig m_config;
    const ViewCatalogue& m_catalogue;
    mutable std::recursive_mutex m_mutex;
    mutable std::map<std::string, PlannedView> m_planned;
};

} // namespace teesim::views
