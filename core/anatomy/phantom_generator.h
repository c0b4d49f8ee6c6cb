#pragma once
// Procedural patients: an anatomically plausible thorax label map built from analytic
// shapes (ellipsoids, tapered tubes, valve sheets) whose sizes and relations vary per seed
// within adult normal ranges (docs/ARCHITECTURE.md §3). Same seed, same patient, bit for bit.

#include "anatomy/label_volume.h"
#include "anatomy/landmarks.h"

#include <cstdint>
#include <string>

namespace teesim::anatomy {

struct PhantomConfig {
    double spacingMm = 1.5;          // isotropic voxel size
    bool labelAppendage = false;     // LAA as its own label (else it is part of the LA label)
    void validate() const;
};

// The version of the procedural anatomy. Models record it; a model trained on another
// version sees different patients (the trainer and `eval` warn).
//  1: the heart beside the oesophagus, no abdomen (releases before the view library).
//  2: the oesophagus directly behind the LA, the heart's long axis pointing away from the
//     mid-oesophageal probe, stomach, liver, diaphragm, aortic arch and venae cavae placed
//     for the 22-view library.
//  3: the heart beats (anatomy::HeartMotion over the cardiac cycle); version 2's anatomy is
//     its end-diastole, and a still patient's images are version 2's.
inline constexpr int kAnatomyVersion = 3;

// The sampled anatomical parameters of one phantom (for tests and the model card).
struct PhantomParameters {
    double lvCavityRadiusMm = 0, lvLengthMm = 0, lvWallMm = 0;
    double laRadiiMm[3] = {0, 0, 0};
    double heartAzimuthDeg = 0, heartElevationDeg = 0, heartTwistDeg = 0;
    double oesophagusTiltDeg = 0;    // at the LA's level: + = running posteriorly as it descends
    double aorticAnnulusRadiusMm = 0, aorticSinusRadiusMm = 0, ascendingAortaRadiusMm = 0,
           descendingAortaRadiusMm = 0;
    double mitralRadiusMm = 0, tricuspidRadiusMm = 0;
    double laaLengthMm = 0, laaBendDeg = 0, laaBaseRadiusMm = 0;
    double archHeightMm = 0;         // arch apex above the mid-oesophageal reference level
    double stomachRadiusMm = 0;
    double diaphragmTopMm = 0;       // height of the dome under the heart
};

struct Phantom {
    LabelVolume volume;
    Landmarks landmarks;       // exact, from the construction
    PhantomParameters parameters;
};

class PhantomGenerator {
public:
    explicit PhantomGenerator(uint64_t seed, PhantomConfig config = {});
    Phantom generate() const;

private:
    uint64_t m_seed;
    PhantomConfig m_config;
};

} // namespace teesim::anatomy
