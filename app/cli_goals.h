#pragma once
// tee-cli goals: a goals file of bookmarks at views the policy never trained around, on the
// patients of a split, for `tee-cli eval --goals custom` and the trainer's goal menu.

#include <string>
#include <vector>

namespace teesim::app {

extern const char* kGoalsUsage;
int cmdGoals(const std::vector<std::string>& argv);

} // namespace teesim::app
