#pragma once
// The beating heart's motion (docs/ARCHITECTURE.md §3): a smooth displacement field from the
// end-diastolic (ED) label map of a patient to any phase φ of its cardiac cycle, driven by the
// cycle's curves (CardiacCycle) and the chamber geometry measured on the ED map.
//
// The model, in the LV's frame (the long axis from the mitral centre to the apex, h the height
// above the apex, r the distance from the axis):
//  - The LV shortens towards its apex, which stays still: h' = l h with l = (L - MAPSE(φ)) / L,
//    so the mitral annulus descends by mitralAnnulusMm(φ). Its cavity scales in cross-section,
//    r' = c r inside the endocardial radius r_e(h) measured on the map, and the myocardium is
//    incompressible: r'^2 = c^2 r_e^2 + (r^2 - r_e^2) / l (a wall ring keeps its area times
//    its height), so it thickens as the cavity empties. c's mean is set so that the cavity's
//    volume follows lvVolume(φ), calibrated once on the ED map (the Jacobian of the field summed
//    over the cavity's voxels at end-systole, then one step on the warped label map); c varies
//    with height by a bump (0 at the apex and the base, largest half-way, its mean over the
//    cavity zero so the volume stays) weighted so that the wall thickens at mid-ventricle by
//    the set wallThickening at end-systole.
//  - The right heart descends towards the RV's apex by tricuspidAnnulusMm(φ) (TAPSE); above the
//    atrioventricular plane the descent fades to nothing at the atria's far walls, which
//    stretches the atria as the base descends. The RV's free wall also moves towards the LV's
//    epicardium (the gap between them scales), and each atrium scales about its centroid (the
//    lever capped at 1.5 times its equivalent sphere's radius), calibrated so that their volumes
//    follow rvVolume / laVolume / raVolume (an RV too small to eject the LV's stroke volume
//    ejects at most kMaxRvEjection of its own, and the RA's excursion shrinks with it).
//  - The fields are blended with smooth weights (1 inside a chamber, falling off across its
//    wall): the LV's own field alone inside its myocardium, the others outside it. The sum falls
//    smoothly to zero outside the pericardial region, and is exactly zero near the oesophagus,
//    the spine and the aorta away from its root (the descending aorta does not move).
//  - The valves: the mitral and tricuspid leaflets swing about their annulus from the ED
//    map's open funnel to a closed, shallow cone over isovolumic contraction (the first heart
//    sound; the cycle's mitralOpening closes them just before the R wave, but φ = 0 must be the
//    ED map) and open again with mitralOpening in E and A; the aortic cusps swing up towards
//    the root's wall with aorticOpening in ejection. The valves' swing lives in labelsAt only:
//    displace moves the valves' meshes with the surrounding field.
//  - Where the field folds (its Jacobian not positive: under 0.15 % of the moving region in
//    systole on the cohort's first 16 phantoms, in the fat and lung around the atria, and
//    almost never inside the chambers and the LV's myocardium) the backward warp takes the
//    nearest answer it finds.
//
// How a renderer uses it: build one HeartMotion per patient (it measures the map; about a
// second), then per displayed frame take `frame(phase)` once and
//  - move mesh vertices and speckle scatterers (anchored in ED patient space) by
//    Frame::displace — the forward map ED -> φ;
//  - take label images (the medium between interfaces) from labelsAt(phase), the backward warp
//    of the ED map, which changes only inside movingBox() (about a quarter of a second per phase
//    on one core for a default phantom: a renderer computes a cycle's frames once and keeps them).
// Everything is const, deterministic (same map, landmarks, parameters and phase give the same
// output bit for bit) and thread-safe; φ = 0 is the identity exactly and φ -> 1 returns to it.

#include "anatomy/cardiac_cycle.h"
#include "anatomy/label_volume.h"
#include "anatomy/landmarks.h"

#include <array>
#include <memory>
#include <string>

