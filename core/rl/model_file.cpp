#include "rl/model_file.h"

#include "common/atomic_file.h"
#include "common/error.h"
#include "common/memory.h"

#include <cstdio>
#include <cstring>
#include <filesystem>
#include <mutex>

#include <zlib.h>
#include <fstream>
#include <iterator>

namespace teesim::rl {

namespace {
constexpr char kMagic[8] = {'T', 'E', 'E', 'M', 'O', 'D', 'E', 'L'};
constexpr uint32_t kFirstChecksummedVersion = 2;  // version 1 files end with the archive, unchecked

uint32_t crc32Of(const std::string& bytes, size_t n) {
    return uint32_t(crc32(0L, reinterpret_cast<const Bytef*>(bytes.data()), uInt(n)));
}
} // namespace

// Layout (little-endian): magic[8], version u32, header length u32, header JSON, archive
// length u64, archive, CRC-32 (zlib) u32 of everything before it.
void writeModelFile(const std::string& path, const Json& header, const std::string& archive) {
    const std::string json = header.dump();
    std::string out(kMagic, sizeof kMagic);
    const uint32_t version = kModelFormatVersion, len = uint32_t(json.size());
    const uint64_t archiveLen = archive.size();
    out.append(reinterpret_cast<const char*>(&version), 4);
    out.append(reinterpret_cast<const char*>(&len), 4);
    out += json;
    out.append(reinterpret_cast<const char*>(&archiveLen), 8);
    out += archive;
    const uint32_t crc = crc32Of(out, out.size());
    out.append(reinterpret_cast<const char*>(&crc), 4);
    writeFileAtomic(path, out);
}

Json parseModelFile(const std::string& path, std::string* archive, uint32_t* versionOut) {
    std::ifstream in(path, std::ios::binary);
    if (!in) throw Error(path + ": cannot open model file");
    // The file, then its archive and the networks built from it: about three times its size.
    std::error_code ec;
    const auto size = std::filesystem::file_size(path, ec);
    if (!ec) requireMemory(path, 3 * uint64_t(size), "to load this model file");
    std::string bytes((std::istreambuf_iterator<char>(in)), {});
    if (bytes.size() < 16 || std::memcmp(bytes.data(), kMagic, 8) != 0) throw Error(path + ": not a TEE trainer model file");
    uint32_t version, len;
    std::memcpy(&version, bytes.data() + 8, 4);
    std::memcpy(&len, bytes.data() + 12, 4);
    if (version < 1 || version > kModelFormatVersion)
        throw Error(path + ": model format version " + std::to_string(version) + ", this build reads versions 1.." +
                    std::to_string(kModelFormatVersion));
    if (bytes.size() < 16 + size_t(len)) throw Error(path + ": truncated model file (header)");
    size_t archiveAt = 16 + size_t(len), archiveLen = bytes.size() - archiveAt;
    if (version >= kFirstChecksummedVersion) {
        // Archive length, archive, checksum: nothing missing, nothing after it, no bit changed.
        if (bytes.size() < archiveAt + 8 + 4) throw Error(path + ": truncated model file (archive length)");
        uint64_t n;
        std::memcpy(&n, bytes.data() + archiveAt, 8);
        archiveAt += 8;
        if (n > bytes.size() - archiveAt - 4 ) throw Error(path + ": truncated model file (archive)");
        if (archiveAt + n + 4 != bytes.size())
            throw Error(path + ": " + std::to_string(bytes.size() - archiveAt - n - 4) + " unexpected bytes after the model (checksum mismatch)");
        archiveLen = size_t(n);
        uint32_t stored;
        std::memcpy(&stored, bytes.data() + archiveAt + n, 4);
        if (stored != crc32Of(bytes, archiveAt + n)) throw Error(path + ": checksum mismatch (the file is corrupted)");
    } else {
        static std::mutex warned;
        std::lock_guard<std::mutex> lock(warned);
        std::fprintf(stderr, "warning: %s: model file of format 1, without a checksum: corruption cannot be detected (re-save it with this build)\n",
                     path.c_str());
    }
    Json header;
    try {
        header = Json::parse(bytes.substr(16, len));
    } catch (const std::exception&) {
        throw Error(path + ": corrupt model header");
    }
    if (!header.is_object() || !header.contains("config") || !header["config"].is_object())
        throw Error(path + ": model header has no agent config");
    if (header.contains("kind") && header["kind"] != "model" && header["kind"] != "checkpoint")
        throw Error(path + ": model header: field 'kind' must be \"model\" or \"checkpoint\"");
    if (header.contains("extra") && header["extra"].is_null()) header.erase("extra");  // written without one
    if (header.contains("extra") && !header["extra"].is_object()) throw Error(path + ": model header: field 'extra' must be an object");
    if (archive) *archive = bytes.substr(archiveAt, archiveLen);
    if (versionOut) *versionOut = version;
    return header;
}


} // namespace teesim::rl
