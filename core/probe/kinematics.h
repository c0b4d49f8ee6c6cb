#pragma once
// Forward kinematics of the TEE probe inside a patient's oesophagus.
//
// The shaft follows the centreline to arc length advanceMm (the base of the flexible tip),
// rotated about the centreline by rotationDeg; the tip bends as a constant-curvature arc
// of length tipLengthMm by the anteflex / lateral angles; the transducer sits at the end
// of the arc on the anterior face. A tip that would leave the lumen is pushed back inside
// the oesophageal wall (it presses on the wall; its orientation is kept).

#include "anatomy/centreline.h"
#include "common/geometry.h"
#include "probe/probe_state.h"

#include <vector>

namespace teesim::probe {

// The image plane: worldFromImage rotation columns = image lateral (screen right),
// image axial (beam, screen down), elevation (lateral x axial).
struct ImagePlane {
    Vec3 originMm{0, 0, 0};   // transducer centre (sector apex)
    Mat3 rotation = Mat3::Identity();
    Vec3 lateral() const { return rotation.col(0); }
    Vec3 axial() const { return rotation.col(1); }
    Vec3 elevation() const { return rotation.col(2); }
    // World point of in-plane coordinates (x lateral, y depth), mm.
    Vec3 worldOf(double xMm, double depthMm) const { return originMm + xMm * lateral() + depthMm * axial(); }
};

struct KinematicsConfig {
    double tipLengthMm = 30.0;        // length of the flexible tip segment
    double probeRadiusMm = 5.0;       // shaft radius (the transducer centre stays this far inside the wall)
    double wallAllowanceMm = 3.0;     // how far the wall may be pushed outward by the tip
    int shaftSamples = 24;            // polyline points for drawing the shaft
    void validate() const;
};

struct ProbePose {
    ImagePlane plane;                 // the scan plane
    Isometry3 worldFromTip;           // tip frame: x = tip left, y = transducer face, z = tip direction
    Vec3 shaftBaseMm{0, 0, 0};        // start of the flexible segment
    std::vector<Vec3> shaftMm;        // shaft + tip polyline for display (superior -> tip)
    bool pressedOnWall = false;       // the tip was pushed back inside the wall
};

class Kinematics {
public:
    Kinematics(const anatomy::Centreline& centreline, KinematicsConfig config = {});

    ProbePose forward(const ProbeState& s) const;
    // The limits for this centreline: advance range keeps the whole tip on the centreline.
    ProbeLimits limits() const;
    const KinematicsConfig& config() const { return m_config; }
    // Largest allowed distance of the transducer centre from the centreline.
    double maxRadialOffsetMm() const;

private:
    const anatomy::Centreline* m_centreline;
    KinematicsConfig m_config;
};

// Pose errors as the seed paper reports them.
struct PoseError {
    double positionMm = 0.0;  // distance between transducer centres
    double angleDeg = 0.0;    // geodesic angle between image-plane orientations
};
PoseError poseError(const ImagePlane& a, const ImagePlane& b);

// A goal counts as reached within these (the seed paper's success thresholds): the one source
// for the environment, the evaluation, the trainer window and the curricula's default pass marks.
inline constexpr double kReachedPositionMm = 5.0;
inline constexpr double kReachedAngleDeg = 10.0;
inline bool reached(const PoseError& e) { return e.positionMm <= kReachedPositionMm && e.angleDeg <= kReachedAngleDeg; }

} // namespace teesim::probe
