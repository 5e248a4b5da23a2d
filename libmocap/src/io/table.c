/* table.c: numeric tab-separated tables (one header row) and the shared
 * streaming parser of numeric TSV files that recording.c also uses for
 * Motion-BIDS _motion.tsv (which has no header row).
 *
 * The parser reads one line at a time (io/reader.h: lines up to
 * MOCAP__MAX_LINE_BYTES, the file opened and read once), counts the tabs of a
 * line before parsing it (so a
 * ragged row is reported as such, not as a bad number), and converts cells
 * with strtod in place: no allocation per cell, which keeps a 60000 x 153 file
 * well under a second. Lines may end in "\n" or "\r\n"; trailing blank lines
 * are ignored, a blank line followed by data is an error (a silently dropped
 * row would shift every later sample in time). */
#define _POSIX_C_SOURCE 200809L
#include "mocap/table.h"

#include <errno.h>
#include <float.h>
#include <math.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "core/names.h"
#include "core/util.h"
#include "io/atomic.h"
#include "io/tsv.h"

/* Longest cell text quoted in a message. */
#define TABLE_QUOTE_MAX 40
/* Rows reserved before the first reallocation. */
#define TABLE_INITIAL_ROWS 256

int mocap_table_create(size_t n_rows, size_t n_cols, const char *const *names, mocap_table **out) {
  if (!out) return MOCAP_E_INVALID;
  *out = NULL;
  if (n_cols > 0 && n_rows > SIZE_MAX / n_cols) return MOCAP_E_NOMEM;
  mocap_table *t = mocap__calloc(1, sizeof *t);
  if (!t) return MOCAP_E_NOMEM;
  t->n_rows = n_rows;
  t->n_cols = n_cols;
  t->data = mocap__calloc(n_rows * n_cols, sizeof *t->data);
  t->names = mocap__calloc(n_cols, sizeof *t->names);
  if (!t->data || !t->names) {
    mocap_table_destroy(&t);
    return MOCAP_E_NOMEM;
  }
  for (size_t c = 0; c < n_cols; ++c) {
    char buf[32];
    const char *nm = names && names[c] ? names[c] : NULL;
    if (!nm) { /* no name given: a placeholder that the writer accepts */
      snprintf(buf, sizeof buf, "c%zu", c + 1);
      nm = buf;
    }
    t->names[c] = mocap__strdup(nm);
    if (!t->names[c]) {
      mocap_table_destroy(&t);
      return MOCAP_E_NOMEM;
    }
  }
  *out = t;
  return MOCAP_OK;
}

void mocap_table_destroy(mocap_table **t) {
  if (!t || !*t) return;
  mocap__free_strings((*t)->names, (*t)->names ? (*t)->n_cols : 0);
  mocap__free((*t)->data);
  mocap__free(*t);
  *t = NULL;
}

int mocap_table_find(const mocap_table *t, const char *name) {
  if (!t || !name) return -1;
  for (size_t c = 0; c < t->n_cols; ++c)
    if (t->names[c] && strcmp(t->names[c], name) == 0) return (int)c;
  return -1;
}

double *mocap_table_at(mocap_table *t, size_t row, size_t col) {
  if (!t || row >= t->n_rows || col >= t->n_cols) return NULL;
  return &t->data[row * t->n_cols + col];
}

/* A column name must survive the round trip: non-empty, no tab or newline. */
static int bad_name(const char *s) { return !s || !*s || strpbrk(s, "\t\r\n") != NULL; }

int mocap_table_write(const mocap_table *t, const char *path, int precision, mocap_error *err) {
  if (!t || !path) return mocap_error_set(err, MOCAP_E_INVALID, path, 0, "no table or no path");
  if (precision == 0) precision = 17;
  if (precision < 1 || precision > 17)
    return mocap_error_set(err, MOCAP_E_INVALID, path, 0, "precision %d, expected 1..17", precision);
  if (t->n_cols == 0) return mocap_error_set(err, MOCAP_E_INVALID, path, 0, "table has no columns");
  mocap__names idx;
  if (mocap__names_init(&idx, t->n_cols, 0)) return mocap_error_set(err, MOCAP_E_NOMEM, path, 0, "out of memory");
  for (size_t c = 0; c < t->n_cols; ++c) {
    if (bad_name(t->names[c])) {
      mocap__names_free(&idx);
      return mocap_error_set(err, MOCAP_E_INVALID, path, 0,
                             "column %zu: name is empty or contains a tab or newline", c + 1);
    }
    long d = mocap__names_add(&idx, t->names[c], c);
    if (d != -1) {
      mocap__names_free(&idx);
      if (d == -2) return mocap_error_set(err, MOCAP_E_NOMEM, path, 0, "out of memory");
      return mocap_error_set(err, MOCAP_E_INVALID, path, 0, "column %zu: duplicate name '%s' (also column %ld)",
                             c + 1, t->names[c], d + 1);
    }
  }
  mocap__names_free(&idx);
  mocap__atomic_file f;
  int st = mocap__atomic_open(&f, path, err);
  if (st) return st;
  for (size_t c = 0; c < t->n_cols; ++c) {
    fputs(t->names[c], f.fp);
    fputc(c + 1 < t->n_cols ? '\t' : '\n', f.fp);
  }
  const double *row = t->data;
  for (size_t r = 0; r < t->n_rows; ++r, row += t->n_cols)
    for (size_t c = 0; c < t->n_cols; ++c)
      fprintf(f.fp, c + 1 < t->n_cols ? "%.*g\t" : "%.*g\n", precision, row[c]);
  return mocap__atomic_commit(&f, err);
}

