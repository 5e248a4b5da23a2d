#!/usr/bin/env bash
# bench_ab.sh: two builds of bench_solve on one case, interleaved (A, B, A, B,
# ...) so that both see the same load of a shared machine; the medians of the
# solve's wall time and of the total CPU time, and B / A.
#
#   scripts/bench_ab.sh A/bench_solve B/bench_solve CASE [ROUNDS]   (CASE: paper | walk37; ROUNDS 9)
#   REPS=3 ...   solves per process (bench_solve's own median of them; default 1)
#
# The rounds alternate A B and B A (ABBA), so that a drift of the machine's
# load over the run falls on both alike. The minima are printed too: on a
# loaded machine they are the least disturbed runs.
set -euo pipefail
[ $# -ge 3 ] || { echo "usage: $0 A/bench_solve B/bench_solve paper|walk37 [ROUNDS]" >&2; exit 2; }
A=$1 B=$2 CASE=$3 ROUNDS=${4:-9} REPS=${REPS:-1}
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
for r in $(seq "$ROUNDS"); do
  order="A B"
  [ $((r % 2)) = 0 ] && order="B A"
  for x in $order; do
    bin=$A
    [ "$x" = B ] && bin=$B
    # The table row: | case | ... | solve ms (8) | ... | total CPU ms (16) |
    "$bin" --case "$CASE" --reps "$REPS" | awk -F'|' -v x="$x" '/^\| (paper|walk)/ { gsub(/ /, "", $9); gsub(/ /, "", $17); print x, $9, $17 }' >>"$tmp/rows"
  done
done
awk -v case_="$CASE" '
  function minimum(v, n,    i, m) { m = v[1]; for (i = 2; i <= n; i++) if (v[i] < m) m = v[i]; return m }
  function median(v, n,    i, j, t) {
    for (i = 2; i <= n; i++) { t = v[i]; for (j = i - 1; j >= 1 && v[j] > t; j--) v[j + 1] = v[j]; v[j + 1] = t }
    return n % 2 ? v[(n + 1) / 2] : (v[n / 2] + v[n / 2 + 1]) / 2
  }
  $1 == "A" { na++; sa[na] = $2; ca[na] = $3; la = la " " $2 }
  $1 == "B" { nb++; sb[nb] = $2; cb[nb] = $3; lb = lb " " $2 }
  END {
    xa = minimum(sa, na); xb = minimum(sb, nb); ya = minimum(ca, na); yb = minimum(cb, nb)
    ms = median(sa, na); mb = median(sb, nb); ca_ = median(ca, na); cb_ = median(cb, nb)
    printf "%s, %d rounds interleaved\n", case_, na
    printf "  A solve ms:%s\n  B solve ms:%s\n", la, lb
    printf "  median solve ms: A %.1f, B %.1f, B/A %.3f\n", ms, mb, mb / ms
    printf "  median total CPU ms: A %.1f, B %.1f, B/A %.3f\n", ca_, cb_, cb_ / ca_
    printf "  minimum solve ms: A %.1f, B %.1f, B/A %.3f; minimum total CPU ms: A %.1f, B %.1f, B/A %.3f\n", xa, xb, xb / xa, ya, yb, yb / ya
  }' "$tmp/rows"
