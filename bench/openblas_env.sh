# Sourced by run_kernels.sh and run_model.sh: lets OpenBLAS (the GEMM peer, and PyTorch's nn.Linear,
# which runs through it) pick its own kernels for this CPU, as a peer at its best would.
# The sandbox these benchmarks run in exports OPENBLAS_CORETYPE=Haswell and OPENBLAS_L2_SIZE=512
# to every process. On an AVX-512 CPU that forces OpenBLAS's AVX2 kernels and a 512 KiB L2
# blocking: on Zen 5 (session 22; OpenBLAS 0.3.21 detects it as Cooperlake), 300x2048x2048 at
# 1 thread ran at 85 GFLOP/s forced against 110-150 with its own choice. So both are unset here;
# OSMI_BENCH_OPENBLAS_CORETYPE=NAME sets a core on purpose. gemm_bench prints and records the
# core OpenBLAS used ("openblas core: NAME", context key openblas_core), and the reports show it.
osmi_openblas_env() {
  unset OPENBLAS_CORETYPE OPENBLAS_L2_SIZE
  if [ -n "${OSMI_BENCH_OPENBLAS_CORETYPE:-}" ]; then
    export OPENBLAS_CORETYPE="$OSMI_BENCH_OPENBLAS_CORETYPE"
  fi
}
