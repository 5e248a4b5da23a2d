#!/usr/bin/env bash
# smoke.sh BIN NAME RUNS: the short fuzz run of CI (CTest fuzz_NAME): the
# harness BIN on a fresh copy of its seed corpus (tests/fuzz/seeds.sh) plus
# every regression input kept in tests/fuzz/regressions/NAME, for a fixed
# number of executions with a fixed seed, so that an input that crashed once
# is run again every time. A crash, a leak, a timeout (10 s) or a round trip
# that does not hold fails it; the input is left in the scratch folder.
# scripts/fuzz.sh NAME SECONDS is the long run.
set -euo pipefail
BIN=$(cd "$(dirname "$1")" && pwd)/$(basename "$1")
NAME=$2
RUNS=${3:-20000}
HERE=$(cd "$(dirname "$0")" && pwd)
WORK=$(mktemp -d "${TMPDIR:-/tmp}/mocap-fuzz-$NAME.XXXXXX")
trap 'rm -rf "$WORK"' EXIT
"$HERE/seeds.sh" "$NAME" "$WORK/corpus"
REG="$HERE/regressions/$NAME"
mkdir -p "$WORK/reg"
[ -d "$REG" ] && cp "$REG"/* "$WORK/reg/" 2>/dev/null || true
n_seeds=$(ls "$WORK/corpus" | wc -l)
n_reg=$(ls "$WORK/reg" | wc -l)
cd "$WORK"
t0=$(date +%s.%N)
set +e
"$BIN" -runs="$RUNS" -seed=1 -timeout=10 -rss_limit_mb=2048 -error_exitcode=1 -print_final_stats=1 -artifact_prefix="$WORK/" \
  "$WORK/corpus" "$WORK/reg" > "$WORK/log" 2>&1
rc=$?
set -e
t1=$(date +%s.%N)
execs=$(sed -n 's/^stat::number_of_executed_units: *//p' "$WORK/log" | tail -1)
echo "fuzz_$NAME: ${execs:-?} executions in $(awk "BEGIN {printf \"%.1f\", $t1 - $t0}") s, $n_seeds seeds + $n_reg regression inputs, exit $rc"
if [ $rc -ne 0 ]; then
  tail -n 60 "$WORK/log"
  trap - EXIT
  echo "fuzz_$NAME: the failing input is in $WORK (keep it in $REG once fixed)"
  exit 1
fi
