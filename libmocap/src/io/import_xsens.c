/* import_xsens.c: one Xsens vendor file (MT Manager text export or Xsens /
 * Movella DOT CSV export) into a dense series of consecutive packets.
 *
 * Both formats are a block of header lines and then a separated table whose
 * header row starts with PacketCounter:
 *   MT Manager  `// Key: value` lines (`// Update Rate: 100.0Hz`,
 *               `// DeviceId: 00B40B91`), a comma- or tab-separated header;
 *               Acc_* m/s^2, Gyr_* rad/s, Mag_* normalised, Quat_q0..q3 (w first),
 *               SampleTimeFine in 1e-4 s ticks (may be empty).
 *   DOT         `sep=,`, `Key:,value,,,` lines (`DeviceTag:`, `OutputRate:,60Hz`),
 *               a blank line, a comma-separated header; Acc_* m/s^2, Gyr_* deg/s,
 *               Mag_* arbitrary units, Quat_W..Z, SampleTimeFine in microseconds.
 * Optional in both: dq_W..dq_Z (orientation increment over one sample, unit
 * quaternion) and dv[1]..dv[3] (velocity increment, m/s). Other columns
 * (Euler_*, FreeAcc_*, Status, ...) are ignored.
 *
 * Packet counters: 16-bit ones are unwrapped modulo 65536. A packet already
 * seen (the same counter, or one at most max_gap behind the last) is dropped;
 * a run of at most max_gap missing packets is filled by linear interpolation
 * (quaternions by normalised linear interpolation); anything else is an error
 * naming the file and line. */
#define _POSIX_C_SOURCE 200809L
#include "mocap/import.h"

#include <ctype.h>
#include <errno.h>
#include <float.h>
#include <math.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "core/util.h"
#include "io/import_internal.h"
#include "io/reader.h"

#define DEG_TO_RAD (3.14159265358979323846 / 180.0)
/* SampleTimeFine tick of each format, s. */
#define MTM_TICK_S 1e-4
#define DOT_TICK_S 1e-6
/* A quaternion column set (Quat_*, dq_*) must be unit within this. */
#define QUAT_UNIT_TOL 1e-3
/* Below this norm a magnetometer sample has no direction. */
#define MAG_MIN_NORM 1e-12

mocap_import_options mocap_import_options_default(void) {
  mocap_import_options o;
  memset(&o, 0, sizeof o);
  o.format = MOCAP_IMPORT_AUTO;
  o.max_gap = MOCAP_IMPORT_DEFAULT_MAX_GAP;
  o.rate_hz = 0.0;
  o.allow_missing = 0;
  return o;
}

int mocap_import_options_validate(const mocap_import_options *opt, mocap_error *err) {
  if (!opt) return mocap_error_set(err, MOCAP_E_INVALID, NULL, 0, "import options: NULL");
  if (opt->format != MOCAP_IMPORT_AUTO && opt->format != MOCAP_IMPORT_MTMANAGER &&
      opt->format != MOCAP_IMPORT_DOT)
    return mocap_error_set(err, MOCAP_E_INVALID, NULL, 0, "import options: format %d is unknown",
                           (int)opt->format);
  if (!isfinite(opt->rate_hz) || opt->rate_hz < 0)
    return mocap_error_set(err, MOCAP_E_INVALID, NULL, 0,
                           "import options: rate_hz must be 0 (from the files) or > 0, got %g",
                           opt->rate_hz);
  if (opt->rate_hz > MOCAP_IMPORT_MAX_RATE_HZ)
    return mocap_error_set(err, MOCAP_E_INVALID, NULL, 0, "import options: rate_hz %g is implausible (at most %g Hz)",
                           opt->rate_hz, MOCAP_IMPORT_MAX_RATE_HZ);
  if (opt->max_gap >= MOCAP_IMPORT_COUNTER_MODULUS / 2)
    return mocap_error_set(err, MOCAP_E_INVALID, NULL, 0,
                           "import options: max_gap %zu must be below %d", opt->max_gap,
                           MOCAP_IMPORT_COUNTER_MODULUS / 2);
  return MOCAP_OK;
}

int mocap_import_format_parse(const char *s) {
  if (!s) return -1;
  if (!strcmp(s, "auto")) return MOCAP_IMPORT_AUTO;
  if (!strcmp(s, "mtmanager")) return MOCAP_IMPORT_MTMANAGER;
  if (!strcmp(s, "dot")) return MOCAP_IMPORT_DOT;
  return -1;
}