/* Exact powers of ten: 10^k is a double for k <= 22 and, since 5^27 < 2^64,
 * an x87 long double for k <= 27. */
static const double POW10[23] = {1e0,  1e1,  1e2,  1e3,  1e4,  1e5,  1e6,  1e7,
                                 1e8,  1e9,  1e10, 1e11, 1e12, 1e13, 1e14, 1e15,
                                 1e16, 1e17, 1e18, 1e19, 1e20, 1e21, 1e22};
#if FLT_EVAL_METHOD == 0 && defined(__x86_64__) && LDBL_MANT_DIG == 64
#define TABLE_X87 1
static const long double POW10L[28] = {
    1e0L,  1e1L,  1e2L,  1e3L,  1e4L,  1e5L,  1e6L,  1e7L,  1e8L,  1e9L,
    1e10L, 1e11L, 1e12L, 1e13L, 1e14L, 1e15L, 1e16L, 1e17L, 1e18L, 1e19L,
    1e20L, 1e21L, 1e22L, 1e23L, 1e24L, 1e25L, 1e26L, 1e27L};
#endif

/* strtod, correctly rounded, with fast exact paths for plain decimals (glibc
 * strtod spends most of a large file's load time in multi-precision code).
 * A decimal is m * 10^e with m < 10^19 read as an integer:
 *  - m <= 2^53 and |e| <= 22: m and 10^|e| are exact doubles, so one IEEE
 *    multiply or divide is the correctly rounded result (Clinger 1990);
 *  - |e| <= 27 on x86-64: the same in 64-bit-mantissa long double, then
 *    rounded to double. That double rounding can only go wrong when the long
 *    double lands exactly on a midpoint between two doubles (low 11 mantissa
 *    bits 0x400): then, and for everything else (nan, inf, hex, long
 *    mantissas, big exponents), strtod decides. */
static double parse_double(const char *p, char **endp) {
#if FLT_EVAL_METHOD == 0
  const char *s = p;
  int neg = 0, nd = 0, e = 0, any = 0;
  uint64_t m = 0;
  if (*s == '-' || *s == '+') neg = *s++ == '-';
  while (*s == '0') ++s, any = 1;
  for (; (unsigned)(*s - '0') < 10; ++s, any = 1) {
    if (nd == 19) goto slow;
    m = m * 10 + (uint64_t)(*s - '0'), ++nd;
  }
  if (*s == '.') {
    ++s;
    /* Leading zeros of the fraction: the exponent saturates (it is checked
     * below; an int counter of a 2 GB cell of zeros would overflow). */
    if (nd == 0)
      while (*s == '0') ++s, e -= e > -100000, any = 1;
    for (; (unsigned)(*s - '0') < 10; ++s, any = 1) {
      if (nd == 19) goto slow;
      m = m * 10 + (uint64_t)(*s - '0'), ++nd, --e;
    }
  }
  if (!any) goto slow;
  if (*s == 'e' || *s == 'E') {
    const char *q = s + 1;
    int eneg = 0, x = 0;
    if (*q == '-' || *q == '+') eneg = *q++ == '-';
    if ((unsigned)(*q - '0') >= 10) goto slow;
    for (; (unsigned)(*q - '0') < 10; ++q)
      if (x < 100000) x = x * 10 + (*q - '0');
    e += eneg ? -x : x;
    s = q;
  }
  /* Anything but the end of a cell ("0x1p3", "1.5x") is strtod's call. */
  if (*s != '\t' && *s != ' ' && *s != '\0') goto slow;
  if (m == 0) {
    *endp = (char *)s;
    return neg ? -0.0 : 0.0;
  }
  if (m <= (UINT64_C(1) << 53) && e >= -22 && e <= 22) {
    double v = (double)m;
    v = e < 0 ? v / POW10[-e] : v * POW10[e];
    *endp = (char *)s;
    return neg ? -v : v;
  }
#ifdef TABLE_X87
  if (e >= -27 && e <= 27) {
    long double v = (long double)m;
    v = e < 0 ? v / POW10L[-e] : v * POW10L[e];
    uint64_t bits;
    memcpy(&bits, &v, sizeof bits); /* the explicit 64-bit mantissa */
    if ((bits & 0x7FF) != 0x400) {
      double d = (double)v;
      *endp = (char *)s;
      return neg ? -d : d;
    }
  }
#endif
slow:
#endif
  return strtod(p, endp);
}

