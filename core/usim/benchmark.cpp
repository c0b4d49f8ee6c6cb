#include "usim/benchmark.h"

#include "common/error.h"

#include <chrono>
#include <cmath>

namespace teesim::usim {

namespace {

// Timed renders at one size and the wall time they took.
struct Timed {
    long renders = 0;
    double seconds = 0.0;
};

Timed timeRenders(const Simulator& sim, const std::vector<probe::ImagePlane>& planes, int size, double seconds) {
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
    return {count, elapsed.count()};
}

} // namespace

SimBenchFigures benchmarkSimulator(const Simulator& sim, const std::vector<probe::ImagePlane>& planes,
                                   double secondsPerSize) {
    if (planes.empty()) throw Error("benchmarkSimulator: no image planes given");
    if (!(secondsPerSize > 0.0 && std::isfinite(secondsPerSize)))
        throw Error("benchmarkSimulator: secondsPerSize must be positive");
    SimBenchFigures f;
    const Timed t128 = timeRenders(sim, planes, 128, secondsPerSize);
    const Timed t512 = timeRenders(sim, planes, 512, secondsPerSize);
    f.renders128 = t128.renders;
    f.renders512 = t512.renders;
    f.seconds128 = t128.seconds;
    f.seconds512 = t512.seconds;
    f.imagesPerSec128 = double(t128.renders) / t128.seconds;
    f.framesPerSec512 = double(t512.renders) / t512.seconds;
    f.msPer128 = 1000.0 * t128.seconds / double(t128.renders);
    f.msPer512 = 1000.0 * t512.seconds / double(t512.renders);
    f.triangles = static_cast<int>(sim.patient().triangleCount());
    return f;
}

} // namespace teesim::usim
