/* import_align.c: many vendor files -> one recording (mocap_import_run),
 * and the device's own orientations as a table.
 *
 * Steps: each file's device ID is looked up in the mapping and resolved to a
 * body sensor (files not in the mapping are an error, or skipped when found by
 * scanning a folder); each body sensor comes from exactly one file; the files
 * are read (duplicates dropped and short gaps filled by import_xsens.c); their
 * sampling rates must agree; their packet counters, unwrapped modulo 65536
 * relative to the first sensor's, are cut to the span every file covers.
 * Files without Acc_/Gyr_ but with dv/dq get acc = dv * f and
 * gyr = Log(dq) * f (f the sampling rate): the increments over one sample
 * divided by its length. */
#define _POSIX_C_SOURCE 200809L
#include "mocap/import.h"

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <stdint.h>

#include "core/names.h"
#include "core/util.h"
#include "io/import_internal.h"
#include "mocap/quat.h"
#include "mocap/table.h"

/* Skipped-file notes are at most this long. */
#define NOTE_MAX 640

void mocap_import_result_destroy(mocap_import_result **res) {
  if (!res || !*res) return;
  mocap_import_result *r = *res;
  mocap_recording_destroy(&r->rec);
  mocap__free(r->device_quat);
  for (size_t i = 0; i < r->n_reports; ++i) {
    mocap__free(r->reports[i].path);
    mocap__free(r->reports[i].device_id);
    mocap__free(r->reports[i].sensor);
  }
  mocap__free(r->reports);
  mocap__free_strings(r->skipped, r->n_skipped);
  mocap__free_strings(r->missing, r->n_missing);
  mocap__free(r);
  *res = NULL;
}

/* Appends a copy of s; the list grows by doubling (its capacity is the next
 * power of two at or above *n). */
static int push_string(char ***list, size_t *n, const char *s) {
  if ((*n & (*n - 1)) == 0) { /* 0, 1, 2, 4, ...: full */
    char **l = mocap__realloc_array(*list, *n ? 2 * *n : 1, sizeof *l);
    if (!l) return -1;
    *list = l;
  }
  if (!((*list)[*n] = mocap__strdup(s))) return -1;
  ++*n;
  return 0;
}

/* The mapping row of a device ID (case-insensitive, a leading '_' dropped),
 * or -1. */
static int find_id(const mocap__names *ids, const char *id, size_t len) {
  if (len && id[0] == '_') ++id, --len;
  return (int)mocap__names_findn(ids, id, len);
}

/* 1 if the file name's `_<ID>.<ext>` suffix is an ID of the mapping. */
static int name_in_mapping(const mocap__names *ids, const char *path) {
  const char *base = strrchr(path, '/');
  base = base ? base + 1 : path;
  const char *us = strrchr(base, '_'), *dot = strrchr(base, '.');
  if (!us || !dot || dot <= us + 1) return 0;
  return find_id(ids, us + 1, (size_t)(dot - us - 1)) >= 0;
}

/* The body sensor a mapping name means (mocap_import_body_sensor, through
 * the body's sensor index): the exact name, else its OpenSim translation. */
static int body_sensor(const mocap__names *sensors, const char *name) {
  long s = mocap__names_find(sensors, name);
  if (s >= 0) return (int)s;
  const char *t = mocap_import_opensim_sensor(name);
  return t ? (int)mocap__names_find(sensors, t) : -1;
}

/* The 16-bit counter c moved by whole wraps to within half a wrap of ref
 * (the same moment may be counted before or after a wrap), without a loop
 * over the wraps. Both are below MOCAP__IMPORT_MAX_COUNTER. */
static long long near_wrap(long long c, long long ref) {
  const long long m = MOCAP_IMPORT_COUNTER_MODULUS;
  long long d = ((c - ref) % m + m) % m; /* in [0, m) */
  if (d > m / 2) d -= m;
  return ref + d;
}

