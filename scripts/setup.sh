#!/usr/bin/env bash
# Installs every Debian package osmi needs. Idempotent and non-interactive.
set -euo pipefail
PKGS=(
  build-essential cmake ninja-build pkg-config git
  libflatbuffers-dev flatbuffers-compiler
  libopencv-dev libeigen3-dev nlohmann-json3-dev
  libbenchmark-dev googletest libgtest-dev
  python3-torch python3-numpy python3-pot python3-pil python3-xxhash
  libopenblas-dev libdnnl-dev
  g++-aarch64-linux-gnu g++-arm-linux-gnueabihf qemu-user
  clang libclang-rt-14-dev
)
missing=()
for p in "${PKGS[@]}"; do
  dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing+=("$p")
done
if [ "${#missing[@]}" -gt 0 ]; then
  SUDO=""; [ "$(id -u)" -ne 0 ] && SUDO="sudo"
  export DEBIAN_FRONTEND=noninteractive
  $SUDO apt-get update -qq
  $SUDO apt-get install -y -qq --no-install-recommends "${missing[@]}"
fi
echo "setup: all ${#PKGS[@]} packages present"
