#!/usr/bin/env python3
"""sweep_allocator.py: routes the library's allocations through its allocator.

Every malloc, calloc, realloc, free and strdup call in libmocap/src becomes
mocap__malloc, mocap__calloc, mocap__realloc, mocap__free and mocap__strdup
(core/util.h), so that mocap_set_allocator (mocap/alloc.h) sees it and the
out-of-memory test (tests/test_oom.c) can fail it. The change is mechanical:
the calls are renamed and "core/util.h" is included where it is not yet.
Run it again after merging code that allocates with the C library directly.

    scripts/sweep_allocator.py            rewrite, list the files changed
    scripts/sweep_allocator.py --check    list the calls left, exit 1 if any

Calls to the C library that allocate behind the caller's back (getline,
asprintf, strndup, realpath, posix_memalign, ...) cannot be renamed; --check
lists them too, to be rewritten by hand (io/reader.h reads lines through the
allocator; core/util.h has mocap__strndup and mocap__alloc_large).
"""
import pathlib
import re
import sys

ROOT = pathlib.Path(__file__).resolve().parent.parent
SRC = ROOT / "libmocap" / "src"
# The allocator itself calls the C library.
EXEMPT = {SRC / "core" / "alloc.c", SRC / "core" / "util.c"}
CALLS = {"malloc": "mocap__malloc", "calloc": "mocap__calloc", "realloc": "mocap__realloc",
         "free": "mocap__free", "strdup": "mocap__strdup"}
CALL_RE = re.compile(r"(?<![\w.>])(malloc|calloc|realloc|free|strdup)\s*\(")
HIDDEN_RE = re.compile(r"(?<![\w.>])(getline|getdelim|asprintf|vasprintf|strndup|realpath|posix_memalign|"
                       r"aligned_alloc|reallocarray|open_memstream|scandir)\s*\(")
INCLUDE = '#include "core/util.h"'


def code_only(text):
    """text with comments and string literals blanked (same length)."""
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
            while j < n and text[j] != q:
                j += 2 if text[j] == "\\" else 1
            j = min(j + 1, n)
            out.append(text[i] + " " * (j - i - 2) + text[j - 1] if j - i >= 2 else text[i:j])
            i = j
        else:
            out.append(text[i])
            i += 1
    return "".join(out)


def sources():
    for p in sorted(SRC.rglob("*")):
        if p.suffix in (".c", ".h") and p not in EXEMPT:
            yield p


def sweep(path):
    text = path.read_text()
    code = code_only(text)
    spans = [m for m in CALL_RE.finditer(code)]
    if not spans:
        return False
    parts, last = [], 0
    for m in spans:
        parts.append(text[last:m.start(1)])
        parts.append(CALLS[m.group(1)])
        last = m.end(1)
    parts.append(text[last:])
    text = "".join(parts)
    if INCLUDE not in text and path.suffix == ".c":
        lines = text.split("\n")
        last_inc = max(i for i, l in enumerate(lines) if l.startswith("#include"))
        lines.insert(last_inc + 1, INCLUDE)
        text = "\n".join(lines)
    path.write_text(text)
    return True


def check():
    left = 0
    for p in sources():
        code = code_only(p.read_text())
        for m in list(CALL_RE.finditer(code)) + list(HIDDEN_RE.finditer(code)):
            line = code.count("\n", 0, m.start()) + 1
            print(f"{p.relative_to(ROOT)}:{line}: {m.group(1)}(")
            left += 1
    return left


def main():
    if sys.argv[1:] == ["--check"]:
        sys.exit(1 if check() else 0)
    if sys.argv[1:]:
        sys.exit(__doc__)
    changed = [p for p in sources() if sweep(p)]
    for p in changed:
        print(p.relative_to(ROOT))
    hidden = [m for p in sources() for m in HIDDEN_RE.finditer(code_only(p.read_text()))]
    if hidden:
        print("sweep_allocator: calls that allocate with the C library remain; rewrite them by hand "
              "(scripts/sweep_allocator.py --check lists them)", file=sys.stderr)
        sys.exit(1)


if __name__ == "__main__":
    main()
