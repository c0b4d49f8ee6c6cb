#include "rl/model_file.h"

#include "common/atomic_file.h"
#include "common/error.h"
#include "rl/agent.h"

#include <cstring>
#include <fstream>
#include <iterator>

namespace teesim::rl {

namespace {
constexpr char kMagic[8] = {'T', 'E', 'E', 'M', 'O', 'D', 'E', 'L'};
}

void writeModelFile(const std::string& path, const Json& header, const std::string& archive) {
    const std::string json = header.dump();
    std::string out(kMagic, sizeof kMagic);
    const uint32_t version = kModelFormatVersion, len = uint32_t(json.size());
    out.append(reinterpret_cast<const char*>(&version), 4);
    out.append(reinterpret_cast<const char*>(&len), 4);
    out += json;
    out += archive;
    writeFileAtomic(path, out);
}

Json parseModelFile(const std::string& path, std::string* archive) {
    std::ifstream in(path, std::ios::binary);
    if (!in) throw Error(path + ": cannot open model file");
    std::string bytes((std::istreambuf_iterator<char>(in)), {});
    if (bytes.size() < 16 || std::memcmp(bytes.data(), kMagic, 8) != 0) throw Error(path + ": not a TEE trainer model file");
    uint32_t version, len;
    std::memcpy(&version, bytes.data() + 8, 4);
    std::memcpy(&len, bytes.data() + 12, 4);
    if (version != kModelFormatVersion)
        throw Error(path + ": model format version " + std::to_string(version) + ", this build reads version " +
                    std::to_string(kModelFormatVersion));
    if (bytes.size() < 16 + size_t(len)) throw Error(path + ": truncated model file (header)");
    Json header;
    try {
        header = Json::parse(bytes.substr(16, len));
    } catch (const std::exception&) {
        throw Error(path + ": corrupt model header");
    }
    if (!header.is_object() || !header.contains("config") || !header["config"].is_object())
        throw Error(path + ": model header has no agent config");
    if (archive) *archive = bytes.substr(16 + len);
    return header;
}

std::string agentFamily(const std::string& preset) {
    if (preset == "crl-d" || preset == "crl-b" || preset == "crl-ba") return "crl";
    if (preset == "sac" || preset == "rl-tee") return preset;
    throw Error("unknown preset '" + preset + "' (expected crl-d, crl-b, crl-ba, sac or rl-tee)");
}

} // namespace teesim::rl
