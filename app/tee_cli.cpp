// tee-cli: the headless front end of the TEE trainer core. Each subcommand is its own file
// (app/cmd_<name>.cpp, declared in commands.h); this file dispatches.

#include "cli_common.h"
#include "commands.h"
#include "common/error.h"

#include <functional>
#include <iostream>
#include <map>
#include <string>
#include <utility>
#include <vector>

using namespace teesim;
using namespace teesim::app;

namespace {

const char* const kMainUsage =
    "usage: tee-cli <command> [options]\n"
    "\n"
    "commands:\n"
    "  simulate   render a B-mode image, its label image and the pose JSON\n"
    "  plan       the standard-view table of a patient\n"
    "  cohort     list patients and splits; export a patient's label map to NIfTI\n"
    "  train      train a CRL policy (crl-d, crl-b, crl-ba; crl-il, crl-bc, crl-ilft from the expert) or a per-view baseline (sac, rl-tee) headless\n"
    "  eval       the seed paper's evaluation protocol on the test split\n"
    "  average    average the weights of checkpoints of one run into a model\n"
    "  bench      simulation and learner speed figures\n"
    "  navigate   an autopilot run from one view to another, optionally as a video\n"
    "  calibrate  calibrate a policy's goal-confidence meter on the validation split\n"
    "  goals      a goals file of bookmarks at held-out views on a split's patients (eval --goals custom)\n"
    "  report     a trainee's instructor report (PDF) from the trainer's progress database\n"
    "  expert     the simulator's expert (the exact hint) from every view to every other on a split\n"
    "\n"
    "Run 'tee-cli <command> --help' for the options of a command.\n";

} // namespace

int main(int argc, char** argv) {
    if (argc > 1) execWithPassiveOmpWait(argv, argv[1]);
    std::vector<std::string> args(argv + 1, argv + argc);
    if (args.empty() || args[0] == "--help" || args[0] == "-h" || args[0] == "help") {
        std::cout << kMainUsage;
        return args.empty() ? 2 : 0;
    }
    const std::map<std::string, std::pair<std::function<int(const std::vector<std::string>&)>, std::string>> commands = {
        {"simulate", {cmdSimulate, withPatientOptions(kSimulateUsage)}},
        {"plan", {cmdPlan, withPatientOptions(kPlanUsage)}},
        {"cohort", {cmdCohort, kCohortUsage}},
        {"train", {cmdTrain, trainUsage()}},
        {"eval", {cmdEval, evalUsage()}},
        {"average", {cmdAverage, kAverageUsage}},
        {"bench", {cmdBench, kBenchUsage}},
        {"navigate", {cmdNavigate, withPatientOptions(kNavigateUsage)}},
        {"calibrate", {cmdCalibrate, calibrateUsage()}},
        {"goals", {cmdGoals, kGoalsUsage}},
        {"report", {cmdReport, kReportUsage}},
        {"expert", {cmdExpert, kExpertUsage}}};
    auto it = commands.find(args[0]);
    if (it == commands.end()) {
        std::cerr << "tee-cli: unknown command '" << args[0] << "'\n\n" << kMainUsage;
        return 2;
    }
    const std::vector<std::string> rest(args.begin() + 1, args.end());
    try {
        return it->second.first(rest);
    } catch (const UsageError& e) {
        std::cerr << "tee-cli " << args[0] << ": " << e.what() << "\n\n" << it->second.second;
        return 2;
    } catch (const Error& e) {
        std::cerr << "tee-cli: " << e.what() << "\n";
        return 1;
    } catch (const std::exception& e) {
        std::cerr << "tee-cli: unexpected error: " << e.what() << "\n";
        return 1;
    }
}
