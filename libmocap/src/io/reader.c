/* reader.c: sequential input (io/reader.h). */
#define _POSIX_C_SOURCE 200809L
#include "io/reader.h"

#include <errno.h>
#include <string.h>
#include <sys/stat.h>

#include "core/util.h"

/* fread that goes on after a read a signal interrupted: a handler installed
 * without SA_RESTART (libFuzzer's timer is one) makes a blocking read of a
 * pipe, a FIFO or a terminal fail with EINTR, which is no read error. Returns
 * the bytes read; 0 at the end of the file or on an error (ferror tells). */
static size_t read_some(FILE *fp, char *buf, size_t n) {
  for (;;) {
    errno = 0;
    size_t got = fread(buf, 1, n, fp);
    if (!ferror(fp) || errno != EINTR) return got;
    clearerr(fp);
    if (got) return got;
  }
}

/* First buffer of the line reader; it doubles up to the longest line. */
#define READER_CHUNK ((size_t)64 << 10)

static int open_error(const char *path, const char *verb, int e, mocap_error *err) {
  if (verb) return mocap_error_set(err, MOCAP_E_IO, path, 0, "%s: %s", verb, strerror(e));
  return mocap_error_set(err, MOCAP_E_IO, path, 0, "%s", e == ENOENT ? "missing" : strerror(e));
}

/* fopen, refusing a directory (which glibc opens, and whose size ftell
 * reports as nonsense). */
static FILE *open_file(const char *path, const char *verb, mocap_error *err, int *st) {
  FILE *fp = fopen(path, "rb");
  if (!fp) {
    *st = open_error(path, verb, errno, err);
    return NULL;
  }
  struct stat sb;
  if (fstat(fileno(fp), &sb) == 0 && S_ISDIR(sb.st_mode)) {
    fclose(fp);
    *st = open_error(path, verb, EISDIR, err);
    return NULL;
  }
  *st = MOCAP_OK;
  return fp;
}

int mocap__reader_open(mocap__reader *r, const char *path, const char *verb, mocap_error *err) {
  memset(r, 0, sizeof *r);
  r->path = path;
  if (!path) return mocap_error_set(err, MOCAP_E_INVALID, NULL, 0, "no path");
  int st;
  r->fp = open_file(path, verb, err, &st);
  return st;
}

void mocap__reader_close(mocap__reader *r) {
  if (r->fp) fclose(r->fp);
  mocap__free(r->buf);
  memset(r, 0, sizeof *r);
}

int mocap__reader_line(mocap__reader *r, char **line, size_t *len, int *had_eol, mocap_error *err) {
  for (;;) {
    if (!r->buf && r->eof) return 0; /* an empty file: no buffer was ever needed */
    char *start = r->buf ? r->buf + r->pos : NULL;
    char *nl = r->len > r->pos ? memchr(start, '\n', r->len - r->pos) : NULL;
    if (nl) {
      *nl = '\0';
      *line = start;
      *len = (size_t)(nl - start);
      *had_eol = 1;
      r->pos = (size_t)(nl - r->buf) + 1;
      ++r->lineno;
      return 1;
    }
    if (r->eof) {
      if (r->pos == r->len) return 0;
      /* The last line without a newline; the buffer keeps a spare byte. */
      r->buf[r->len] = '\0';
      *line = start;
      *len = r->len - r->pos;
      *had_eol = 0;
      r->pos = r->len;
      ++r->lineno;
      return 1;
    }
    /* Keep the unfinished line at the front and read more behind it. */
    if (r->pos > 0) {
      memmove(r->buf, r->buf + r->pos, r->len - r->pos);
      r->len -= r->pos;
      r->pos = 0;
    }
    if (r->len + 1 >= r->cap) {
      if (r->cap >= MOCAP__MAX_LINE_BYTES)
        return mocap_error_set(err, MOCAP_E_PARSE, r->path, r->lineno + 1,
                               "line longer than %zu MiB (the limit of a line)", MOCAP__MAX_LINE_BYTES >> 20);
      size_t cap = r->cap ? 2 * r->cap : READER_CHUNK;
      char *b = mocap__realloc(r->buf, cap + 1);
      if (!b) return mocap_error_set(err, MOCAP_E_NOMEM, r->path, r->lineno + 1, "out of memory");
      r->buf = b;
      r->cap = cap;
    }
    size_t got = read_some(r->fp, r->buf + r->len, r->cap - r->len);
    r->len += got;
    if (got == 0) {
      if (ferror(r->fp))
        return mocap_error_set(err, MOCAP_E_IO, r->path, r->lineno + 1, "read error: %s", strerror(errno));
      r->eof = 1;
    }
  }
}

int mocap__read_file(const char *path, const char *verb, size_t max_bytes, int text_only, char **text, size_t *len,
                     mocap_error *err) {
  *text = NULL;
  if (len) *len = 0;
  if (!path) return mocap_error_set(err, MOCAP_E_INVALID, NULL, 0, "no path");
  int st;
  FILE *fp = open_file(path, verb, err, &st);
  if (!fp) return st;
  /* Read in chunks rather than trusting the file's size, so pipes and
   * /proc work and a size that changes is no danger. */
  size_t cap = 0, n = 0;
  char *buf = NULL;
  for (;;) {
    if (n + 1 >= cap) {
      if (cap > max_bytes) {
        st = mocap_error_set(err, MOCAP_E_PARSE, path, 0, "larger than %zu bytes (the limit of this file)",
                             max_bytes);
        break;
      }
      size_t nc = cap ? 2 * cap : 4096;
      char *b = mocap__realloc(buf, nc);
      if (!b) {
        st = mocap_error_set(err, MOCAP_E_NOMEM, path, 0, "out of memory");
        break;
      }
      buf = b;
      cap = nc;
    }
    size_t got = read_some(fp, buf + n, cap - n - 1);
    n += got;
    if (got == 0) {
      if (ferror(fp)) st = mocap_error_set(err, MOCAP_E_IO, path, 0, "read error: %s", strerror(errno));
      break;
    }
  }
  fclose(fp);
  if (!st && n > max_bytes)
    st = mocap_error_set(err, MOCAP_E_PARSE, path, 0, "larger than %zu bytes (the limit of this file)", max_bytes);
  if (!st) {
    buf[n] = '\0';
    if (text_only && memchr(buf, '\0', n)) {
      long line = 1;
      for (const char *p = buf; *p; ++p) line += *p == '\n';
      st = mocap_error_set(err, MOCAP_E_PARSE, path, line, "NUL byte in the file: not a text file");
    }
  }
  if (st) {
    mocap__free(buf);
    return st;
  }
  *text = buf;
  if (len) *len = n;
  return MOCAP_OK;
}
