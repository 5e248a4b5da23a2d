/* recording.c: Motion-BIDS recordings (<stem>_motion.tsv, _channels.tsv,
 * _motion.json): the generic channel reader and the IMU recording reader
 * (unit conversion to SI, body order); the writer is recording_write.c.
 *
 * Units after mocap_recording_load: accelerometer (specific force, sensor
 * frame S) in m/s^2 ("g" is scaled by MOCAP_G0), gyroscope (angular rate of S,
 * in S) in rad/s ("deg/s" is scaled by pi/180), magnetometer as a unit
 * direction in S (any input unit; each sample is divided by its norm).
 * Optional device increments: DELTAQ (w x y z, unit quaternion, renormalised
 * within MOCAP_RECORDING_DQ_UNIT_TOL) and DELTAV (x y z, m/s), as stored.
 * Numbers are parsed by the shared TSV parser in table.c. */
#define _POSIX_C_SOURCE 200809L
#include "mocap/recording.h"

#include <ctype.h>
#include <errno.h>
#include <float.h>
#include <math.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include <cjson/cJSON.h>

#include "core/names.h"
#include "core/util.h"
#include "io/atomic.h"
#include "io/json.h"
#include "io/reader.h"
#include "io/recording_internal.h"
#include "io/tsv.h"
#include "mocap/table.h"

/* Columns channels.tsv must have (Motion-BIDS REQUIRED columns). */
static const char *const REQUIRED_COLS[5] = {"name", "component", "type", "tracked_point",
                                              "units"};
/* A magnetometer sample whose squared norm is this close to 1 is kept as is,
 * so a written unit direction reads back bit-identical. */
#define MAG_UNIT_TOL (4.0 * DBL_EPSILON)
/* How many tracked points a "not in the recording" message lists. */
#define LIST_MAX 8
/* Largest _motion.json read, bytes (it holds a few fields). */
#define JSON_MAX_BYTES ((size_t)16 << 20)
#define DEG_TO_RAD (3.14159265358979323846 / 180.0)

/* ------------------------------------------------------------------ paths */


int mocap_recording_sidecars(const char *motion_tsv, char *channels, char *json, size_t cap,
                             mocap_error *err) {
  if (!motion_tsv) return mocap_error_set(err, MOCAP_E_INVALID, NULL, 0, "no recording path");
  if (!ends_with(motion_tsv, MOTION_SUFFIX) || strlen(motion_tsv) == strlen(MOTION_SUFFIX))
    return mocap_error_set(err, MOCAP_E_INVALID, motion_tsv, 0,
                           "name must end in " MOTION_SUFFIX " (Motion-BIDS)");
  size_t stem = strlen(motion_tsv) - strlen(MOTION_SUFFIX);
  if (stem + strlen(CHANNELS_SUFFIX) + 1 > cap)
    return mocap_error_set(err, MOCAP_E_INVALID, motion_tsv, 0, "path too long");
  if (channels) snprintf(channels, cap, "%.*s%s", (int)stem, motion_tsv, CHANNELS_SUFFIX);
  if (json) snprintf(json, cap, "%.*s%s", (int)stem, motion_tsv, JSON_SUFFIX);
  return MOCAP_OK;
}

/* --------------------------------------------------------- small helpers */

static int ieq(const char *a, const char *b) {
  for (; *a && *b; ++a, ++b)
    if (tolower((unsigned char)*a) != tolower((unsigned char)*b)) return 0;
  return *a == *b;
}

static int kind_of(const char *type) {
  for (int k = 0; k < N_KINDS; ++k)
    if (ieq(type, KIND_TYPE[k])) return k;
  return -1;
}

static int dkind_of(const char *type) {
  for (int k = 0; k < N_DKINDS; ++k)
    if (ieq(type, DKIND_TYPE[k])) return k;
  return -1;
}

/* Component index of a DELTAQ (w x y z) or DELTAV (x y z) channel, or -1. */
static int dcomp_of(int dkind, const char *component) {
  for (int a = 0; a < DKIND_N[dkind]; ++a)
    if (ieq(component, dkind == D_Q ? DQ_COMP[a] : AXIS_NAME[a])) return a;
  return -1;
}

/* DELTAQ is dimensionless, DELTAV in m/s (no other spelling is converted). */
static int dunit_ok(int dkind, const char *u) {
  static const char *const q_ok[] = {"n/a", "arbitrary", "a.u.", "1", "", NULL};
  static const char *const v_ok[] = {"m/s", "m s^-1", NULL};
  const char *const *ok = dkind == D_Q ? q_ok : v_ok;
  for (int i = 0; ok[i]; ++i)
    if (ieq(u, ok[i])) return 1;
  return 0;
}

static int axis_of(const char *component) {
  for (int a = 0; a < 3; ++a)
    if (ieq(component, AXIS_NAME[a])) return a;
  return -1;
}

