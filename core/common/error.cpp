#include "common/error.h"

#include <cstdio>
#include <cstdlib>

namespace teesim {

void checkFailed(const char* file, int line, const std::string& what) {
    std::fprintf(stderr, "%s:%d: internal check failed: %s\n", file, line, what.c_str());
    std::fflush(stderr);
    std::abort();
}

std::string numberText(double v) {
    std::ostringstream o;
    o << v;
    return o.str();
}

} // namespace teesim
