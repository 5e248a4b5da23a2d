#!/usr/bin/env bash
# bench_convergence.sh: the solver's convergence on the cases of issue 11
# (item 3, the globalisation; docs/solver.md "The globalisation, measured"):
# iterations, factorisations, CPU seconds and, on simulated data, the joint
# angles' RMSE against the truth. One row per case in OUT/convergence.tsv.
#
#   scripts/bench_convergence.sh BUILD OUT [CASE ...]
#
# BUILD is a build folder (BUILD/bin/mocap, BUILD/bench/bench_solve,
# BUILD/bench/bench_accuracy), so that two builds can be measured one after
# the other with the same commands. The simulated recordings are made once
# into ${SIMDATA:-OUT/data} by BUILD's simulator (delete them when the simulator
# changes). CPU s is user + sys of the process (/usr/bin/time): the machine is
# shared, so wall times are noisy.
#
# Cases (default: all but the slow ones marked *):
#   paper walk37 acc37        bench_solve --case paper|walk37; bench_accuracy --case walk37
#   walk300 walk600*          lower body 5 / 10 min walk, IMU 120 Hz, seed 1, solved at 30 Hz
#   walk300_nostill           the 5 min walk with --no-still --no-stance
#   s02_25 s02_50 s02_100     the real S02 trial (scripts/real_s02.sh, RATE=25|50|100)
#   full15 full60*            full body 15 / 60 s walk at 60 Hz (IMU 120 Hz)
#   full15_selfcal            full body 15 s with --self-calibration rotation+offset
#   nostill60                 60 s walk, seed 2, first 480 rows (4 s) dropped, lower body, 30 Hz
#   midwalk                   6 s walk at IMU 60 Hz, seed 1, first 210 rows (3.5 s) dropped, 30 Hz
# EXTRA="--flag ..." is added to every `mocap solve`.
set -euo pipefail
cd "$(dirname "$0")/.."
B=${1:?usage: bench_convergence.sh BUILD OUT [CASE ...]}
OUT=${2:?usage: bench_convergence.sh BUILD OUT [CASE ...]}
shift 2
CASES=("$@")
[ ${#CASES[@]} -gt 0 ] || CASES=(paper walk37 acc37 walk300 walk300_nostill s02_25 s02_50 s02_100 full15 full15_selfcal
  nostill60 midwalk)
B=$(cd "$B" && pwd)
MOCAP=$B/bin/mocap
SIMDATA=${SIMDATA:-$OUT/data}
EXTRA=${EXTRA:-}
# The solver is single-threaded: a threaded BLAS selected by the system's
# alternatives (OpenMP OpenBLAS) spins its threads on a shared machine. The
# serial OpenBLAS that scripts/setup.sh installs is used when it is there
# (BLAS_LIB_DIR= to keep the system's choice).
BLAS_LIB_DIR=${BLAS_LIB_DIR-/usr/lib/x86_64-linux-gnu/openblas-serial}
if [ -n "$BLAS_LIB_DIR" ] && [ -d "$BLAS_LIB_DIR" ]; then export LD_LIBRARY_PATH=$BLAS_LIB_DIR${LD_LIBRARY_PATH:+:$LD_LIBRARY_PATH}; fi
export OMP_NUM_THREADS=1 OPENBLAS_NUM_THREADS=1
mkdir -p "$OUT" "$SIMDATA"
TSV=$OUT/convergence.tsv
[ -f "$TSV" ] || printf 'case\tconverged\titerations\tfactorisations\tcpu_s\twall_s\tfinal_cost\tmax_gap_m\tknee_flex_rmse_deg\tworst_rmse_deg\tnote\n' >"$TSV"
STEM=sub-sim_task-walk_tracksys-imu

# sim NAME ARGS...: a simulated recording in DATA/NAME (once).
sim() {
  local name=$1
  shift
  [ -f "$SIMDATA/$name/${STEM}_motion.tsv" ] || "$MOCAP" simulate -q "$@" --motion walk --out "$SIMDATA/$name"
}

# cut NAME SRC ROWS: SRC's recording without its first ROWS samples (the
# sidecars copied), and the truth's joint angles shifted to the new start.
cut_rec() {
  local name=$1 src=$2 rows=$3 rate
  [ -f "$SIMDATA/$name/${STEM}_motion.tsv" ] && return 0
  mkdir -p "$SIMDATA/$name"
  tail -n +$((rows + 1)) "$SIMDATA/$src/${STEM}_motion.tsv" >"$SIMDATA/$name/${STEM}_motion.tsv"
  cp "$SIMDATA/$src/${STEM}_channels.tsv" "$SIMDATA/$src/${STEM}_motion.json" "$SIMDATA/$name/"
  rate=$(awk -F'\t' 'NR == 2 { print $6 }' "$SIMDATA/$src/${STEM}_channels.tsv")
  awk -F'\t' -v OFS='\t' -v t0="$(awk -v r="$rows" -v f="$rate" 'BEGIN { printf "%.17g", r / f }')" '
    NR == 1 { print; next }
    $1 >= t0 - 1e-9 { $1 = sprintf("%.17g", $1 - t0); print }' "$SIMDATA/$src/truth_joint_angles.tsv" \
    >"$SIMDATA/$name/truth_joint_angles.tsv"
}

# rmse EST TRUTH: "knee-flexion RMSE (mean of both knees) <tab> worst joint-angle RMSE", deg.
rmse() {
  python3 - "$1" "$2" <<'EOF'
import math, sys
def load(p):
    rows = [l.rstrip('\n').split('\t') for l in open(p)]
    return rows[0], {round(float(r[0]), 6): [float(v) for v in r[1:]] for r in rows[1:]}
he, est = load(sys.argv[1]); ht, tru = load(sys.argv[2])
col = {n: i for i, n in enumerate(ht[1:])}
acc = {}
for t, v in est.items():
    if t not in tru: continue
    for i, n in enumerate(he[1:]):
        d = (v[i] - tru[t][col[n]] + 180.0) % 360.0 - 180.0
        s = acc.setdefault(n, [0.0, 0]); s[0] += d * d; s[1] += 1
r = {n: math.sqrt(s[0] / s[1]) for n, s in acc.items() if s[1]}
knees = [r[n] for n in r if n.endswith('knee.flexion')]
print('%.2f\t%.2f' % (sum(knees) / len(knees) if knees else float('nan'), max(r.values()) if r else float('nan')))
EOF
}

# solve CASE DIR TRUTH ARGS...: mocap solve, timed, one row.
solve() {
  local case=$1 dir=$2 truth=$3
  shift 3
  rm -rf "$OUT/$case"
  mkdir -p "$OUT/$case"
  set +e
  # shellcheck disable=SC2086
  /usr/bin/time -f '%U %S %e' -o "$OUT/$case/time.txt" "$MOCAP" solve -v "$@" --out "$OUT/$case/o" $EXTRA \
    >"$OUT/$case/log.txt" 2>&1
  local rc=$?
  set -e
  row "$case" "$OUT/$case/o/summary.json" "$OUT/$case/time.txt" "rc $rc" "$truth" "$OUT/$case/o/joint_angles.tsv"
}

# row CASE SUMMARY TIME NOTE [TRUTH EST]
row() {
  local case=$1 sum=$2 tm=$3 note=$4 truth=${5:-} est=${6:-} acc=$'\t'
  local fields
  fields=$(python3 -c '
import json, sys
d = json.load(open(sys.argv[1]))
print("%s\t%d\t%d\t%.17g\t%.3g" % ("yes" if d["converged"] else "NO", d["iterations"], d["factorisations"],
                                   d["final_cost"], d["max_constraint_violation"]))' "$sum")
  local cpu wall
  read -r u s wall < <(tail -1 "$tm")
  cpu=$(awk -v u="$u" -v s="$s" 'BEGIN { printf "%.2f", u + s }')
  if [ -n "$truth" ] && [ -f "$est" ]; then acc=$(rmse "$est" "$truth"); fi
  IFS=$'\t' read -r conv it fac cost gap <<<"$fields"
  printf '%s\t%s\t%s\t%s\t%s\t%s\t%s\t%s\t%s\t%s\n' "$case" "$conv" "$it" "$fac" "$cpu" "$wall" "$cost" "$gap" "$acc" \
    "$note" >>"$TSV"
  tail -1 "$TSV"
}

# bench_solve CASE: its table's iterations and total CPU; the factorisations from --verbose.
bench_case() {
  local case=$1
  mkdir -p "$OUT/$case"
  /usr/bin/time -f '%U %S %e' -o "$OUT/$case/time.txt" "$B/bench/bench_solve" --case "$case" --reps 1 --verbose \
    >"$OUT/$case/log.txt" 2>&1 || true
  local line it fac cost cpu
  line=$(grep -E 'after [0-9]+ iterations' "$OUT/$case/log.txt" | tail -1)
  it=$(sed -E 's/.*after ([0-9]+) iterations.*/\1/' <<<"$line")
  fac=$(sed -E 's/.*, ([0-9]+) factorisations.*/\1/' <<<"$line")
  cost=$(sed -E 's/.*final cost ([^ ]+).*/\1/' <<<"$line")
  cpu=$(grep -E '^\| (paper|walk)' "$OUT/$case/log.txt" | awk -F'|' '{ gsub(/ /, "", $(NF-1)); print $(NF-1) / 1000 }')
  local conv=yes
  grep -q 'converged\|below tolerance' <<<"$line" || conv=NO
  printf '%s\t%s\t%s\t%s\t%s\t\t%s\t\t\t\t%s\n' "$case" "$conv" "$it" "$fac" "$cpu" "$cost" "bench_solve, total CPU" >>"$TSV"
  tail -1 "$TSV"
}

s02() {
  local case=$1 rate=$2
  rm -rf "$OUT/$case"
  mkdir -p "$OUT/$case"
  set +e
  env -u SIMDATA RATE=$rate MOCAP=$MOCAP /usr/bin/time -f '%U %S %e' -o "$OUT/$case/time.txt" scripts/real_s02.sh "$OUT/$case/run" \
    >"$OUT/$case/log.txt" 2>&1
  local rc=$?
  set -e
  if [ $rc -eq 77 ]; then
    echo "$case: ../shared absent, skipped"
    return 0
  fi
  local knees
  knees=$(awk -F'\t' '$1 ~ /knee.flexion/ { printf "%s%s", sep, $2; sep = "/" }' "$OUT/$case/run/real_s02.tsv" 2>/dev/null || true)
  row "$case" "$OUT/$case/run/solve/summary.json" "$OUT/$case/time.txt" "rc $rc; knee flexion r/l $knees deg (whole script CPU)"
}

for c in "${CASES[@]}"; do
  case $c in
    paper | walk37) bench_case "$c" ;;
    acc37)
      /usr/bin/time -f '%U %S %e' -o "$OUT/acc37.time" "$B/bench/bench_accuracy" --case walk37 >"$OUT/acc37.md" 2>&1 || true
      grep -E '^\| [0-9] \||knee \| flexion|^\| all' "$OUT/acc37.md" | sed 's/^/acc37: /'
      ;;
    walk300 | walk600)
      d=${c#walk}
      sim "walk$d" --body lower_body --duration "$d" --imu-rate 120 --seed 1
      solve "$c" "$SIMDATA/walk$d" "$SIMDATA/walk$d/truth_joint_angles.tsv" --body lower_body \
        --recording "$SIMDATA/walk$d/${STEM}_motion.tsv" --rate 30
      ;;
    walk300_nostill)
      sim walk300 --body lower_body --duration 300 --imu-rate 120 --seed 1
      solve "$c" "$SIMDATA/walk300" "$SIMDATA/walk300/truth_joint_angles.tsv" --body lower_body \
        --recording "$SIMDATA/walk300/${STEM}_motion.tsv" --rate 30 --no-still --no-stance
      ;;
    s02_25) s02 "$c" 25 ;;
    s02_50) s02 "$c" 50 ;;
    s02_100) s02 "$c" 100 ;;
    full15 | full60 | full15_selfcal)
      d=${c#full}
      d=${d%_selfcal}
      sim "full$d" --body full_body --duration "$d" --imu-rate 120 --seed 1
      extra=()
      [ "$c" = full15_selfcal ] && extra=(--self-calibration rotation+offset)
      solve "$c" "$SIMDATA/full$d" "$SIMDATA/full$d/truth_joint_angles.tsv" --body full_body \
        --recording "$SIMDATA/full$d/${STEM}_motion.tsv" --rate 60 "${extra[@]}"
      ;;
    nostill60)
      sim walk60s2 --body lower_body --duration 60 --imu-rate 120 --seed 2
      cut_rec nostill60 walk60s2 480
      solve "$c" "$SIMDATA/nostill60" "$SIMDATA/nostill60/truth_joint_angles.tsv" --body lower_body \
        --recording "$SIMDATA/nostill60/${STEM}_motion.tsv" --rate 30
      ;;
    midwalk)
      sim walk6 --body lower_body --duration 6 --imu-rate 60 --seed 1
      cut_rec midwalk walk6 210
      solve "$c" "$SIMDATA/midwalk" "$SIMDATA/midwalk/truth_joint_angles.tsv" --body lower_body \
        --recording "$SIMDATA/midwalk/${STEM}_motion.tsv" --rate 30
      ;;
    *) echo "bench_convergence: unknown case '$c'" >&2; exit 2 ;;
  esac
done
