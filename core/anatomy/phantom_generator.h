#pragma once
// Procedural patients: an anatomically plausible thorax label map built from analytic
// shapes (ellipsoids, tapered tubes, valve sheets) whose sizes and relations vary per seed
// within adult normal ranges (DESIGN.md section 3). Same seed, same patient, bit for bit.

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

// The sampled anatomical parameters of one phantom (for tests and the model card).
struct PhantomParameters {
    double lvCavityRadiusMm = 0, lvLengthMm = 0, lvWallMm = 0;
    double laRadiiMm[3] = {0, 0, 0};
    double heartAzimuthDeg = 0, heartElevationDeg = 0, heartTwistDeg = 0;
    double aorticAnnulusRadiusMm = 0, aorticSinusRadiusMm = 0, ascendingAortaRadiusMm = 0,
           descendingAortaRadiusMm = 0;
    double mitralRadiusMm = 0, tricuspidRadiusMm = 0;
    double laaLengthMm = 0, laaBendDeg = 0, laaBaseRadiusMm = 0;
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