namespace teesim::anatomy {

class Patient;
struct HeartGeometry;     // what construction measures (heart_motion_geometry.h)
struct HeartCalibration;  // the chambers' drives, calibrated on the ED map

class HeartMotion {
public:
    // Why an ED label map cannot beat (a missing chamber, named), or empty when it can: a map
    // without the LV, its myocardium, the RV, the LA or the RA (an import of part of the heart)
    // stays static, and the trainer says so.
    static std::string refusal(const LabelVolume& ed, const Landmarks& landmarks);

    // Measures the ED map and calibrates the chambers' volumes; throws teesim::Error with
    // refusal()'s reason for a heart that cannot beat.
    HeartMotion(const LabelVolume& ed, const Landmarks& landmarks, const CardiacParameters& parameters);
    HeartMotion(const Patient& patient, const CardiacParameters& parameters);
    ~HeartMotion();
    HeartMotion(HeartMotion&&) noexcept;
    HeartMotion& operator=(HeartMotion&&) noexcept;

    const CardiacCycle& cycle() const { return m_cycle; }

    // The field at one phase (its drives evaluated once): cheap to make, valid while the
    // HeartMotion lives.
    class Frame {
    public:
        double phase() const { return m_phase; }
        // The point at φ of a point of the ED map (identity outside the pericardial region).
        Vec3 displace(const Vec3& edPointMm) const;
        // The ED point that moves to a point at φ (the inverse, by fixed-point / Newton
        // iteration; within 0.02 mm).
        Vec3 edPointOf(const Vec3& pointMm) const;
        // Where the motion may be non-zero: a cheap, exact test (false -> displace is the identity).
        bool moves(const Vec3& pointMm) const;

        // The inverse from a first guess (the backward warp starts from a neighbour's answer).
        Vec3 invertNear(const Vec3& pointMm, Vec3 guessMm) const;
        // The determinant of the forward map's Jacobian at an ED point (finite differences).
        double jacobian(const Vec3& edPointMm) const;

    private:
        friend class HeartMotion;
        const HeartGeometry* m_g = nullptr;
        double m_phase = 0;
        bool m_atRest = true;
        double m_mapseMm = 0, m_tapseMm = 0, m_l = 1, m_c = 1, m_c2 = 1, m_shape = 0;
        double m_sRv = 1, m_sLa = 1, m_sRa = 1;
    };
    Frame frame(double phase) const;

    Vec3 displace(const Vec3& edPointMm, double phase) const { return frame(phase).displace(edPointMm); }

    // The label map at φ (the ED map's grid): backward warping inside movingBox(), each voxel
    // taking the ED label nearest to the point that moves onto it; the ED map elsewhere.
    LabelVolume labelsAt(double phase) const;

    // Voxel index box (inclusive) of the ED map outside which labelsAt never changes a voxel.
    struct Box {
        Vec3i lo{0, 0, 0}, hi{-1, -1, -1};
    };
    Box movingBox() const;

    // End-diastolic volumes measured on the map (mL) and the calibration's result: each
    // chamber's relative volume at end-systole as the field gives it (the Jacobian summed over
    // the chamber's voxels) next to its target.
    struct Measured {
        double lvMl = 0, rvMl = 0, laMl = 0, raMl = 0, myocardiumMl = 0;
        double lvEsTarget = 0, lvEsField = 0, rvEsTarget = 0, rvEsField = 0;
        double laEsTarget = 0, laEsField = 0, raEsTarget = 0, raEsField = 0;
    };
    const Measured& measured() const;
    // The chambers' target volumes at φ over their ED volumes (CardiacCycle's curves with this
    // patient's ED ratios).
    double lvTarget(double phase) const;
    double rvTarget(double phase) const;
    double laTarget(double phase) const;
    double raTarget(double phase) const;

private:
    Frame frameWith(double phase, const HeartCalibration& calibration) const;
    std::array<double, 4> fieldVolumes(const Frame& f) const;
    double diastolicPhaseAt(double contraction) const;
    void calibrate();
    CardiacCycle m_cycle;
    std::unique_ptr<HeartGeometry> m_g;  // holds a copy of the ED map
};

}  // namespace teesim::anatomy
