#pragma once
// Measurements in the image plane, as an echo machine's measurement package makes them
// (docs/ARCHITECTURE.md §4): the area of a traced outline, and the ventricle's volume by the
// method of discs (modified Simpson's rule) from one plane or from two orthogonal planes
// (biplane), with the ejection fraction from the end-diastolic and end-systolic volumes.
// Points are in-plane millimetres (x lateral, y depth), as the calipers hold them.

#include <Eigen/Core>

#include <vector>

namespace teesim::usim::measure {

using PlanePoint = Eigen::Vector2d;

inline constexpr int kSimpsonDiscs = 20;  // the guidelines' disc count (ASE/EACVI chamber quantification)

// The area enclosed by an outline (closed from its last point back to its first), mm²;
// zero below three points.
double outlineAreaMm2(const std::vector<PlanePoint>& outline);

// The ventricle's long axis in one plane: from the middle of its annulus to its apex.
struct LongAxis {
    PlanePoint baseMm{0, 0}, apexMm{0, 0};
    double lengthMm() const { return (apexMm - baseMm).norm(); }
};

// A cavity traced as a machine asks for it: from one annulus hinge point around the cavity to the
// other, so that the closing segment is the annulus. The long axis runs from the annulus's middle
// to the outline's point farthest from it. Throws teesim::Error below three points.
LongAxis tracedLongAxis(const std::vector<PlanePoint>& trace);

// The discs of one plane: `discs` equal slices of the long axis, each disc's diameter the length of
// the outline's inside along the line through the slice's middle, perpendicular to the axis.
struct DiscProfile {
    double lengthMm = 0;
    std::vector<double> diametersMm;
};
DiscProfile discProfile(const std::vector<PlanePoint>& outline, const LongAxis& axis, int discs = kSimpsonDiscs);

// Volumes, ml: one plane's discs taken as circles (π/4 · d² · h), or two orthogonal planes' as
// ellipses (π/4 · a · b · h, h the longer axis over the disc count). Throws teesim::Error when
// the two profiles' disc counts differ or a profile is empty.
double singlePlaneVolumeMl(const DiscProfile& plane);
double biplaneVolumeMl(const DiscProfile& a, const DiscProfile& b);

// The ejection fraction, percent: (EDV − ESV) / EDV. Throws teesim::Error for EDV ≤ 0.
double ejectionFractionPercent(double endDiastolicMl, double endSystolicMl);

} // namespace teesim::usim::measure
