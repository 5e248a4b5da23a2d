#!/bin/sh
# batch_shards.sh MOCAP: the cluster recipe of docs/batch.md on one machine.
# Six short simulated recordings, a manifest, three shards of `mocap batch`
# run at once by GNU parallel into one --out, `mocap batch-merge`, and a
# check that the merged summary lists every recording exactly once, ok.
# Exits 77 (CTest's SKIP_RETURN_CODE) only when GNU parallel is missing;
# scripts/setup.sh installs it, so CI runs the check.
set -eu
MOCAP=${1:?usage: batch_shards.sh MOCAP}
if ! command -v parallel >/dev/null 2>&1; then
  echo "batch_shards: SKIP: GNU parallel is not installed (apt-get install parallel)"
  exit 77
fi
WORK=$(mktemp -d "${TMPDIR:-/tmp}/mocap-shards-XXXXXX")
trap 'rm -rf "$WORK"' EXIT
N=6
printf 'recording\tbody\n' > "$WORK/manifest.tsv"
i=1
while [ $i -le $N ]; do
  stem=$(printf 'sub-%02d_task-walk_tracksys-imu' $i)
  "$MOCAP" simulate -q --body lower_body --duration 4 --imu-rate 60 --seed $i --stem "$stem" --out "$WORK/data/sub-$i"
  printf 'data/sub-%d/%s_motion.tsv\tlower_body\n' $i "$stem" >> "$WORK/manifest.tsv"
  i=$((i + 1))
done
# --will-cite: no citation notice from GNU parallel; --halt never: every shard runs.
parallel --will-cite -j3 "$MOCAP" batch -q "$WORK/manifest.tsv" --out "$WORK/results" --shard {}/3 --jobs 1 ::: 1 2 3
"$MOCAP" batch-merge -q "$WORK/results"
S="$WORK/results/batch_summary.tsv"
rows=$(tail -n +2 "$S" | wc -l)
[ "$rows" -eq $N ] || { echo "batch_shards: FAIL: $rows rows in the merged summary, expected $N"; cat "$S"; exit 1; }
i=1
while [ $i -le $N ]; do
  rec=$(printf 'data/sub-%d/sub-%02d_task-walk_tracksys-imu_motion.tsv' $i $i)
  c=$(cut -f1 "$S" | grep -c -F "$rec" || true)
  [ "$c" -eq 1 ] || { echo "batch_shards: FAIL: $rec appears $c times"; cat "$S"; exit 1; }
  # In manifest order: row i is recording i.
  r=$(sed -n "$((i + 1))p" "$S" | cut -f1)
  case "$r" in *"$rec") ;; *) echo "batch_shards: FAIL: row $i is $r"; exit 1 ;; esac
  i=$((i + 1))
done
bad=$(tail -n +2 "$S" | cut -f2 | grep -v -c '^ok$' || true)
[ "$bad" -eq 0 ] || { echo "batch_shards: FAIL: $bad recordings not ok"; cat "$S"; exit 1; }
echo "batch_shards: 3 shards through GNU parallel cover all $N recordings exactly once"
