/* batch_input.c: what `mocap batch` processes: a manifest (TSV with a
 * header) or every IMU recording under a directory, and the output folder
 * name of each. Errors name <file>:<line>:<column>. */
#define _XOPEN_SOURCE 700
#include <dirent.h>
#include <errno.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>

#include "app.h"
#include "batch.h"

void batch_list_free(batch_list *l) {
  for (size_t i = 0; i < l->n; ++i) {
    batch_item *it = &l->items[i];
    free(it->recording);
    free(it->body);
    free(it->solver);
    free(it->noise);
    free(it->name);
  }
  free(l->items);
  memset(l, 0, sizeof *l);
}

static batch_item *list_push(batch_list *l) {
  if (l->n == l->cap) {
    size_t cap = l->cap ? 2 * l->cap : 16;
    batch_item *p = realloc(l->items, cap * sizeof *p);
    if (!p) return NULL;
    l->items = p;
    l->cap = cap;
  }
  batch_item *it = &l->items[l->n++];
  memset(it, 0, sizeof *it);
  return it;
}

static int failf(char *msg, size_t cap, const char *fmt, ...) __attribute__((format(printf, 3, 4)));
static int failf(char *msg, size_t cap, const char *fmt, ...) {
  va_list ap;
  va_start(ap, fmt);
  vsnprintf(msg, cap, fmt, ap);
  va_end(ap);
  return -1;
}

static char *dupstr(const char *s) {
  size_t n = strlen(s) + 1;
  char *p = malloc(n);
  if (p) memcpy(p, s, n);
  return p;
}

static int is_file(const char *p) {
  struct stat st;
  return stat(p, &st) == 0 && S_ISREG(st.st_mode);
}

/* dir/rel, or rel itself when it is absolute or dir is empty. */
static char *join(const char *dir, const char *rel) {
  if (rel[0] == '/' || !dir[0]) return dupstr(rel);
  size_t n = strlen(dir) + strlen(rel) + 2;
  char *p = malloc(n);
  if (p) snprintf(p, n, "%s/%s", dir, rel);
  return p;
}

/* A body cell: a file relative to the manifest, else a bundled model name. */
static char *resolve_body(const char *dir, const char *cell) {
  char *p = join(dir, cell);
  if (p && is_file(p)) return p;
  free(p);
  return dupstr(app_model_path(cell));
}

enum { COL_RECORDING, COL_BODY, COL_SOLVER, COL_RATE, COL_NOISE, N_COLS };
static const char *const col_names[N_COLS] = {"recording", "body", "solver", "rate", "noise"};

/* Splits line (modified) at tabs into at most cap cells; returns the count. */
static size_t split_tabs(char *line, char **cells, size_t cap) {
  size_t n = 0;
  char *p = line;
  for (;;) {
    if (n < cap) cells[n] = p;
    ++n;
    char *t = strchr(p, '\t');
    if (!t) break;
    *t = '\0';
    p = t + 1;
  }
  return n;
}