/* Strips "\n", "\r\n" (and a lone trailing "\r"); returns the new length. */
static size_t strip_eol(char *line, size_t n) {
  while (n > 0 && (line[n - 1] == '\n' || line[n - 1] == '\r')) line[--n] = '\0';
  return n;
}

static size_t count_fields(const char *line, size_t n) {
  size_t k = 1;
  for (const char *p = line; (p = memchr(p, '\t', n - (size_t)(p - line))) != NULL; ++p) ++k;
  return k;
}

/* "column 5 (r_foot_imu_ACC_y)" for messages. */
static const char *col_label(char *buf, size_t cap, size_t c, const char *const *names) {
  if (names && names[c])
    snprintf(buf, cap, "column %zu (%s)", c + 1, names[c]);
  else
    snprintf(buf, cap, "column %zu", c + 1);
  return buf;
}

/* Parses the n cells of one line into row; returns 0 or fills err. */
static int parse_row(char *line, size_t n, double *row, const char *path, long lineno,
                     const char *const *names, const unsigned char *finite_only,
                     mocap_error *err) {
  char *p = line;
  char lab[160];
  for (size_t c = 0; c < n; ++c) {
    while (*p == ' ') ++p;
    char *end = p;
    double v = 0.0;
    /* strtod would skip a tab and read the next cell, so test for an empty
     * cell before calling it. */
    if (*p != '\t' && *p != '\0') v = parse_double(p, &end);
    if (end == p && strncmp(p, "n/a", 3) == 0) {
      end = p + 3;
      v = NAN;
      if (finite_only && finite_only[c])
        return mocap_error_set(err, MOCAP_E_PARSE, path, lineno, "%s: missing value 'n/a'",
                               col_label(lab, sizeof lab, c, names));
    }
    while (*end == ' ') ++end;
    if (end == p || (*end != '\t' && *end != '\0')) {
      if (*p == '\t' || *p == '\0')
        return mocap_error_set(err, MOCAP_E_PARSE, path, lineno, "%s: empty cell",
                               col_label(lab, sizeof lab, c, names));
      size_t len = strcspn(p, "\t");
      return mocap_error_set(err, MOCAP_E_PARSE, path, lineno, "%s: not a number '%.*s%s'",
                             col_label(lab, sizeof lab, c, names),
                             (int)(len > TABLE_QUOTE_MAX ? TABLE_QUOTE_MAX : len), p,
                             len > TABLE_QUOTE_MAX ? "..." : "");
    }
    if (finite_only && finite_only[c] && !isfinite(v))
      return mocap_error_set(err, MOCAP_E_PARSE, path, lineno, "%s: %s",
                             col_label(lab, sizeof lab, c, names),
                             isnan(v) ? "NaN" : "infinite");
    row[c] = v;
    p = *end ? end + 1 : end;
  }
  return MOCAP_OK;
}

/* Splits a header line into n names (copied), rejecting empty and duplicate
 * names so that mocap_table_find is unambiguous. */
