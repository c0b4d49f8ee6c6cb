// Fuzz target: replay-buffer checkpoints (replay-<steps>.bin of a training run). The reader
// takes a stream; the trainer prefixes its refusals with the file's path.
#include "fuzz_target.h"
#include "rl/replay_buffer.h"

#include <sstream>

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
    std::istringstream in(std::string(reinterpret_cast<const char*>(data), size), std::ios::binary);
    teesim::fuzz::expectAcceptOrRefuse("", [&] { (void)teesim::rl::ReplayBuffer::load(in); });
    return 0;
}