int mocap_import_run(const char *const *paths, const unsigned char *skip_unmapped, size_t n_paths,
                     const mocap_import_mapping *map, const mocap_body *body,
                     const mocap_import_options *opt, mocap_import_result **out, mocap_error *err) {
  if (!paths || !map || !body || !out)
    return mocap_error_set(err, MOCAP_E_INVALID, NULL, 0, "import: NULL argument");
  *out = NULL;
  mocap_import_options def = mocap_import_options_default();
  if (!opt) opt = &def;
  int st = mocap_import_options_validate(opt, err);
  if (st) return st;
  if (n_paths == 0) return mocap_error_set(err, MOCAP_E_INVALID, NULL, 0, "import: no input files");

  const size_t ns = body->n_sensors;
  mocap_import_file **files = mocap__calloc(ns, sizeof *files);
  int *map_row = mocap__calloc(ns, sizeof *map_row);
  long long *first = mocap__calloc(ns, sizeof *first);
  mocap_import_result *res = mocap__calloc(1, sizeof *res);
  char **names = NULL;
  char note[NOTE_MAX];
  mocap__names ids, sensors; /* the mapping's device IDs -> rows; the body's sensor names -> index */
  int ids_ok = mocap__names_init(&ids, map->n, 1) == 0, sensors_ok = mocap__names_init(&sensors, ns, 0) == 0;
  if (!files || !map_row || !first || !res || !ids_ok || !sensors_ok) {
    st = mocap_error_set(err, MOCAP_E_NOMEM, NULL, 0, "out of memory");
    goto done;
  }
  for (size_t r = 0; r < map->n; ++r) {
    const char *id = map->device_id[r];
    if (mocap__names_add(&ids, id[0] == '_' ? id + 1 : id, r) == -2) goto nomem;
  }
  for (size_t s = 0; s < ns; ++s) {
    map_row[s] = -1;
    if (mocap__names_add(&sensors, body->sensors[s].name, s) == -2) goto nomem;
  }

  /* Which file is which body sensor: each file is opened once; its header
   * says which device it is, and only a wanted file's data are read, from
   * the same stream. */
  for (size_t i = 0; i < n_paths; ++i) {
    const int skip = skip_unmapped && skip_unmapped[i];
    mocap__xsens_file x;
    mocap_error e2;
    mocap_error_clear(&e2);
    st = mocap__xsens_open(paths[i], opt->format, &x, &e2);
    if (st) {
      /* A file found by scanning whose header cannot be read is skipped,
       * unless its name says it is a mapped device: then the reason matters. */
      if (!skip || st == MOCAP_E_NOMEM || name_in_mapping(&ids, paths[i])) {
        if (err) *err = e2;
        goto done;
      }
      snprintf(note, sizeof note, "%s (%s)", paths[i], e2.msg);
      st = MOCAP_OK;
      if (push_string(&res->skipped, &res->n_skipped, note)) goto nomem;
      continue;
    }
    const char *id = x.id;
    int row = find_id(&ids, id, strlen(id));
    if (row < 0) {
      if (!skip) {
        st = mocap_error_set(err, MOCAP_E_PARSE, paths[i], 0, "sensor ID '%s' is not in the mapping %s",
                             id, map->path ? map->path : "");
        mocap__xsens_close(&x);
        goto done;
      }
      snprintf(note, sizeof note, "%s (ID %s is not in the mapping)", paths[i], id);
      mocap__xsens_close(&x);
      if (push_string(&res->skipped, &res->n_skipped, note)) goto nomem;
      continue;
    }
    int s = body_sensor(&sensors, map->sensor[row]);
    if (s < 0) {
      snprintf(note, sizeof note, "%s (ID %s maps to '%s', not a sensor of body '%s')", paths[i], id,
               map->sensor[row], body->name ? body->name : "");
      mocap__xsens_close(&x);
      if (push_string(&res->skipped, &res->n_skipped, note)) goto nomem;
      continue;
    }
    if (files[s]) {
      if (map_row[s] == row)
        st = mocap_error_set(err, MOCAP_E_PARSE, paths[i], 0,
                             "two files for sensor ID '%s': this one and %s", id, files[s]->path);
      else
        st = mocap_error_set(err, MOCAP_E_PARSE, map->path, map->line[row],
                             "sensor IDs '%s' (%s) and '%s' (%s) both map to body sensor '%s'",
                             files[s]->device_id, files[s]->path, id, paths[i],
                             body->sensors[s].name);
      mocap__xsens_close(&x);
      goto done;
    }
    st = mocap__xsens_read(&x, opt, &files[s], err);
    mocap__xsens_close(&x);
    if (st) goto done;
    map_row[s] = row;
  }

  /* Every body sensor needs a file. */
  size_t n_in = 0;
  for (size_t s = 0; s < ns; ++s) {
    if (files[s]) {
      ++n_in;
      continue;
    }
    if (opt->allow_missing) {
      if (push_string(&res->missing, &res->n_missing, body->sensors[s].name)) goto nomem;
      continue;
    }
    int row = -1;
    for (size_t r = 0; r < map->n && row < 0; ++r)
      if (body_sensor(&sensors, map->sensor[r]) == (int)s) row = (int)r;
    if (row >= 0)
      st = mocap_error_set(err, MOCAP_E_PARSE, map->path, map->line[row],
                           "body sensor '%s' (ID '%s') has no input file", body->sensors[s].name,
                           map->device_id[row]);
    else
      st = mocap_error_set(err, MOCAP_E_PARSE, map->path, 0,
                           "body sensor '%s' is not in the mapping (and so has no input file)",
                           body->sensors[s].name);
    goto done;
  }
  if (n_in == 0) {
    st = mocap_error_set(err, MOCAP_E_PARSE, map->path, 0,
                         "no input file maps to a sensor of body '%s'", body->name ? body->name : "");
    goto done;
  }

  /* One sampling rate: the caller's, or the first file's that states one;
   * every file that states one must agree with it. */
  double rate = opt->rate_hz;
  const mocap_import_file *rate_src = NULL;
  for (size_t s = 0; s < ns && rate > 0; ++s)
    if (files[s] && files[s]->rate_hz > 0 && fabs(files[s]->rate_hz - rate) > MOCAP_IMPORT_RATE_RTOL * rate) {
      st = mocap_error_set(err, MOCAP_E_PARSE, files[s]->path, 0, "sampling rate %g Hz differs from the %g Hz asked for",
                           files[s]->rate_hz, rate);
      goto done;
    }
  for (size_t s = 0; s < ns && rate <= 0; ++s)
    if (files[s] && files[s]->rate_hz > 0) {
      rate = files[s]->rate_hz;
      rate_src = files[s];
    }
  if (!(rate > 0)) {
    for (size_t s = 0; s < ns; ++s)
      if (files[s]) {
        st = mocap_error_set(err, MOCAP_E_PARSE, files[s]->path, 0,
                             "sampling rate unknown (no 'Update Rate'/'OutputRate' header line, no "
                             "SampleTimeFine): give it with --rate");
        goto done;
      }
  }
  if (rate_src)
    for (size_t s = 0; s < ns; ++s)
      if (files[s] && files[s]->rate_hz > 0 &&
          fabs(files[s]->rate_hz - rate) > MOCAP_IMPORT_RATE_RTOL * rate) {
        st = mocap_error_set(err, MOCAP_E_PARSE, files[s]->path, 0,
                             "sampling rate %g Hz differs from %g Hz of %s", files[s]->rate_hz, rate,
                             rate_src->path);
        goto done;
      }

  /* acc, gyr from the increments where the file has none. */
  for (size_t s = 0; s < ns; ++s) {
    mocap_import_file *f = files[s];
    if (!f || (f->acc && f->gyr)) continue;
    res->gyr_from_dq = 1;
    if (!f->acc) {
      f->acc = mocap__calloc(f->n_samples, 3 * sizeof(double));
      if (!f->acc) goto nomem;
      for (size_t k = 0; k < f->n_samples * 3; ++k) f->acc[k] = f->dv[k] * rate;
    }
    if (!f->gyr) {
      f->gyr = mocap__calloc(f->n_samples, 3 * sizeof(double));
      if (!f->gyr) goto nomem;
      for (size_t k = 0; k < f->n_samples; ++k) {
        mocap_quat_log(f->dq + 4 * k, f->gyr + 3 * k);
        for (int a = 0; a < 3; ++a) f->gyr[3 * k + a] *= rate;
      }
    }
  }

  /* Common span of packet counters. */
  long long ref = 0, start = 0, end = 0;
  const mocap_import_file *f_start = NULL, *f_end = NULL;
  int have_ref = 0;
  for (size_t s = 0; s < ns; ++s) {
    const mocap_import_file *f = files[s];
    if (!f) continue;
    long long c = f->first_counter;
    if (!have_ref) {
      ref = c;
      have_ref = 1;
    } else if (f->counter_16bit) {
      c = near_wrap(c, ref);
    }
    first[s] = c;
    long long e = c + (long long)f->n_samples;
    if (!f_start || c > start) {
      start = c;
      f_start = f;
    }
    if (!f_end || e < end) {
      end = e;
      f_end = f;
    }
  }
  if (end <= start) {
    st = mocap_error_set(err, MOCAP_E_PARSE, f_start->path, 0,
                         "does not overlap %s: its packets start at %lld, those of the other end "
                         "before %lld",
                         f_end->path, start, end);
    goto done;
  }
  const size_t n = (size_t)(end - start);

  /* The recording, in body order. */
  names = mocap__calloc(n_in, sizeof *names);
  res->reports = mocap__calloc(n_in, sizeof *res->reports);
  if (!names || !res->reports) goto nomem;
  int with_mag = 1, with_quat = 1, with_deltas = 1;
  {
    size_t j = 0;
    for (size_t s = 0; s < ns; ++s)
      if (files[s]) {
        names[j++] = body->sensors[s].name;
        with_mag &= files[s]->mag != NULL;
        with_quat &= files[s]->quat != NULL;
        with_deltas &= files[s]->dq != NULL && files[s]->dv != NULL;
      }
  }
  st = mocap_recording_create(n_in, n, rate, (const char *const *)names, with_mag, &res->rec);
  if (st) goto nomem;
  if (with_deltas && mocap_recording_add_deltas(res->rec)) goto nomem;
  if (with_quat) {
    res->device_quat = n_in > SIZE_MAX / 4 / sizeof(double) ? NULL : mocap__calloc(n, n_in * 4 * sizeof(double));
    if (!res->device_quat) goto nomem;
  }
  res->has_deltas = with_deltas;
  res->first_counter = start;
  res->n_reports = n_in;
  {
    size_t j = 0;
    for (size_t s = 0; s < ns; ++s) {
      const mocap_import_file *f = files[s];
      if (!f) continue;
      size_t off = (size_t)(start - first[s]);
      memcpy(MOCAP_REC_ACC(res->rec, j, 0), f->acc + 3 * off, n * 3 * sizeof(double));
      memcpy(MOCAP_REC_GYR(res->rec, j, 0), f->gyr + 3 * off, n * 3 * sizeof(double));
      if (with_mag) memcpy(MOCAP_REC_MAG(res->rec, j, 0), f->mag + 3 * off, n * 3 * sizeof(double));
      if (with_quat) memcpy(res->device_quat + j * n * 4, f->quat + 4 * off, n * 4 * sizeof(double));
      if (with_deltas) {
        memcpy(MOCAP_REC_DQ(res->rec, j, 0), f->dq + 4 * off, n * 4 * sizeof(double));
        memcpy(MOCAP_REC_DV(res->rec, j, 0), f->dv + 3 * off, n * 3 * sizeof(double));
      }
      mocap_import_report *r = &res->reports[j];
      r->path = mocap__strdup(f->path);
      r->device_id = mocap__strdup(f->device_id);
      r->sensor = mocap__strdup(body->sensors[s].name);
      if (!r->path || !r->device_id || !r->sensor) goto nomem;
      r->n_rows = f->n_rows;
      r->n_duplicates = f->n_duplicates;
      r->n_gaps = f->n_gaps;
      r->n_filled = f->n_filled;
      r->longest_gap = f->longest_gap;
      r->cut_start = off;
      r->cut_end = f->n_samples - off - n;
      r->has_quat = f->quat != NULL;
      r->has_mag = f->mag != NULL;
      r->has_deltas = f->dq != NULL && f->dv != NULL;
      ++j;
    }
  }
  *out = res;
  res = NULL;
  goto done;
nomem:
  st = mocap_error_set(err, MOCAP_E_NOMEM, NULL, 0, "out of memory");
done:
  if (files)
    for (size_t s = 0; s < ns; ++s) mocap_import_file_destroy(&files[s]);
  mocap__free(files);
  mocap__free(map_row);
  mocap__free(first);
  mocap__free(names);
  mocap__names_free(&ids);
  mocap__names_free(&sensors);
  mocap_import_result_destroy(&res);
  return st;
}

