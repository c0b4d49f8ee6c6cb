#include "commands.h"

#include "cli_args.h"
#include "common/atomic_file.h"
#include "common/error.h"
#include "eval/expert_table.h"
#include "views/view_catalogue.h"

#include <cstdio>
#include <filesystem>
#include <iostream>

namespace teesim::app {

namespace fs = std::filesystem;

namespace {
constexpr int kDefaultMaxMoves = 1000;  // the expert's step limit per episode (the trainer's autopilot stops at 300)
}

const char* const kExpertUsage =
    "usage: tee-cli expert --out DIR [--cohort NAME] [--split NAME] [--patients N] [--views LIST] [--max-moves N] [--threads N]\n"
    "\n"
    "Measures the simulator's expert (what the trainer's exact hint shows and its autopilot follows:\n"
    "a flexed tip straightened before travelling, the depth, then rotation and omniplane, flexion last)\n"
    "on every patient of the split: from every library view the patient can show to every other, whether\n"
    "it reaches the goal, its moves, and the tip's path against the straight distance. Kinematics only.\n"
    "Writes DIR/expert.md (per start and goal group, headed by the command, the split and the episodes'\n"
    "digest) and DIR/expert.csv (one row per episode).\n"
    "\n"
    "  --out DIR           where the tables go (created)\n"
    "  --cohort NAME       default or laa [default]\n"
    "  --split NAME        [test]\n"
    "  --patients N        the first N patients of the split [all]\n"
    "  --views LIST        comma-separated view ids or names [all 22]\n"
    "  --max-moves N       the expert's step limit per episode [1000]\n"
    "  --threads N         patients in parallel [2]\n";

int cmdExpert(const std::vector<std::string>& argv) {
    const Args args(argv, {"out", "cohort", "split", "patients", "views", "max-moves", "threads"}, {"help"});
    if (args.has("help")) {
        std::cout << kExpertUsage;
        return 0;
    }
    if (!args.has("out")) throw UsageError("expert needs --out DIR");
    const int maxPatients = int(args.getInt("patients", 0, 1, 100000));
    const int maxMoves = int(args.getInt("max-moves", kDefaultMaxMoves, 1, 1000000));
    const int threads = int(args.getInt("threads", 2, 1, 64));
    std::vector<std::string> viewIds;
    for (const auto& v : args.getList("views")) {
        const views::ViewDefinition* def = views::ViewCatalogue::defaultCatalogue().findOrNull(v);
        if (!def) throw UsageError("unknown view '" + v + "' (see `tee-cli plan` for the library's views)");
        viewIds.push_back(def->id);
    }
    auto cohort = anatomy::Cohort::byName(args.get("cohort", "default"));
    const std::string split = args.get("split", "test");
    const std::vector<std::string> ids = cohort->splitIds(anatomy::parseSplit(split), maxPatients);
    if (ids.empty()) throw Error("no patients in split '" + split + "' of cohort '" + cohort->config().name + "'");
    const env::PatientBank bank(cohort, {}, size_t(threads) * 2, viewIds);
    const eval::ExpertTable table = eval::runExpertTable(bank, ids, viewIds, maxMoves, threads);

    std::string command = "tee-cli expert";
    for (const auto& a : argv) command += " " + a;
    char split_line[256];
    std::snprintf(split_line, sizeof split_line, "%s of the %s cohort, %s%zu patients, every ordered pair of the views each can show (%zu episodes)",
                  split.c_str(), cohort->config().name.c_str(), maxPatients ? "the first " : "all ", ids.size(), table.episodes.size());
    const std::string md = "# The simulator's expert, view to view\n\n- command: `" + command + "`\n- split: " + split_line +
                           "\n- episodes' digest: " + table.digest + "\n- step limit: " + std::to_string(maxMoves) + " moves\n\n" + table.markdown();
    const std::string out = args.get("out");
    fs::create_directories(out);
    writeFileAtomic(out + "/expert.md", md);
    writeFileAtomic(out + "/expert.csv", table.csv());
    std::cout << md;
    std::printf("\nwritten: %s/expert.md, %s/expert.csv\n", out.c_str(), out.c_str());
    return 0;
}

} // namespace teesim::app