/* Scale to SI of a unit spelling, or 0 if unknown. MAGN is direction only. */
static double unit_scale(int kind, const char *u) {
  static const char *const acc_si[] = {"m/s^2", "m/s2", "m/s/s", "m/s\xC2\xB2", "m s^-2", NULL};
  static const char *const gyr_si[] = {"rad/s", "rad s^-1", NULL};
  static const char *const gyr_deg[] = {"deg/s", "\xC2\xB0/s", "dps", "degree/s", NULL};
  if (kind == K_MAG) return 1.0;
  if (kind == K_ACC) {
    for (int i = 0; acc_si[i]; ++i)
      if (ieq(u, acc_si[i])) return 1.0;
    if (ieq(u, "g")) return MOCAP_G0;
    return 0.0;
  }
  for (int i = 0; gyr_si[i]; ++i)
    if (ieq(u, gyr_si[i])) return 1.0;
  for (int i = 0; gyr_deg[i]; ++i)
    if (ieq(u, gyr_deg[i])) return DEG_TO_RAD;
  return 0.0;
}

/* ----------------------------------------------------------- channels.tsv */

void mocap_channels_destroy(mocap_channels **ch) {
  if (!ch || !*ch) return;
  mocap_channels *c = *ch;
  mocap__free_strings(c->name, c->name ? c->n_channels : 0);
  mocap__free_strings(c->component, c->component ? c->n_channels : 0);
  mocap__free_strings(c->type, c->type ? c->n_channels : 0);
  mocap__free_strings(c->tracked_point, c->tracked_point ? c->n_channels : 0);
  mocap__free_strings(c->units, c->units ? c->n_channels : 0);
  mocap__free(c->data);
  mocap__free(c);
  *ch = NULL;
}

int mocap_channels_find(const mocap_channels *ch, const char *tracked_point, const char *type,
                        const char *component) {
  if (!ch) return -1;
  for (size_t i = 0; i < ch->n_channels; ++i)
    if ((!tracked_point || strcmp(ch->tracked_point[i], tracked_point) == 0) &&
        (!type || ieq(ch->type[i], type)) && (!component || strcmp(ch->component[i], component) == 0))
      return (int)i;
  return -1;
}

/* Appends to a growing string array. */
static int push_string(char ***arr, size_t n, size_t *cap, const char *s) {
  if (n == *cap) {
    size_t nc = *cap ? *cap * 2 : 64;
    char **na = mocap__realloc_array(*arr, nc, sizeof *na);
    if (!na) return MOCAP_E_NOMEM;
    *arr = na;
    *cap = nc;
  }
  (*arr)[n] = mocap__strdup(s);
  return (*arr)[n] ? MOCAP_OK : MOCAP_E_NOMEM;
}

/* Everything known about a recording's channels while loading it. */
typedef struct loaded {
  mocap_channels *ch;
  long *line;            /* channels.tsv line of each channel */
  char *chan_path, *json_path;
} loaded;

static void loaded_free(loaded *L) {
  mocap_channels_destroy(&L->ch);
  mocap__free(L->line);
  mocap__free(L->chan_path);
  mocap__free(L->json_path);
  memset(L, 0, sizeof *L);
}

/* Reads channels.tsv into L->ch (strings only) and L->line. Checks the
 * required columns, the field count of each row and unique channel names. */
