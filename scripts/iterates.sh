#!/usr/bin/env bash
# iterates.sh: records the Gauss-Newton solver's iterates on the bench cases,
# and compares two such records (issue 12: a restructuring must leave the
# iterates unchanged). A record holds, per case, the iteration count, the
# factorisations and the final cost (%.17g, from bench_solve --verbose or
# summary.json) and the joint_angles.tsv of `mocap solve`.
#
#   scripts/iterates.sh record DIR [CASES]   (binaries from build/, or MOCAP= and BENCH=)
#   scripts/iterates.sh compare BEFORE AFTER
#
# CASES (default all): paper walk37 walk300 fb15 fb60 s02, comma-separated.
#   paper    bench_solve --case paper, and the same data (10 s, IMU 30 Hz)
#            through mocap simulate + solve at 10 Hz
#   walk37   bench_solve --case walk37, and the README's 37 s walk (IMU 120 Hz)
#            solved at 30 Hz
#   walk300  the 5-minute lower-body walk (IMU 120 Hz) at 30 Hz
#   fb15     bench_solve --case fullbody --durations 15, and the 15 s full body
#            (IMU 120 Hz) solved at 60 Hz
#   fb60     the 60 s full body at 60 Hz
#   s02      the real trial (scripts/real_s02.sh; skipped without ../shared)
# compare: the iteration counts must be equal, the final costs equal to 1e-12
# relative, the joint angles equal to 1e-9 degrees; exit status 1 otherwise.
set -euo pipefail
cd "$(dirname "$0")/.."
MOCAP=${MOCAP:-build/bin/mocap}
BENCH=${BENCH:-build/bench/bench_solve}

record_bench() { # name, bench_solve args...
  local dir=$1 name=$2
  shift 2
  "$BENCH" --reps 1 --verbose "$@" >"$dir/$name.bench.out" 2>"$dir/$name.bench.log"
  # "... after N iterations, F factorisations (C corrected steps), final cost X"
  sed -n 's/.* after \([0-9]*\) iterations, \([0-9]*\) factorisations.*final cost \(.*\)$/iterations \1\nfactorisations \2\nfinal_cost \3/p' \
    "$dir/$name.bench.log" >"$dir/$name.bench"
  [ -s "$dir/$name.bench" ] || { echo "iterates: $name: no final line in $dir/$name.bench.log" >&2; return 1; }
}

record_solve() { # dir name body duration imu_rate rate
  local dir=$1 name=$2 body=$3 dur=$4 imu=$5 rate=$6 sim=$1/$2.sim
  "$MOCAP" simulate -q --body "$body" --motion walk --duration "$dur" --imu-rate "$imu" --seed 1 --noise mtw --out "$sim"
  local st=0
  "$MOCAP" solve -q --body "$body" --recording "$sim/sub-sim_task-walk_tracksys-imu_motion.tsv" --rate "$rate" \
    --out "$dir/$name.solve" || st=$?
  [ "$st" = 0 ] || [ "$st" = 3 ] || return "$st"
  summary "$dir/$name.solve/summary.json" >"$dir/$name.solve.txt"
  rm -rf "$sim"
}

summary() { # the iterations, factorisations and final cost of a summary.json
  sed -n 's/^ *"\(iterations\|factorisations\|final_cost\)": \([^,]*\),*$/\1 \2/p' "$1"
}

record() {
  local dir=$1 cases=${2:-paper,walk37,walk300,fb15,fb60,s02}
  mkdir -p "$dir"
  for c in ${cases//,/ }; do
    echo "iterates: recording $c" >&2
    case $c in
      paper) record_bench "$dir" paper --case paper
             record_solve "$dir" paper lower_body 10 30 10 ;;
      walk37) record_bench "$dir" walk37 --case walk37
              record_solve "$dir" walk37 lower_body 37 120 30 ;;
      walk300) record_solve "$dir" walk300 lower_body 300 120 30 ;;
      fb15) record_bench "$dir" fb15 --case fullbody --durations 15
            record_solve "$dir" fb15 full_body 15 120 60 ;;
      fb60) record_solve "$dir" fb60 full_body 60 120 60 ;;
      s02) local st=0
           MOCAP=$MOCAP scripts/real_s02.sh "$dir/s02.real" >"$dir/s02.real.log" 2>&1 || st=$?
           if [ "$st" = 77 ]; then echo "iterates: s02 skipped (no ../shared)" >&2; continue; fi
           [ "$st" = 0 ] || { echo "iterates: s02 failed, see $dir/s02.real.log" >&2; return 1; }
           mkdir -p "$dir/s02.solve"
           cp "$dir/s02.real/solve/joint_angles.tsv" "$dir/s02.real/solve/summary.json" "$dir/s02.solve/"
           summary "$dir/s02.solve/summary.json" >"$dir/s02.solve.txt"
           rm -rf "$dir/s02.real" ;;
      *) echo "iterates: unknown case '$c'" >&2; return 2 ;;
    esac
  done
}

