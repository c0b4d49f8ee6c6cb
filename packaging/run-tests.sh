#!/usr/bin/env bash
# Installs what is missing, builds, and runs the whole test suite (CTest, Qt Test).
set -euo pipefail
cd "$(dirname "$0")/.."
bash packaging/build.sh
ctest --preset release
