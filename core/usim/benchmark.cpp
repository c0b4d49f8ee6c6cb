#include "usim/benchmark.h"

#include "common/error.h"

#include <chrono>
#include <cmath>

namespace teesim::usim {

namespace {

// Mean seconds per render at one size.
double timeRenders(const Simulator& sim, const std::vector<probe::ImagePlane>& planes, int size, double seconds) {
    using Clock = std::chrono::steady_clock;
    volatile int sink = 0;  // keeps the renders observable
    sink = sink + sim.render(planes.front(), size, size, 0).bmode.at<uint8_t>(size / 2, size / 2);
    const auto start = Clock::now();
    const auto budget = std::chrono::duration<double>(seconds);
    long count = 0;
    std::chrono::duration<double> elapsed{0};
    do {
        const auto& plane = planes[static_cast<size_t>(count) % planes.size()];
        const UltrasoundImage img = sim.render(plane, size, size, static_cast<uint64_t>(count));
        sink = sink + img.bmode.at<uint8_t>(size / 2, size / 2);
        ++count;
        elapsed = Clock::now() - start;
    } while (elapsed < budget);
    return elapsed.count() / static_cast<double>(count);
}

} // namespace

SimBenchFigures benchmarkSimulator(const Simulator& sim, const std::vector<probe::ImagePlane>& planes,
                                   double secondsPerSize) {
    if (planes.empty()) throw Error("benchmarkSimulator: no image planes given");
    if (!(secondsPerSize > 0.0 && std::isfinite(secondsPerSize)))
        throw Error("benchmarkSimulator: secondsPerSize must be positive");
    SimBenchFigures f;
    const double s128 = timeRenders(sim, planes, 128, secondsPerSize);
    const double s512 = timeRenders(sim, planes, 512, secondsPerSize);
    f.imagesPerSec128 = 1.0 / s128;
    f.framesPerSec512 = 1.0 / s512;
    f.msPer128 = 1000.0 * s128;
    f.msPer512 = 1000.0 * s512;
    f.triangles = static_cast<int>(sim.patient().triangleCount());
    return f;
}

} // namespace teesim::usim
