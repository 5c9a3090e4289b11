#!/usr/bin/env bash
# Configures and builds the CUDA backend (docs/cuda.md) in build/cuda: -DOSMI_CUDA=ON, -Werror,
# Release, architectures sm_86 / sm_89 (SASS) and sm_90 (SASS + PTX) unless
# CMAKE_CUDA_ARCHITECTURES is given. Needs the CUDA toolkit (nvcc at /usr/local/cuda/bin or
# CUDACXX); no GPU is needed to build.
# Usage: scripts/build_cuda.sh [-j N] [target...]   (default: every target)
set -euo pipefail
cd "$(dirname "$0")/.."
jobs="$(nproc)"
if [[ "${1:-}" == "-j" ]]; then jobs="$2"; shift 2; fi
nvcc="${CUDACXX:-/usr/local/cuda/bin/nvcc}"
if [[ ! -x "$nvcc" ]]; then
  echo "build_cuda.sh: no nvcc at $nvcc (install the CUDA toolkit or set CUDACXX)" >&2
  exit 1
fi
cmake -S . -B build/cuda -G Ninja -DCMAKE_BUILD_TYPE=Release -DOSMI_WERROR=ON -DOSMI_CUDA=ON \
      -DCMAKE_CUDA_COMPILER="$nvcc" ${CUDA_ARCHS:+-DCMAKE_CUDA_ARCHITECTURES="$CUDA_ARCHS"} >/dev/null
if [[ $# -gt 0 ]]; then
  cmake --build build/cuda -j "$jobs" --target "$@"
else
  cmake --build build/cuda -j "$jobs"
fi
