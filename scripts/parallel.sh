# A small job pool for the scripts (sourced, not run): commands run in the background, at most
# $par_jobs at once (default: one per CPU), each with its output captured; par_wait prints the
# outputs in the order the commands were started, so a log reads the same however they finished.
#   source scripts/parallel.sh
#   par_run <label> <command...>    # start (waits for a free slot first)
#   par_wait                        # wait for all; fails if any failed, labels in PAR_FAILED
# Used by fuzz.sh (one libFuzzer target per CPU) and test_cpu_variants.sh (one qemu variant per
# CPU). It owns an EXIT trap that removes its temporary directory.
par_jobs="${par_jobs:-$(nproc)}"
_par_dir=$(mktemp -d)
trap 'rm -rf "$_par_dir"' EXIT
_par_n=0
PAR_FAILED=()

par_run() {
  local i=$_par_n label=$1
  shift
  _par_n=$((_par_n + 1))
  printf '%s\n' "$label" >"$_par_dir/$i.label"
  while [ "$(jobs -rp | wc -l)" -ge "$par_jobs" ]; do wait -n || true; done
  # The status goes to a file: `wait -n` above may already have reaped this job.
  ( if "$@" >"$_par_dir/$i.log" 2>&1; then echo 0; else echo 1; fi >"$_par_dir/$i.rc" ) &
}

par_wait() {
  wait
  local i
  PAR_FAILED=()
  for ((i = 0; i < _par_n; ++i)); do
    cat "$_par_dir/$i.log" 2>/dev/null || true
    [ "$(cat "$_par_dir/$i.rc" 2>/dev/null)" = 0 ] || PAR_FAILED+=("$(cat "$_par_dir/$i.label")")
  done
  _par_n=0
  rm -f "$_par_dir"/*
  [ ${#PAR_FAILED[@]} -eq 0 ]
}
