#include "common/resources.h"

#include "common/error.h"

#include <cstdlib>
#include <filesystem>
#include <system_error>

namespace teesim {

namespace fs = std::filesystem;

std::string resourceDir() {
    if (const char* env = std::getenv("TEE_RESOURCE_DIR"); env && *env) {
        if (fs::is_directory(env)) return env;
        throw Error(std::string("TEE_RESOURCE_DIR=") + env + ": not a directory");
    }
    std::error_code ec;
    const fs::path exe = fs::read_symlink("/proc/self/exe", ec);
    if (!ec) {
        const fs::path installed = exe.parent_path().parent_path() / "share" / "tee-trainer" / "resources";
        if (fs::is_directory(installed)) return installed.string();
    }
    if (fs::is_directory(TEE_SOURCE_RESOURCE_DIR)) return TEE_SOURCE_RESOURCE_DIR;
    throw Error("cannot find the resources folder; set TEE_RESOURCE_DIR");
}

std::string resourcePath(const std::string& relative) {
    return (fs::path(resourceDir()) / relative).string();
}

std::string shippedModelPath(const std::string& cohort) {
    const fs::path dir = fs::path(resourceDir()).parent_path() / "models";
    if (cohort == "laa" && fs::exists(dir / "crl-ba-laa.teemodel")) return (dir / "crl-ba-laa.teemodel").lexically_normal().string();
    return (dir / "crl-ba.teemodel").lexically_normal().string();
}

} // namespace teesim
