#!/usr/bin/env bash
# real_s02.sh: the real trial end to end (issue 5): import the MT Manager
# exports, calibrate from the recording alone, solve magnetometer-free, and
# score libmocap, Xsens MVN's BVH and the devices' own orientations against
# the Vicon reference with the same `mocap evaluate`. Prints the table of
# docs/real_data.md and writes it to OUT/real_s02.tsv.
#
#   scripts/real_s02.sh [OUT]          (default out/s02; builds first if needed)
#   MOCAP=path/to/mocap DATA=path/to/neura-sparse-s02-walk1 scripts/real_s02.sh OUT
#   RATE=50 scripts/real_s02.sh OUT   (the solve's rate, default 25 Hz)
#   START=12 scripts/real_s02.sh OUT  (issue 11: the recording cut to begin
#       START s in, mid-walk, so that no sensor starts still; calibrated and
#       solved from the cut alone, every estimate scored from START on)
#   START=12 LENGTH=8 scripts/real_s02.sh OUT  (also cut after LENGTH s: a
#       clip of walk with no still phase at all; `mocap calibrate` then
#       calibrates from the quietest window, docs/calibration.md)
#   NOISE=FILE scripts/real_s02.sh OUT  (the solve's noise parameters,
#       `mocap solve --noise FILE`; default the built-in ones)
#
# Exit status 0 when every step worked, 1 otherwise, 77 when the data folder
# is absent (a user's clone has no ../shared).
set -euo pipefail
cd "$(dirname "$0")/.."
OUT=${1:-out/s02}
DATA=${DATA:-../shared/data/neura-sparse-s02-walk1}
if [ ! -d "$DATA/rawimu" ]; then
  echo "real_s02: $DATA not found, nothing to do" >&2
  exit 77
fi
if [ -z "${MOCAP:-}" ]; then
  [ -x build/bin/mocap ] || scripts/setup.sh build >/dev/null
  MOCAP=build/bin/mocap
fi
REF=$DATA/reference/sub-S02_task-walk_run-1_tracksys-omc_motion.tsv
STEM=sub-S02_task-walk_run-1_tracksys-imu
REC=$OUT/imu/${STEM}_motion.tsv
RATE=${RATE:-25}
START=${START:-0}
LENGTH=${LENGTH:-0}
mkdir -p "$OUT"

# 1. import the paper's 7 sensors (IDs in models/mappings/neura_s02.tsv)
"$MOCAP" import -q --body lower_body --mapping models/mappings/neura_s02.tsv --stem "$STEM" \
  --device-orientation "$OUT/device_orientation.tsv" --out "$OUT/imu" "$DATA/rawimu"
# 1b. START > 0: keep the samples from START s on (the rows of _motion.tsv,
#     which has no time column: time is sample / rate); the recording's
#     duration in _motion.json follows.
if [ "$START" != 0 ] || [ "$LENGTH" != 0 ]; then
  HZ=$(awk -F: '/"SamplingFrequency"/ { gsub(/[ \t,]/, "", $2); print $2 }' "$OUT/imu/${STEM}_motion.json")
  SKIP=$(awk -v s="$START" -v r="$HZ" 'BEGIN { printf "%d", s * r + 0.5 }')
  KEEP=$(awk -v l="$LENGTH" -v r="$HZ" 'BEGIN { printf "%d", (l > 0 ? l * r + 0.5 : 1e9) }')
  awk -v a="$SKIP" -v n="$KEEP" 'NR > a && NR <= a + n' "$REC" >"$REC.tmp"
  mv "$REC.tmp" "$REC"
  ROWS=$(wc -l <"$REC")
  awk -v d="$(awk -v n="$ROWS" -v r="$HZ" 'BEGIN { printf "%.6g", n / r }')" \
    '/"RecordingDuration"/ { sub(/:.*/, ":\t" d ","); } { print }' "$OUT/imu/${STEM}_motion.json" >"$OUT/imu/motion.json.tmp"
  mv "$OUT/imu/motion.json.tmp" "$OUT/imu/${STEM}_motion.json"
