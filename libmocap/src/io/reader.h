/* reader.h (internal): how the parsers read their input, once, front to back.
 *
 * Every input file is opened once and read sequentially, so a FIFO or
 * /dev/stdin works wherever a file does (docs/hardening.md); all memory comes
 * from the library's allocator (mocap/alloc.h), so allocation failures are
 * testable; and every size has a limit with a clear message, so no input can
 * make the library allocate without bound. */
#ifndef MOCAP__READER_H
#define MOCAP__READER_H

#include <stddef.h>
#include <stdio.h>

#include "mocap/status.h"

/* Longest line of a line-oriented file (a 10^5-column table line is a few
 * MB; a 10^6-column one still fits). */
#define MOCAP__MAX_LINE_BYTES ((size_t)64 << 20)

typedef struct mocap__reader {
  FILE *fp;
  const char *path; /* for messages (borrowed) */
  char *buf;        /* [0, len) read, [pos, len) not yet returned */
  size_t cap, len, pos;
  long lineno;      /* of the line last returned */
  int eof;
} mocap__reader;

/* Opens path for reading: MOCAP_OK, or MOCAP_E_IO with "<path>: missing" (or
 * the system's reason, or "is a directory") in err; with a verb, "<path>:
 * <verb>: <the system's reason>" instead (the message some formats always
 * gave, such as "cannot read"). */
int mocap__reader_open(mocap__reader *r, const char *path, const char *verb, mocap_error *err);
/* The next line, without its "\n" (a "\r" before it is kept), NUL-terminated
 * in the reader's buffer (valid and writable until the next call): returns
 * 1 and sets *line, *len and *had_eol (0 only for a last line without a
 * newline); 0 at the end; or a negative status with err filled (a read error,
 * out of memory, a line longer than MOCAP__MAX_LINE_BYTES). */
int mocap__reader_line(mocap__reader *r, char **line, size_t *len, int *had_eol, mocap_error *err);
void mocap__reader_close(mocap__reader *r);

/* A whole file (opened as mocap__reader_open does) of at most max_bytes (a larger one is an error naming the
 * limit), NUL-terminated, in *text (free with mocap__free), its length in
 * *len (may be NULL). A NUL byte inside is an error when text_only. */
int mocap__read_file(const char *path, const char *verb, size_t max_bytes, int text_only, char **text, size_t *len,
                     mocap_error *err);

#endif
