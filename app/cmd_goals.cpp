#include "commands.h"

#include "cli_args.h"
#include "common/error.h"
#include "common/thread_pool.h"
#include "env/patient_bank.h"
#include "curriculum/custom_goals.h"
#include "views/view_catalogue.h"

#include <cstdio>
#include <filesystem>
#include <iostream>
#include <memory>

namespace teesim::app {

namespace fs = std::filesystem;

namespace {

struct PatientGoals {
    std::vector<curriculum::CustomGoal> goals;
    std::vector<cv::Mat> images;
    std::vector<std::string> skipped;  // "view (why)"
};

// One patient's goals: each view it can show, at its planned pose, with its image.
PatientGoals patientGoals(const env::PatientBank& bank, const std::string& cohort, const std::string& patientId,
                          const std::vector<const views::ViewDefinition*>& viewList) {
    PatientGoals out;
    const auto ctx = bank.get(patientId);
    for (const auto* v : viewList) {
        const auto state = ctx->viewStates.find(v->id);
        const auto problem = ctx->viewProblems.find(v->id);
        if (state == ctx->viewStates.end() || problem != ctx->viewProblems.end()) {
            out.skipped.push_back(v->name + " (" + (problem != ctx->viewProblems.end() ? problem->second : "not planned") + ")");
            continue;
        }
        curriculum::CustomGoal g;
        g.name = v->name + " " + patientId;
        g.cohort = cohort;
        g.patient = patientId;
        g.pose = state->second;
        g.view = v->id;
        out.goals.push_back(g);
        out.images.push_back(ctx->simulator->renderBmode(ctx->kinematics->forward(state->second).plane, curriculum::kBookmarkImagePx,
                                                         curriculum::kBookmarkImagePx, 0));
    }
    return out;
}

// The library views the protocol file holds by default: outside the shipped policy's
// training views (and ME 5CH, the seed's own held-out view), reachable by every patient.
const std::vector<std::string>& heldOutGoalViews() {
    static const std::vector<std::string> views = {"me_laa", "me_asc_aortic_lax", "me_asc_aortic_sax", "tg_mid_sax", "desc_aortic_sax"};
    return views;
}

} // namespace

const char* const kGoalsUsage =
    "usage: tee-cli goals --out GOALS.json [--cohort NAME] [--split NAME] [--patients N] [--views LIST] [--threads N]\n"
    "\n"
    "Writes a goals file in the trainer's \"Save as goal\" format: on every patient of the split, a\n"
    "bookmark at each of the views named, at its planned pose, with its image (named \"<view> <patient>\").\n"
    "By default the views are ones the shipped policy never trained around, as a clinician would\n"
    "bookmark them: the evaluation protocol of `tee-cli eval --goals custom --goal-file GOALS.json`.\n"
    "A view a patient cannot show is left out for that patient and listed. The file must not exist.\n"
    "\n"
    "  --out PATH          the goals file to write (its images go beside it)\n"
    "  --cohort NAME       default or laa [default]\n"
    "  --split NAME        [test]\n"
    "  --patients N        the first N patients of the split [all]\n"
    "  --views LIST        comma-separated view ids or names\n"
    "                      [me_laa,me_asc_aortic_lax,me_asc_aortic_sax,tg_mid_sax,desc_aortic_sax]\n"
    "  --threads N         patients prepared in parallel [2]\n";

int cmdGoals(const std::vector<std::string>& argv) {
    const Args args(argv, {"out", "cohort", "split", "patients", "views", "threads"}, {"help"});
    if (args.has("help")) {
        std::cout << kGoalsUsage;
        return 0;
    }
    if (!args.has("out")) throw UsageError("goals needs --out GOALS.json");
    const std::string out = args.get("out");
    if (fs::exists(out)) throw UsageError(out + " exists; goals are written to a new file");
    const int maxPatients = int(args.getInt("patients", 0, 1, 100000));
    const int threads = int(args.getInt("threads", 2, 1, 64));
    std::vector<const views::ViewDefinition*> viewList;
    std::vector<std::string> viewIds;
    for (const auto& v : args.has("views") ? args.getList("views") : heldOutGoalViews()) {
        const views::ViewDefinition* def = views::ViewCatalogue::defaultCatalogue().findOrNull(v);
        if (!def) throw UsageError("unknown view '" + v + "' (see `tee-cli plan` for the library's views)");
        viewList.push_back(def);
        viewIds.push_back(def->id);
    }
    if (viewList.empty()) throw UsageError("--views names no view");

    auto cohort = anatomy::Cohort::byName(args.get("cohort", "default"));
    const std::string split = args.get("split", "test");
    const std::vector<std::string> ids = cohort->splitIds(anatomy::parseSplit(split), maxPatients);
    if (ids.empty()) throw Error("no patients in split '" + split + "' of cohort '" + cohort->config().name + "'");
    const env::PatientBank bank(cohort, {}, size_t(threads) * 2, viewIds);

    // Patients are prepared in parallel; the file is written in split order.
    std::vector<PatientGoals> perPatient(ids.size());
    ThreadPool pool(threads - 1);
    pool.parallelFor(int(ids.size()), [&](int i) { perPatient[size_t(i)] = patientGoals(bank, cohort->config().name, ids[size_t(i)], viewList); });

    std::vector<curriculum::CustomGoal> all;
    std::vector<cv::Mat> images;
    size_t skipped = 0;
    for (size_t i = 0; i < ids.size(); ++i) {
        all.insert(all.end(), perPatient[i].goals.begin(), perPatient[i].goals.end());
        images.insert(images.end(), perPatient[i].images.begin(), perPatient[i].images.end());
        for (const auto& s : perPatient[i].skipped) std::fprintf(stderr, "tee-cli goals: %s: %s left out\n", ids[i].c_str(), s.c_str());
        skipped += perPatient[i].skipped.size();
    }
    if (all.empty()) throw Error("no patient of the split can show any of the views named; nothing written");
    curriculum::CustomGoals goals;
    goals.path = out;
    curriculum::addCustomGoals(goals, std::move(all), images);
    std::printf("%zu goals on %zu patients of the %s cohort's %s split (%zu left out) -> %s\n", goals.goals.size(), ids.size(),
                cohort->config().name.c_str(), split.c_str(), skipped, out.c_str());
    return 0;
}

} // namespace teesim::app