int mocap_import_write_device_orientation(const mocap_import_result *res, const mocap_body *body,
                                          const char *path, mocap_error *err) {
  if (!res || !res->rec || !body || !path)
    return mocap_error_set(err, MOCAP_E_INVALID, NULL, 0, "device orientation: NULL argument");
  if (!res->device_quat) {
    for (size_t j = 0; j < res->n_reports; ++j)
      if (!res->reports[j].has_quat)
        return mocap_error_set(err, MOCAP_E_PARSE, res->reports[j].path, 0,
                               "no orientation columns (Quat_q0..Quat_q3 or Quat_W..Quat_Z) for "
                               "the device orientation table");
    return mocap_error_set(err, MOCAP_E_INVALID, path, 0, "no device orientations");
  }
  const mocap_recording *rec = res->rec;
  const size_t m = rec->n_sensors, n = rec->n_samples;
  static const char *const COMP[4] = {"qw", "qx", "qy", "qz"};
  char **names = mocap__calloc(1 + 4 * m, sizeof *names);
  long *seg_user = mocap__calloc(body->n_segments, sizeof *seg_user); /* 1 + the column set on each segment */
  mocap_table *t = NULL;
  mocap__names sensors;
  int st = MOCAP_OK, index_ok = mocap__names_init(&sensors, body->n_sensors, 0) == 0;
  if (!names || !seg_user || !index_ok || !(names[0] = mocap__strdup("time"))) goto nomem;
  for (size_t s = 0; s < body->n_sensors; ++s)
    if (mocap__names_add(&sensors, body->sensors[s].name, s) == -2) goto nomem;
  for (size_t j = 0; j < m; ++j) {
    long s = mocap__names_find(&sensors, rec->sensor_names[j]);
    if (s < 0) {
      st = mocap_error_set(err, MOCAP_E_INVALID, path, 0, "sensor '%s' is not in the body",
                           rec->sensor_names[j]);
      goto done;
    }
    const int sg = body->sensors[s].segment;
    const char *seg = body->segments[sg].name;
    if (seg_user[sg]) {
      st = mocap_error_set(err, MOCAP_E_INVALID, path, 0,
                           "sensors '%s' and '%s' are both on segment '%s': one column set per "
                           "segment",
                           rec->sensor_names[seg_user[sg] - 1], rec->sensor_names[j], seg);
      goto done;
    }
    seg_user[sg] = (long)j + 1;
    for (int c = 0; c < 4; ++c) {
      size_t len = strlen(seg) + 4;
      char *nm = mocap__malloc(len);
      if (!nm) goto nomem;
      snprintf(nm, len, "%s.%s", seg, COMP[c]);
      names[1 + 4 * j + (size_t)c] = nm;
    }
  }
  st = mocap_table_create(n, 1 + 4 * m, (const char *const *)names, &t);
  if (st) goto nomem;
  for (size_t k = 0; k < n; ++k) {
    *mocap_table_at(t, k, 0) = (double)k / rec->rate_hz;
    for (size_t j = 0; j < m; ++j)
      for (int c = 0; c < 4; ++c)
        *mocap_table_at(t, k, 1 + 4 * j + (size_t)c) = res->device_quat[(j * n + k) * 4 + (size_t)c];
  }
  st = mocap_table_write(t, path, 0, err);
  goto done;
nomem:
  st = mocap_error_set(err, MOCAP_E_NOMEM, path, 0, "out of memory");
done:
  if (names) mocap__free_strings(names, 1 + 4 * m);
  mocap__free(seg_user);
  mocap__names_free(&sensors);
  mocap_table_destroy(&t);
  return st;
}
