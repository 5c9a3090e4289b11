#!/usr/bin/env bash
# Runs the kernel benchmarks and regenerates bench/results/kernels.md + kernels.json.
#   bench/run_kernels.sh [BUILD_DIR] [MIN_TIME_SECONDS] [REPETITIONS] [NAME]
# BUILD_DIR must hold a Release build with bench/gemm_bench and bench/conv_bench. NAME (default
# kernels) names the report, NAME.md / NAME.json, and, for another name, the raw JSON
# NAME_gemm_raw.json / NAME_conv_raw.json: a run on another CPU (kernels_zen3) does not
# overwrite the reference machine's report.
set -euo pipefail
root="$(cd "$(dirname "$0")/.." && pwd)"
build="${1:-$root/build/release}"
min_time="${2:-0.2}"
reps="${3:-3}"
name="${4:-kernels}"
raw_prefix=""
[ "$name" = kernels ] || raw_prefix="${name}_"
out="$root/bench/results"
mkdir -p "$out"
tmp="$(mktemp -d)"
trap 'rm -rf "$tmp"' EXIT
# Peers at their best on 2 cores: OpenMP (oneDNN, Eigen) and OpenBLAS threads are set per
# benchmark from the code; passive waiting stops idle OpenMP/OpenBLAS threads from spinning
# against the next benchmark (and against ours).
export OMP_WAIT_POLICY=PASSIVE
. "$root/bench/openblas_env.sh"
osmi_openblas_env
# Random interleaving runs the repetitions of all benchmarks in a shuffled order instead of each
# benchmark's back to back, so the implementations in a report row are sampled across the same
# stretch of a shared host's drifting load (the report takes each one's best repetition).
# OSMI_BENCH_INTERLEAVE=0 restores Google Benchmark's default order.
[ "${OSMI_BENCH_INTERLEAVE:-1}" = 1 ] && ileave=true || ileave=false
common=(--benchmark_min_time="$min_time" --benchmark_repetitions="$reps" --benchmark_format=console
        --benchmark_enable_random_interleaving="$ileave" --benchmark_context=osmi_random_interleaving="$ileave")
"$build/bench/gemm_bench" "${common[@]}" --benchmark_out="$tmp/gemm.json" --benchmark_out_format=json \
  ${OSMI_GEMM_FILTER:+--benchmark_filter="$OSMI_GEMM_FILTER"}
"$build/bench/conv_bench" "${common[@]}" --benchmark_out="$tmp/conv.json" --benchmark_out_format=json \
  ${OSMI_CONV_FILTER:+--benchmark_filter="$OSMI_CONV_FILTER"}
# PyTorch on the backbone's same 52 convs (the issue's "backbone >= 1.4x PyTorch" peer), on the paper
# checkpoint run_model.sh uses (made once, 1.1 GB, under out/bench). OSMI_BACKBONE_TORCH=0 skips it.
torch_json=()
if [ "${OSMI_BACKBONE_TORCH:-1}" = 1 ]; then
  ck="$root/out/bench/paper.safetensors"
  mkdir -p "$root/out/bench"
  [ -f "$ck" ] || /usr/bin/python3 "$root/models/make_checkpoint.py" --config paper --seed 0 -o "$ck" >/dev/null
  /usr/bin/python3 "$root/bench/model_peer.py" --part backbone --checkpoint "$ck" --threads 1,2 --runs 5 \
    --json "$tmp/torch_backbone.json"
  cp "$tmp/torch_backbone.json" "$out/${raw_prefix}backbone_torch_raw.json"
  torch_json=("$tmp/torch_backbone.json")
fi
cp "$tmp/gemm.json" "$out/${raw_prefix}gemm_raw.json"
cp "$tmp/conv.json" "$out/${raw_prefix}conv_raw.json"
(cd "$root" && /usr/bin/python3 bench/report_kernels.py "$out/$name.md" "$out/$name.json" \
  "$tmp/gemm.json" "$tmp/conv.json" "${torch_json[@]}")
echo "wrote $out/$name.md"
