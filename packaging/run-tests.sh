#!/usr/bin/env bash
# Installs what is missing, builds, and runs the whole test suite (CTest, Qt Test), then the
# fast core and CLI tests and every fuzz replay again under AddressSanitizer +
# UndefinedBehaviorSanitizer (the asan-ci test preset, build-asan/; `ctest --preset asan`
# runs all core, CLI and fuzz tests under it).
# TEE_SKIP_ASAN=1 skips the sanitizer pass.
set -euo pipefail
cd "$(dirname "$0")/.."
bash packaging/build.sh
ctest --preset release
if [ "${TEE_SKIP_ASAN:-0}" != "1" ]; then
  cmake --preset asan >/dev/null
  cmake --build --preset asan
  ctest --preset asan-ci
fi
