#!/usr/bin/env python3
"""alloc_sweep.py: routes the library's allocations through its allocator.

Every malloc, calloc, realloc, free and strdup call in libmocap/src (C files
and headers) becomes mocap__malloc, mocap__calloc, mocap__realloc,
mocap__free and mocap__strdup (core/util.h), so that mocap_set_allocator
(mocap/alloc.h) sees it and the out-of-memory test (tests/test_oom.c) can
fail it. The change is mechanical: the calls are renamed and
"core/util.h" is included where it is not yet. It is idempotent (a second
run changes nothing) and meant to be run again after a merge brings code
that allocates with the C library directly.

    scripts/alloc_sweep.py              rewrite; lists the files changed
    scripts/alloc_sweep.py --check      lists the calls left; exit 1 if any (CTest alloc_sweep)
    scripts/alloc_sweep.py --self-test  the rewriter on planted text

What it leaves alone (the system-allocator boundaries):
  - the allocator itself: core/alloc.c (the hooks call the C library) and
    core/util.c (mocap__alloc_large: posix_memalign memory, freed by the C
    library's free, which is mocap__free only with the default allocator);
  - C++ (solvers/ceres/bridge.cc): Ceres's objects are new/delete inside the
    bridge and never cross into C;
  - memory of a library that frees it itself: CHOLMOD's (cholmod_allocate_*,
    cholmod_free_*, never free()), cJSON's (its hooks are the library's
    allocator, so cJSON_Print's text is freed with cJSON_free);
  - comments, string literals, member calls (o->free(...), a.malloc(...))
    and calls already renamed;
  - a call on a line that says `alloc_sweep: system` in a comment, for
    memory that must come from or go back to the C library (none today;
    say why on that line).
Calls of the C library that allocate behind the caller's back (getline,
asprintf, strndup, realpath, scandir, ...) cannot be renamed: memory from
them must be freed with free(), not mocap__free. --check and the sweep list
them, to be rewritten by hand (io/reader.h reads lines through the
allocator; core/util.h has mocap__strndup).

Memory the library hands to its caller is freed with mocap_free (the public
name of mocap__free), or by the object's _destroy: the apps and tests must
not free() it. That, and that no block allocated one way is freed the
other, is checked at run time by tests/test_oom.c, whose allocator puts a
header on every block it hands out and aborts on a block it did not.
"""
import pathlib
import re
import sys
import tempfile

ROOT = pathlib.Path(__file__).resolve().parent.parent
SRC = ROOT / "libmocap" / "src"
# The allocator itself calls the C library (see above).
EXEMPT = {pathlib.Path("core/alloc.c"), pathlib.Path("core/util.c")}
CALLS = {"malloc": "mocap__malloc", "calloc": "mocap__calloc", "realloc": "mocap__realloc",
         "free": "mocap__free", "strdup": "mocap__strdup"}
CALL_RE = re.compile(r"(?<![\w.>$])(malloc|calloc|realloc|free|strdup)\s*\(")
HIDDEN_RE = re.compile(r"(?<![\w.>$])(getline|getdelim|asprintf|vasprintf|strndup|realpath|posix_memalign|"
                       r"aligned_alloc|reallocarray|open_memstream|scandir|canonicalize_file_name|"
                       r"get_current_dir_name|tempnam|backtrace_symbols|glob|memalign|valloc|pvalloc)\s*\(")
KEEP = "alloc_sweep: system"
INCLUDE = '#include "core/util.h"'


def code_only(text):
    """text with comments and string and character literals blanked (same
    length, newlines kept), so that only code is matched."""
    out, i, n = [], 0, len(text)
    while i < n:
        if text.startswith("/*", i):
            j = text.find("*/", i + 2)
            j = n if j < 0 else j + 2
            out.append("".join(c if c == "\n" else " " for c in text[i:j]))
            i = j
        elif text.startswith("//", i):
            j = text.find("\n", i)
            j = n if j < 0 else j
            out.append(" " * (j - i))
            i = j
        elif text[i] in "\"'":
            q, j = text[i], i + 1
            while j < n and text[j] != q and text[j] != "\n":
                j += 2 if text[j] == "\\" else 1
            j = min(j + 1, n)
            out.append(text[i] + "".join(c if c == "\n" else " " for c in text[i + 1:j - 1]) + text[j - 1]
                       if j - i >= 2 else text[i:j])
            i = j
        else:
            out.append(text[i])
            i += 1
    return "".join(out)


def kept_lines(text):
    """Line numbers (0-based) that carry the alloc_sweep: system marker."""
    return {i for i, line in enumerate(text.split("\n")) if KEEP in line}


def calls(text, regex):
    """(match, 0-based line) of regex in the code of text, less kept lines."""
    code = code_only(text)
    keep = kept_lines(text)
    for m in regex.finditer(code):
        line = code.count("\n", 0, m.start())
        if line not in keep:
            yield m, line


def rewrite(text, is_c):
    """text with its calls renamed (and core/util.h included in a C file)."""
    spans = [m for m, _ in calls(text, CALL_RE)]
    if not spans:
        return text
    parts, last = [], 0
    for m in spans:
        parts.append(text[last:m.start(1)])
        parts.append(CALLS[m.group(1)])
        last = m.end(1)
    parts.append(text[last:])
    text = "".join(parts)
    if is_c and INCLUDE not in text:
        text = add_include(text)
    return text


