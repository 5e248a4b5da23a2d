#!/usr/bin/env bash
# fuzz.sh NAME SECONDS [libFuzzer options...]: fuzzes one parser for a while
# (docs/hardening.md). NAME is a harness of tests/fuzz (body, recording,
# recording_body, table, noise, mapping, bvh, mtmanager, dot, manifest, sto) or
# "all" (SECONDS each, one after the other); "fuzz.sh list" lists them.
#
# Builds build-fuzz/ with clang (scripts/setup.sh installs it), keeps a
# growing corpus in build-fuzz/corpus/NAME (seeded by tests/fuzz/seeds.sh),
# and writes any crash, leak, timeout or out-of-memory input into
# tests/fuzz/regressions/NAME/, where the CI's short runs (CTest fuzz_NAME)
# replay it from then on. On a shared machine run it as `nice -n 19
# scripts/fuzz.sh ...`. JOBS=N runs N processes (libFuzzer -fork=N).
set -euo pipefail
cd "$(dirname "$0")/.."
HARNESSES=(body recording recording_body table noise mapping bvh mtmanager dot manifest sto)
if [ $# -lt 1 ] || [ "$1" = "list" ] || [ "$1" = "-h" ] || [ "$1" = "--help" ]; then
  echo "usage: scripts/fuzz.sh NAME|all SECONDS [libFuzzer options...]"
  echo "harnesses: ${HARNESSES[*]}"
  [ $# -ge 1 ] && [ "$1" = "list" ] && exit 0
  exit 2
fi
NAME=$1
SECONDS_EACH=${2:?"usage: scripts/fuzz.sh NAME|all SECONDS"}
shift 2
BUILD=${FUZZ_BUILD:-build-fuzz}
scripts/setup.sh "$BUILD" -DMOCAP_FUZZ=ON >/dev/null

run_one() {
  local h=$1
  shift
  local corpus="$BUILD/corpus/$h" reg="tests/fuzz/regressions/$h"
  if [ ! -d "$corpus" ]; then tests/fuzz/seeds.sh "$h" "$corpus"; fi
  mkdir -p "$reg"
  local fork=()
  [ -n "${JOBS:-}" ] && fork=(-fork="$JOBS" -ignore_crashes=0)
  local log="$BUILD/fuzz-$h.log"
  local t0 t1 rc execs
  t0=$(date +%s)
  set +e
  ASAN_OPTIONS=detect_leaks=1 UBSAN_OPTIONS=print_stacktrace=1:halt_on_error=1 \
    "$BUILD/tests/fuzz/fuzz_$h" -max_total_time="$SECONDS_EACH" -timeout=10 -rss_limit_mb=2048 -error_exitcode=1 \
    -print_final_stats=1 -artifact_prefix="$reg/" "${fork[@]}" "$@" "$corpus" "$reg" > "$log" 2>&1
  rc=$?
  set -e
  t1=$(date +%s)
  execs=$(sed -n 's/^stat::number_of_executed_units: *//p' "$log" | tail -1)
  [ -z "$execs" ] && execs=$(grep -o '#[0-9]*' "$log" | tail -1 | tr -d '#')
  echo "fuzz_$h: ${execs:-?} executions in $((t1 - t0)) s, corpus $(ls "$corpus" | wc -l) inputs, exit $rc (log $log)"
  if [ $rc -ne 0 ]; then
    grep -E "ERROR|SUMMARY|fuzz: round trip|Test unit written" "$log" | head -20
    return 1
  fi
}

if [ "$NAME" = "all" ]; then
  bad=0
  for h in "${HARNESSES[@]}"; do run_one "$h" "$@" || bad=1; done
  exit $bad
fi
printf '%s\n' "${HARNESSES[@]}" | grep -qx "$NAME" || { echo "fuzz.sh: unknown harness '$NAME' (fuzz.sh list)" >&2; exit 2; }
run_one "$NAME" "$@"
