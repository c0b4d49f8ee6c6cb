#pragma once
// tee-cli report: the instructor's PDF report of a trainee, from the progress database.

#include <string>
#include <vector>

namespace teesim::app {

extern const char* kReportUsage;
int cmdReport(const std::vector<std::string>& argv);

} // namespace teesim::app
