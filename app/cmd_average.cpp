// tee-cli average: the weights of checkpoints of one run averaged into a model.

#include "commands.h"

#include "cli_args.h"
#include "cli_common.h"
#include "common/error.h"
#include "common/json_util.h"
#include "rl/agent.h"
#include "rl/crl_agent.h"
#include "rl/trainer.h"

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

const char* const kAverageUsage =
    "usage: tee-cli average --out MODEL [--described-by MODEL] INPUT...\n"
    "\n"
    "Writes the element-wise mean of the weights of the INPUT model or checkpoint files (one agent\n"
    "kind and config, e.g. checkpoints taken late in one training run: stochastic weight averaging)\n"
    "as a model file. Its header records the inputs and their environment steps. Refuses inputs\n"
    "whose config, view or action scale differ. --described-by: a model of the same run (its\n"
    "DIR/model.teemodel) that supplies the run's description (action scale, episode length, ...)\n"
    "to checkpoints written before checkpoints recorded it.\n";


int cmdAverage(const std::vector<std::string>& argv) {
    const app::Args args(argv, {"out", "described-by"}, {"help"});
    if (args.has("help")) {
        std::cout << kAverageUsage;
        return 0;
    }
    if (!args.has("out")) throw UsageError("average needs --out MODEL");
    if (args.positional().empty()) throw UsageError("average needs at least one input model");
    for (const auto& p : args.positional())
        if (fs::absolute(p) == fs::absolute(args.get("out"))) throw UsageError(p + " is both an input and the output");
    rl::averageModelFiles(args.positional(), args.get("out"), args.get("described-by", ""));
    std::printf("averaged %zu models -> %s\n", args.positional().size(), args.get("out").c_str());
    return 0;
}

} // namespace teesim::app