int batch_manifest_read(const char *path, const char *default_body, batch_list *out, char *msg, size_t cap) {
  memset(out, 0, sizeof *out);
  FILE *f = fopen(path, "r");
  if (!f) return failf(msg, cap, "%s: cannot read: %s", path, errno == ENOENT ? "missing" : strerror(errno));
  char dir[4096];
  snprintf(dir, sizeof dir, "%s", path);
  char *slash = strrchr(dir, '/');
  if (slash) *slash = '\0';
  else dir[0] = '\0';
  int col_of[N_COLS];
  for (int k = 0; k < N_COLS; ++k) col_of[k] = -1;
  size_t n_header = 0;
  char *line = NULL;
  size_t lcap = 0;
  ssize_t len;
  int lineno = 0, rc = 0, have_header = 0;
  char *cells[64];
  while ((len = getline(&line, &lcap, f)) >= 0) {
    ++lineno;
    while (len > 0 && (line[len - 1] == '\n' || line[len - 1] == '\r')) line[--len] = '\0';
    if (len == 0 || line[0] == '#') continue; /* blank lines and comments */
    size_t n = split_tabs(line, cells, 64);
    if (n > 64) {
      rc = failf(msg, cap, "%s:%d:65: too many columns (at most 64)", path, lineno);
      break;
    }
    if (!have_header) {
      have_header = 1;
      n_header = n;
      for (size_t c = 0; c < n && !rc; ++c) {
        int k = 0;
        while (k < N_COLS && strcmp(cells[c], col_names[k])) ++k;
        if (k == N_COLS)
          rc = failf(msg, cap, "%s:%d:%zu: unknown column '%s' (recording, body, solver, rate, noise)", path, lineno,
                     c + 1, cells[c]);
        else if (col_of[k] >= 0)
          rc = failf(msg, cap, "%s:%d:%zu: column '%s' appears twice", path, lineno, c + 1, cells[c]);
        else
          col_of[k] = (int)c;
      }
      if (rc) break;
      if (col_of[COL_RECORDING] < 0) {
        rc = failf(msg, cap, "%s:%d:1: the header has no 'recording' column", path, lineno);
        break;
      }
      if (col_of[COL_BODY] < 0 && !default_body) {
        rc = failf(msg, cap, "%s:%d:1: the header has no 'body' column (or give --body)", path, lineno);
        break;
      }
      continue;
    }
    if (n != n_header) {
      rc = failf(msg, cap, "%s:%d:%zu: expected %zu columns as in the header, got %zu", path, lineno,
                 (n < n_header ? n : n_header) + 1, n_header, n);
      break;
    }
    batch_item *it = list_push(out);
    if (!it) {
      rc = failf(msg, cap, "%s:%d: out of memory", path, lineno);
      break;
    }
    it->line = lineno;
    const char *rcell = cells[col_of[COL_RECORDING]];
    if (!*rcell) {
      rc = failf(msg, cap, "%s:%d:%d: recording: empty", path, lineno, col_of[COL_RECORDING] + 1);
      break;
    }
    it->recording = join(dir, rcell);
    const char *bcell = col_of[COL_BODY] >= 0 ? cells[col_of[COL_BODY]] : "";
    if (!*bcell && !default_body) {
      rc = failf(msg, cap, "%s:%d:%d: body: empty (or give --body)", path, lineno, col_of[COL_BODY] + 1);
      break;
    }
    it->body = *bcell ? resolve_body(dir, bcell) : dupstr(app_model_path(default_body));
    if (col_of[COL_SOLVER] >= 0 && cells[col_of[COL_SOLVER]][0]) {
      const char *s = cells[col_of[COL_SOLVER]];
      if (strcmp(s, "gn") && strcmp(s, "ceres-al") && strcmp(s, "ceres-penalty")) {
        rc = failf(msg, cap, "%s:%d:%d: solver: unknown solver '%s' (gn, ceres-al, ceres-penalty)", path, lineno,
                   col_of[COL_SOLVER] + 1, s);
        break;
      }
      it->solver = dupstr(s);
    }
    if (col_of[COL_RATE] >= 0 && cells[col_of[COL_RATE]][0]) {
      const char *s = cells[col_of[COL_RATE]];
      if (app_parse_double(s, &it->rate_hz) || !(it->rate_hz > 0)) {
        rc = failf(msg, cap, "%s:%d:%d: rate: expected a rate in Hz > 0, got '%s'", path, lineno,
                   col_of[COL_RATE] + 1, s);
        break;
      }
    }
    if (col_of[COL_NOISE] >= 0 && cells[col_of[COL_NOISE]][0]) {
      const char *s = cells[col_of[COL_NOISE]];
      it->noise = strcmp(s, "mtw") ? join(dir, s) : dupstr(s);
    }
    if (!it->recording || !it->body || (col_of[COL_SOLVER] >= 0 && cells[col_of[COL_SOLVER]][0] && !it->solver)) {
      rc = failf(msg, cap, "%s:%d: out of memory", path, lineno);
      break;
    }
  }
  if (!rc && ferror(f)) rc = failf(msg, cap, "%s: read error", path);
  if (!rc && !have_header) rc = failf(msg, cap, "%s:1:1: empty manifest (expected a header line)", path);
  free(line);
  fclose(f);
  if (rc) batch_list_free(out);
  return rc;
}

