#!/usr/bin/env bash
# real_s02_check.sh MOCAP OUT: the real trial end to end (scripts/real_s02.sh)
# and the issue's bar: libmocap's knee flexion RMSE against Vicon is below
# Xsens MVN's for both knees, scored by the same `mocap evaluate`. Exit 77
# (CTest: skipped) when ../shared/data is absent.
set -euo pipefail
MOCAP=$1 OUT=$2
SRC=$(cd "$(dirname "$0")/.." && pwd)
rm -rf "$OUT"
set +e
MOCAP=$MOCAP "$SRC/scripts/real_s02.sh" "$OUT"
rc=$?
set -e
[ $rc -eq 77 ] && { echo "SKIP: ../shared/data/neura-sparse-s02-walk1 is absent"; exit 77; }
[ $rc -eq 0 ] || { echo "FAIL: scripts/real_s02.sh exited $rc"; exit 1; }
fail=0
for k in r_knee l_knee; do
  line=$(awk -F'\t' -v k="$k.flexion" '$1 == k' "$OUT/real_s02.tsv")
  [ -n "$line" ] || { echo "FAIL: no $k.flexion row"; exit 1; }
  echo "$line" | awk -F'\t' -v k="$k" '{
    ok = ($2 + 0 < $3 + 0) && ($2 + 0 > 0);
    printf "%s flexion RMSE: libmocap %.2f deg, MVN %.2f deg, device %.2f deg: %s\n", k, $2, $3, $4, ok ? "ok" : "FAIL";
    exit ok ? 0 : 1 }' || fail=1
done
exit $fail