const char *mocap_import_format_name(mocap_import_format f) {
  switch (f) {
    case MOCAP_IMPORT_MTMANAGER: return "mtmanager";
    case MOCAP_IMPORT_DOT: return "dot";
    default: return "auto";
  }
}

void mocap_import_file_destroy(mocap_import_file **f) {
  if (!f || !*f) return;
  mocap_import_file *p = *f;
  mocap__free(p->path);
  mocap__free(p->device_id);
  mocap__free(p->acc);
  mocap__free(p->gyr);
  mocap__free(p->mag);
  mocap__free(p->quat);
  mocap__free(p->dq);
  mocap__free(p->dv);
  mocap__free(p);
  *f = NULL;
}

/* ------------------------------------------------------------ text helpers */

static void chomp(char *s) {
  size_t n = strlen(s);
  while (n && (s[n - 1] == '\n' || s[n - 1] == '\r')) s[--n] = 0;
}

static char *trim(char *s) {
  while (*s && isspace((unsigned char)*s)) ++s;
  size_t n = strlen(s);
  while (n && isspace((unsigned char)s[n - 1])) s[--n] = 0;
  return s;
}

/* Splits s in place at sep into at most cap trimmed fields; returns the count
 * (fields beyond cap are counted but not stored). */
static size_t split(char *s, char sep, char **fields, size_t cap) {
  size_t n = 0;
  for (;;) {
    char *e = strchr(s, sep);
    if (e) *e = 0;
    if (n < cap) fields[n] = trim(s);
    ++n;
    if (!e) break;
    s = e + 1;
  }
  return n;
}

/* The ID in a file name "..._<ID>.<ext>": the text between the last '_' and
 * the last '.', or NULL (allocated). */
static char *id_from_name(const char *path) {
  const char *base = strrchr(path, '/');
  base = base ? base + 1 : path;
  const char *dot = strrchr(base, '.');
  const char *us = strrchr(base, '_');
  if (!dot) dot = base + strlen(base);
  if (!us || us > dot || dot - us < 2) return NULL;
  return mocap__strndup(us + 1, (size_t)(dot - us - 1));
}

static int ends_with_ci(const char *s, const char *suffix) {
  size_t n = strlen(s), m = strlen(suffix);
  if (n < m) return 0;
  for (size_t i = 0; i < m; ++i)
    if (tolower((unsigned char)s[n - m + i]) != tolower((unsigned char)suffix[i])) return 0;
  return 1;
}

/* A header line's key (before ':') and value (after ':' and a DOT ','),
 * both trimmed, in place; 0 if the line has no ':' before the value. */
static int key_value(char *line, char **key, char **value) {
  char *c = strchr(line, ':');
  if (!c) return 0;
  *c = 0;
  *key = trim(line);
  char *v = c + 1;
  while (*v == ' ' || *v == '\t' || *v == ',') ++v;
  /* DOT pads header lines with commas: the value ends at the first one. */
  char *e = strchr(v, ',');
  if (e) *e = 0;
  *value = trim(v);
  return 1;
}

static int key_is(const char *key, const char *want) {
  for (; *key && *want; ++key, ++want) {
    while (*key == ' ') ++key;
    while (*want == ' ') ++want;
    if (tolower((unsigned char)*key) != tolower((unsigned char)*want)) return 0;
  }
  return *key == 0 && *want == 0;
}

/* ------------------------------------------------------------ header */

/* Reads header lines up to and including the column header row (first field
 * PacketCounter). On success the reader is positioned at the first data row
 * and r->lineno is the header row's line. */
