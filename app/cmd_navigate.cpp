// tee-cli navigate: an autopilot run from one view to another, optionally as a video.

#include "commands.h"

#include "cli_args.h"
#include "cli_common.h"
#include "common/error.h"
#include "common/json_util.h"
#include "guidance/calibration_fit.h"
#include "guidance/model_rows.h"
#include "rl/agent.h"
#include "rl/crl_agent.h"
#include "rl/trainer.h"
#include "eval/evaluator.h"
#include "eval/goal_confidence.h"
#include "eval/guidance_choice.h"
#include "eval/guidance_forecast.h"
#include "eval/trainer_guidance.h"
#include "usim/benchmark.h"
#include "usim/image_io.h"
#include "usim/simulator.h"
#include "views/view_planner.h"
#include "video/navigation_video.h"
#include "probe/expert.h"
#include "env/vector_env.h"
#include "probe/kinematics.h"
#include "common/resources.h"
#include "probe/probe_state.h"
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

using namespace guidance;  // the model's rows and calibration (core/guidance)

const char* const kNavigateUsage =
    "usage: tee-cli navigate [patient options] --view START --goal GOAL [--model PATH | --exact-hint] [options]\n"
    "\n"
    "The autopilot from one view of the patient to another view's image, as the trainer runs it:\n"
    "the guidance policy's default guidance (the one `tee-cli calibrate` chose for it, else the critic\n"
    "search), its actor, critic search or hybrid when asked, or the exact hint, one move per step until the\n"
    "goal is reached (within 5 mm and 10 degrees) or the step limit.\n"
    "\n"
    "%s"
    "  --view ID           the start view\n"
    "  --goal ID           the goal view (its image is the goal)\n"
    "  --model PATH        the guidance policy [the shipped models/crl-ba.teemodel]\n"
    "  --actor             follow the policy's 5-DOF action (actor)\n"
    "  --search            follow the critic's best single-DOF move (critic search)\n"
    "  --hybrid            the critic search where the calibrated goal score says \"at the goal\",\n"
    "                      the actor elsewhere (needs a calibrated model)\n"
    "  --exact-hint        follow the exact hint (knows the goal pose; no model)\n"
    "  --steps N           step limit [64]\n"
    "  --video PATH        write the run as a video: .mp4 (or .png, an animated PNG; used when MP4 is\n"
    "                      not available): live image, goal image and 3D view side by side\n"
    "  --fps X             frames per second of the video [8]\n";


