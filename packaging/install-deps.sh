#!/usr/bin/env bash
# Installs the Debian 12 packages the TEE trainer needs to build, test and run.
# Idempotent and non-interactive: installs only what is missing. Run as root.
set -euo pipefail

PACKAGES=(
  build-essential cmake ninja-build ccache pkg-config git
  clang-14 libclang-rt-14-dev
  qt6-base-dev libgl-dev libqt6sql6-sqlite
  libvtk9-dev libgdcm-dev
  libopencv-dev
  libembree-dev
  libtorch-dev libopenblas0-openmp libgloo-dev
  libeigen3-dev nlohmann-json3-dev zlib1g-dev
  xvfb xauth xdotool
  poppler-utils
)

missing=()
for p in "${PACKAGES[@]}"; do
  if ! dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed"; then
    missing+=("$p")
  fi
done

if [ ${#missing[@]} -eq 0 ]; then
  echo "install-deps: all ${#PACKAGES[@]} packages present"
  exit 0
fi

if [ "$(id -u)" -ne 0 ]; then
  echo "install-deps: missing packages: ${missing[*]}; run this script as root" >&2
  exit 1
fi

echo "install-deps: installing ${missing[*]}"
export DEBIAN_FRONTEND=noninteractive
apt-get update -qq
apt-get install -y -qq --no-install-recommends "${missing[@]}"
echo "install-deps: done"