static int read_header(mocap__reader *rd, const char *path, mocap_import_format want, mocap__xsens_header *h,
                       mocap_error *err) {
  memset(h, 0, sizeof *h);
  int got, eol;
  char *line;
  size_t len;
  while ((got = mocap__reader_line(rd, &line, &len, &eol, err)) > 0) {
    long *line_no = &rd->lineno;
    chomp(line);
    char *t = trim(line);
    if (*line_no == 1 && (unsigned char)t[0] == 0xEF && (unsigned char)t[1] == 0xBB &&
        (unsigned char)t[2] == 0xBF)
      t += 3; /* UTF-8 byte order mark */
    if (*t == 0) continue;
    int mtm_line = 0;
    if (t[0] == '/' && t[1] == '/') {
      mtm_line = 1;
      h->saw_mtm = 1;
      t = trim(t + 2);
    } else if (!strncmp(t, "sep=", 4)) {
      h->saw_dot = 1;
      continue;
    }
    /* The column header row. */
    {
      size_t n = strcspn(t, ",\t");
      if (!mtm_line && n == strlen("PacketCounter") && !strncmp(t, "PacketCounter", n)) {
        h->columns = mocap__strdup(t);
        h->columns_line = *line_no;
        if (!h->columns) return mocap_error_set(err, MOCAP_E_NOMEM, path, 0, "out of memory");
        break;
      }
    }
    char *key, *value;
    if (!key_value(t, &key, &value)) {
      if (mtm_line) continue; /* free-text comment */
      if (strstr(t, "Movella") || strstr(t, "Xsens")) {
        h->saw_dot = 1; /* the DOT export's copyright line */
        continue;
      }
      return mocap_error_set(err, MOCAP_E_PARSE, path, *line_no,
                             "expected a header line or the column header 'PacketCounter,...'");
    }
    if (!mtm_line) h->saw_dot = 1;
    if (key_is(key, "DeviceId") || key_is(key, "Device ID") || key_is(key, "DeviceTag") ||
        key_is(key, "Device Tag")) {
      if (*value && !h->device_id) {
        h->device_id = mocap__strdup(value);
        if (!h->device_id) return mocap_error_set(err, MOCAP_E_NOMEM, path, 0, "out of memory");
      }
    } else if (key_is(key, "Update Rate") || key_is(key, "OutputRate") ||
               key_is(key, "Output Rate") || key_is(key, "Sample Rate")) {
      char *end;
      errno = 0;
      double r = strtod(value, &end);
      while (*end == ' ') ++end;
      if (errno || end == value || !(r > 0) || !isfinite(r) ||
          (*end && !(tolower((unsigned char)end[0]) == 'h' && tolower((unsigned char)end[1]) == 'z')))
        return mocap_error_set(err, MOCAP_E_PARSE, path, *line_no,
                               "'%s': expected a rate such as '100.0Hz', got '%s'", key, value);
      if (r > MOCAP_IMPORT_MAX_RATE_HZ)
        return mocap_error_set(err, MOCAP_E_PARSE, path, *line_no, "'%s': %g Hz is implausible (at most %g Hz)", key,
                               r, MOCAP_IMPORT_MAX_RATE_HZ);
      h->rate_hz = r;
    }
  }
  if (got < 0) return err ? err->status : MOCAP_E_IO;
  if (!h->columns) {
    return mocap_error_set(err, MOCAP_E_PARSE, path, 0,
                           "no column header row starting with 'PacketCounter'");
  }
  if (want != MOCAP_IMPORT_AUTO)
    h->format = want;
  else if (h->saw_mtm)
    h->format = MOCAP_IMPORT_MTMANAGER;
  else if (h->saw_dot || ends_with_ci(path, ".csv"))
    h->format = MOCAP_IMPORT_DOT;
  else
    h->format = MOCAP_IMPORT_MTMANAGER;
  return MOCAP_OK;
}

static void header_free(mocap__xsens_header *h) {
  mocap__free(h->device_id);
  mocap__free(h->columns);
  memset(h, 0, sizeof *h);
}

static int resolve_id(const char *path, mocap__xsens_header *h, char **id, mocap_error *err) {
  if (h->device_id) {
    *id = h->device_id;
    h->device_id = NULL;
    return MOCAP_OK;
  }
  unsigned long failures = mocap__alloc_failures();
  *id = id_from_name(path);
  if (!*id && mocap__alloc_failures() != failures) return mocap_error_set(err, MOCAP_E_NOMEM, path, 0, "out of memory");
  if (!*id)
    return mocap_error_set(err, MOCAP_E_PARSE, path, 0,
                           "no device ID: expected a '// DeviceId:' (or DOT 'DeviceTag:') header "
                           "line or a file name ending in _<ID>.<ext>");
  return MOCAP_OK;
}

void mocap__xsens_close(mocap__xsens_file *x) {
  mocap__reader_close(&x->r);
  header_free(&x->h);
  mocap__free(x->id);
  memset(x, 0, sizeof *x);
}

