// The fuzz targets under the normal compiler (ctest): every corpus file, then a bounded
// number of deterministic mutations of them, through LLVMFuzzerTestOneInput. A finding
// aborts (the test fails with the reader's message); the seed replays it exactly.
//   fuzz_<reader> [--mutations N] [--seed S] CORPUS_DIR_OR_FILE...
#include "common/rng.h"

#include <algorithm>
#include <csignal>
#include <fcntl.h>
#include <unistd.h>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <string>
#include <vector>

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size);

namespace {
using Bytes = std::vector<uint8_t>;

// Mutations in the spirit of libFuzzer's: bit flips, interesting values at random offsets
// (also over length and count fields), erased, inserted and duplicated ranges, truncation,
// splices of two inputs, and JSON-aware token swaps for text inputs.
class Mutator {
public:
    explicit Mutator(uint64_t seed) : m_rng(seed) {}

    Bytes mutate(const std::vector<Bytes>& corpus) {
        Bytes b = corpus[pick(corpus.size())];
        const int n = 1 + int(pick(4));
        for (int i = 0; i < n; ++i) once(b, corpus);
        return b;
    }

private:
    size_t pick(size_t n) { return n == 0 ? 0 : size_t(m_rng.nextU64() % n); }

    void once(Bytes& b, const std::vector<Bytes>& corpus) {
        static const uint32_t kInteresting[] = {0, 1, 0x7f, 0x80, 0xff, 0x7fff, 0x8000, 0xffff, 0x7fffffff, 0x80000000u, 0xffffffffu, 16, 64, 100, 255, 256};
        static const char* kTokens[] = {"null", "true", "[]", "{}", "\"\"", "-1", "0", "1e309", "-1e309", "NaN", "65536", "2147483648",
                                        "9999999999999999999", "0.0", "\"x\"", "[1,2,3]", "{\"a\":1}", ",", ":", "\"", "\\u0000"};
        switch (pick(b.empty() ? 3 : 9)) {
        case 0: {  // insert random bytes
            const size_t at = pick(b.size() + 1), n = 1 + pick(16);
            Bytes ins(n);
            for (auto& c : ins) c = uint8_t(m_rng.nextU64());
            b.insert(b.begin() + long(at), ins.begin(), ins.end());
            break;
        }
        case 1: {  // append garbage or a piece of another input
            const Bytes& o = corpus[pick(corpus.size())];
            if (o.empty()) break;
            const size_t from = pick(o.size()), n = 1 + pick(std::min<size_t>(o.size() - from, 4096));
            b.insert(b.end(), o.begin() + long(from), o.begin() + long(from + n));
            break;
        }
        case 2: {  // JSON token in place of another token, or inserted
            const std::string tok = kTokens[pick(std::size(kTokens))];
            const size_t at = pick(b.size() + 1);
            size_t end = at;
            while (end < b.size() && end - at < 24 && std::strchr(",:]}\n", char(b[end])) == nullptr) ++end;
            if (pick(2)) b.erase(b.begin() + long(at), b.begin() + long(end));
            b.insert(b.begin() + long(std::min(at, b.size())), tok.begin(), tok.end());
            break;
        }
        case 3: b[pick(b.size())] ^= uint8_t(1u << pick(8)); break;
        case 4: b[pick(b.size())] = uint8_t(m_rng.nextU64()); break;
        case 5: {  // an interesting 1-, 2- or 4-byte value
            const uint32_t v = kInteresting[pick(std::size(kInteresting))];
            const size_t width = size_t(1) << pick(3), at = pick(b.size());
            for (size_t i = 0; i < width && at + i < b.size(); ++i) b[at + i] = uint8_t(v >> (8 * i));
            break;
        }
        case 6: {  // erase a range
            const size_t at = pick(b.size()), n = 1 + pick(std::min<size_t>(b.size() - at, 256));
            b.erase(b.begin() + long(at), b.begin() + long(at + n));
            break;
        }
        case 7: b.resize(pick(b.size())); break;  // truncate
        case 8: {  // duplicate a range
            const size_t at = pick(b.size()), n = 1 + pick(std::min<size_t>(b.size() - at, 64));
            const Bytes piece(b.begin() + long(at), b.begin() + long(at + n));
            b.insert(b.begin() + long(pick(b.size() + 1)), piece.begin(), piece.end());
            break;
        }
        }
    }

    teesim::Rng m_rng;
};

// The input being run, written out by the crash handler so that a finding can be replayed
// with the target alone (fuzz_<reader> crash-fuzz_<reader>.bin, or the libFuzzer build).
const Bytes* gCurrent = nullptr;
long gIndex = -1;
std::string gCrashFile = "crash-input.bin";

void onCrash(int sig) {
    if (gCurrent) {
        const int fd = ::open(gCrashFile.c_str(), O_WRONLY | O_CREAT | O_TRUNC, 0644);
        if (fd >= 0) {
            ssize_t ignored = ::write(fd, gCurrent->data(), gCurrent->size());
            (void)ignored;
            ::close(fd);
        }
        const std::string msg = "fuzz replay: finding; the input is in " + gCrashFile + " (working folder)\n";
        ssize_t ignored = ::write(2, msg.data(), msg.size());
        (void)ignored;
    }
    std::signal(sig, SIG_DFL);
    std::raise(sig);
}

Bytes readFile(const std::filesystem::path& p) {
    std::ifstream in(p, std::ios::binary);
    return Bytes((std::istreambuf_iterator<char>(in)), {});
}
} // namespace

int main(int argc, char** argv) {
    long mutations = 2000;
    uint64_t seed = 1;
    std::vector<std::filesystem::path> files;
    for (int i = 1; i < argc; ++i) {
        const std::string a = argv[i];
        if (a == "--mutations" && i + 1 < argc) mutations = std::atol(argv[++i]);
        else if (a == "--seed" && i + 1 < argc) seed = std::strtoull(argv[++i], nullptr, 10);
        else if (std::filesystem::is_directory(a)) {
            for (const auto& e : std::filesystem::directory_iterator(a))
                if (e.is_regular_file()) files.push_back(e.path());
        } else if (std::filesystem::is_regular_file(a)) files.push_back(a);
        else {
            std::fprintf(stderr, "%s: no such corpus file or folder\n", a.c_str());
            return 2;
        }
    }
    std::sort(files.begin(), files.end());
    if (files.empty()) {
        std::fprintf(stderr, "usage: %s [--mutations N] [--seed S] CORPUS_DIR_OR_FILE...\n", argv[0]);
        return 2;
    }
    gCrashFile = "crash-" + std::filesystem::path(argv[0]).filename().string() + ".bin";
    for (int sig : {SIGABRT, SIGSEGV, SIGBUS, SIGFPE, SIGILL}) std::signal(sig, onCrash);
    std::vector<Bytes> corpus;
    for (const auto& f : files) corpus.push_back(readFile(f));
    for (const Bytes& b : corpus) {
        gCurrent = &b;
        LLVMFuzzerTestOneInput(b.data(), b.size());
    }
    Mutator m(seed);
    for (long i = 0; i < mutations; ++i) {
        const Bytes b = m.mutate(corpus);
        gCurrent = &b;
        gIndex = i;
        LLVMFuzzerTestOneInput(b.data(), b.size());
    }
    gCurrent = nullptr;
    std::printf("%s: %zu corpus files and %ld mutations (seed %llu): no findings\n", argv[0], corpus.size(), mutations,
                static_cast<unsigned long long>(seed));
    return 0;
}
