#!/usr/bin/env bash
# Installs what is missing, builds, and runs the main job: the trainer window on the default
# cohort's default patient. Without a display it renders that patient's view library
# (B-mode beside the label overlay) to PNG files instead and says where they are.
set -euo pipefail
cd "$(dirname "$0")/.."
bash packaging/build.sh
if [ -n "${DISPLAY:-}${WAYLAND_DISPLAY:-}" ]; then
  exec ./build/app/tee-trainer "$@"
fi
echo "run-trainer: no display; rendering the view library instead"
./build/app/tee-cli simulate --all-views --size 256x256 --out out/views