int mocap__xsens_open(const char *path, mocap_import_format format, mocap__xsens_file *x, mocap_error *err) {
  memset(x, 0, sizeof *x);
  x->path = path;
  int st = mocap__reader_open(&x->r, path, "cannot open", err);
  if (!st) st = read_header(&x->r, path, format, &x->h, err);
  if (!st) st = resolve_id(path, &x->h, &x->id, err);
  if (st) mocap__xsens_close(x);
  return st;
}

int mocap_import_file_id(const char *path, mocap_import_format format, char **id,
                         mocap_error *err) {
  if (!path || !id) return mocap_error_set(err, MOCAP_E_INVALID, NULL, 0, "import: NULL argument");
  *id = NULL;
  mocap__xsens_file x;
  int st = mocap__xsens_open(path, format, &x, err);
  if (st) return st;
  *id = x.id;
  x.id = NULL;
  mocap__xsens_close(&x);
  return MOCAP_OK;
}

/* ------------------------------------------------------------ columns */

enum {
  C_COUNTER, C_STF,
  C_ACC, C_GYR = C_ACC + 3, C_MAG = C_GYR + 3, C_QUAT = C_MAG + 3, C_DQ = C_QUAT + 4,
  C_DV = C_DQ + 4, N_COLS = C_DV + 3
};
/* Column names per format (index into the enum); DOT and MT Manager differ in
 * the orientation columns only. */
static const char *const COL_NAMES[N_COLS] = {
    "PacketCounter", "SampleTimeFine", "Acc_X", "Acc_Y", "Acc_Z", "Gyr_X", "Gyr_Y", "Gyr_Z",
    "Mag_X", "Mag_Y", "Mag_Z", "Quat_q0", "Quat_q1", "Quat_q2", "Quat_q3", "dq_W", "dq_X",
    "dq_Y", "dq_Z", "dv[1]", "dv[2]", "dv[3]"};
static const char *const QUAT_ALT[4] = {"Quat_W", "Quat_X", "Quat_Y", "Quat_Z"};

/* A group of columns is all there or all absent. */
typedef struct group {
  int first, count;
  const char *what;
} group;
static const group GROUPS[] = {{C_ACC, 3, "Acc"}, {C_GYR, 3, "Gyr"}, {C_MAG, 3, "Mag"},
                               {C_QUAT, 4, "Quat"}, {C_DQ, 4, "dq"}, {C_DV, 3, "dv"}};
#define N_GROUPS (sizeof GROUPS / sizeof GROUPS[0])

/* ------------------------------------------------------------ data rows */

typedef struct raw_rows {
  size_t n, cap;
  long long *counter;
  long *line;
  double *stf;        /* SampleTimeFine or NAN */
  double *v;          /* [row][N_COLS] values (counter and stf slots unused) */
} raw_rows;

static int rows_push(raw_rows *r) {
  if (r->n < r->cap) return 0;
  size_t nc = r->cap ? 2 * r->cap : 1024;
  long long *c = mocap__realloc_array(r->counter, nc, sizeof *c);
  if (c) r->counter = c;
  long *l = mocap__realloc_array(r->line, nc, sizeof *l);
  if (l) r->line = l;
  double *s = mocap__realloc_array(r->stf, nc, sizeof *s);
  if (s) r->stf = s;
  double *v = nc > SIZE_MAX / N_COLS ? NULL : mocap__realloc_array(r->v, nc * N_COLS, sizeof *v);
  if (v) r->v = v;
  if (!c || !l || !s || !v) return -1;
  r->cap = nc;
  return 0;
}

static void rows_free(raw_rows *r) {
  mocap__free(r->counter);
  mocap__free(r->line);
  mocap__free(r->stf);
  mocap__free(r->v);
}

static int parse_number(const char *s, double *out) {
  if (!*s) return -1;
  char *end;
  errno = 0;
  double x = strtod(s, &end);
  if (errno == ERANGE || *end || !isfinite(x)) return -1;
  *out = x;
  return 0;
}

static int parse_counter(const char *s, long long *out) {
  if (!*s) return -1;
  for (const char *p = s; *p; ++p)
    if (!isdigit((unsigned char)*p)) return -1;
  char *end;
  errno = 0;
  long long x = strtoll(s, &end, 10);
  if (errno || *end || x > MOCAP__IMPORT_MAX_COUNTER) return -1;
  *out = x;
  return 0;
}