static int parse_header(char *line, size_t len, const char *path, long lineno, char ***names_out, size_t *n_out,
                        mocap_error *err) {
  size_t n = count_fields(line, len);
  if (n > MOCAP_TABLE_MAX_COLUMNS)
    return mocap_error_set(err, MOCAP_E_PARSE, path, lineno, "%zu columns, more than the limit of %d", n,
                           MOCAP_TABLE_MAX_COLUMNS);
  char **names = mocap__calloc(n, sizeof *names);
  mocap__names idx;
  if (!names || mocap__names_init(&idx, n, 0)) {
    mocap__free(names);
    return mocap_error_set(err, MOCAP_E_NOMEM, path, lineno, "out of memory");
  }
  char *p = line;
  int st = MOCAP_OK;
  for (size_t c = 0; c < n && !st; ++c) {
    char *tab = strchr(p, '\t');
    if (tab) *tab = '\0';
    if (!*p) {
      st = mocap_error_set(err, MOCAP_E_PARSE, path, lineno, "column %zu: empty column name", c + 1);
      break;
    }
    if (c == 0 && memcmp(p, "\xEF\xBB\xBF", 3) == 0) { /* a second byte-order mark: lost on a round trip */
      st = mocap_error_set(err, MOCAP_E_PARSE, path, lineno, "column 1: byte-order mark inside the name");
      break;
    }
    if (strchr(p, '\r')) { /* the writer refuses it too: the name would not survive */
      st = mocap_error_set(err, MOCAP_E_PARSE, path, lineno, "column %zu: carriage return inside the name", c + 1);
      break;
    }
    long d = mocap__names_add(&idx, p, c);
    if (d >= 0)
      st = mocap_error_set(err, MOCAP_E_PARSE, path, lineno, "column %zu: duplicate column name '%s' (also column %ld)",
                           c + 1, p, d + 1);
    else if (d == -2 || !(names[c] = mocap__strdup(p)))
      st = mocap_error_set(err, MOCAP_E_NOMEM, path, lineno, "out of memory");
    p = tab ? tab + 1 : p + strlen(p);
  }
  mocap__names_free(&idx);
  if (st) {
    mocap__free_strings(names, n);
    return st;
  }
  *names_out = names;
  *n_out = n;
  return MOCAP_OK;
}

int mocap__tsv_read(mocap__reader *r, const mocap__tsv_spec *spec, mocap_table **out, mocap_error *err) {
  const char *path = r->path;
  if (!out) return mocap_error_set(err, MOCAP_E_INVALID, path, 0, "no output");
  *out = NULL;
  const int has_header = spec->has_header;
  size_t n_cols = spec->n_cols;
  const char *const *names = spec->names;
  const char *count_what = spec->count_what ? spec->count_what : "header has";
  if (!has_header && n_cols == 0)
    return mocap_error_set(err, MOCAP_E_INVALID, path, 0, "no columns expected");
  char *line = NULL;
  size_t len = 0;
  char **hdr = NULL;
  double *data = NULL;
  size_t n_rows = 0, rows_cap = 0;
  long blank_at = 0;
  int st = MOCAP_OK, had_eol = 1, got;
  while ((got = mocap__reader_line(r, &line, &len, &had_eol, err)) > 0) {
    const long lineno = r->lineno;
    len = strip_eol(line, len);
    char *text = line;
    if (lineno == 1 && len >= 3 && memcmp(line, "\xEF\xBB\xBF", 3) == 0) { /* UTF-8 BOM */
      text += 3;
      len -= 3;
    }
    if (len == 0) {
      if (!blank_at) blank_at = lineno;
      continue;
    }
    if (blank_at) {
      st = mocap_error_set(err, MOCAP_E_PARSE, path, blank_at, "empty line before more data");
      goto done;
    }
    if (has_header && !hdr) {
      st = parse_header(text, len, path, lineno, &hdr, &n_cols, err);
      if (st) goto done;
      names = (const char *const *)hdr;
      continue;
    }
    size_t k = count_fields(text, len);
    if (k != n_cols) {
      if (spec->width_owner && lineno == 1 && had_eol) {
        st = mocap_error_set(err, MOCAP_E_PARSE, spec->width_owner, 0, "%zu channels but %s has %zu columns", n_cols,
                             path, k);
        goto done;
      }
      /* Is this the last line? Then a missing newline means the writer was
       * cut off, which is worth saying. */
      st = mocap_error_set(err, MOCAP_E_PARSE, path, lineno, "%zu columns, expected %zu (%s %zu)%s", k, n_cols,
                           count_what, n_cols, !had_eol ? "; last line truncated (no newline at end of file)" : "");
      goto done;
    }
    if (n_rows == rows_cap) {
      size_t nc = rows_cap ? rows_cap * 2 : TABLE_INITIAL_ROWS;
      if (n_cols && nc > SIZE_MAX / sizeof(double) / n_cols) {
        st = mocap_error_set(err, MOCAP_E_NOMEM, path, lineno, "too many rows");
        goto done;
      }
      double *nd = mocap__realloc(data, nc * n_cols * sizeof *nd);
      if (!nd) {
        st = mocap_error_set(err, MOCAP_E_NOMEM, path, lineno, "out of memory");
        goto done;
      }
      data = nd;
      rows_cap = nc;
    }
    st = parse_row(text, n_cols, data + n_rows * n_cols, path, lineno, names, spec->finite_only, err);
    if (st) goto done;
    ++n_rows;
  }
  if (got < 0) {
    st = err ? err->status : MOCAP_E_IO;
    goto done;
  }
  if (has_header && !hdr) {
    st = mocap_error_set(err, MOCAP_E_PARSE, path, 0, "empty file, no header");
    goto done;
  }
  if (!has_header && n_rows == 0) {
    st = mocap_error_set(err, MOCAP_E_PARSE, path, 0, "empty file, no samples");
    goto done;
  }
  {
    mocap_table *t = mocap__calloc(1, sizeof *t);
    char **nm = hdr;
    if (!nm && names) {
      nm = mocap__copy_strings(names, n_cols);
    } else if (!nm) {
      nm = mocap__calloc(n_cols, sizeof *nm);
      for (size_t c = 0; nm && c < n_cols; ++c) {
        char buf[32];
        snprintf(buf, sizeof buf, "c%zu", c + 1);
        if (!(nm[c] = mocap__strdup(buf))) {
          mocap__free_strings(nm, c);
          nm = NULL;
        }
      }
    }
    if (!t || !nm) {
      mocap__free(t);
      if (nm != hdr) mocap__free_strings(nm, n_cols);
      st = mocap_error_set(err, MOCAP_E_NOMEM, path, 0, "out of memory");
      goto done;
    }
    hdr = NULL;
    t->n_rows = n_rows;
    t->n_cols = n_cols;
    t->names = nm;
    if (n_rows) {
      /* Give back the unused tail of the doubling growth. */
      double *shrunk = mocap__realloc(data, n_rows * n_cols * sizeof *data);
      t->data = shrunk ? shrunk : data;
      data = NULL;
    } else {
      t->data = mocap__calloc(1, sizeof *t->data);
    }
    if (!t->data) {
      mocap_table_destroy(&t);
      st = mocap_error_set(err, MOCAP_E_NOMEM, path, 0, "out of memory");
      goto done;
    }
    *out = t;
  }
done:
  mocap__free(data);
  mocap__free_strings(hdr, hdr ? n_cols : 0);
  return st;
}

