/* recording_write.c: mocap_recording_write (mocap/recording.h), a
 * recording as Motion-BIDS files: <stem>_motion.tsv, _channels.tsv and
 * _motion.json, each written atomically (io/atomic.h), in the units
 * mocap_recording_load reads back bit-identical. */
#define _POSIX_C_SOURCE 200809L
#include "mocap/recording.h"

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include <cjson/cJSON.h>

#include "core/names.h"
#include "core/util.h"
#include "io/atomic.h"
#include "io/json.h"
#include "io/recording_internal.h"

/* ---------------------------------------------------------------- writing */

/* TaskName from a BIDS stem: the value of its task-<x> entity. */
static void task_name(const char *stem, char *buf, size_t cap) {
  const char *p = stem;
  while ((p = strstr(p, "task-")) != NULL) {
    if (p == stem || p[-1] == '_') {
      p += 5;
      size_t n = strcspn(p, "_");
      if (n > 0) {
        snprintf(buf, cap, "%.*s", (int)n, p);
        return;
      }
    }
    ++p;
  }
  snprintf(buf, cap, "unknown");
}

static int bad_field(const char *s) { return !s || !*s || strpbrk(s, "\t\r\n") != NULL; }

int mocap_recording_write(const mocap_recording *rec, const char *dir, const char *stem,
                          mocap_error *err) {
  if (!rec || !dir || !stem)
    return mocap_error_set(err, MOCAP_E_INVALID, NULL, 0, "recording write: no recording, dir or stem");
  /* Accept a stem given with its suffix, "<stem>_motion" or "<stem>_motion.tsv". */
  size_t sl = strlen(stem);
  if (ends_with(stem, MOTION_SUFFIX))
    sl -= strlen(MOTION_SUFFIX);
  else if (ends_with(stem, "_motion"))
    sl -= strlen("_motion");
  if (sl == 0 || memchr(stem, '/', sl))
    return mocap_error_set(err, MOCAP_E_INVALID, stem, 0, "stem must be a non-empty file name");
  if (!(rec->rate_hz > 0) || !isfinite(rec->rate_hz))
    return mocap_error_set(err, MOCAP_E_INVALID, stem, 0, "rate_hz %g is not a positive number",
                           rec->rate_hz);
  {
    mocap__names idx;
    if (mocap__names_init(&idx, rec->n_sensors, 0)) return mocap_error_set(err, MOCAP_E_NOMEM, stem, 0, "out of memory");
    for (size_t s = 0; s < rec->n_sensors; ++s) {
      long d = bad_field(rec->sensor_names[s]) ? -3 : mocap__names_add(&idx, rec->sensor_names[s], s);
      if (d == -1) continue;
      mocap__names_free(&idx);
      if (d == -3)
        return mocap_error_set(err, MOCAP_E_INVALID, stem, 0,
                               "sensor %zu: name is empty or contains a tab or newline", s + 1);
      if (d == -2) return mocap_error_set(err, MOCAP_E_NOMEM, stem, 0, "out of memory");
      return mocap_error_set(err, MOCAP_E_INVALID, stem, 0, "duplicate sensor name '%s'", rec->sensor_names[s]);
    }
    mocap__names_free(&idx);
  }
  if (rec->n_sensors == 0 || rec->n_samples == 0)
    return mocap_error_set(err, MOCAP_E_INVALID, stem, 0, "recording has no %s",
                           rec->n_sensors ? "samples" : "sensors");
  int nk = rec->mag ? 3 : 2, wd = rec->dq && rec->dv;
  const double *src[3] = {rec->acc, rec->gyr, rec->mag};
  if (wd)
    for (size_t s = 0; s < rec->n_sensors; ++s)
      for (int dk = 0; dk < N_DKINDS; ++dk) {
        const int m = DKIND_N[dk];
        const double *v = (dk == D_Q ? rec->dq : rec->dv) + s * rec->n_samples * (size_t)m;
        for (size_t i = 0; i < rec->n_samples * (size_t)m; ++i)
          if (!isfinite(v[i]))
            return mocap_error_set(err, MOCAP_E_INVALID, stem, 0, "sensor '%s' sample %zu: %s is not finite",
                                   rec->sensor_names[s], i / (size_t)m, DKIND_TYPE[dk]);
      }
  for (size_t s = 0; s < rec->n_sensors; ++s)
    for (int k = 0; k < nk; ++k) {
      const double *v = src[k] + s * rec->n_samples * 3;
      for (size_t i = 0; i < rec->n_samples * 3; ++i)
        if (!isfinite(v[i]))
          return mocap_error_set(err, MOCAP_E_INVALID, stem, 0,
                                 "sensor '%s' sample %zu: %s is not finite", rec->sensor_names[s],
                                 i / 3, KIND_TYPE[k]);
    }

  size_t plen = strlen(dir) + sl + 32;
  char *path[3] = {mocap__malloc(plen), mocap__malloc(plen), mocap__malloc(plen)};
  char task[256];
  mocap__atomic_file f[3];
  int st = MOCAP_OK, opened = 0;
  char *json = NULL;
  memset(f, 0, sizeof f);
  if (!path[0] || !path[1] || !path[2]) {
    st = mocap_error_set(err, MOCAP_E_NOMEM, stem, 0, "out of memory");
    goto done;
  }
  snprintf(path[0], plen, "%s/%.*s%s", dir, (int)sl, stem, JSON_SUFFIX);
  snprintf(path[1], plen, "%s/%.*s%s", dir, (int)sl, stem, CHANNELS_SUFFIX);
  snprintf(path[2], plen, "%s/%.*s%s", dir, (int)sl, stem, MOTION_SUFFIX);
  {
    char stem_buf[256];
    snprintf(stem_buf, sizeof stem_buf, "%.*s", (int)(sl < 255 ? sl : 255), stem);
    task_name(stem_buf, task, sizeof task);
  }
  size_t n_ch = rec->n_sensors * (3 * (size_t)nk + (wd ? 7 : 0));

  /* The rate as the shortest text that reads back to the same double, in
   * both sidecars: cJSON's own number printing keeps 15 digits when they
   * are within an epsilon, which is not always the same double. */
  char rate_txt[40];
  for (int prec = 15; prec <= 17; ++prec) {
    snprintf(rate_txt, sizeof rate_txt, "%.*g", prec, rec->rate_hz);
    if (strtod(rate_txt, NULL) == rec->rate_hz) break;
  }
  /* motion.json, built with cJSON so the task name is escaped. */
  {
    mocap__json_hooks();
    cJSON *o = cJSON_CreateObject();
    int ok = o && cJSON_AddStringToObject(o, "TaskName", task) &&
             cJSON_AddRawToObject(o, "SamplingFrequency", rate_txt) &&
             cJSON_AddStringToObject(o, "TrackingSystemName", "libmocap") &&
             cJSON_AddNumberToObject(o, "RecordingDuration", (double)rec->n_samples / rec->rate_hz) &&
             cJSON_AddNumberToObject(o, "MotionChannelCount", (double)n_ch) &&
             cJSON_AddNumberToObject(o, "ACCELChannelCount", (double)(3 * rec->n_sensors)) &&
             cJSON_AddNumberToObject(o, "GYROChannelCount", (double)(3 * rec->n_sensors)) &&
             cJSON_AddNumberToObject(o, "MAGNChannelCount", (double)(rec->mag ? 3 * rec->n_sensors : 0)) &&
             (!wd || (cJSON_AddNumberToObject(o, "DELTAQChannelCount", (double)(4 * rec->n_sensors)) &&
                      cJSON_AddNumberToObject(o, "DELTAVChannelCount", (double)(3 * rec->n_sensors))));
    json = ok ? cJSON_Print(o) : NULL;
    cJSON_Delete(o);
    if (!json) {
      st = mocap_error_set(err, MOCAP_E_NOMEM, path[0], 0, "out of memory");
      goto done;
    }
  }
  /* Write all three under temporary names, then rename motion.tsv last: a
   * reader that finds the _motion.tsv finds its sidecars too. */
  for (; opened < 3; ++opened)
    if ((st = mocap__atomic_open(&f[opened], path[opened], err))) goto done;
  fputs(json, f[0].fp);
  fputc('\n', f[0].fp);

  fputs("name\tcomponent\ttype\ttracked_point\tunits\tsampling_frequency\n", f[1].fp);
  static const char *const units[3] = {"m/s^2", "rad/s", "arbitrary"};
  for (size_t s = 0; s < rec->n_sensors; ++s) {
    for (int k = 0; k < nk; ++k)
      for (int a = 0; a < 3; ++a)
        fprintf(f[1].fp, "%s_%s_%s\t%s\t%s\t%s\t%s\t%s\n", rec->sensor_names[s], KIND_TAG[k],
                AXIS_NAME[a], AXIS_NAME[a], KIND_TYPE[k], rec->sensor_names[s], units[k], rate_txt);
    for (int dk = 0; wd && dk < N_DKINDS; ++dk)
      for (int a = 0; a < DKIND_N[dk]; ++a) {
        const char *comp = dk == D_Q ? DQ_COMP[a] : AXIS_NAME[a];
        fprintf(f[1].fp, "%s_%s_%s\t%s\t%s\t%s\t%s\t%s\n", rec->sensor_names[s], DKIND_TAG[dk], comp,
                comp, DKIND_TYPE[dk], rec->sensor_names[s], dk == D_Q ? "n/a" : "m/s", rate_txt);
      }
  }

  for (size_t i = 0; i < rec->n_samples; ++i) {
    size_t c = 0;
    for (size_t s = 0; s < rec->n_sensors; ++s) {
      for (int k = 0; k < nk; ++k) {
        const double *v = src[k] + (s * rec->n_samples + i) * 3;
        for (int a = 0; a < 3; ++a, ++c)
          fprintf(f[2].fp, c + 1 < n_ch ? "%.17g\t" : "%.17g\n", v[a]);
      }
      for (int dk = 0; wd && dk < N_DKINDS; ++dk) {
        const int m = DKIND_N[dk];
        const double *v = (dk == D_Q ? rec->dq : rec->dv) + (s * rec->n_samples + i) * (size_t)m;
        for (int a = 0; a < m; ++a, ++c) fprintf(f[2].fp, c + 1 < n_ch ? "%.17g\t" : "%.17g\n", v[a]);
      }
    }
  }
  for (int i = 0; i < 3; ++i) {
    st = mocap__atomic_commit(&f[i], err);
    if (st) goto done;
  }
done:
  for (int i = 0; i < opened && i < 3; ++i) mocap__atomic_abort(&f[i]);
  cJSON_free(json);
  for (int i = 0; i < 3; ++i) mocap__free(path[i]);
  return st;
}
