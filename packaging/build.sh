#!/usr/bin/env bash
# Installs the Debian dependencies (when missing) and builds everything into build/.
set -euo pipefail
cd "$(dirname "$0")/.."
bash packaging/install-deps.sh
cmake --preset release >/dev/null
cmake --build --preset release