int mocap_table_read(const char *path, mocap_table **out, mocap_error *err) {
  if (out) *out = NULL;
  mocap__reader r;
  int st = mocap__reader_open(&r, path, NULL, err);
  if (st) return st;
  mocap__tsv_spec spec = {1, 0, NULL, NULL, "header has", NULL};
  st = mocap__tsv_read(&r, &spec, out, err);
  mocap__reader_close(&r);
  return st;
}

int mocap_table_from_poses(size_t n_rows, size_t n_items, const char *const *item_names,
                           const double *times, const double *pos, const double *quat,
                           mocap_table **out) {
  static const char *const suffix[7] = {".px", ".py", ".pz", ".qw", ".qx", ".qy", ".qz"};
  if (!out) return MOCAP_E_INVALID;
  *out = NULL;
  if ((n_items && !item_names) || (n_rows && (!times || (n_items && (!pos || !quat)))))
    return MOCAP_E_INVALID;
  for (size_t i = 0; i < n_items; ++i)
    if (!item_names[i]) return MOCAP_E_INVALID;
  if (n_items > (SIZE_MAX - 1) / 7) return MOCAP_E_NOMEM;
  size_t n_cols = 1 + 7 * n_items;
  mocap_table *t = NULL;
  int st = mocap_table_create(n_rows, n_cols, NULL, &t);
  if (st) return st;
  mocap__free(t->names[0]);
  t->names[0] = mocap__strdup("time");
  if (!t->names[0]) goto nomem;
  for (size_t i = 0; i < n_items; ++i)
    for (size_t j = 0; j < 7; ++j) {
      size_t c = 1 + 7 * i + j, n = strlen(item_names[i]) + 4;
      char *s = mocap__malloc(n);
      if (!s) goto nomem;
      snprintf(s, n, "%s%s", item_names[i], suffix[j]);
      mocap__free(t->names[c]);
      t->names[c] = s;
    }
  for (size_t r = 0; r < n_rows; ++r) {
    double *row = t->data + r * n_cols;
    row[0] = times[r];
    for (size_t i = 0; i < n_items; ++i) {
      memcpy(row + 1 + 7 * i, pos + (r * n_items + i) * 3, 3 * sizeof *row);
      memcpy(row + 4 + 7 * i, quat + (r * n_items + i) * 4, 4 * sizeof *row);
    }
  }
  *out = t;
  return MOCAP_OK;
nomem:
  mocap_table_destroy(&t);
  return MOCAP_E_NOMEM;
}