static int read_channels_tsv(const char *path, loaded *L, double *sf_col, long *sf_line,
                             mocap_error *err) {
  mocap__reader r;
  int st = mocap__reader_open(&r, path, NULL, err);
  if (st) return st;
  mocap_channels *ch = mocap__calloc(1, sizeof *ch);
  char *line = NULL, **hdr = NULL;
  size_t n_hdr = 0, hdr_cap = 0, cap[5] = {0}, line_cap_n = 0, len = 0, fields_cap = 0;
  int col[5] = {-1, -1, -1, -1, -1}, sf = -1, had_eol, got;
  long blank_at = 0;
  char ***dst[5];
  char **fields = NULL;
  mocap__names names;
  int names_ok = mocap__names_init(&names, 64, 0) == 0;
  *sf_col = NAN;
  *sf_line = 0;
  L->ch = ch;
  if (!ch || !names_ok) {
    st = mocap_error_set(err, MOCAP_E_NOMEM, path, 0, "out of memory");
    goto done;
  }
  dst[0] = &ch->name;
  dst[1] = &ch->component;
  dst[2] = &ch->type;
  dst[3] = &ch->tracked_point;
  dst[4] = &ch->units;
  while ((got = mocap__reader_line(&r, &line, &len, &had_eol, err)) > 0) {
    const long lineno = r.lineno;
    while (len > 0 && line[len - 1] == '\r') line[--len] = '\0';
    char *text = line;
    if (lineno == 1 && len >= 3 && memcmp(line, "\xEF\xBB\xBF", 3) == 0) text += 3, len -= 3;
    if (len == 0) {
      if (!blank_at) blank_at = lineno;
      continue;
    }
    if (blank_at) {
      st = mocap_error_set(err, MOCAP_E_PARSE, path, blank_at, "empty line before more channels");
      goto done;
    }
    /* Split in place on tabs. */
    size_t nf = 1;
    for (char *p = text; (p = memchr(p, '\t', len - (size_t)(p - text))) != NULL; ++p) ++nf;
    if (nf > fields_cap) {
      char **nfields = mocap__realloc_array(fields, nf, sizeof *nfields);
      if (!nfields) {
        st = mocap_error_set(err, MOCAP_E_NOMEM, path, lineno, "out of memory");
        goto done;
      }
      fields = nfields;
      fields_cap = nf;
    }
    fields[0] = text;
    for (size_t i = 1; i < nf; ++i) {
      char *tab = strchr(fields[i - 1], '\t');
      *tab = '\0';
      fields[i] = tab + 1;
    }
    for (size_t i = 0; i < nf; ++i) { /* trim the spaces some editors add */
      while (*fields[i] == ' ') ++fields[i];
      size_t n = strlen(fields[i]);
      while (n > 0 && fields[i][n - 1] == ' ') fields[i][--n] = '\0';
    }
    if (!hdr) {
      for (size_t i = 0; i < nf; ++i) {
        if ((st = push_string(&hdr, n_hdr, &hdr_cap, fields[i]))) {
          st = mocap_error_set(err, st, path, lineno, "out of memory");
          goto done;
        }
        ++n_hdr;
        for (int c = 0; c < 5; ++c)
          if (strcmp(fields[i], REQUIRED_COLS[c]) == 0 && col[c] < 0) col[c] = (int)i;
        if (strcmp(fields[i], "sampling_frequency") == 0) sf = (int)i;
      }
      for (int c = 0; c < 5; ++c)
        if (col[c] < 0) {
          st = mocap_error_set(err, MOCAP_E_PARSE, path, 0, "missing column '%s'", REQUIRED_COLS[c]);
          goto done;
        }
      continue;
    }
    if (nf != n_hdr) {
      st = mocap_error_set(err, MOCAP_E_PARSE, path, lineno, "%zu fields, expected %zu", nf, n_hdr);
      goto done;
    }
    for (int q = 0; q < 5; ++q) /* names are written back: no control characters in them */
      for (const char *p = fields[col[q]]; *p; ++p)
        if ((unsigned char)*p < 0x20) {
          st = mocap_error_set(err, MOCAP_E_PARSE, path, lineno, "%s: control character 0x%02x", REQUIRED_COLS[q],
                               (unsigned)(unsigned char)*p);
          goto done;
        }
    size_t c = ch->n_channels;
    if (c >= MOCAP_TABLE_MAX_COLUMNS) {
      st = mocap_error_set(err, MOCAP_E_PARSE, path, lineno, "more than %d channels (the limit)",
                           MOCAP_TABLE_MAX_COLUMNS);
      goto done;
    }
    /* Room for the line number first, so that a failure leaves every array
     * at n_channels entries (destroy frees exactly those). */
    if (c == line_cap_n) {
      size_t nc = line_cap_n ? line_cap_n * 2 : 64;
      long *nl = mocap__realloc_array(L->line, nc, sizeof *nl);
      if (!nl) {
        st = mocap_error_set(err, MOCAP_E_NOMEM, path, lineno, "out of memory");
        goto done;
      }
      L->line = nl;
      line_cap_n = nc;
    }
    for (int q = 0; q < 5; ++q) {
      size_t capq = cap[q];
      if ((st = push_string(dst[q], c, &capq, fields[col[q]]))) {
        /* The arrays before this one got their string: free it, so that
         * every array keeps n_channels strings. */
        for (int p = 0; p < q; ++p) mocap__free((*dst[p])[c]);
        st = mocap_error_set(err, st, path, lineno, "out of memory");
        goto done;
      }
      cap[q] = capq;
    }
    L->line[c] = lineno;
    ch->n_channels = c + 1;
    long d = mocap__names_add(&names, ch->name[c], c);
    if (d != -1) {
      st = d == -2 ? mocap_error_set(err, MOCAP_E_NOMEM, path, lineno, "out of memory")
                   : mocap_error_set(err, MOCAP_E_PARSE, path, lineno, "duplicate channel name '%s' (also line %ld)",
                                     ch->name[c], L->line[d]);
      goto done;
    }
    if (sf >= 0 && isnan(*sf_col)) { /* the first numeric per-channel rate, checked later */
      char *end;
      double v = strtod(fields[sf], &end);
      if (end != fields[sf] && *end == '\0') {
        *sf_col = v;
        *sf_line = lineno;
      }
    }
  }
  if (got < 0) {
    st = err ? err->status : MOCAP_E_IO;
    goto done;
  }
  if (!hdr) {
    st = mocap_error_set(err, MOCAP_E_PARSE, path, 0, "empty file, no header");
    goto done;
  }
  if (ch->n_channels == 0) st = mocap_error_set(err, MOCAP_E_PARSE, path, 0, "no channels");
done:
  mocap__free(fields);
  mocap__free_strings(hdr, n_hdr);
  mocap__names_free(&names);
  mocap__reader_close(&r);
  return st;
}

