#!/usr/bin/env bash
# Long libFuzzer runs of every reader: builds the fuzz preset (clang 14, ASan + UBSan) into
# build-fuzz/, writes the seed corpus with the project's own writers, and runs each target for
# SECONDS (default 600), JOBS at a time (default 2). Findings are written to
# build-fuzz/findings/<target>-crash-* (replay one: build-fuzz/tests/fuzz/fuzz_<target> FILE);
# the grown corpora stay in build-fuzz/corpus/ for the next run.
#   bash packaging/run-fuzzers.sh [SECONDS] [TARGET...]
set -euo pipefail
cd "$(dirname "$0")/.."
seconds=${1:-600}
shift || true
targets=("$@")
[ ${#targets[@]} -gt 0 ] || targets=(nifti landmarks tissues views run_config model replay class_map dicom curriculum progress_db)
jobs=${JOBS:-2}
cmake --preset fuzz >/dev/null
cmake --build --preset fuzz
mkdir -p build-fuzz/corpus build-fuzz/findings
# The seeds join what earlier runs found.
TEE_RESOURCE_DIR="$PWD/resources" build-fuzz/tests/fuzz/fuzz-seeds build-fuzz/seeds >/dev/null
for t in "${targets[@]}"; do
  mkdir -p build-fuzz/corpus/$t
  cp -n build-fuzz/seeds/$t/* build-fuzz/corpus/$t/
done
status=0
run() {
  local t=$1
  (cd build-fuzz/findings && TEE_RESOURCE_DIR="$OLDPWD/resources" \
     UBSAN_OPTIONS=print_stacktrace=1:halt_on_error=1 ASAN_OPTIONS=detect_leaks=1 \
     ../tests/fuzz/fuzz_$t -max_total_time="$seconds" -rss_limit_mb=4096 -timeout=25 -close_fd_mask=2 \
       -artifact_prefix="$t-" ../corpus/$t > ../fuzz_$t.log 2>&1) \
    && echo "fuzz_$t: $(grep -o 'Done [0-9]* runs in [0-9]* second(s)' build-fuzz/fuzz_$t.log | tail -1): no findings" \
    || { echo "fuzz_$t: FINDING, see build-fuzz/fuzz_$t.log and build-fuzz/findings/"; return 1; }
}
pids=()
for t in "${targets[@]}"; do
  run "$t" &
  pids+=($!)
  if [ ${#pids[@]} -ge "$jobs" ]; then wait "${pids[0]}" || status=1; pids=("${pids[@]:1}"); fi
done
for p in "${pids[@]}"; do wait "$p" || status=1; done
exit $status
