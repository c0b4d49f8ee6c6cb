#!/usr/bin/env bash
# Installs what is missing, builds, and runs the main job: renders the default patient's six
# standard views (B-mode beside the label overlay) to PNG files and says where they are.
set -euo pipefail
cd "$(dirname "$0")/.."
bash packaging/build.sh
./build/app/tee-cli simulate --all-views --size 256x256 --out out/views "$@"
