#include "fuzz_target.h"

#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <unistd.h>

namespace teesim::fuzz {

std::string scratchDir() {
    // Never destroyed: the exit handler that removes the folder runs after static destructors.
    static const std::string* dir = [] {
        namespace fs = std::filesystem;
        const fs::path base = fs::exists("/dev/shm") ? fs::path("/dev/shm") : fs::temp_directory_path();
        // A new folder with a unique name (mkdtemp), never one an earlier run left behind.
        std::string pattern = (base / "tee-fuzz-XXXXXX").string();
        if (!::mkdtemp(pattern.data())) {
            std::perror(("fuzz: cannot create a folder like " + pattern).c_str());
            std::abort();
        }
        auto* path = new std::string(pattern);
        // Removed at exit; a crashed run leaves it for inspection.
        std::atexit([] { std::error_code ec; std::filesystem::remove_all(scratchDir(), ec); });
        return path;
    }();
    return *dir;
}

std::string writeInput(const uint8_t* data, size_t size, const std::string& name) {
    const std::string path = scratchDir() + "/" + name;
    std::ofstream out(path, std::ios::binary | std::ios::trunc);
    out.write(reinterpret_cast<const char*>(data), std::streamsize(size));
    if (!out) {
        std::fprintf(stderr, "fuzz: cannot write %s\n", path.c_str());
        std::abort();
    }
    return path;
}

} // namespace teesim::fuzz
