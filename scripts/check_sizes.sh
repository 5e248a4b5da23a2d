#!/usr/bin/env bash
# check_sizes.sh: files and functions that grew too long (issue 12: no file
# in src/solvers/gn/ over 700 lines, no function over 150 lines).
#
#   scripts/check_sizes.sh [-v] [DIR...]     (default: the repository's libmocap/src/solvers/gn)
#   MAX_FILE=700 MAX_FUNC=150                 (the limits, from the environment)
#
# Reads every .c and .h below the folders. A function is a top-level
# definition: a signature with "(" and without "=" followed by a brace block;
# its length runs from the signature's first line to the closing brace
# (comments, strings and character literals do not count as braces). Prints
# each file or function over its limit and exits 1 if there is one; -v also
# prints every file's length and its longest function.
set -euo pipefail
VERBOSE=0
if [ "${1:-}" = "-v" ]; then VERBOSE=1; shift; fi
[ $# -gt 0 ] || set -- "$(dirname "$0")/../libmocap/src/solvers/gn"
MAX_FILE=${MAX_FILE:-700}
MAX_FUNC=${MAX_FUNC:-150}
files=$(find "$@" -type f \( -name '*.c' -o -name '*.h' \) | sort)
[ -n "$files" ] || { echo "check_sizes: no C files in $*" >&2; exit 2; }
# shellcheck disable=SC2086
awk -v max_file="$MAX_FILE" -v max_func="$MAX_FUNC" -v verbose="$VERBOSE" '
  # The line without comments, strings and character literals (state in
  # in_comment across lines).
  function code(line,    out, i, n, c, d, q) {
    out = ""; n = length(line)
    for (i = 1; i <= n; i++) {
      c = substr(line, i, 1); d = substr(line, i, 2)
      if (in_comment) { if (d == "*/") { in_comment = 0; i++ } ; continue }
      if (d == "/*") { in_comment = 1; i++; continue }
      if (d == "//") break
      if (c == "\"" || c == "\047") {
        q = c
        for (i++; i <= n; i++) { c = substr(line, i, 1); if (c == "\\") { i++; continue } if (c == q) break }
        out = out q q
        continue
      }
      out = out c
    }
    return out
  }
  function report_file() {
    if (fname == "") return
    if (lines > max_file) { printf "%s: %d lines (limit %d)\n", fname, lines, max_file; bad = 1 }
    if (verbose) printf "  %5d lines  %-48s longest function %s (%d)\n", lines, fname, best_name, best_len
  }
  FNR == 1 {
    report_file()
    fname = FILENAME; lines = 0; depth = 0; in_comment = 0; sig = ""; sig_start = 0; fstart = 0
    best_name = "-"; best_len = 0
  }
  {
    lines = FNR
    c = code($0)
    if (depth == 0 && fstart == 0) {
      if (sig == "" && c ~ /^[A-Za-z_]/ && c !~ /^(typedef|struct|union|enum)[ \t]/) { sig = c; sig_start = FNR }
      else if (sig != "") sig = sig " " c
    }
    n = length(c)
    for (i = 1; i <= n; i++) {
      ch = substr(c, i, 1)
      if (ch == "{") {
        if (depth == 0 && sig != "" && fstart == 0) {
          head = substr(sig, 1, index(sig, "{") ? index(sig, "{") - 1 : length(sig))
          if (head ~ /\(/ && head !~ /=/) {
            fstart = sig_start
            name = head; sub(/\(.*/, "", name); sub(/.*[ \t*]/, "", name)
          }
        }
        depth++
      } else if (ch == "}") {
        depth--
        if (depth == 0 && fstart) {
          len = FNR - fstart + 1
          if (len > max_func) { printf "%s:%d: %s() is %d lines (limit %d)\n", fname, fstart, name, len, max_func; bad = 1 }
          if (len > best_len) { best_len = len; best_name = name "()" }
          fstart = 0
        }
        if (depth == 0) sig = ""
      } else if (ch == ";" && depth == 0) {
        sig = ""
      }
    }
  }
  END {
    report_file()
    if (!bad) printf "check_sizes: no file over %d lines, no function over %d lines\n", max_file, max_func
    exit bad
  }' $files