fi
# 2. calibrate sensor orientations and offsets from the still phase and the walk
"$MOCAP" calibrate -q --body lower_body --recording "$REC" --out "$OUT/body.json"
# 3. solve (magnetometer-free apart from the first orientation prior)
NOISE_ARGS=()
[ -n "${NOISE:-}" ] && NOISE_ARGS=(--noise "$NOISE")
"$MOCAP" solve -q --body "$OUT/body.json" --recording "$REC" --rate "$RATE" "${NOISE_ARGS[@]}" --out "$OUT/solve"
# 4. score the three estimates with the same evaluation (from START on; the
#    cut estimate's times are put back on the recording's clock first)
EST=$OUT/solve/segments.tsv
if [ "$START" != 0 ]; then
  awk -F'\t' -v OFS='\t' -v s="$START" 'NR > 1 { $1 = sprintf("%.6f", $1 + s) } { print }' "$EST" >"$OUT/segments_clock.tsv"
  EST=$OUT/segments_clock.tsv
fi
WIN=(--from "$START")
[ "$LENGTH" != 0 ] && WIN+=(--to "$(awk -v s="$START" -v l="$LENGTH" 'BEGIN { print s + l }')")
"$MOCAP" evaluate -q --body lower_body --estimate "$EST" --reference "$REF" "${WIN[@]}" --out "$OUT/eval_libmocap"
"$MOCAP" evaluate -q --body lower_body --estimate "$DATA/xsens/S02-Trial-Walk-1.bvh" --reference "$REF" "${WIN[@]}" --out "$OUT/eval_mvn"
"$MOCAP" evaluate -q --body lower_body --estimate "$OUT/device_orientation.tsv" --reference "$REF" "${WIN[@]}" --out "$OUT/eval_device"

# 5. the figures: knee angles over the reference (the paper's Fig. 5), stick
#    figures seen from the side (Fig. 4; poses only, as the estimated positions
#    drift), and the solver's convergence
"$MOCAP" plot angles -q --angles "$OUT/eval_libmocap/estimate_joint_angles.tsv" \
  --reference "$OUT/eval_libmocap/reference_joint_angles.tsv" --joints r_knee,l_knee --out "$OUT/knees.png"
TIMES=$(awk -v s="$START" 'BEGIN { t0 = s > 12 ? s : 12; for (i = 0; i < 8; ++i) printf "%s%.1f", i ? "," : "", t0 + 0.3 * i }')
"$MOCAP" plot stick -q --body "$OUT/body.json" --segments "$EST" --times "$TIMES" --spacing 0.7 --out "$OUT/stick.png"
"$MOCAP" plot convergence -q --summary "$OUT/solve/summary.json" --out "$OUT/convergence.png"

# The table: RMSE (deg) of every joint angle for the three estimates.
awk -F'\t' '
  FNR == 1 { f++; next }
  { key = $1 "." $2; if (!(key in seen)) { seen[key] = 1; order[++n] = key } v[f, key] = $3 }
  END {
    printf "joint.angle\tlibmocap_rmse_deg\tmvn_rmse_deg\tdevice_rmse_deg\n"
    for (i = 1; i <= n; i++) printf "%s\t%.2f\t%.2f\t%.2f\n", order[i], v[1, order[i]], v[2, order[i]], v[3, order[i]]
  }' "$OUT/eval_libmocap/evaluation.tsv" "$OUT/eval_mvn/evaluation.tsv" "$OUT/eval_device/evaluation.tsv" \
  > "$OUT/real_s02.tsv.tmp"
mv "$OUT/real_s02.tsv.tmp" "$OUT/real_s02.tsv"
column -t -s$'\t' "$OUT/real_s02.tsv"
echo "outputs in $OUT/ (real_s02.tsv, solve/, eval_*/, knees.png, stick.png, convergence.png)"