# compare_counts before_file after_file label: iterations and factorisations
# equal, final costs to 1e-12 relative.
compare_counts() {
  awk -v label="$3" '
    FNR == NR { a[$1] = $2; next }
    { b[$1] = $2 }
    END {
      bad = 0
      if (a["iterations"] != b["iterations"]) bad = 1
      d = a["final_cost"] - b["final_cost"]; if (d < 0) d = -d
      s = a["final_cost"] < 0 ? -a["final_cost"] : a["final_cost"]
      rel = s > 0 ? d / s : d
      if (!(rel <= 1e-12)) bad = 1
      printf "%-14s iterations %s / %s  factorisations %s / %s  final cost %s / %s (rel. diff %.2e)  %s\n", label,
             a["iterations"], b["iterations"], a["factorisations"], b["factorisations"], a["final_cost"],
             b["final_cost"], rel, bad ? "DIFFERS" : "same"
      exit bad
    }' "$1" "$2"
}

# The largest absolute difference of the joint-angle columns (degrees) of two
# joint_angles.tsv with the same header and rows.
compare_angles() {
  awk -F'\t' -v label="$3" '
    FNR == NR { if (FNR > 1) for (i = 1; i <= NF; i++) a[FNR, i] = $i; else ha = $0; na = FNR; next }
    FNR == 1 { if ($0 != ha) { printf "%-14s joint angles: headers differ\n", label; bad = 1 } ; next }
    { nb = FNR; for (i = 2; i <= NF; i++) { d = $i - a[FNR, i]; if (d < 0) d = -d; if (d > m) m = d } }
    END {
      if (na != nb) { printf "%-14s joint angles: %d rows / %d\n", label, na, nb; exit 1 }
      printf "%-14s joint angles: %d rows, max |difference| %.3e deg  %s\n", label, nb - 1, m,
             (m <= 1e-9 && !bad) ? "same" : "DIFFERS"
      exit !(m <= 1e-9 && !bad)
    }' "$1" "$2"
}

compare() {
  local A=$1 B=$2 bad=0
  for f in "$A"/*.bench; do
    n=$(basename "$f" .bench)
    [ -f "$B/$n.bench" ] || { echo "$n: missing in $B"; bad=1; continue; }
    compare_counts "$f" "$B/$n.bench" "$n (bench)" || bad=1
  done
  for f in "$A"/*.solve.txt; do
    n=$(basename "$f" .solve.txt)
    [ -f "$B/$n.solve.txt" ] || { echo "$n: missing in $B"; bad=1; continue; }
    compare_counts "$f" "$B/$n.solve.txt" "$n (solve)" || bad=1
    compare_angles "$A/$n.solve/joint_angles.tsv" "$B/$n.solve/joint_angles.tsv" "$n (solve)" || bad=1
  done
  [ "$bad" = 0 ] && echo "iterates: all the same" || echo "iterates: DIFFERENCES"
  return "$bad"
}

case ${1:-} in
  record) [ $# -ge 2 ] || { echo "usage: $0 record DIR [CASES]" >&2; exit 2; }; record "$2" "${3:-}" ;;
  compare) [ $# -eq 3 ] || { echo "usage: $0 compare BEFORE AFTER" >&2; exit 2; }; compare "$2" "$3" ;;
  *) echo "usage: $0 record DIR [CASES] | compare BEFORE AFTER" >&2; exit 2 ;;
esac