/* The first numeric per-channel rate of channels.tsv must be SamplingFrequency
 * (to about 12 significant digits: a writer that prints the JSON number with
 * 15 digits and the column with 17 still agrees with itself). */
#define RATE_RTOL 1e-12

/* Loads channels.tsv, motion.json and motion.tsv, each file opened once and
 * read front to back (so a FIFO works as motion.tsv). */
static int load_all(const char *motion_tsv, loaded *L, double *rate, mocap_error *err) {
  memset(L, 0, sizeof *L);
  int st;
  if (!motion_tsv) return mocap_error_set(err, MOCAP_E_INVALID, NULL, 0, "no recording path");
  size_t cap = strlen(motion_tsv) + 16;
  L->chan_path = mocap__malloc(cap);
  L->json_path = mocap__malloc(cap);
  if (!L->chan_path || !L->json_path) {
    loaded_free(L);
    return mocap_error_set(err, MOCAP_E_NOMEM, motion_tsv, 0, "out of memory");
  }
  if ((st = mocap_recording_sidecars(motion_tsv, L->chan_path, L->json_path, cap, err))) {
    loaded_free(L);
    return st;
  }
  /* The recording itself first, so a wrong path is reported as such rather
   * than as a missing sidecar; it stays open for the data below. */
  mocap__reader motion;
  if ((st = mocap__reader_open(&motion, motion_tsv, NULL, err))) {
    loaded_free(L);
    return st;
  }
  double sf_col = NAN;
  long sf_line = 0;
  char *text = NULL;
  cJSON *root = NULL;
  unsigned char *finite = NULL;
  mocap_table *t = NULL;
  if ((st = read_channels_tsv(L->chan_path, L, &sf_col, &sf_line, err))) goto done;
  mocap_channels *ch = L->ch;

  /* motion.json: SamplingFrequency. */
  if ((st = mocap__read_file(L->json_path, NULL, JSON_MAX_BYTES, 0, &text, NULL, err))) goto done;
  const char *end = NULL;
  int oom = 0;
  root = mocap__json_parse(text, &end, 0, &oom);
  if (!root || !cJSON_IsObject(root)) {
    long ln = 1;
    if (!root && end)
      for (const char *p = text; p < end && *p; ++p) ln += *p == '\n';
    st = oom ? mocap_error_set(err, MOCAP_E_NOMEM, L->json_path, 0, "out of memory")
             : mocap_error_set(err, MOCAP_E_PARSE, L->json_path, root ? 0 : ln, "%s",
                               root ? "not a JSON object" : "not valid JSON");
    goto done;
  }
  const cJSON *sfj = cJSON_GetObjectItemCaseSensitive(root, "SamplingFrequency");
  if (!sfj || !cJSON_IsNumber(sfj) || !(sfj->valuedouble > 0) || !isfinite(sfj->valuedouble)) {
    st = mocap_error_set(err, MOCAP_E_PARSE, L->json_path, 0, "SamplingFrequency: %s",
                         sfj ? "not a positive number" : "missing");
    goto done;
  }
  *rate = sfj->valuedouble;
  if (!isnan(sf_col) && !(fabs(sf_col - *rate) <= RATE_RTOL * *rate)) {
    st = mocap_error_set(err, MOCAP_E_PARSE, L->chan_path, sf_line,
                         "sampling_frequency %.17g differs from SamplingFrequency %.17g in %s",
                         sf_col, *rate, L->json_path);
    goto done;
  }
  ch->rate_hz = *rate;

  /* motion.tsv: IMU channels must be real numbers; reference systems may
   * mark missing samples "n/a" (BIDS), read as NaN. A first line of another
   * width than channels.tsv says is reported against channels.tsv. */
  finite = mocap__malloc(ch->n_channels);
  if (!finite) {
    st = mocap_error_set(err, MOCAP_E_NOMEM, motion_tsv, 0, "out of memory");
    goto done;
  }
  for (size_t c = 0; c < ch->n_channels; ++c)
    finite[c] = kind_of(ch->type[c]) >= 0 || dkind_of(ch->type[c]) >= 0;
  mocap__tsv_spec spec = {0, ch->n_channels, (const char *const *)ch->name, finite, "channels.tsv lists",
                          L->chan_path};
  if ((st = mocap__tsv_read(&motion, &spec, &t, err))) goto done;
  ch->n_samples = t->n_rows;
  ch->data = t->data; /* take the parsed block, no copy */
  t->data = NULL;
done:
  mocap_table_destroy(&t);
  mocap__free(finite);
  cJSON_Delete(root);
  mocap__free(text);
  mocap__reader_close(&motion);
  if (st) loaded_free(L);
  return st;
}

