#!/usr/bin/env bash
# Builds the libFuzzer harnesses (tests/fuzz, clang, ASan+UBSan) in build-fuzz/ and runs each for a bounded time.
#   bash scripts/fuzz.sh            # 60 s per harness
#   bash scripts/fuzz.sh 3600       # an hour per harness
#   JWM_FUZZ_ONLY="safetensors run_config" bash scripts/fuzz.sh 600   # some harnesses only
# Each harness starts from its seed corpus tests/fuzz/corpus/<harness>/ (read only; made by
# tests/fuzz/make_corpus.sh) plus tests/fuzz/regressions/<harness>/ (every crash found so far, run first as
# part of the corpus) and grows build-fuzz/corpus/<harness>/, which later runs reuse. A crash leaves
# its input in build-fuzz/artifacts/<harness>/ (reproduce: build-fuzz/fuzz_<harness> <file>) and makes the
# script exit 1. The summary (executions, libFuzzer's cov:/ft: figures, corpus size) is printed and
# written to build-fuzz/fuzz-summary.txt.
# The file-level HDF5 harnesses (trajectory_file, feature_cache_file: arbitrary bytes through the seal check and
# the forked probe, ~100 ms per input) are not fuzzed for the time given: each run replays their seed corpus and
# every regression once (the crash isolation stays tested), and the in-process harnesses trajectory and
# feature_cache (tests/fuzz/fuzz_hdf5_edit.h) fuzz the readers. JWM_FUZZ_ONLY=trajectory_file fuzzes one anyway.
# Env: JWM_FUZZ_BUILD_DIR (build-fuzz), JWM_JOBS (nproc; build only), JWM_FUZZ_ONLY (harness names).
set -euo pipefail
cd "$(dirname "$0")/.."
SECONDS_PER=${1:-60}
[[ "$SECONDS_PER" =~ ^[1-9][0-9]*$ ]] || { echo "fuzz.sh: seconds '$SECONDS_PER': expected a positive integer" >&2; exit 2; }
B="${JWM_FUZZ_BUILD_DIR:-build-fuzz}"
JOBS="${JWM_JOBS:-$(nproc)}"
HARNESSES=(${JWM_FUZZ_ONLY:-safetensors trajectory feature_cache model_config run_config actions_csv eval_records run_dir})
REPLAY=()  # (a failing command substitution here ended the script under set -e whenever JWM_FUZZ_ONLY was set)
if [ -z "${JWM_FUZZ_ONLY:-}" ]; then REPLAY=(trajectory_file feature_cache_file); fi
command -v clang++ > /dev/null || { echo "fuzz.sh: clang++ missing (bash scripts/install-deps.sh)" >&2; exit 1; }

cmake -S . -B "$B" -G Ninja -DJWM_FUZZ=ON -DCMAKE_C_COMPILER=clang -DCMAKE_CXX_COMPILER=clang++ > "$B.configure.log" 2>&1 \
  || { cat "$B.configure.log" >&2; exit 1; }
rm -f "$B.configure.log"
nice -n 10 cmake --build "$B" -j "$JOBS" --target fuzz_all

# Inputs are written to a temp file per process: keep it in memory when possible.
TMPDIR=$( [ -d /dev/shm ] && [ -w /dev/shm ] && echo /dev/shm || echo "${TMPDIR:-/tmp}" )
export TMPDIR
export ASAN_OPTIONS=${ASAN_OPTIONS:-detect_leaks=1:abort_on_error=1:symbolize=1}
export LSAN_OPTIONS=${LSAN_OPTIONS:-suppressions=$PWD/tests/fuzz/lsan.supp:print_suppressions=0}
# A damaged HDF5 file can make libhdf5 loop; jwm's probe gives up after JWM_H5_PROBE_SECONDS (60 by default,
# data/hdf5_util.h) and reports the file as damaged: below libFuzzer's -timeout, so a loop is a clean refusal.
export JWM_H5_PROBE_SECONDS=${JWM_H5_PROBE_SECONDS:-3}
export UBSAN_OPTIONS=${UBSAN_OPTIONS:-print_stacktrace=1:halt_on_error=1}
summary="$B/fuzz-summary.txt"
printf '%-18s %8s %12s %8s %8s %8s %s\n' harness seconds executions cov ft corpus result > "$summary"
failed=0
for h in "${HARNESSES[@]}"; do
  [ -x "$B/fuzz_$h" ] || { echo "fuzz.sh: no harness '$h'" >&2; exit 2; }
  mkdir -p "$B/corpus/$h" "$B/artifacts/$h"
  log="$B/fuzz_$h.log"
  echo "fuzz: $h for ${SECONDS_PER} s"
  rc=0
  nice -n 10 "$B/fuzz_$h" -max_total_time="$SECONDS_PER" -timeout=10 -rss_limit_mb=2048 -print_final_stats=1 \
    -artifact_prefix="$B/artifacts/$h/" "$B/corpus/$h" "tests/fuzz/corpus/$h" \
    $( [ -d "tests/fuzz/regressions/$h" ] && echo "tests/fuzz/regressions/$h" ) > "$log" 2>&1 || rc=$?
  execs=$(sed -n 's/^stat::number_of_executed_units: *//p' "$log" | tail -1)
  covline=$(grep -E '^#[0-9]+.*cov: ' "$log" | tail -1 || true)
  cov=$(sed -n 's/.* cov: \([0-9]*\).*/\1/p' <<< "$covline")
  ft=$(sed -n 's/.* ft: \([0-9]*\).*/\1/p' <<< "$covline")
  n=$(find "$B/corpus/$h" -type f | wc -l)
  if [ $rc -eq 0 ]; then result=ok; else result="CRASH (exit $rc, see $log and $B/artifacts/$h/)"; failed=$((failed + 1)); fi
  printf '%-18s %8s %12s %8s %8s %8s %s\n' "$h" "$SECONDS_PER" "${execs:-?}" "${cov:-?}" "${ft:-?}" "$n" "$result" >> "$summary"
  if [ $rc -ne 0 ]; then grep -E "ERROR|SUMMARY|terminate|what\(\)" "$log" | head -5 >&2 || true; fi
done
for h in "${REPLAY[@]}"; do
  log="$B/fuzz_$h.log"
  mapfile -t inputs < <(find "tests/fuzz/corpus/$h" "tests/fuzz/regressions/$h" -type f 2>/dev/null | sort)
  echo "fuzz: $h: replaying ${#inputs[@]} corpus and regression inputs"
  rc=0
  nice -n 10 "$B/fuzz_$h" -timeout=10 -rss_limit_mb=2048 "${inputs[@]}" > "$log" 2>&1 || rc=$?
  if [ $rc -eq 0 ]; then result=ok; else result="CRASH (exit $rc, see $log)"; failed=$((failed + 1)); fi
  printf '%-18s %8s %12s %8s %8s %8s %s\n' "$h" replay "${#inputs[@]}" - - - "$result" >> "$summary"
  if [ $rc -ne 0 ]; then grep -E "ERROR|SUMMARY|terminate|what\(\)" "$log" | head -5 >&2 || true; fi
done
cat "$summary"
[ $failed -eq 0 ] || { echo "fuzz.sh: $failed harness(es) crashed" >&2; exit 1; }
