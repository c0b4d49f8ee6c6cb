#pragma once
// Finds each standard view's probe state for a patient: a coarse search over the 5 DOF
// (omniplane restricted to the view's guideline range) followed by Nelder-Mead refinement of
// a landmark cost, all within the kinematic limits.

#include "anatomy/patient.h"
#include "probe/kinematics.h"
#include "views/view_catalogue.h"

#include <array>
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

// Share of the sector's area covered by each label (index = label ID).
using Coverage = std::array<double, 256>;
Coverage sectorCoverage(const anatomy::LabelVolume& volume, const probe::ImagePlane& plane, double sectorAngleDeg,
                        double depthMm);
// The first heart structure (not oesophagus, soft tissue or wall) along the central scan line; 0 if none.
uint8_t firstStructureOnCentralLine(const anatomy::LabelVolume& volume, const probe::ImagePlane& plane, double depthMm);

// The point a view keeps near the central scan line (mean of its sector_centre landmarks).
Vec3 sectorCentreOf(const ViewDefinition& view, const anatomy::Landmarks& lm);

struct PlannedView {
    std::string viewId;
    probe::ProbeState state;
    probe::ImagePlane plane;
    double residualMm = 0;         // weighted RMS distance of the in-plane landmarks to the plane
    double normalResidualDeg = 0;  // angle between the plane normal and the view's axis (short-axis views)
    double cost = 0;
    Coverage coverage{};
    std::vector<std::string> missing;     // required structures below min_fraction
    std::vector<std::string> unexpected;  // excluded structures above max_fraction
    std::vector<std::string> unlabelled;  // required structures this patient has no label for
    uint8_t topStructure = 0;
    bool showsRequired() const { return missing.empty() && unexpected.empty(); }
};

class ViewPlanner {
public:
    ViewPlanner(const anatomy::Patient& patient, probe::KinematicsConfig kinematics = {}, PlannerConfig config = {});

    PlannedView plan(const ViewDefinition& view) const;
    std::vector<PlannedView> planAll(const ViewCatalogue& catalogue = ViewCatalogue::defaultCatalogue()) const;
    // The landmark cost of a state for a view (mm^2; lower is better).
    double cost(const ViewDefinition& view, const probe::ProbeState& s) const;
    const probe::Kinematics& kinematics() const { return m_kinematics; }

private:
    const anatomy::Patient& m_patient;
    probe::Kinematics m_kinematics;
    PlannerConfig m_config;
};

} // namespace teesim::views