def add_include(text):
    """text with core/util.h included: in order within the last run of
    quoted includes (below the file's first include, its own header), else
    after the last include, else at the top."""
    lines = text.split("\n")
    incs = [i for i, l in enumerate(lines) if l.startswith("#include")]
    quoted = [i for i in incs if lines[i].startswith('#include "')]
    at = incs[-1] + 1 if incs else 0
    if quoted:
        run = [quoted[-1]]
        while run[0] - 1 in quoted:
            run.insert(0, run[0] - 1)
        at = run[-1] + 1
        for i in run:
            # (never above the file's first include: its own header)
            if lines[i] > INCLUDE and i != incs[0]:
                at = i
                break
    lines.insert(at, INCLUDE)
    return "\n".join(lines)


def sources(root):
    src = root / "libmocap" / "src"
    for p in sorted(src.rglob("*")):
        if p.suffix in (".c", ".h") and p.relative_to(src) not in EXEMPT:
            yield p


def check(root):
    left = 0
    for p in sources(root):
        text = p.read_text()
        for m, line in list(calls(text, CALL_RE)) + list(calls(text, HIDDEN_RE)):
            kind = "rename" if m.group(1) in CALLS else "allocates with the C library, rewrite by hand"
            print(f"{p.relative_to(root)}:{line + 1}: {m.group(1)}( ({kind})")
            left += 1
    return left


def sweep(root):
    changed = []
    for p in sources(root):
        text = p.read_text()
        new = rewrite(text, p.suffix == ".c")
        if new != text:
            p.write_text(new)
            changed.append(p)
    return changed


def self_test():
    planted = (
        '#include <stdlib.h>\n'
        '#include "a/b.h"\n'
        '#include "mocap/quat.h"\n'
        '/* free(p) in a comment */\n'
        'static void f(struct a *o, struct b b) {\n'
        '  char *s = malloc(3), *t = strdup("free(x)");  // realloc( here\n'
        '  int *v = calloc (2, sizeof *v);\n'
        '  v = realloc(v, 8);\n'
        '  o->free(s); b.malloc(1); mocap__free(t);\n'
        "  char c = '(';\n"
        '  free(s); /* alloc_sweep: system (planted) */\n'
        '  free(v);\n'
        '  char *l = NULL; size_t n = 0; getline(&l, &n, stdin);\n'
        '}\n')
    want = (
        '#include <stdlib.h>\n'
        '#include "a/b.h"\n'
        '#include "core/util.h"\n'
        '#include "mocap/quat.h"\n'
        '/* free(p) in a comment */\n'
        'static void f(struct a *o, struct b b) {\n'
        '  char *s = mocap__malloc(3), *t = mocap__strdup("free(x)");  // realloc( here\n'
        '  int *v = mocap__calloc (2, sizeof *v);\n'
        '  v = mocap__realloc(v, 8);\n'
        '  o->free(s); b.malloc(1); mocap__free(t);\n'
        "  char c = '(';\n"
        '  free(s); /* alloc_sweep: system (planted) */\n'
        '  mocap__free(v);\n'
        '  char *l = NULL; size_t n = 0; getline(&l, &n, stdin);\n'
        '}\n')
    ok = True
    got = rewrite(planted, True)
    if got != want:
        print("alloc_sweep --self-test: the rewrite differs:\n" + got, file=sys.stderr)
        ok = False
    if rewrite(got, True) != got:
        print("alloc_sweep --self-test: a second run changed the text", file=sys.stderr)
        ok = False
    with tempfile.TemporaryDirectory() as d:
        root = pathlib.Path(d)
        (root / "libmocap" / "src" / "core").mkdir(parents=True)
        (root / "libmocap" / "src" / "x.c").write_text(planted)
        (root / "libmocap" / "src" / "core" / "alloc.c").write_text("void *g(void) { return malloc(1); }\n")
        changed = sweep(root)
        if [p.name for p in changed] != ["x.c"] or sweep(root):
            print("alloc_sweep --self-test: the sweep changed the wrong files or was not idempotent", file=sys.stderr)
            ok = False
        import contextlib
        import io
        buf = io.StringIO()
        with contextlib.redirect_stdout(buf):
            left = check(root)
        if left != 1 or "getline" not in buf.getvalue():
            print("alloc_sweep --self-test: --check should list the one getline, listed:\n" + buf.getvalue(),
                  file=sys.stderr)
            ok = False
    print("alloc_sweep --self-test: " + ("passed" if ok else "FAILED"))
    return ok


def main():
    args = sys.argv[1:]
    if args == ["--check"]:
        left = check(ROOT)
        if left:
            print(f"alloc_sweep: {left} call(s) left; run scripts/alloc_sweep.py", file=sys.stderr)
        sys.exit(1 if left else 0)
    if args == ["--self-test"]:
        sys.exit(0 if self_test() else 1)
    if args:
        sys.exit(__doc__)
    for p in sweep(ROOT):
        print(p.relative_to(ROOT))
    hidden = [1 for p in sources(ROOT) for _ in calls(p.read_text(), HIDDEN_RE)]
    if hidden:
        print("alloc_sweep: calls that allocate with the C library remain; rewrite them by hand "
              "(scripts/alloc_sweep.py --check lists them)", file=sys.stderr)
        sys.exit(1)


if __name__ == "__main__":
    main()
