#!/usr/bin/env bash
# Installs what is missing, builds, and runs the whole test suite (CTest, Qt Test), then the
# core, CLI and fuzz-replay tests again under AddressSanitizer + UndefinedBehaviorSanitizer
# (the asan preset, build-asan/). TEE_SKIP_ASAN=1 skips the sanitizer pass.
set -euo pipefail
cd "$(dirname "$0")/.."
bash packaging/build.sh
ctest --preset release
if [ "${TEE_SKIP_ASAN:-0}" != "1" ]; then
  cmake --preset asan >/dev/null
  cmake --build --preset asan
  ctest --preset asan
fi
