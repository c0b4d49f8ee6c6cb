// tee-cli simulate: a B-mode image, its label image and the pose JSON.

#include "commands.h"

#include "cli_args.h"
#include "cli_common.h"
#include "common/error.h"
#include "common/json_util.h"
#include "anatomy/cohort.h"
#include "anatomy/nifti_io.h"
#include "anatomy/segmentation_export.h"
#include "anatomy/segmentation_import.h"
#include "anatomy/tissue_table.h"
#include "usim/beating_heart.h"
#include "usim/benchmark.h"
#include "usim/image_io.h"
#include "usim/simulator.h"
#include "views/view_planner.h"
#include "probe/kinematics.h"
#include "common/atomic_file.h"
#include <opencv2/imgproc.hpp>

#include <algorithm>
#include <cerrno>
#include <chrono>
#include <csignal>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <functional>
#include <iostream>
#include <map>
#include <mutex>
#include <optional>
#include <sstream>

namespace fs = std::filesystem;

namespace teesim::app {

const char* const kSimulateUsage =
    "usage: tee-cli simulate [patient options] (--view ID | --all-views | --state A,R,O,F,L) [options]\n"
    "\n"
    "Renders the simulated TEE image at a standard view or an explicit probe state and writes\n"
    "<prefix>_bmode.png, <prefix>_labels.png (pixel = label ID), <prefix>_overlay.png and <prefix>.json.\n"
    "\n"
    "patient options:\n%s"
    "options:\n"
    "  --view ID           a view of the library (tee-cli plan lists them): me_4ch, me_2ch, tg_mid_sax,\n"
    "                      ue_aortic_arch_lax, ... (or its name: 'ME 4CH', 'TG Mid SAX', ...)\n"
    "  --all-views         every standard view, plus a montage (views.png)\n"
    "  --state A,R,O,F,L   advance mm, rotation deg, omniplane deg, anteflex deg, lateral flex deg\n"
    "  --size WxH          output size, 64..512 each [256x256]\n"
    "  --seed N            noise seed [0]\n"
    "  --out DIR           output folder [out/simulate]\n"
    "  --prefix NAME       file-name prefix [the view id, or 'state']\n"
    "the beating heart (a cohort patient's own rate and EF; an imported patient's 70 bpm, 62 %%):\n"
    "  --phase P           the cardiac phase in [0, 1) from the R wave, or 'ed' / 'es' [static: end-diastole]\n"
    "  --cine              also a loop of one cycle, <prefix>_cine.png (an animated PNG, played at the heart rate)\n"
    "  --frames N          frames of the loop, 2..240 [30 per second of the cycle]\n"
    "  --heart-rate BPM    40..150 [the patient's]\n"
    "  --ef PERCENT        the LV's ejection fraction, 10..80 [the patient's]\n"
    "  --keyframes K       phases the heart is built at, 2..32 (a phase shows its nearest) [8]\n"
    "the machine's knobs (recorded in <prefix>.json with the frame rate they give):\n"
    "  --depth MM          imaging depth, 40..200 [140]\n"
    "  --sector-width DEG  the sector's opening, 30..90; the frame rate falls as it widens [90]\n"
    "  --frequency MHZ     transmit frequency 3.5, 5 or 7: finer resolution, less penetration as it rises [5]\n"
    "  --gain DB           overall gain, -30..30 [0]\n"
    "  --dynamic-range DB  log compression's range, 30..90 (lower: more contrast) [55]\n"
    "  --tgc LIST          the 8 TGC pots, near field to far: comma-separated dB, each -20..20 [0,...]\n";

namespace {

struct HeartOptions {
    bool beating = false;  // --phase or --cine
    bool cine = false;
    std::string phaseText;
    int frames = 0;
    int keyframes = usim::kDefaultHeartKeyframes;
    anatomy::CardiacParameters cardiac;
};

HeartOptions parseHeartOptions(const Args& args, const anatomy::CardiacParameters& patients) {
    HeartOptions h;
    h.cine = args.has("cine");
    h.phaseText = args.get("phase", "");
    h.beating = h.cine || args.has("phase") || args.has("frames") || args.has("heart-rate") || args.has("ef") || args.has("keyframes");
    h.cardiac = patients;
    h.cardiac.heartRateBpm = args.getDouble("heart-rate", patients.heartRateBpm);
    if (args.has("ef")) h.cardiac.ejectionFraction = args.getDouble("ef", 0) / 100.0;
    try {
        h.cardiac.validate("the heart");
    } catch (const Error& e) {
        throw UsageError(std::string(e.what()) + " (--heart-rate 40..150, --ef 10..80)");
    }
    h.keyframes = int(args.getInt("keyframes", usim::kDefaultHeartKeyframes, usim::kMinHeartKeyframes, usim::kMaxHeartKeyframes));
    const double cycleS = anatomy::CardiacCycle(h.cardiac).cycleS();
    h.frames = int(args.getInt("frames", std::clamp(long(std::lround(cycleS * 30)), 2L, 240L), 2, 240));
    if (args.has("frames") && !h.cine) throw UsageError("--frames needs --cine");
    return h;
}

// The simulator's config with the knobs the user turned.
usim::SimulatorConfig imagingOf(const Args& args) {
    usim::SimulatorConfig c;
    c.sector.depthMm = args.getDouble("depth", c.sector.depthMm);
    c.sector.sectorAngleDeg = args.getDouble("sector-width", c.sector.sectorAngleDeg);
    c.sector.frequencyMhz = args.getDouble("frequency", c.sector.frequencyMhz);
    c.echo.gainDb = args.getDouble("gain", c.echo.gainDb);
    c.echo.dynamicRangeDb = args.getDouble("dynamic-range", c.echo.dynamicRangeDb);
    if (args.has("tgc")) {
        const std::vector<std::string> pots = args.getList("tgc");
        if (pots.size() != c.echo.tgcBandsDb.size()) throw UsageError("--tgc: give " + std::to_string(usim::kTgcBands) + " comma-separated gains in dB");
        for (size_t b = 0; b < pots.size(); ++b) {
            char* end = nullptr;
            c.echo.tgcBandsDb[b] = std::strtod(pots[b].c_str(), &end);
            if (end == pots[b].c_str() || *end != '\0' || !(std::abs(c.echo.tgcBandsDb[b]) <= usim::kMaxTgcBandDb))
                throw UsageError("--tgc: pot " + std::to_string(b + 1) + " is '" + pots[b] + "': give a gain in -20..20 dB");
        }
    }
    try {
        usim::knobs::check(c, "simulate");
    } catch (const Error& e) {
        throw UsageError(e.what());
    }
    return c;
}

double parsePhase(const std::string& text, const anatomy::CardiacCycle& cycle) {
    if (text.empty()) return 0.0;
    try {
        return cycle.phaseOfText(text);
    } catch (const Error& e) {
        throw UsageError(std::string("--phase: ") + e.what());
    }
}

// One cycle of B-mode frames at the plane, written as <base>_cine.png; its record for the JSON.
Json writeCine(const usim::BeatingHeart& heart, const probe::ImagePlane& plane, int width, int height, uint64_t seed, int frames,
               const std::string& base) {
    std::vector<cv::Mat> loop;
    for (int i = 0; i < frames; ++i) loop.push_back(heart.at(double(i) / frames).renderBmode(plane, width, height, seed + uint64_t(i)));
    const int frameMs = std::max(1, int(std::lround(1000.0 * heart.cycle().cycleS() / frames)));
    usim::writeAnimatedPngAtomic(base + "_cine.png", loop, frameMs);
    return {{"file", base + "_cine.png"}, {"frames", frames}, {"frame_ms", frameMs}};
}

// The JSON's "heart": the parameters, the phase and the keyframe shown, and the loop when asked for.
Json heartRecord(const usim::BeatingHeart& heart, const HeartOptions& o, double phase, const probe::ImagePlane& plane, int width,
                 int height, uint64_t seed, const std::string& base) {
    Json j = {{"parameters", o.cardiac.toJson()}, {"phase", phase}, {"keyframe_phase", heart.keyframePhase(heart.keyframeAt(phase))},
              {"keyframes", heart.keyframes()}};
    if (o.cine) j["cine"] = writeCine(heart, plane, width, height, seed, o.frames, base);
    return j;
}

struct Job {
    std::string prefix, viewId, caption;
    probe::ProbeState state;
};

// The views (or the state) to render; none when a single view asked for is unavailable.
std::optional<std::vector<Job>> planJobs(const Args& args, const std::vector<const views::ViewDefinition*>& wanted,
                                         const views::ViewPlanner& planner, const std::string& patientId,
                                         const probe::ProbeState& explicitState) {
    std::vector<Job> jobs;
    for (const auto* v : wanted) {
        const views::PlannedView pv = planner.plan(*v);
        if (!pv.available()) {
            std::cerr << "tee-cli: " << v->name << " is unavailable for " << patientId << ": " << pv.reason << "\n";
            if (!args.has("all-views")) return std::nullopt;
            continue;
        }
        if (!pv.ok()) std::cerr << "tee-cli: note: " << v->name << " is unreachable for " << patientId << " (" << pv.reason << "); rendering the closest pose\n";
        jobs.push_back({args.get("prefix", "") .empty() || wanted.size() > 1 ? v->id : args.get("prefix"), v->id, v->name, pv.state});
    }
    if (args.has("state")) {
        const probe::ProbeState s = planner.kinematics().limits().clamp(explicitState);
        if (!(s == explicitState)) std::cerr << "tee-cli: note: state clamped to the probe limits: " << probe::toString(s) << "\n";
        jobs.push_back({args.get("prefix", "state"), "", "state", s});
    }
    return jobs;
}

} // namespace

int cmdSimulate(const std::vector<std::string>& argv) {
    const app::Args args(argv, withPatientOptionNames({"view", "state", "size", "seed", "out", "prefix", "phase", "frames", "heart-rate", "ef", "keyframes",
                                                   "depth", "sector-width", "frequency", "gain", "dynamic-range", "tgc"}),
                     {"all-views", "help", "cine"});
    if (args.has("help")) {
        std::cout << withPatientOptions(kSimulateUsage);
        return 0;
    }
    if (!args.positional().empty()) throw UsageError("unexpected argument '" + args.positional().front() + "'");
    const int modes = int(args.has("view")) + int(args.has("all-views")) + int(args.has("state"));
    if (modes != 1) throw UsageError("give exactly one of --view, --all-views or --state");
    int width = 256, height = 256;
    if (args.has("size")) app::parseSize(args.get("size"), width, height, 64, 512);
    const uint64_t seed = uint64_t(args.getInt("seed", 0, 0, 1L << 62));
    const std::string outDir = args.get("out", "out/simulate");
    const auto& catalogue = views::ViewCatalogue::defaultCatalogue();
    std::vector<const views::ViewDefinition*> wanted;
    if (args.has("view")) wanted.push_back(&catalogue.find(args.get("view")));
    if (args.has("all-views"))
        for (const auto& v : catalogue.views()) wanted.push_back(&v);
    const probe::ProbeState explicitState = args.has("state") ? parseState(args.get("state")) : probe::ProbeState{};

    const LoadedPatient lp = loadPatient(args);
    const HeartOptions heartOptions = parseHeartOptions(args, lp.cardiac);
    const double phase = parsePhase(heartOptions.phaseText, anatomy::CardiacCycle(heartOptions.cardiac));
    const usim::SimulatorConfig imaging = imagingOf(args);
    fs::create_directories(outDir);
    const auto staticSim = std::make_shared<const usim::Simulator>(lp.patient, imaging);
    // The heart's keyframes (about 2.5 s) only when a phase or a loop is asked for.
    const std::unique_ptr<const usim::BeatingHeart> heart =
        heartOptions.beating ? std::make_unique<const usim::BeatingHeart>(staticSim, heartOptions.cardiac, heartOptions.keyframes) : nullptr;
    const usim::Simulator& sim = heart ? heart->at(phase) : *staticSim;
    const views::ViewPlanner planner(*lp.patient);
    const auto& tissues = anatomy::TissueTable::defaultTable();

    const std::optional<std::vector<Job>> planned = planJobs(args, wanted, planner, lp.patient->id(), explicitState);
    if (!planned) return 1;
    const std::vector<Job>& jobs = *planned;
    std::vector<cv::Mat> tiles;
    std::vector<std::string> captions;
    for (const Job& job : jobs) {
        const probe::ProbePose pose = planner.kinematics().forward(job.state);
        const usim::UltrasoundImage img = sim.render(pose.plane, width, height, seed);
        const cv::Mat overlay = usim::labelOverlay(img.bmode, img.labels, tissues);
        const std::string base = (fs::path(outDir) / job.prefix).string();
        usim::writePngAtomic(base + "_bmode.png", img.bmode);
        usim::writePngAtomic(base + "_labels.png", img.labels);
        usim::writePngAtomic(base + "_overlay.png", overlay);
        const usim::SectorLayout layout = usim::SectorLayout::make(sim.config().sector, width, height);
        Json j = {{"patient", lp.patient->id()}, {"source", lp.source}, {"view", job.viewId}, {"state", stateJson(job.state)},
                  {"plane", planeJson(pose.plane)}, {"pressed_on_wall", pose.pressedOnWall},
                  {"image", {{"width", width}, {"height", height}, {"mm_per_pixel", layout.mmPerPixel},
                             {"sector_angle_deg", sim.config().sector.sectorAngleDeg}, {"depth_mm", sim.config().sector.depthMm},
                             {"seed", seed}, {"imaging", usim::knobs::record(imaging)}}},
                  {"files", {{"bmode", base + "_bmode.png"}, {"labels", base + "_labels.png"}, {"overlay", base + "_overlay.png"}}}};
        if (heart) j["heart"] = heartRecord(*heart, heartOptions, phase, pose.plane, width, height, seed, base);
        writeFileAtomic(base + ".json", j.dump(2) + "\n");
        std::cout << (job.viewId.empty() ? "state" : job.caption) << ": " << base << "_bmode.png, _labels.png, _overlay.png, .json" << (heartOptions.cine ? ", _cine.png" : "") << "\n";
        cv::Mat bgr;
        cv::cvtColor(img.bmode, bgr, cv::COLOR_GRAY2BGR);
        tiles.push_back(bgr);
        tiles.push_back(overlay);
        captions.push_back(job.caption + " B-mode");
        captions.push_back(job.caption + " labels");
    }
    if (jobs.size() > 1) {
        const std::string path = (fs::path(outDir) / "views.png").string();
        usim::writePngAtomic(path, usim::montage(tiles, captions, 4));
        std::cout << "montage of " << jobs.size() << " views: " << path << "\n";
    }
    return 0;
}

} // namespace teesim::app