/* The norm of v, computed on v / max|v_i| so that it cannot overflow. */
static double norm3_scaled(const double v[3]) {
  double m = fmax(fabs(v[0]), fmax(fabs(v[1]), fabs(v[2])));
  if (!(m > 0) || !isfinite(m)) return m > 0 ? m : 0;
  double x = v[0] / m, y = v[1] / m, z = v[2] / m;
  return m * sqrt(x * x + y * y + z * z);
}

/* v made a unit vector (v must not be zero); one that is unit to rounding
 * already is kept as it is, so the writer's values read back the same. */
static void unit3(double v[3]) {
  double n2 = v[0] * v[0] + v[1] * v[1] + v[2] * v[2];
  if (fabs(n2 - 1.0) <= 4.0 * DBL_EPSILON) return;
  double m = fmax(fabs(v[0]), fmax(fabs(v[1]), fabs(v[2])));
  for (int a = 0; a < 3; ++a) v[a] /= m;
  double n = sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2]);
  for (int a = 0; a < 3; ++a) v[a] /= n;
}

/* Linear interpolation of n values at fraction t. */
static void lerp(const double *a, const double *b, double t, int n, double *out) {
  for (int i = 0; i < n; ++i) out[i] = (1.0 - t) * a[i] + t * b[i];
}

/* Normalised linear interpolation of unit quaternions (shorter arc). */
static void nlerp(const double *a, const double *b, double t, double *out) {
  double d = a[0] * b[0] + a[1] * b[1] + a[2] * b[2] + a[3] * b[3];
  double s = d < 0 ? -1.0 : 1.0, n2 = 0;
  for (int i = 0; i < 4; ++i) {
    out[i] = (1.0 - t) * a[i] + t * s * b[i];
    n2 += out[i] * out[i];
  }
  double n = sqrt(n2);
  for (int i = 0; i < 4; ++i) out[i] /= n;
}

/* Rate from the median of the SampleTimeFine step per packet, in Hz; 0 if
 * unknown, -1 when out of memory. */
static int cmp_double(const void *a, const void *b) {
  double x = *(const double *)a, y = *(const double *)b;
  return (x > y) - (x < y);
}

static double stf_rate(const raw_rows *r, const long long *unwrapped, double tick) {
  if (r->n < 2) return 0;
  double *d = mocap__malloc((r->n - 1) * sizeof *d);
  if (!d) return -1;
  size_t m = 0;
  for (size_t i = 1; i < r->n; ++i) {
    long long dc = unwrapped[i] - unwrapped[i - 1];
    double ds = r->stf[i] - r->stf[i - 1];
    if (dc > 0 && isfinite(ds) && ds > 0) d[m++] = ds / (double)dc;
  }
  double rate = 0;
  if (m) {
    qsort(d, m, sizeof *d, cmp_double);
    double step = d[m / 2] * tick;
    if (step > 0) rate = 1.0 / step;
  }
  mocap__free(d);
  /* An implausible rate from garbled time stamps counts as unknown. */
  return rate <= MOCAP_IMPORT_MAX_RATE_HZ ? rate : 0;
}

int mocap_import_file_read(const char *path, const mocap_import_options *opt,
                           mocap_import_file **out, mocap_error *err) {
  if (!path || !out) return mocap_error_set(err, MOCAP_E_INVALID, NULL, 0, "import: NULL argument");
  *out = NULL;
  mocap_import_options def = mocap_import_options_default();
  if (!opt) opt = &def;
  int st = mocap_import_options_validate(opt, err);
  if (st) return st;
  mocap__xsens_file x;
  if ((st = mocap__xsens_open(path, opt->format, &x, err))) return st;
  st = mocap__xsens_read(&x, opt, out, err);
  mocap__xsens_close(&x);
  return st;
}

