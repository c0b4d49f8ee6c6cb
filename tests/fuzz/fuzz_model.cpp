// Fuzz target: model and checkpoint files (.teemodel): the container, its JSON header, the
// agent config and the tensor table of the weights. Half of the inputs (those of even size)
// get their container bookkeeping repaired first (archive length and CRC-32), so that
// mutations reach the parsers behind the checksum; the other half exercise the checksum.
//
// Files of formats 1 and 2 hold libtorch's serialised module, parsed by libtorch itself
// (its TorchScript reader crashes on some corrupt archives): the seeds are of format 3,
// which this build writes, and format 2 is reached only behind its checksum.
#include "fuzz_target.h"
#include "rl/agent.h"
#include "rl/model_file.h"

#include <cstring>
#include <vector>
#include <zlib.h>

namespace {
std::vector<uint8_t> repaired(const uint8_t* data, size_t size) {
    std::vector<uint8_t> b(data, data + size);
    if (size < 16 + 8 + 4) return b;
    uint32_t version, len;
    std::memcpy(&version, b.data() + 8, 4);
    std::memcpy(&len, b.data() + 12, 4);
    if (version < 2 || size_t(len) > size - 16 - 8 - 4) return b;
    const uint64_t archive = size - 16 - len - 8 - 4;
    std::memcpy(b.data() + 16 + len, &archive, 8);
    const uint32_t crc = uint32_t(crc32(0L, b.data(), uInt(size - 4)));
    std::memcpy(b.data() + size - 4, &crc, 4);
    return b;
}
} // namespace

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
    const std::vector<uint8_t> input = size % 2 == 0 ? repaired(data, size) : std::vector<uint8_t>(data, data + size);
    const std::string path = teesim::fuzz::writeInput(input.data(), input.size(), "input.teemodel");
    uint32_t version = 0;
    if (input.size() >= 12) std::memcpy(&version, input.data() + 8, 4);
    teesim::fuzz::expectAcceptOrRefuse(path, [&] {
        const teesim::Json header = teesim::rl::ModelInfo::read(path).header;
        // Archives of formats 1 and 2 are libtorch's own (see above): not handed to it here.
        if (version < teesim::rl::kFirstTensorTableVersion) return;
        auto agent = teesim::rl::loadAgent(path);
        // A checkpoint also carries the optimiser state: load all of it, as a resume does.
        if (header.value("kind", "") == "checkpoint") (void)agent->load(path);
    });
    return 0;
}