/* ---------------------------------------------------------------- directory */

static int ends_with(const char *s, const char *suffix) {
  size_t a = strlen(s), b = strlen(suffix);
  return a >= b && !strcmp(s + a - b, suffix);
}

/* 1 if the recording's channels.tsv lists ACCEL or GYRO channels. */
static int has_imu_channels(const char *motion_tsv) {
  mocap_channels *ch = NULL;
  mocap_error err;
  mocap_error_clear(&err);
  if (mocap_channels_load(motion_tsv, &ch, &err) != MOCAP_OK) return 0;
  int yes = 0;
  for (size_t i = 0; i < ch->n_channels && !yes; ++i)
    yes = ch->type[i] && (!strcmp(ch->type[i], "ACCEL") || !strcmp(ch->type[i], "GYRO"));
  mocap_channels_destroy(&ch);
  return yes;
}

static int scan(const char *dir, batch_list *out, int depth) {
  if (depth > 64) return 0;
  DIR *d = opendir(dir);
  if (!d) return depth ? 0 : -1;
  struct dirent *e;
  int rc = 0;
  while (!rc && (e = readdir(d))) {
    if (e->d_name[0] == '.') continue; /* ., .., hidden folders and files */
    size_t n = strlen(dir) + strlen(e->d_name) + 2;
    char *p = malloc(n);
    if (!p) {
      rc = -1;
      break;
    }
    snprintf(p, n, "%s/%s", dir, e->d_name);
    struct stat st;
    if (lstat(p, &st) == 0 && S_ISDIR(st.st_mode)) {
      rc = scan(p, out, depth + 1);
      free(p);
    } else if (S_ISREG(st.st_mode) && ends_with(e->d_name, "_motion.tsv") &&
               (ends_with(e->d_name, "_tracksys-imu_motion.tsv") || has_imu_channels(p))) {
      batch_item *it = list_push(out);
      if (!it) {
        free(p);
        rc = -1;
      } else {
        it->recording = p;
      }
    } else {
      free(p);
    }
  }
  closedir(d);
  return rc;
}

static int cmp_items(const void *a, const void *b) {
  return strcmp(((const batch_item *)a)->recording, ((const batch_item *)b)->recording);
}

int batch_dir_scan(const char *dir, const char *body, batch_list *out, char *msg, size_t cap) {
  memset(out, 0, sizeof *out);
  char d[4096];
  snprintf(d, sizeof d, "%s", dir);
  size_t n = strlen(d);
  while (n > 1 && d[n - 1] == '/') d[--n] = '\0';
  if (scan(d, out, 0)) {
    batch_list_free(out);
    return failf(msg, cap, "%s: cannot read the directory: %s", dir, strerror(errno));
  }
  qsort(out->items, out->n, sizeof *out->items, cmp_items);
  for (size_t i = 0; i < out->n; ++i)
    if (!(out->items[i].body = dupstr(app_model_path(body)))) {
      batch_list_free(out);
      return failf(msg, cap, "%s: out of memory", dir);
    }
  return 0;
}

/* ---------------------------------------------------------------- names */

static uint64_t row_hash(const batch_item *it) {
  uint64_t h = BATCH_FNV_OFFSET;
  char rate[64];
  snprintf(rate, sizeof rate, "%.17g", it->rate_hz);
  const char *parts[5] = {it->recording, it->body, it->solver ? it->solver : "", rate, it->noise ? it->noise : ""};
  for (int k = 0; k < 5; ++k) h = batch_fnv(h, parts[k], strlen(parts[k]) + 1);
  return h;
}

static char *stem_of(const char *path) {
  const char *b = strrchr(path, '/');
  b = b ? b + 1 : path;
  size_t n = strlen(b);
  if (ends_with(b, "_motion.tsv")) n -= strlen("_motion.tsv");
  else if (ends_with(b, ".tsv")) n -= 4;
  char *s = malloc(n + 1);
  if (!s) return NULL;
  memcpy(s, b, n);
  s[n] = '\0';
  if (!n || !strcmp(s, ".") || !strcmp(s, "..")) {
    free(s);
    return dupstr("recording");
  }
  return s;
}

