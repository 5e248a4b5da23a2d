#!/usr/bin/env bash
# real_s02_check.sh MOCAP OUT [START [LENGTH]]: the real trial end to end
# (scripts/real_s02.sh) and the issue's bar: the solve converges (the script
# fails if `mocap solve` exits 3) and libmocap's knee flexion RMSE against
# Vicon is below Xsens MVN's for both knees, scored by the same `mocap
# evaluate` over the same window. START > 0 cuts the recording to begin START
# s in (mid-walk: no sensor starts still) and also asserts that the solve saw
# it so (summary.json: no sensor starts still, the root's moving start).
# LENGTH > 0 also cuts it after LENGTH s (a clip of walk with no still phase
# at all) and asserts that `mocap calibrate` calibrated from the quietest
# window (calibration.json).
# Exit 77 (CTest: skipped) when ../shared/data is absent.
set -euo pipefail
MOCAP=$1 OUT=$2 START=${3:-0} LENGTH=${4:-0}
SRC=$(cd "$(dirname "$0")/.." && pwd)
rm -rf "$OUT"
set +e
MOCAP=$MOCAP START=$START LENGTH=$LENGTH "$SRC/scripts/real_s02.sh" "$OUT"
rc=$?
set -e
[ $rc -eq 77 ] && { echo "SKIP: ../shared/data/neura-sparse-s02-walk1 is absent"; exit 77; }
[ $rc -eq 0 ] || { echo "FAIL: scripts/real_s02.sh exited $rc"; exit 1; }
fail=0
if [ "$START" != 0 ]; then
  grep -q '"start_still_sensors":[[:space:]]*0,' "$OUT/solve/summary.json" &&
    grep -q '"root_moving_start":[[:space:]]*true' "$OUT/solve/summary.json" ||
    { echo "FAIL: the cut at $START s was not solved as a moving start (summary.json model)"; fail=1; }
  if [ "$LENGTH" != 0 ]; then
    grep -q '"quiet_window": true' "$OUT/calibration.json" ||
      { echo "FAIL: the clip was not calibrated from the quietest window (calibration.json)"; fail=1; }
  fi
  grep -E '"(iterations|start_still_sensors|root_moving_start|self_calibration)"' "$OUT/solve/summary.json" | tr -d '\t' | tr '\n' ' '; echo
fi
for k in r_knee l_knee; do
  line=$(awk -F'\t' -v k="$k.flexion" '$1 == k' "$OUT/real_s02.tsv")
  [ -n "$line" ] || { echo "FAIL: no $k.flexion row"; exit 1; }
  echo "$line" | awk -F'\t' -v k="$k" '{
    ok = ($2 + 0 < $3 + 0) && ($2 + 0 > 0);
    printf "%s flexion RMSE: libmocap %.2f deg, MVN %.2f deg, device %.2f deg: %s\n", k, $2, $3, $4, ok ? "ok" : "FAIL";
    exit ok ? 0 : 1 }' || fail=1
done
exit $fail
