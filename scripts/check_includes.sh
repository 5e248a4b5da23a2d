#!/usr/bin/env bash
# check_includes.sh: every #include of the library and the apps against the
# tables of docs/architecture.md ("Modules and who may include whom" and the
# libraries' include prefixes), the one source of truth: a new module is a
# row there, not a line here.
#
#   scripts/check_includes.sh [ROOT]     (default: this repository)
#   scripts/check_includes.sh --self-test
#
# A file belongs to the module whose folder holds it (the longest match:
# src/solvers/gn/riccati/ is solvers/gn); a public header libmocap/include/
# mocap/X.h to the module that lists X.h. An include is allowed when it is
# the module's own (its folder, its public headers, a header beside the
# file), a public or internal header of a module it may use, a header of a
# library it may use (by its include prefix), or any other <...> header (the
# C library, the system). "the public headers only" allows every public
# header and none of the library's internal ones; the umbrella mocap.h counts
# as every public header. Prints one line per violation,
# <file>:<line>: <module> may not include <header> (<owner>), and exits 1 if
# there is one.
set -euo pipefail

check() { # root
  local root=$1 doc=$1/docs/architecture.md
  [ -f "$doc" ] || { echo "check_includes: $doc not found" >&2; return 2; }
  local files
  files=$(cd "$root" && find libmocap/src libmocap/include apps -type f \( -name '*.c' -o -name '*.cc' -o -name '*.h' \) 2>/dev/null | sort)
  (cd "$root" && awk -v doc="$doc" '
    function trim(s) { gsub(/^[ \t`]+|[ \t`]+$/, "", s); return s }
    # The two tables of the architecture page.
    function read_doc(    line, n, f, i, cell, items, k, it, words, w, m, h, hs, nm) {
      while ((getline line < doc) > 0) {
        if (line !~ /^\|/ || line ~ /^\|[-| ]+\|$/) { if (line !~ /^\|/) header = ""; continue }
        n = split(line, f, "|")
        if (header == "") { header = trim(f[2]); continue }
        if (header == "module") {
          nm = trim(f[2]); mods[nm] = 1
          folder[nm] = trim(f[3]); sub(/^src\//, "libmocap/src/", folder[nm])
          hs = f[4]; gsub(/\(.*\)/, "", hs)
          m = split(hs, h, ",")
          for (i = 1; i <= m; i++) { it = trim(h[i]); if (it ~ /\.h$/) pub_owner[it] = nm }
          cell = f[5]; gsub(/\([^)]*\)/, "", cell)
          k = split(cell, items, /[,;]/)
          for (i = 1; i <= k; i++) {
            it = trim(items[i])
            if (it ~ /^never/) continue
            if (it ~ /public headers/) all_public[nm] = 1
            m = split(it, words, /[ \t]+/)
            for (w = 1; w <= m; w++) uses[nm, words[w]] = 1
          }
        } else if (header == "library") {
          nm = trim(f[2]); libs[nm] = 1
          m = split(f[3], h, ",")
          for (i = 1; i <= m; i++) { it = trim(h[i]); if (it != "") prefix[it] = nm }
        }
      }
    }
    function module_of(path,    nm, best, bl) {
      best = ""; bl = 0
      for (nm in mods) if (folder[nm] != "" && index(path, folder[nm]) == 1 && length(folder[nm]) > bl) { best = nm; bl = length(folder[nm]) }
      return best
    }
    function may(m, o) { return m == o || ((m, o) in uses) }
    BEGIN { read_doc() }
    FNR == 1 {
      path = FILENAME; dir = path; sub(/[^\/]*$/, "", dir)
      mod = ""
      if (index(path, "libmocap/include/mocap/") == 1) { b = path; sub(/.*\//, "", b); mod = (b in pub_owner) ? pub_owner[b] : "" }
      else mod = module_of(path)
    }
    mod != "" && /^[ \t]*#[ \t]*include[ \t]*[<"]/ {
      inc = $0; sub(/^[ \t]*#[ \t]*include[ \t]*/, "", inc)
      angle = substr(inc, 1, 1) == "<"
      inc = substr(inc, 2); sub(/[>"].*$/, "", inc)
      owner = ""; ok = 1
      if (inc ~ /^mocap\//) {
        b = inc; sub(/^mocap\//, "", b)
        if (b == "mocap.h") { owner = "every public header"; ok = (mod in all_public) }
        else if (b in pub_owner) { owner = pub_owner[b]; ok = may(mod, owner) || (mod in all_public) }
        else { owner = "no module"; ok = 0 }
      } else if (!angle && inc !~ /\//) {
        ok = 1 # beside the file
      } else if (!angle) {
        owner = module_of("libmocap/src/" inc)
        if (owner == "" && index(path, dir inc) == 1) owner = mod
        if (owner == "") { owner = "no module"; ok = 0 } else ok = may(mod, owner)
      } else {
        for (p in prefix) if (index(inc, p) == 1) owner = prefix[p]
        ok = owner == "" || may(mod, owner)
      }
      if (!ok) { printf "%s:%d: %s may not include %s (%s)\n", path, FNR, mod, inc, owner; bad = 1 }
      n_inc++
    }
    END {
      if (!bad) printf "check_includes: %d includes, all allowed by docs/architecture.md\n", n_inc
      exit bad
    }' $files)
}

self_test() {
  local tmp bad=0 out
  tmp=$(mktemp -d)
  trap 'rm -rf "$tmp"' RETURN
  mkdir -p "$tmp/docs" "$tmp/libmocap/src/io" "$tmp/libmocap/src/terms" "$tmp/libmocap/src/detect" "$tmp/apps" \
    "$tmp/libmocap/include/mocap" "$tmp/libmocap/src/solvers/gn/riccati"
  cp "$(dirname "$0")/../docs/architecture.md" "$tmp/docs/"
  printf '#include <math.h>\n#include "mocap/status.h"\n#include <cjson/cJSON.h>\n#include "mocap/gn.h"\n' >"$tmp/libmocap/src/io/a.c"
  printf '#include "mocap/problem.h"\n#include "solvers/gn/backend.h"\n' >"$tmp/libmocap/src/terms/b.c"
  printf '#include "mocap/recording.h"\n#include "core/util.h"\n#include "mocap/estimator.h"\n' >"$tmp/libmocap/src/detect/c.c"
  printf '#include <mocap/mocap.h>\n#include "app.h"\n#include "problem/problem_internal.h"\n#include <plplot/plplot.h>\n' >"$tmp/apps/d.c"
  printf '#include "solvers/gn/riccati/internal.h"\n#include "problem/problem_internal.h"\n#include <suitesparse/cholmod.h>\n#include <ceres/ceres.h>\n' \
    >"$tmp/libmocap/src/solvers/gn/riccati/e.c"
  printf '#include "mocap/status.h"\n#include "mocap/terms.h"\n' >"$tmp/libmocap/include/mocap/problem.h"
  out=$(check "$tmp" 2>&1) && { echo "check_includes --self-test: the violations passed"; return 1; }
  local want="libmocap/include/mocap/problem.h:2: problem may not include mocap/terms.h (terms)
libmocap/src/detect/c.c:3: detect may not include mocap/estimator.h (estimator)
libmocap/src/io/a.c:4: io may not include mocap/gn.h (solvers/gn)
libmocap/src/solvers/gn/riccati/e.c:4: solvers/gn may not include ceres/ceres.h (Ceres)
libmocap/src/terms/b.c:2: terms may not include solvers/gn/backend.h (solvers/gn)
apps/d.c:3: apps may not include problem/problem_internal.h (problem)"
  if [ "$(printf '%s\n' "$out" | sort)" != "$(printf '%s\n' "$want" | sort)" ]; then
    printf 'check_includes --self-test: got\n%s\nexpected\n%s\n' "$out" "$want"
    bad=1
  fi
  [ "$bad" = 0 ] && echo "check_includes --self-test: the 6 planted violations found, the allowed includes passed"
  return "$bad"
}

if [ "${1:-}" = "--self-test" ]; then
  self_test
else
  check "${1:-$(cd "$(dirname "$0")/.." && pwd)}"
fi
