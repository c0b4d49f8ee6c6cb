#pragma once
// Single-thread throughput of the simulator (the CLI prints it; tests never assert speed).

#include "usim/simulator.h"

#include <vector>

namespace teesim::usim {

struct SimBenchFigures {
    double imagesPerSec128 = 0.0;  // render() calls per second at 128x128
    double framesPerSec512 = 0.0;  // render() calls per second at 512x512
    double msPer128 = 0.0;         // mean wall time of one 128x128 render, ms
    double msPer512 = 0.0;         // mean wall time of one 512x512 render, ms
    int triangles = 0;             // triangles in the patient's scene
    // What the figures above are computed from: the timed renders per size (the warm-up
    // render not counted) and the wall time they took, s.
    long renders128 = 0, renders512 = 0;
    double seconds128 = 0.0, seconds512 = 0.0;
};

// Renders on the calling thread only, cycling through `planes`, for about secondsPerSize
// per size (after one untimed warm-up render per size). Throws teesim::Error on no planes or
// a non-positive duration.
SimBenchFigures benchmarkSimulator(const Simulator& sim, const std::vector<probe::ImagePlane>& planes,
                                   double secondsPerSize);

} // namespace teesim::usim