int mocap_channels_load(const char *motion_tsv, mocap_channels **out, mocap_error *err) {
  if (!out) return mocap_error_set(err, MOCAP_E_INVALID, motion_tsv, 0, "no output");
  *out = NULL;
  loaded L;
  double rate;
  int st = load_all(motion_tsv, &L, &rate, err);
  if (st) return st;
  *out = L.ch;
  L.ch = NULL;
  loaded_free(&L);
  return MOCAP_OK;
}

/* -------------------------------------------------------------- recording */

int mocap_recording_create(size_t n_sensors, size_t n_samples, double rate_hz,
                           const char *const *sensor_names, int with_mag,
                           mocap_recording **out) {
  if (!out) return MOCAP_E_INVALID;
  *out = NULL;
  if ((n_sensors && !sensor_names) || !(rate_hz > 0) || !isfinite(rate_hz))
    return MOCAP_E_INVALID;
  if (n_sensors && n_samples > SIZE_MAX / 3 / sizeof(double) / n_sensors) return MOCAP_E_NOMEM;
  mocap_recording *r = mocap__calloc(1, sizeof *r);
  if (!r) return MOCAP_E_NOMEM;
  size_t n = n_sensors * n_samples * 3;
  r->rate_hz = rate_hz;
  r->n_samples = n_samples;
  r->n_sensors = n_sensors;
  r->sensor_names = mocap__copy_strings(sensor_names, n_sensors);
  r->acc = mocap__calloc(n, sizeof *r->acc);
  r->gyr = mocap__calloc(n, sizeof *r->gyr);
  if (with_mag) r->mag = mocap__calloc(n, sizeof *r->mag);
  r->ignored = mocap__calloc(1, sizeof *r->ignored);
  if (!r->sensor_names || !r->acc || !r->gyr || (with_mag && !r->mag) || !r->ignored) {
    mocap_recording_destroy(&r);
    return MOCAP_E_NOMEM;
  }
  *out = r;
  return MOCAP_OK;
}

int mocap_recording_add_deltas(mocap_recording *rec) {
  if (!rec) return MOCAP_E_INVALID;
  size_t n = rec->n_sensors * rec->n_samples;
  if (!rec->dq) {
    rec->dq = mocap__calloc(n * 4, sizeof *rec->dq);
    if (!rec->dq) return MOCAP_E_NOMEM;
    for (size_t i = 0; i < n; ++i) rec->dq[4 * i] = 1.0;
  }
  if (!rec->dv) {
    rec->dv = mocap__calloc(n * 3, sizeof *rec->dv);
    if (!rec->dv) return MOCAP_E_NOMEM;
  }
  return MOCAP_OK;
}

void mocap_recording_destroy(mocap_recording **rec) {
  if (!rec || !*rec) return;
  mocap_recording *r = *rec;
  mocap__free_strings(r->sensor_names, r->sensor_names ? r->n_sensors : 0);
  mocap__free_strings(r->ignored, r->ignored ? r->n_ignored : 0);
  mocap__free(r->acc);
  mocap__free(r->gyr);
  mocap__free(r->mag);
  mocap__free(r->dq);
  mocap__free(r->dv);
  mocap__free(r->path);
  mocap__free(r);
  *rec = NULL;
}

/* One tracked point's IMU columns while classifying channels. */
typedef struct tpoint {
  const char *name;
  int col[N_KINDS][3];      /* channel index, -1 if absent */
  double scale[N_KINDS][3]; /* to SI */
  int dcol[N_DKINDS][4];    /* DELTAQ w x y z, DELTAV x y z channel index, -1 if absent */
  int used;
} tpoint;

static int kind_count(const tpoint *p, int kind) {
  return (p->col[kind][0] >= 0) + (p->col[kind][1] >= 0) + (p->col[kind][2] >= 0);
}

static int dkind_count(const tpoint *p, int dk) {
  int n = 0;
  for (int a = 0; a < DKIND_N[dk]; ++a) n += p->dcol[dk][a] >= 0;
  return n;
}

/* Increments: each set complete, and DELTAQ only with DELTAV (and back). */
static int check_deltas(const tpoint *p, const char *chan_path, mocap_error *err) {
  for (int dk = 0; dk < N_DKINDS; ++dk) {
    int n = dkind_count(p, dk);
    if (n == 0 || n == DKIND_N[dk]) continue;
    for (int a = 0; a < DKIND_N[dk]; ++a)
      if (p->dcol[dk][a] < 0)
        return mocap_error_set(err, MOCAP_E_PARSE, chan_path, 0, "sensor '%s': %s has no component %s",
                               p->name, DKIND_TYPE[dk], dk == D_Q ? DQ_COMP[a] : AXIS_NAME[a]);
  }
  int hq = dkind_count(p, D_Q) > 0, hv = dkind_count(p, D_V) > 0;
  if (hq != hv)
    return mocap_error_set(err, MOCAP_E_PARSE, chan_path, 0,
                           "sensor '%s': %s channels without %s (increments come in pairs)", p->name,
                           DKIND_TYPE[hq ? D_Q : D_V], DKIND_TYPE[hq ? D_V : D_Q]);
  return MOCAP_OK;
}

