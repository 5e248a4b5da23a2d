/* noise.c: noise and tuning parameters of the estimator: defaults, JSON
 * files (`mocap solve --noise FILE`), validation. */
#include <cjson/cJSON.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "core/util.h"
#include "io/atomic.h"
#include "io/json.h"
#include "io/reader.h"
#include "mocap/estimator.h"
#include "mocap/quat.h"

mocap_noise mocap_noise_default(void) {
  mocap_noise n;
  /* Sensor terms: Xsens MTw data sheet (gyroscope noise density
   * 0.01 deg/s/sqrt(Hz), accelerometer 200 ug/sqrt(Hz)), the values the
   * simulator's MTW model uses. */
  n.gyro_density = 0.01 * MOCAP_DEG2RAD;
  n.acc_density = 200e-6 * 9.81;
  /* Model noise on top of the white sensor noise: the unmodelled
   * accelerometer bias (~0.02 m/s^2 over T = 1/30 s gives ~7e-4 m/s) and
   * vibration. Tuning values. */
  n.dyn_q = 0.01 * MOCAP_DEG2RAD;
  n.dyn_v = 2e-3;
  n.dyn_p = 1e-4;
  /* Soft tissue: the paper models the sensor moving a little on the bone;
   * MTW wobble is ~1 deg and a few mm. Tuning values (the paper found the
   * solution insensitive to them). */
  n.placement_pos = 0.01;
  n.placement_ori = 2.0 * MOCAP_DEG2RAD;
  n.hinge = 0.02;
  /* First orientation: inclination from gravity is good to a fraction of a
   * degree; heading from the magnetometer only to several degrees. */
  n.init_inclination = 1.0 * MOCAP_DEG2RAD;
  n.init_heading = 10.0 * MOCAP_DEG2RAD;
  n.init_pos = 0.01;
  /* Zero velocity where a sensor is detected still (and the root's first
   * velocity when the recording starts still): a quiet stance sways by
   * centimetres per second. A constant velocity of the whole body is
   * otherwise unobservable (a Galilean boost), and the KKT system singular
   * in it; a recording that starts moving gets the wide init_vel_moving, the
   * pace of a person, as that gauge instead. */
  n.init_vel = 0.05;
  n.init_vel_moving = 2.0;
  /* The rate of a still sensor as a random walk between steps (tuning): the
   * zero-rate priors that carry the bias over a still phase. Quiet standing
   * sways by 1-2 deg/s back and forth, which averages out over a phase; the
   * bias the phases measure is what ends the heading drift of a long
   * recording (0.5 deg/s: a 5-minute walk took 36 iterations, 0.2 deg/s 17). */
  n.still_rate = 0.2 * MOCAP_DEG2RAD;
  /* A flat foot in stance rolls slowly about its contact: a sensor on the
   * instep moves at centimetres per second (tuning). */
  n.stance_vel = 0.1;
  /* Self-calibration priors when the body file gives none: a template's
   * mountings, or a calibration without its uncertainty. */
  n.calib_ori = 10.0 * MOCAP_DEG2RAD;
  n.calib_offset = 0.05;
  /* Magnetometer direction (unit vector) with a Cauchy loss: ~6 deg. */
  n.mag = 0.1;
  /* MTw gyroscope bias stability: in-run bias ~0.2 deg/s; the prior is wide. */
  n.gyro_bias = 1.0 * MOCAP_DEG2RAD;
  /* Mean acceleration (section 4.2): our formulation, docs/model.md. */
  n.mean_acc = 0.3;
  n.mean_acc_dyn = 0.05;
  n.mean_acc_tau = 2.0;
  n.rel_ori = 20.0 * MOCAP_DEG2RAD;
  /* 0: the hinge's axial component weighs as the rest (the isotropic eq. 5;
   * docs/model.md, "The hinge prior"). */
  n.hinge_axial = 0.0;
  return n;
}

#define NOISE_POSITIVE(X) \
  X(gyro_density)        \
  X(acc_density)         \
  X(dyn_q)               \
  X(dyn_v)               \
  X(dyn_p)               \
  X(placement_pos)       \
  X(placement_ori)       \
  X(hinge)               \
  X(init_inclination)    \
  X(init_heading)        \
  X(init_pos)            \
  X(init_vel)            \
  X(gyro_bias)           \
  X(init_vel_moving)     \
  X(still_rate)          \
  X(stance_vel)          \
  X(calib_ori)           \
  X(calib_offset)        \
  X(mag)                 \
  X(mean_acc)            \
  X(mean_acc_dyn)        \
  X(mean_acc_tau)        \
  X(rel_ori)
