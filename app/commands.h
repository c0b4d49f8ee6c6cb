#pragma once
// tee-cli's subcommands, one file each (app/cmd_<name>.cpp): the command and its usage text.
// tee_cli.cpp dispatches; domain code lives in core/ (docs/ARCHITECTURE.md §1).

#include <string>
#include <vector>

namespace teesim::app {

// Each returns the process's exit status; a UsageError prints the command's usage (exit 2),
// another teesim::Error its message (exit 1).
int cmdSimulate(const std::vector<std::string>& argv);
int cmdPlan(const std::vector<std::string>& argv);
int cmdCohort(const std::vector<std::string>& argv);
int cmdTrain(const std::vector<std::string>& argv);
int cmdEval(const std::vector<std::string>& argv);
int cmdAverage(const std::vector<std::string>& argv);
int cmdBench(const std::vector<std::string>& argv);
int cmdNavigate(const std::vector<std::string>& argv);
int cmdCalibrate(const std::vector<std::string>& argv);
int cmdGoals(const std::vector<std::string>& argv);
int cmdReport(const std::vector<std::string>& argv);
int cmdExpert(const std::vector<std::string>& argv);

// Their usage texts (simulate, plan and navigate with "%s" where the patient options go:
// withPatientOptions in cli_common.h).
extern const char* const kSimulateUsage;
extern const char* const kPlanUsage;
extern const char* const kCohortUsage;
std::string trainUsage();  // from the declared settings
std::string evalUsage();  // with the declared options
extern const char* const kAverageUsage;
extern const char* const kBenchUsage;
extern const char* const kNavigateUsage;
std::string calibrateUsage();  // with the declared options
extern const char* const kGoalsUsage;
extern const char* const kReportUsage;
extern const char* const kExpertUsage;

} // namespace teesim::app