/* An incomplete x/y/z triple is an error: "has x, y but no z". */
static int check_triple(const tpoint *p, int kind, const char *chan_path, mocap_error *err) {
  int n = kind_count(p, kind);
  if (n == 0 || n == 3) return MOCAP_OK;
  char have[16] = "", miss[16] = "";
  for (int a = 0; a < 3; ++a) {
    char *d = p->col[kind][a] >= 0 ? have : miss;
    if (*d) strcat(d, ", ");
    strcat(d, AXIS_NAME[a]);
  }
  return mocap_error_set(err, MOCAP_E_PARSE, chan_path, 0, "sensor '%s': %s has %s but no %s",
                         p->name, KIND_TYPE[kind], have, miss);
}

/* The IMU recording from the channels read (L), in body order with a body. */
static int build_recording(const char *motion_tsv, const loaded *Lp, double rate, const mocap_body *body,
                           mocap_recording **out, mocap_error *err) {
  const loaded L = *Lp;
  int st = MOCAP_OK;
  mocap_channels *ch = L.ch;
  tpoint *tp = mocap__calloc(ch->n_channels, sizeof *tp);
  size_t n_tp = 0, *pick = NULL, n_pick = 0;
  mocap_recording *rec = NULL;
  mocap__names tp_index; /* tracked point name -> index into tp */
  int index_ok = mocap__names_init(&tp_index, 64, 0) == 0;
  if (!tp || !index_ok) {
    st = mocap_error_set(err, MOCAP_E_NOMEM, motion_tsv, 0, "out of memory");
    goto done;
  }

  /* Group the IMU channels by tracked point, in file order. */
  for (size_t c = 0; c < ch->n_channels; ++c) {
    const char *name = ch->tracked_point[c];
    int kind = kind_of(ch->type[c]), dk = dkind_of(ch->type[c]);
    if (!*name || strcmp(name, "n/a") == 0) {
      if (kind >= 0 || dk >= 0) {
        st = mocap_error_set(err, MOCAP_E_PARSE, L.chan_path, L.line[c],
                             "%s channel '%s' has no tracked_point",
                             kind >= 0 ? KIND_TYPE[kind] : DKIND_TYPE[dk], ch->name[c]);
        goto done;
      }
      continue;
    }
    long found = mocap__names_add(&tp_index, name, n_tp);
    if (found == -2) {
      st = mocap_error_set(err, MOCAP_E_NOMEM, motion_tsv, 0, "out of memory");
      goto done;
    }
    size_t i = found >= 0 ? (size_t)found : n_tp;
    if (i == n_tp) {
      tp[n_tp].name = name;
      for (int k = 0; k < N_KINDS; ++k)
        for (int a = 0; a < 3; ++a) tp[n_tp].col[k][a] = -1;
      for (int k = 0; k < N_DKINDS; ++k)
        for (int a = 0; a < 4; ++a) tp[n_tp].dcol[k][a] = -1;
      ++n_tp;
    }
    if (dk >= 0) {
      int comp = dcomp_of(dk, ch->component[c]);
      if (comp < 0) {
        st = mocap_error_set(err, MOCAP_E_PARSE, L.chan_path, L.line[c], "component '%s' for %s (expected %s)",
                             ch->component[c], DKIND_TYPE[dk], dk == D_Q ? "w, x, y or z" : "x, y or z");
        goto done;
      }
      if (!dunit_ok(dk, ch->units[c])) {
        st = mocap_error_set(err, MOCAP_E_PARSE, L.chan_path, L.line[c], "unknown unit '%s' for %s (expected %s)",
                             ch->units[c], DKIND_TYPE[dk], dk == D_Q ? "n/a" : "m/s");
        goto done;
      }
      if (tp[i].dcol[dk][comp] >= 0) {
        st = mocap_error_set(err, MOCAP_E_PARSE, L.chan_path, L.line[c],
                             "duplicate channel: '%s' is %s %s of '%s' like '%s' (line %ld)", ch->name[c],
                             DKIND_TYPE[dk], ch->component[c], name, ch->name[tp[i].dcol[dk][comp]],
                             L.line[tp[i].dcol[dk][comp]]);
        goto done;
      }
      tp[i].dcol[dk][comp] = (int)c;
      continue;
    }
    if (kind < 0) continue;
    int axis = axis_of(ch->component[c]);
    if (axis < 0) {
      st = mocap_error_set(err, MOCAP_E_PARSE, L.chan_path, L.line[c],
                           "component '%s' for %s (expected x, y or z)", ch->component[c],
                           KIND_TYPE[kind]);
      goto done;
    }
    double scale = unit_scale(kind, ch->units[c]);
    if (scale == 0.0) {
      st = mocap_error_set(err, MOCAP_E_PARSE, L.chan_path, L.line[c],
                           "unknown unit '%s' for %s (expected %s)", ch->units[c], KIND_TYPE[kind],
                           kind == K_ACC ? "m/s^2 or g" : "rad/s or deg/s");
      goto done;
    }
    if (tp[i].col[kind][axis] >= 0) {
      st = mocap_error_set(err, MOCAP_E_PARSE, L.chan_path, L.line[c],
                           "duplicate channel: '%s' is %s %s of '%s' like '%s' (line %ld)",
                           ch->name[c], KIND_TYPE[kind], AXIS_NAME[axis], name,
                           ch->name[tp[i].col[kind][axis]], L.line[tp[i].col[kind][axis]]);
      goto done;
    }
    tp[i].col[kind][axis] = (int)c;
    tp[i].scale[kind][axis] = scale;
  }

  /* Choose the sensors: body order, or every point with ACCEL and GYRO. */
  pick = mocap__calloc(body ? body->n_sensors : n_tp, sizeof *pick);
  if (!pick) {
    st = mocap_error_set(err, MOCAP_E_NOMEM, motion_tsv, 0, "out of memory");
    goto done;
  }
  if (body) {
    const char *bname = body->name ? body->name : "?";
    for (size_t s = 0; s < body->n_sensors; ++s) {
      const char *sname = body->sensors[s].name;
      long found = mocap__names_find(&tp_index, sname);
      size_t i = found >= 0 ? (size_t)found : n_tp;
      if (i == n_tp) {
        char list[256] = "";
        for (size_t j = 0; j < n_tp && j < LIST_MAX; ++j) {
          size_t used = strlen(list);
          snprintf(list + used, sizeof list - used, "%s%s", j ? ", " : "", tp[j].name);
        }
        if (n_tp > LIST_MAX) strncat(list, ", ...", sizeof list - strlen(list) - 1);
        st = mocap_error_set(err, MOCAP_E_PARSE, motion_tsv, 0,
                             "sensor '%s' of body '%s' is not in the recording (tracked points: %s)",
                             sname, bname, n_tp ? list : "none");
        goto done;
      }
      for (int k = K_ACC; k <= K_GYR; ++k)
        if (kind_count(&tp[i], k) == 0) {
          st = mocap_error_set(err, MOCAP_E_PARSE, motion_tsv, 0,
                               "sensor '%s' of body '%s' has no %s channels", sname, bname,
                               KIND_TYPE[k]);
          goto done;
        }
      pick[n_pick++] = i;
      tp[i].used = 1;
    }
  } else {
    for (size_t i = 0; i < n_tp; ++i)
      if (kind_count(&tp[i], K_ACC) && kind_count(&tp[i], K_GYR)) {
        pick[n_pick++] = i;
        tp[i].used = 1;
      }
  }
  if (n_pick == 0) {
    st = mocap_error_set(err, MOCAP_E_PARSE, L.chan_path, 0,
                         "no tracked point has both ACCEL and GYRO channels");
    goto done;
  }
  if (n_pick > MOCAP_BODY_MAX_SENSORS) {
    st = mocap_error_set(err, MOCAP_E_PARSE, L.chan_path, 0, "%zu sensors, more than the limit of %d", n_pick,
                         MOCAP_BODY_MAX_SENSORS);
    goto done;
  }
  int with_mag = 1, with_deltas = 1;
  for (size_t j = 0; j < n_pick; ++j) {
    const tpoint *p = &tp[pick[j]];
    for (int k = 0; k < N_KINDS; ++k)
      if ((st = check_triple(p, k, L.chan_path, err))) goto done;
    if ((st = check_deltas(p, L.chan_path, err))) goto done;
    /* One array for all sensors: magnetometer data only if every sensor has it. */
    if (kind_count(p, K_MAG) != 3) with_mag = 0;
    /* The same for the increments. */
    if (dkind_count(p, D_Q) == 0) with_deltas = 0;
  }

  {
    const char **names = mocap__calloc(n_pick, sizeof *names);
    if (!names) {
      st = mocap_error_set(err, MOCAP_E_NOMEM, motion_tsv, 0, "out of memory");
      goto done;
    }
    for (size_t j = 0; j < n_pick; ++j) names[j] = tp[pick[j]].name;
    st = mocap_recording_create(n_pick, ch->n_samples, rate, names, with_mag, &rec);
    mocap__free(names);
    if (!st && with_deltas) st = mocap_recording_add_deltas(rec);
    if (st) {
      st = mocap_error_set(err, st, motion_tsv, 0, "out of memory");
      goto done;
    }
  }
  /* Ignored: tracked points in the file that are not returned. */
  if (n_tp > n_pick) {
    char **ni = mocap__realloc_array(rec->ignored, n_tp - n_pick, sizeof *ni);
    if (!ni) {
      st = mocap_error_set(err, MOCAP_E_NOMEM, motion_tsv, 0, "out of memory");
      goto done;
    }
    rec->ignored = ni;
  }
  for (size_t i = 0; i < n_tp; ++i) {
    if (tp[i].used) continue;
    if (!(rec->ignored[rec->n_ignored] = mocap__strdup(tp[i].name))) {
      st = mocap_error_set(err, MOCAP_E_NOMEM, motion_tsv, 0, "out of memory");
      goto done;
    }
    rec->n_ignored++;
  }
  rec->path = mocap__strdup(motion_tsv);
  if (!rec->path) {
    st = mocap_error_set(err, MOCAP_E_NOMEM, motion_tsv, 0, "out of memory");
    goto done;
  }

  /* Copy with unit conversion, row by row so each row of the row-major
   * block is read from memory once. */
  for (size_t k = 0; k < ch->n_samples; ++k) {
    const double *row = ch->data + k * ch->n_channels;
    for (size_t j = 0; j < n_pick; ++j) {
      const tpoint *p = &tp[pick[j]];
      double *dst[N_KINDS] = {MOCAP_REC_ACC(rec, j, k), MOCAP_REC_GYR(rec, j, k),
                              rec->mag ? MOCAP_REC_MAG(rec, j, k) : NULL};
      for (int kind = 0; kind < N_KINDS; ++kind) {
        double *d = dst[kind];
        if (!d) continue;
        for (int a = 0; a < 3; ++a) d[a] = row[p->col[kind][a]] * p->scale[kind][a];
        if (kind == K_MAG) {
          double n2 = d[0] * d[0] + d[1] * d[1] + d[2] * d[2];
          if (!(n2 > 0) || !isfinite(n2)) {
            st = mocap_error_set(err, MOCAP_E_PARSE, motion_tsv, (long)k + 1,
                                 "sensor '%s': MAGN is %s", p->name,
                                 n2 > 0 ? "too large to normalise" : "a zero vector");
            goto done;
          }
          if (fabs(n2 - 1.0) > MAG_UNIT_TOL) {
            double inv = 1.0 / sqrt(n2);
            for (int a = 0; a < 3; ++a) d[a] *= inv;
          }
        } else if (!isfinite(d[0]) || !isfinite(d[1]) || !isfinite(d[2])) {
          st = mocap_error_set(err, MOCAP_E_PARSE, motion_tsv, (long)k + 1,
                               "sensor '%s': %s overflows after unit conversion", p->name,
                               KIND_TYPE[kind]);
          goto done;
        }
      }
      if (rec->dq) {
        double *q = MOCAP_REC_DQ(rec, j, k), *v = MOCAP_REC_DV(rec, j, k);
        for (int a = 0; a < 4; ++a) q[a] = row[p->dcol[D_Q][a]];
        for (int a = 0; a < 3; ++a) v[a] = row[p->dcol[D_V][a]];
        double n2 = q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3], nq = sqrt(n2);
        if (!(fabs(nq - 1.0) <= MOCAP_RECORDING_DQ_UNIT_TOL)) {
          st = mocap_error_set(err, MOCAP_E_PARSE, motion_tsv, (long)k + 1,
                               "sensor '%s': DELTAQ has norm %.6g, not a unit quaternion (tolerance %g)",
                               p->name, nq, MOCAP_RECORDING_DQ_UNIT_TOL);
          goto done;
        }
        if (fabs(n2 - 1.0) > MAG_UNIT_TOL)
          for (int a = 0; a < 4; ++a) q[a] /= nq;
      }
    }
  }
  *out = rec;
  rec = NULL;
done:
  mocap_recording_destroy(&rec);
  mocap__names_free(&tp_index);
  mocap__free(pick);
  mocap__free(tp);
  return st;
}

int mocap_recording_load(const char *motion_tsv, const mocap_body *body, mocap_recording **out,
                         mocap_error *err) {
  return mocap_recording_load_with_channels(motion_tsv, body, out, NULL, err);
}

int mocap_recording_load_with_channels(const char *motion_tsv, const mocap_body *body, mocap_recording **out,
                                       mocap_channels **channels, mocap_error *err) {
  if (out) *out = NULL;
  if (channels) *channels = NULL;
  if (!out) return mocap_error_set(err, MOCAP_E_INVALID, motion_tsv, 0, "no output");
  loaded L;
  double rate;
  int st = load_all(motion_tsv, &L, &rate, err);
  if (st) return st;
  st = build_recording(motion_tsv, &L, rate, body, out, err);
  if (channels) {
    *channels = L.ch;
    L.ch = NULL;
  }
  loaded_free(&L);
  return st;
}