int mocap__xsens_read(mocap__xsens_file *x, const mocap_import_options *opt, mocap_import_file **out,
                      mocap_error *err) {
  const char *path = x->path;
  mocap__xsens_header h = x->h;
  *out = NULL;
  int st = MOCAP_OK;
  char *buf = NULL;
  size_t buf_len = 0;
  int eol = 0, got;
  raw_rows rows;
  memset(&rows, 0, sizeof rows);
  long long *unw = NULL;
  unsigned char *keep = NULL;
  mocap_import_file *f = NULL;
  char **fields = NULL, **names = NULL;
  int colidx[N_COLS];
  size_t n_hdr = 0;

  f = mocap__calloc(1, sizeof *f);
  if (!f || !(f->path = mocap__strdup(path)) || !(f->device_id = mocap__strdup(x->id))) {
    st = mocap_error_set(err, MOCAP_E_NOMEM, path, 0, "out of memory");
    goto done;
  }
  f->format = h.format;
  f->rate_hz = h.rate_hz;

  /* Header row: tab separated if it has a tab, else comma separated. */
  const char sep = strchr(h.columns, '\t') ? '\t' : ',';
  {
    size_t n = 1;
    for (const char *p = h.columns; *p; ++p) n += *p == sep;
    fields = mocap__calloc(n + 1, sizeof *fields);
    if (!fields) {
      st = mocap_error_set(err, MOCAP_E_NOMEM, path, 0, "out of memory");
      goto done;
    }
    /* Trailing empty names (a trailing separator) are not columns. */
    n_hdr = split(h.columns, sep, fields, n);
    while (n_hdr && !*fields[n_hdr - 1]) --n_hdr;
    names = fields;
    fields = NULL;
  }
  for (int c = 0; c < N_COLS; ++c) colidx[c] = -1;
  int quat_alt = 0; /* the file names its orientation Quat_W..Quat_Z (DOT) */
  for (size_t j = 0; j < n_hdr; ++j) {
    for (int c = 0; c < N_COLS; ++c) {
      int match = !strcmp(names[j], COL_NAMES[c]) ||
                  (c >= C_QUAT && c < C_QUAT + 4 && !strcmp(names[j], QUAT_ALT[c - C_QUAT]));
      if (!match) continue;
      if (c >= C_QUAT && c < C_QUAT + 4 && !strcmp(names[j], QUAT_ALT[c - C_QUAT])) quat_alt = 1;
      if (colidx[c] >= 0) {
        st = mocap_error_set(err, MOCAP_E_PARSE, path, h.columns_line, "column '%s' appears twice",
                             names[j]);
        goto done;
      }
      colidx[c] = (int)j;
    }
  }
  int have[N_GROUPS];
  for (size_t g = 0; g < N_GROUPS; ++g) {
    int n = 0, missing = -1;
    for (int k = 0; k < GROUPS[g].count; ++k) {
      if (colidx[GROUPS[g].first + k] >= 0) ++n;
      else if (missing < 0) missing = GROUPS[g].first + k;
    }
    if (n && n < GROUPS[g].count) {
      st = mocap_error_set(err, MOCAP_E_PARSE, path, h.columns_line, "column '%s' is missing",
                           GROUPS[g].first == C_QUAT && quat_alt ? QUAT_ALT[missing - C_QUAT]
                                                                 : COL_NAMES[missing]);
      goto done;
    }
    have[g] = n > 0;
  }
  if (colidx[C_COUNTER] < 0) {
    st = mocap_error_set(err, MOCAP_E_PARSE, path, h.columns_line, "column 'PacketCounter' is missing");
    goto done;
  }
  /* Acc and Gyr are needed, unless dv and dq stand in for them. */
  for (int g = 0; g < 2; ++g)
    if (!have[g] && !(have[4] && have[5])) {
      st = mocap_error_set(err, MOCAP_E_PARSE, path, h.columns_line,
                           "column '%s' is missing (and there are no dq_*/dv[*] columns to derive "
                           "it from)",
                           COL_NAMES[GROUPS[g].first]);
      goto done;
    }

  /* Data rows. */
  {
    fields = mocap__calloc(n_hdr + 2, sizeof *fields);
    if (!fields) {
      st = mocap_error_set(err, MOCAP_E_NOMEM, path, 0, "out of memory");
      goto done;
    }
  }
  while ((got = mocap__reader_line(&x->r, &buf, &buf_len, &eol, err)) > 0) {
    const long line_no = x->r.lineno;
    chomp(buf);
    if (!*trim(buf)) continue;
    size_t n = split(buf, sep, fields, n_hdr + 1);
    /* A trailing separator (one empty field more) is tolerated. */
    if (n == n_hdr + 1 && !*fields[n_hdr]) n = n_hdr;
    if (n != n_hdr) {
      st = mocap_error_set(err, MOCAP_E_PARSE, path, line_no, "%zu fields, the header (line %ld) has %zu",
                           n, h.columns_line, n_hdr);
      goto done;
    }
    if (rows_push(&rows)) {
      st = mocap_error_set(err, MOCAP_E_NOMEM, path, 0, "out of memory");
      goto done;
    }
    size_t r = rows.n;
    rows.line[r] = line_no;
    const char *cs = fields[colidx[C_COUNTER]];
    if (parse_counter(cs, &rows.counter[r])) {
      st = mocap_error_set(err, MOCAP_E_PARSE, path, line_no,
                           "column 'PacketCounter': expected a whole number from 0 to 2^62, got '%s'", cs);
      goto done;
    }
    rows.stf[r] = NAN;
    if (colidx[C_STF] >= 0 && *fields[colidx[C_STF]] &&
        parse_number(fields[colidx[C_STF]], &rows.stf[r])) {
      st = mocap_error_set(err, MOCAP_E_PARSE, path, line_no,
                           "column 'SampleTimeFine': '%s' is not a number", fields[colidx[C_STF]]);
      goto done;
    }
    double *v = rows.v + r * N_COLS;
    for (size_t g = 0; g < N_GROUPS; ++g) {
      if (!have[g]) continue;
      for (int k = 0; k < GROUPS[g].count; ++k) {
        int c = GROUPS[g].first + k;
        const char *s = fields[colidx[c]];
        if (parse_number(s, &v[c])) {
          st = mocap_error_set(err, MOCAP_E_PARSE, path, line_no, "column '%s': %s", names[colidx[c]],
                               *s ? "not a finite number" : "empty");
          goto done;
        }
      }
    }
    rows.n++;
  }
  if (got < 0) {
    st = err ? err->status : MOCAP_E_IO;
    goto done;
  }
  if (rows.n == 0) {
    st = mocap_error_set(err, MOCAP_E_PARSE, path, h.columns_line, "header row without data rows");
    goto done;
  }

  /* Unwrap the counters; drop packets already seen; check the gaps. */
  f->n_rows = rows.n;
  f->counter_16bit = 1;
  for (size_t i = 0; i < rows.n; ++i)
    if (rows.counter[i] >= MOCAP_IMPORT_COUNTER_MODULUS) f->counter_16bit = 0;
  unw = mocap__calloc(rows.n, sizeof *unw);
  keep = mocap__malloc(rows.n);
  if (!unw || !keep) {
    st = mocap_error_set(err, MOCAP_E_NOMEM, path, 0, "out of memory");
    goto done;
  }
  {
    long long last = 0;
    for (size_t i = 0; i < rows.n; ++i) {
      keep[i] = 1;
      if (i == 0) {
        last = unw[0] = rows.counter[0];
        continue;
      }
      long long step;
      if (f->counter_16bit) {
        /* The step from the last kept packet, as a signed 16-bit difference. */
        step = ((rows.counter[i] - last) % MOCAP_IMPORT_COUNTER_MODULUS + MOCAP_IMPORT_COUNTER_MODULUS) %
               MOCAP_IMPORT_COUNTER_MODULUS;
        if (step >= MOCAP_IMPORT_COUNTER_MODULUS / 2) step -= MOCAP_IMPORT_COUNTER_MODULUS;
      } else {
        step = rows.counter[i] - last;
      }
      unw[i] = last + step;
      const long long shown = f->counter_16bit ? last % MOCAP_IMPORT_COUNTER_MODULUS : last;
      if (step <= 0) {
        if (-step <= (long long)opt->max_gap) {
          f->n_duplicates++; /* a packet already seen (or filled) */
          keep[i] = 0;
          continue;
        }
        st = mocap_error_set(err, MOCAP_E_PARSE, path, rows.line[i],
                             "packet counter goes back from %lld to %lld", shown, rows.counter[i]);
        goto done;
      }
      if (step - 1 > (long long)opt->max_gap) {
        st = mocap_error_set(err, MOCAP_E_PARSE, path, rows.line[i],
                             "packet counter jumps from %lld to %lld: %lld samples missing, at most "
                             "%zu are filled",
                             shown, rows.counter[i], step - 1, opt->max_gap);
        goto done;
      }
      if (step > 1) {
        f->n_gaps++;
        f->n_filled += (size_t)(step - 1);
        if ((size_t)(step - 1) > f->longest_gap) f->longest_gap = (size_t)(step - 1);
      }
      last = unw[i];
    }
    f->first_counter = rows.counter[0];
    f->n_samples = (size_t)(last - unw[0] + 1);
  }
  if (f->rate_hz <= 0 && colidx[C_STF] >= 0) {
    f->rate_hz = stf_rate(&rows, unw, f->format == MOCAP_IMPORT_DOT ? DOT_TICK_S : MTM_TICK_S);
    if (f->rate_hz < 0) {
      st = mocap_error_set(err, MOCAP_E_NOMEM, path, 0, "out of memory");
      goto done;
    }
  }

  /* Dense arrays. */
  {
    size_t n = f->n_samples;
    double **dst[N_GROUPS] = {&f->acc, &f->gyr, &f->mag, &f->quat, &f->dq, &f->dv};
    for (size_t g = 0; g < N_GROUPS; ++g) {
      if (!have[g]) continue;
      *dst[g] = mocap__calloc(n, (size_t)GROUPS[g].count * sizeof(double));
      if (!*dst[g]) {
        st = mocap_error_set(err, MOCAP_E_NOMEM, path, 0, "out of memory");
        goto done;
      }
    }
    const double gyr_scale = f->format == MOCAP_IMPORT_DOT ? DEG_TO_RAD : 1.0;
    long long base = unw[0];
    size_t prev = (size_t)-1;
    for (size_t i = 0; i < rows.n; ++i) {
      if (!keep[i]) continue;
      size_t k = (size_t)(unw[i] - base);
      double *v = rows.v + i * N_COLS;
      /* Validate the unit quaternions of this row. */
      for (int q = 0; q < 2; ++q) {
        int g = q ? 4 : 3, c0 = GROUPS[g].first;
        if (!have[g]) continue;
        double n2 = v[c0] * v[c0] + v[c0 + 1] * v[c0 + 1] + v[c0 + 2] * v[c0 + 2] + v[c0 + 3] * v[c0 + 3];
        if (fabs(sqrt(n2) - 1.0) > QUAT_UNIT_TOL) {
          st = mocap_error_set(err, MOCAP_E_PARSE, path, rows.line[i],
                               "columns %s: not a unit quaternion (norm %.6g)",
                               q ? "dq_W..dq_Z" : "Quat_*", sqrt(n2));
          goto done;
        }
        for (int a = 0; a < 4; ++a) v[c0 + a] /= sqrt(n2);
      }
      if (have[2]) {
        /* Only the direction is kept: made unit here, so that huge values
         * cannot overflow in the norm or in a filled gap. */
        double nm = norm3_scaled(v + C_MAG);
        if (!(nm > MAG_MIN_NORM)) {
          st = mocap_error_set(err, MOCAP_E_PARSE, path, rows.line[i],
                               "columns Mag_X..Mag_Z: zero vector has no direction");
          goto done;
        }
        unit3(v + C_MAG);
      }
      for (size_t g = 0; g < N_GROUPS; ++g) {
        if (!have[g]) continue;
        int cnt = GROUPS[g].count;
        double *d = *dst[g] + k * (size_t)cnt;
        for (int a = 0; a < cnt; ++a) d[a] = v[GROUPS[g].first + a] * (g == 1 ? gyr_scale : 1.0);
        if (prev != (size_t)-1 && k > prev + 1) {
          const double *a0 = *dst[g] + prev * (size_t)cnt;
          for (size_t j = prev + 1; j < k; ++j) {
            double t = (double)(j - prev) / (double)(k - prev);
            double *o = *dst[g] + j * (size_t)cnt;
            if (g == 3 || g == 4) nlerp(a0, d, t, o);
            else lerp(a0, d, t, cnt, o);
          }
        }
      }
      prev = k;
    }
    /* Filled samples are blends of unit directions: unit again, and one
     * between two opposite directions (no direction at all) takes the
     * sample before it. */
    if (f->mag)
      for (size_t k = 0; k < n; ++k) {
        double *m = f->mag + 3 * k;
        if (norm3_scaled(m) > MAG_MIN_NORM)
          unit3(m);
        else if (k > 0)
          memcpy(m, m - 3, 3 * sizeof *m);
      }
  }
  *out = f;
  f = NULL;
done:
  mocap_import_file_destroy(&f);
  rows_free(&rows);
  mocap__free(unw);
  mocap__free(keep);
  mocap__free(fields);
  mocap__free(names);
  return st;
}