/* Sorting rows by folder name, then by their hash (ties by row order). */
typedef struct name_ref {
  const batch_item *it;
  size_t row;
  uint64_t hash;
} name_ref;

static int cmp_name_ref(const void *a, const void *b) {
  const name_ref *x = a, *y = b;
  int c = strcmp(x->it->name, y->it->name);
  if (c) return c;
  if (x->hash != y->hash) return x->hash < y->hash ? -1 : 1;
  return x->row < y->row ? -1 : x->row > y->row;
}

int batch_assign_names(batch_list *l, const char *manifest, char *msg, size_t cap) {
  for (size_t i = 0; i < l->n; ++i)
    if (!(l->items[i].name = stem_of(l->items[i].recording))) return failf(msg, cap, "out of memory");
  /* Sorted by name (O(n log n)): a stem that occurs more than once gets the
   * row's hash; two rows with the same hash are the same recording with the
   * same settings. */
  name_ref *by = malloc((l->n ? l->n : 1) * sizeof *by);
  char *clash = calloc(l->n ? l->n : 1, 1);
  if (!by || !clash) {
    free(by);
    free(clash);
    return failf(msg, cap, "out of memory");
  }
  for (size_t i = 0; i < l->n; ++i) by[i] = (name_ref){&l->items[i], i, row_hash(&l->items[i])};
  qsort(by, l->n, sizeof *by, cmp_name_ref);
  int rc = 0;
  for (size_t k = 1; k < l->n && !rc; ++k) {
    if (strcmp(by[k - 1].it->name, by[k].it->name)) continue;
    clash[by[k - 1].row] = clash[by[k].row] = 1;
    if (by[k - 1].hash == by[k].hash) {
      const batch_item *first = by[k - 1].it, *again = by[k].it;
      rc = again->line ? failf(msg, cap, "%s:%d:1: the same recording with the same settings as line %d", manifest,
                               again->line, first->line)
                       : failf(msg, cap, "%s: listed twice", again->recording);
    }
  }
  free(by);
  for (size_t i = 0; i < l->n && !rc; ++i) {
    if (!clash[i]) continue;
    uint64_t h = row_hash(&l->items[i]);
    size_t n = strlen(l->items[i].name) + 18;
    char *s = malloc(n);
    if (!s) {
      rc = failf(msg, cap, "out of memory");
      break;
    }
    snprintf(s, n, "%s-%08x", l->items[i].name, (unsigned)(h >> 32));
    free(l->items[i].name);
    l->items[i].name = s;
  }
  free(clash);
  /* A name made so may still equal another row's (a recording whose stem is
   * "x-1234abcd", or 32 bits of two hashes alike): such a row gets its
   * position too, until every name is unique. */
  for (int round = 0; !rc && round < 64; ++round) {
    name_ref *sorted = malloc((l->n ? l->n : 1) * sizeof *sorted);
    if (!sorted) return failf(msg, cap, "out of memory");
    for (size_t i = 0; i < l->n; ++i) sorted[i] = (name_ref){&l->items[i], i, 0};
    qsort(sorted, l->n, sizeof *sorted, cmp_name_ref);
    int again = 0;
    for (size_t k = 1; k < l->n && !rc; ++k) {
      if (strcmp(sorted[k - 1].it->name, sorted[k].it->name)) continue;
      batch_item *it = &l->items[sorted[k].row];
      size_t n = strlen(it->name) + 24;
      char *s = malloc(n);
      if (!s) {
        rc = failf(msg, cap, "out of memory");
        break;
      }
      snprintf(s, n, "%s-r%zu", it->name, sorted[k].row + 1);
      free(it->name);
      it->name = s;
      again = 1;
    }
    free(sorted);
    if (!again) break;
  }
  return rc;
}

/* ---------------------------------------------------------------- rm -rf */

int batch_remove_tree(const char *path) { return app_remove_tree(path); }