/* The fields that may be 0: hinge_axial ("as hinge"). */
#define NOISE_NONNEGATIVE(X) X(hinge_axial)
#define NOISE_FIELDS(X) NOISE_POSITIVE(X) NOISE_NONNEGATIVE(X)

int mocap_noise_validate(const mocap_noise *n, mocap_error *err) {
#define CHECK(f)                                                                                  \
  if (!(n->f > 0) || !isfinite(n->f))                                                             \
    return mocap_error_set(err, MOCAP_E_INVALID, NULL, 0, "noise: %s must be a positive number (got %g)", #f, \
                           n->f);
#define CHECK0(f)                                                                                 \
  if (!(n->f >= 0) || !isfinite(n->f))                                                            \
    return mocap_error_set(err, MOCAP_E_INVALID, NULL, 0, "noise: %s must be a non-negative number (got %g)", \
                           #f, n->f);
  NOISE_POSITIVE(CHECK)
  NOISE_NONNEGATIVE(CHECK0)
#undef CHECK0
#undef CHECK
  return MOCAP_OK;
}

/* Largest noise file read, bytes (it holds a few numbers). */
#define NOISE_MAX_BYTES ((size_t)1 << 20)

int mocap_noise_load(const char *path, mocap_noise *out, mocap_error *err) {
  /* Read in chunks, never trusting the file's size (a folder or a pipe has
   * none that means anything). */
  char *text = NULL;
  int st = mocap__read_file(path, "cannot read", NOISE_MAX_BYTES, 1, &text, NULL, err);
  if (st) return st;
  const char *ep = NULL;
  int oom = 0;
  cJSON *root = mocap__json_parse(text, &ep, 0, &oom);
  if (!root) {
    long line = 1;
    for (const char *c = text; ep && c < ep && *c; ++c) line += *c == '\n';
    mocap__free(text);
    if (oom) return mocap_error_set(err, MOCAP_E_NOMEM, path, 0, "out of memory");
    return mocap_error_set(err, MOCAP_E_PARSE, path, line, "JSON syntax error");
  }
  mocap__free(text);
  mocap_noise n = mocap_noise_default();
  if (!cJSON_IsObject(root)) {
    st = mocap_error_set(err, MOCAP_E_PARSE, path, 0, "expected a JSON object of noise parameters");
    goto done;
  }
  for (cJSON *it = root->child; it; it = it->next) {
    int known = 0;
#define FIELD(fname)                                                                                     \
  if (!known && strcmp(it->string, #fname) == 0) {                                                       \
    known = 1;                                                                                           \
    if (!cJSON_IsNumber(it)) {                                                                           \
      st = mocap_error_set(err, MOCAP_E_PARSE, path, 0, "%s: expected a number", it->string);            \
      goto done;                                                                                         \
    }                                                                                                    \
    n.fname = it->valuedouble;                                                                           \
  }
    NOISE_FIELDS(FIELD)
#undef FIELD
    /* Comments and provenance may ride along. */
    if (!known && (it->string[0] == '_' || !strcmp(it->string, "source") || !strcmp(it->string, "comment")))
      known = 1;
    if (!known) {
      st = mocap_error_set(err, MOCAP_E_PARSE, path, 0, "%s: unknown noise parameter", it->string);
      goto done;
    }
  }
  if (mocap_noise_validate(&n, err) != MOCAP_OK) {
    char msg[MOCAP_ERROR_MAX];
    snprintf(msg, sizeof msg, "%s", err ? err->msg : "");
    st = mocap_error_set(err, MOCAP_E_INVALID, path, 0, "%s", msg);
    goto done;
  }
  *out = n;
done:
  cJSON_Delete(root);
  return st;
}

int mocap_noise_save(const mocap_noise *n, const char *path, mocap_error *err) {
  mocap__atomic_file f;
  int st = mocap__atomic_open(&f, path, err);
  if (st) return st;
  fprintf(f.fp, "{\n");
  int first = 1;
#define OUT(fname)                                                   \
  fprintf(f.fp, "%s  \"%s\": %.17g", first ? "" : ",\n", #fname, n->fname); \
  first = 0;
  NOISE_FIELDS(OUT)
#undef OUT
  fprintf(f.fp, "\n}\n");
  return mocap__atomic_commit(&f, err);
}
