#pragma once
// The project namespace is teesim, not tee: glibc declares a global function tee(2) in
// <fcntl.h>, which clashes with a namespace of that name.
// Errors and invariant checks.
//  - teesim::Error: bad user input (a file, a field, an argument), caught at the app boundary.
//  - TEE_CHECK*: invariants of the program itself; always on, abort with the operands.

#include <sstream>
#include <stdexcept>
#include <string>

namespace teesim {

// An error caused by input the user controls; the message names the file/field and problem.
class Error : public std::runtime_error {
public:
    explicit Error(const std::string& message) : std::runtime_error(message) {}
};

// An error in the command line (the CLI prints usage and exits with code 2).
class UsageError : public Error {
public:
    using Error::Error;
};

[[noreturn]] void checkFailed(const char* file, int line, const std::string& what);

// A number as messages write it (the stream's shortest form: 1.5, 2, 1e+09).
std::string numberText(double v);

} // namespace teesim

#define TEE_CHECK(cond)                                                                      \
    do {                                                                                     \
        if (!(cond)) ::teesim::checkFailed(__FILE__, __LINE__, "CHECK(" #cond ")");             \
    } while (0)

#define TEE_CHECK_OP(a, op, b)                                                               \
    do {                                                                                     \
        const auto& tee_a_ = (a);                                                            \
        const auto& tee_b_ = (b);                                                            \
        if (!(tee_a_ op tee_b_)) {                                                           \
            std::ostringstream tee_os_;                                                      \
            tee_os_ << "CHECK(" #a " " #op " " #b ") with " << tee_a_ << " vs " << tee_b_;   \
            ::teesim::checkFailed(__FILE__, __LINE__, tee_os_.str());                           \
        }                                                                                    \
    } while (0)

#define TEE_CHECK_EQ(a, b) TEE_CHECK_OP(a, ==, b)
#define TEE_CHECK_LT(a, b) TEE_CHECK_OP(a, <, b)
#define TEE_CHECK_LE(a, b) TEE_CHECK_OP(a, <=, b)
#define TEE_CHECK_GE(a, b) TEE_CHECK_OP(a, >=, b)
#define TEE_CHECK_GT(a, b) TEE_CHECK_OP(a, >, b)
