// tee-cli bench: simulation and learner speed figures.

#include "commands.h"

#include "cli_args.h"
#include "cli_common.h"
#include "cli_settings.h"
#include "common/error.h"
#include "anatomy/cohort.h"
#include "anatomy/nifti_io.h"
#include "anatomy/segmentation_export.h"
#include "anatomy/segmentation_import.h"
#include "anatomy/tissue_table.h"
#include "rl/agent.h"
#include "rl/crl_agent.h"
#include "rl/train_bench.h"
#include "usim/beating_heart.h"
#include "usim/benchmark.h"
#include "usim/image_io.h"
#include "usim/simulator.h"
#include "views/view_planner.h"
#include "env/vector_env.h"
#include "probe/kinematics.h"
#include "common/rng.h"
#include "probe/probe_state.h"

#include <algorithm>
#include <cerrno>
#include <chrono>
#include <csignal>
#include <cstdio>
#include <cstring>
#include <functional>
#include <iostream>
#include <map>
#include <mutex>
#include <optional>
#include <sstream>
#include <unistd.h>

namespace teesim::app {

const char* const kBenchUsage =
    "usage: tee-cli bench [--cohort NAME] [--patient ID] [--seconds S] [--polar-grid matched|fixed128] [--learner [--preset NAME] [--encoder E] [--threads N] [--profile [--updates N]] [--reference]] [--env] [--train [--patients N] [--updates-per-step X]] [--cine [--keyframes K]]\n"
    "\n"
    "Measures single-thread simulation speed at 128x128 and 512x512 over the standard views,\n"
    "and the patient's generation time and size; --polar-grid fixed128 renders on the earlier\n"
    "releases' fixed grid (at least 128 lines x 128 samples) for a comparison on the same machine.\n"
    "Every mode prints the OpenMP wait policy it runs with. --learner measures CRL learner updates per\n"
    "second instead (batch 256, the given preset, N torch threads), with the FLOPs of one update,\n"
    "the GFLOP/s achieved and this machine's GEMM peak on the encoder's largest product (the\n"
    "roofline); --profile prints a per-op table of where an update's time goes; --reference\n"
    "also times the previous implementation of the critic pass first. --env measures\n"
    "environment steps per second on one and on two threads. --train runs real training for\n"
    "--seconds [120] (crl-ba, 8 environments, 0.1 updates per step) and prints the environment\n"
    "steps and updates per second of its learning phase. --cine also builds the patient's beating heart\n"
    "(K keyframes [8]: time, memory) and measures the images/s at several phases beside the static figure.\n";


namespace {

// Resident set size of this process, MB (from /proc/self/statm).
double residentMb() {
    long pages = 0, resident = 0;
    if (FILE* f = std::fopen("/proc/self/statm", "r")) {
        if (std::fscanf(f, "%ld %ld", &pages, &resident) != 2) resident = 0;
        std::fclose(f);
    }
    return resident * double(sysconf(_SC_PAGESIZE)) / 1e6;
}


// tee-cli bench --train: real training (rl::trainBenchConfig, its patients, updates per step
// and learner threads from the options) for --seconds (default 120); prints the environment
// steps and updates per second of the learning phase (rl::benchmarkTraining).
int benchTraining(const app::Args& args) {
    const double seconds = args.getDouble("seconds", 120.0);
    if (!(seconds > 0 && seconds <= 3600)) throw UsageError("--seconds must be in (0, 3600]");
    // bench's own options, not train's declared flags: its --patients (2..653, default 8) and
    // --threads (the learner's) mean other things than train's.
    rl::TrainConfig c = rl::trainBenchConfig();
    c.maxPatients = int(args.getInt("patients", c.maxPatients, 2, 653));
    c.updatesPerStep = args.getDouble("updates-per-step", c.updatesPerStep);
    c.learnerThreads = int(args.getInt("threads", c.learnerThreads, 1, 64));
    const auto f = rl::benchmarkTraining(c, seconds, [] { return g_stop != 0; });
    if (!f) throw Error("bench --train: the run did not reach its learning phase; give more --seconds");
    std::printf("training crl-ba, %d environments on %d patients, %d environment thread(s), %d learner thread(s), %.2f updates/step:\n",
                c.numEnvs, c.maxPatients, c.threads, c.learnerThreads, c.updatesPerStep);
    std::printf("  %.1f environment steps/s, %.2f updates/s over %.0f s of learning (%.0f s in all, warm-up %lld random steps)\n",
                f->envStepsPerSec, f->updatesPerSec, f->learningSeconds, f->totalSeconds, (long long)c.learningStarts);
    return 0;
}

// tee-cli bench --cine: the beating heart's build time and memory, and its images/s at several
// phases of the cycle, in the same run as the static figure `still`.
void benchCine(const std::shared_ptr<const usim::Simulator>& sim, const anatomy::CardiacParameters& cardiac, int keyframes,
               const std::vector<probe::ImagePlane>& planes, double seconds, const usim::SimBenchFigures& still) {
    const double rssBefore = residentMb();
    const auto t0 = std::chrono::steady_clock::now();
    const usim::BeatingHeart heart(sim, cardiac, keyframes);
    const double buildS = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    std::printf("beating heart (%.0f bpm, EF %.0f %%): %d keyframes built in %.3f s (all threads); keyframes' data %.1f MB, resident growth "
                "%.1f MB\n",
                cardiac.heartRateBpm, 100 * cardiac.ejectionFraction, heart.keyframes(), buildS, heart.memoryBytes() / 1e6,
                residentMb() - rssBefore);
    const double es = heart.cycle().phaseAt(heart.cycle().timing().ejectionEndS);
    std::printf("  static (above): 128x128 %8.1f images/s, 512x512 %6.1f frames/s; each phase beside the static patient, the best "
                "of 5 alternating rounds of each (a shared machine drifts)\n",
                still.imagesPerSec128, still.framesPerSec512);
    // The machine is shared: each phase and the static patient alternate over kCineRounds short
    // rounds, and the best round of each is compared.
    constexpr int kCineRounds = 5;
    for (double phase : {0.1, 0.2, es, 0.55, 0.8, 0.95}) {
        usim::SimBenchFigures s, f;
        for (int r = 0; r < kCineRounds; ++r) {
            const usim::SimBenchFigures a = usim::benchmarkSimulator(heart.keyframe(0), planes, seconds / kCineRounds);
            const usim::SimBenchFigures b = usim::benchmarkSimulator(heart.at(phase), planes, seconds / kCineRounds);
            s.imagesPerSec128 = std::max(s.imagesPerSec128, a.imagesPerSec128), s.framesPerSec512 = std::max(s.framesPerSec512, a.framesPerSec512);
            f.imagesPerSec128 = std::max(f.imagesPerSec128, b.imagesPerSec128), f.framesPerSec512 = std::max(f.framesPerSec512, b.framesPerSec512);
        }
        std::printf("  phase %.3f (keyframe %.3f): 128x128 %7.1f images/s (static %7.1f: %3.0f %%), 512x512 %6.1f frames/s (static %6.1f: "
                    "%3.0f %%)\n",
                    phase, heart.keyframePhase(heart.keyframeAt(phase)), f.imagesPerSec128, s.imagesPerSec128,
                    100 * f.imagesPerSec128 / s.imagesPerSec128, f.framesPerSec512, s.framesPerSec512,
                    100 * f.framesPerSec512 / s.framesPerSec512);
    }
}

} // namespace

int cmdBench(const std::vector<std::string>& argv) {
    const app::Args args(argv, {"cohort", "patient", "seconds", "preset", "threads", "encoder", "updates", "patients", "updates-per-step", "polar-grid", "keyframes"},
                         {"help", "learner", "env", "profile", "reference", "train", "cine"});
    if (args.has("help")) {
        std::cout << kBenchUsage;
        return 0;
    }
    if (!args.positional().empty()) throw UsageError("unexpected argument '" + args.positional().front() + "'");
    const double seconds = args.getDouble("seconds", 3.0);
    if (!(seconds > 0 && seconds <= 600)) throw UsageError("--seconds must be in (0, 600]");
    usim::SimulatorConfig simConfig;  // the image benchmark's
    applyFlags(args, usim::SectorConfig::fields(), simConfig.sector);  // --polar-grid
    try {
        simConfig.validate();
    } catch (const Error& e) {
        throw UsageError(std::string("--polar-grid: ") + e.what());
    }
    std::printf("%s\n", ompWaitPolicyDescription().c_str());
    if (args.has("env")) {
        // Environment steps per second: 8 environments on 2 training patients, random actions,
        // 64x64 observations, after the patients are built (building is not timed).
        auto cohort = anatomy::Cohort::byName(args.get("cohort", "default"));
        const auto train = cohort->split(anatomy::Split::Train);
        const std::vector<std::string> ids = {train.at(0).id, train.at(1).id};
        auto bank = std::make_shared<const env::PatientBank>(cohort);
        for (const auto& id : ids) bank->get(id);
        for (int threads : {1, 2}) {
            env::VectorEnv venv(bank, ids, env::EnvConfig{}, 8, 1, threads);
            venv.resetAll();
            Rng rng(1);
            std::vector<probe::DofVector> acts(8);
            long steps = 0;
            const auto t0 = std::chrono::steady_clock::now();
            double elapsed = 0;
            while (elapsed < seconds) {
                for (auto& a : acts)
                    for (auto& x : a) x = rng.uniform(-1, 1);
                venv.stepAll(acts);
                steps += 8;
                elapsed = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
            }
            std::printf("environment, 8 envs, 64x64 observations, %d thread(s): %.0f steps/s\n", threads, steps / elapsed);
        }
        return 0;
    }
    if (args.has("train")) return benchTraining(args);
    if (args.has("learner")) {
        rl::AgentConfig cfg = rl::AgentConfig::fromPreset(args.get("preset", "crl-ba"));
        cfg.encoder = args.get("encoder", cfg.encoder);
        cfg.validate();
        const int threads = int(args.getInt("threads", 1, 1, 64));
        if (args.has("profile")) {
            std::fputs(rl::profileLearner(cfg, threads, int(args.getInt("updates", 10, 1, 1000))).c_str(), stdout);
            return 0;
        }
        if (args.has("reference")) {
            // The previous critic pass on the same settings first, for a comparison in one run.
            const rl::LearnerBenchFigures r = rl::benchmarkLearner(cfg, threads, seconds, true);
            std::printf("previous implementation: %.2f updates/s (%.0f ms/update over %d updates)\n", r.updatesPerSec,
                        1000.0 / r.updatesPerSec, r.updates);
        }
        const rl::LearnerBenchFigures f = rl::benchmarkLearner(cfg, threads, seconds);
        std::printf("learner %s, %s encoder, batch %d, %dx%d observations, K = %d, %d torch thread(s), %lld parameters:\n",
                    cfg.preset.c_str(), cfg.encoder.c_str(), cfg.batchSize, cfg.observationSize, cfg.observationSize, cfg.augmentations, threads,
                    (long long)f.parameters);
        std::printf("  %.2f updates/s (%.0f ms/update over %d updates)\n", f.updatesPerSec, 1000.0 / f.updatesPerSec, f.updates);
        if (f.flopsPerUpdate > 0) {
            std::printf("  %.2f GFLOP per update (forward + backward, from the layer shapes): %.1f GFLOP/s achieved\n",
                        f.flopsPerUpdate / 1e9, f.achievedGflops);
            std::printf("  GEMM peak %.1f GFLOP/s (torch::mm %s on %d thread(s)): %.0f %% of the roofline\n", f.gemmPeakGflops,
                        f.gemmShape.c_str(), threads, 100.0 * f.achievedGflops / std::max(f.gemmPeakGflops, 1e-9));
        }
        return 0;
    }
    auto cohort = anatomy::Cohort::byName(args.get("cohort", "default"));
    const std::string id = args.get("patient", cohort->defaultPatientId());

    anatomy::TissueTable::defaultTable();  // loaded before the baseline
    const double rssBefore = residentMb();
    const auto t0 = std::chrono::steady_clock::now();
    anatomy::Phantom ph = cohort->phantom(id);
    const auto t1 = std::chrono::steady_clock::now();
    auto patient = anatomy::Patient::fromLabelVolume(id, std::move(ph.volume), ph.landmarks);
    const auto t2 = std::chrono::steady_clock::now();
    const auto simPtr = std::make_shared<const usim::Simulator>(patient, simConfig);
    const usim::Simulator& sim = *simPtr;
    const auto t3 = std::chrono::steady_clock::now();
    const double rssPatient = residentMb() - rssBefore;

    const views::ViewPlanner planner(*patient);
    std::vector<probe::ImagePlane> planes;
    for (const auto& pv : planner.planAll())
        if (pv.available()) planes.push_back(pv.plane);
    const usim::SimBenchFigures f = usim::benchmarkSimulator(sim, planes, seconds);
    std::printf("patient %s: generation %.3f s (label map %.3f s, meshes %.3f s, ray-tracing scene %.3f s)\n", id.c_str(),
                std::chrono::duration<double>(t3 - t0).count(), std::chrono::duration<double>(t1 - t0).count(),
                std::chrono::duration<double>(t2 - t1).count(), std::chrono::duration<double>(t3 - t2).count());
    std::printf("patient %s: %d triangles; volume + meshes %.1f MB; resident growth with BVH %.1f MB\n", id.c_str(),
                f.triangles, patient->memoryBytes() / 1e6, rssPatient);
    std::printf("simulation, one thread, %d standard-view planes (polar grid \"%s\"):\n", int(planes.size()),
                sim.config().sector.polarGrid.c_str());
    const auto g128 = sim.polarGrid(128, 128), g512 = sim.polarGrid(512, 512);
    std::printf("  128x128: %8.1f images/s (%.3f ms/image; %d lines x %d samples, %d sub-rays per line)\n", f.imagesPerSec128,
                f.msPer128, g128.lines, g128.samples, g128.subRays);
    std::printf("  512x512: %8.1f frames/s (%.3f ms/frame; %d lines x %d samples, %d sub-rays per line)\n", f.framesPerSec512,
                f.msPer512, g512.lines, g512.samples, g512.subRays);
    if (args.has("cine"))
        benchCine(simPtr, cohort->cardiacParameters(id),
                  int(args.getInt("keyframes", usim::kDefaultHeartKeyframes, usim::kMinHeartKeyframes, usim::kMaxHeartKeyframes)), planes,
                  seconds, f);
    return 0;
}

} // namespace teesim::app