int cmdNavigate(const std::vector<std::string>& argv) {
    const app::Args args(argv, withPatientOptionNames({"view", "goal", "model", "steps", "video", "fps"}),
                         {"help", "actor", "search", "hybrid", "exact-hint"});
    if (args.has("help")) {
        std::cout << withPatientOptions(kNavigateUsage);
        return 0;
    }
    if (!args.has("view") || !args.has("goal")) throw UsageError("navigate needs --view START and --goal GOAL");
    if (args.has("exact-hint") && (args.has("model") || args.has("actor") || args.has("search") || args.has("hybrid")))
        throw UsageError("--exact-hint needs no model (drop --model, --actor, --search and --hybrid)");
    if (int(args.has("actor")) + int(args.has("search")) + int(args.has("hybrid")) > 1)
        throw UsageError("give one of --actor, --search and --hybrid");
    const int steps = int(args.getInt("steps", 64, 1, 10000));
    const double fps = args.getDouble("fps", video::kDefaultFps);
    if (!(fps > 0 && fps <= 60)) throw UsageError("--fps must be in (0, 60]");
    const auto& catalogue = views::ViewCatalogue::defaultCatalogue();
    const std::string startId = catalogue.find(args.get("view")).id, goalId = catalogue.find(args.get("goal")).id;
    std::shared_ptr<rl::CrlAgent> agent;
    usim::SimulatorConfig sim;
    std::string guide = "exact hint";
    double searchFrom = 0;  // the goal score from which the guidance takes the search's move
    if (!args.has("exact-hint")) {
        const std::string modelPath = args.get("model", shippedModelPath(args.get("cohort", "default")));
        const GoalModel policy = loadGoalModel(modelPath);
        agent = policy.agent;
        sim = policy.info.simulator;
        const eval::GuidanceMode mode = args.has("search")   ? eval::GuidanceMode::Search
                                        : args.has("actor")  ? eval::GuidanceMode::Actor
                                        : args.has("hybrid") ? eval::GuidanceMode::Hybrid
                                                             : eval::defaultGuidanceMode(policy.info.defaultGuidance);
        searchFrom = searchFromScoreOf(mode, policy.info, "--hybrid");
        guide = std::string("the policy's ") + eval::guidanceModeName(mode) + " (" + modelPath + ")";
    }
    const LoadedPatient lp = loadPatient(args);
    const env::PatientContextPtr ctx = env::buildContext(lp.patient, sim, {startId, goalId});
    for (const std::string& id : {startId, goalId})
        if (!ctx->viewStates.count(id))
            throw Error(id + " cannot be shown for patient " + lp.patient->id() + (ctx->viewProblems.count(id) ? " (" + ctx->viewProblems.at(id) + ")" : ""));
    const probe::ProbeState goal = ctx->viewStates.at(goalId);
    const probe::ImagePlane goalPlane = ctx->kinematics->forward(goal).plane;
    const int side = agent ? agent->config().observationSize : 0;
    const cv::Mat goalObs = agent ? ctx->simulator->renderBmode(goalPlane, side, side, 0) : cv::Mat();
    const probe::ActionScale step;
    probe::Guide guideFn = [&](const probe::ProbeState& s) -> std::array<double, probe::kDof> {
        if (!agent) return probe::expertAction(s, goal, step);
        const cv::Mat obs = ctx->simulator->renderBmode(ctx->kinematics->forward(s).plane, side, side, 0);
        return agent->guideHybrid(obs.data, goalObs.data, searchFrom).action;
    };
    const probe::ExpertPath run = probe::autopilotPath(*ctx->kinematics, ctx->limits, ctx->viewStates.at(startId), goal, guideFn, step, steps);
    std::vector<video::VideoFrame> frames;
    for (size_t i = 0; i < run.states.size(); ++i) {
        const probe::PoseError e = probe::poseError(ctx->kinematics->forward(run.states[i]).plane, goalPlane);
        char b[160];
        std::snprintf(b, sizeof b, "%s -> %s  step %zu  %.1f mm / %.1f deg to the goal%s", startId.c_str(), goalId.c_str(), i, e.positionMm,
                      e.angleDeg, probe::reached(e) ? "  reached" : "");
        frames.push_back({run.states[i], b});
    }
    const probe::PoseError e = run.finalError;
    const int taken = run.moves();
    const double pathMm = run.pathMm;
    std::printf("| patient | start | goal | guide | steps | reached | final error | tip path |\n|---|---|---|---|---|---|---|---|\n");
    std::printf("| %s | %s | %s | %s | %d | %s | %.1f mm / %.1f° | %.0f mm |\n", lp.patient->id().c_str(), startId.c_str(), goalId.c_str(),
                guide.c_str(), taken, probe::reached(e) ? "yes" : "no", e.positionMm, e.angleDeg, pathMm);
    if (args.has("video")) {
        const video::VideoResult v = video::writeNavigationVideo(args.get("video"), *ctx, *ctx, goal, goal, frames, fps);
        std::printf("video: %d frames at %g fps, %s -> %s\n", v.frames, fps, v.format.c_str(), v.path.c_str());
        if (v.path != args.get("video")) std::fprintf(stderr, "warning: MP4 is not available here (OpenCV without FFmpeg): wrote an animated PNG\n");
    }
    return 0;
}

} // namespace teesim::app
