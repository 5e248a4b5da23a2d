/* detect.c: the detect module's options, result and driver (detect.h); the
 * detectors are still.c, stance.c and faults.c. Reads the recording and the
 * body, touches nothing else. */
#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "core/util.h"
#include "detect/detect_internal.h"
#include "mocap/vec3.h"

mocap_detect_options mocap_detect_options_default(void) {
  mocap_detect_options o;
  o.still_window_s = MOCAP_DETECT_DEFAULT_STILL_WINDOW_S;
  o.still_gyro_max = MOCAP_DETECT_DEFAULT_STILL_GYRO_MAX;
  o.still_gyro_dev = MOCAP_DETECT_DEFAULT_STILL_GYRO_DEV;
  o.still_acc_dev = MOCAP_DETECT_DEFAULT_STILL_ACC_DEV;
  o.still_min_s = MOCAP_DETECT_DEFAULT_STILL_MIN_S;
  o.still_margin_s = MOCAP_DETECT_DEFAULT_STILL_MARGIN_S;
  o.stance_window_s = MOCAP_DETECT_DEFAULT_STANCE_WINDOW_S;
  o.stance_gyro_max = MOCAP_DETECT_DEFAULT_STANCE_GYRO_MAX;
  o.stance_acc_dev = MOCAP_DETECT_DEFAULT_STANCE_ACC_DEV;
  o.stance_min_s = MOCAP_DETECT_DEFAULT_STANCE_MIN_S;
  o.fault_min_s = MOCAP_DETECT_DEFAULT_FAULT_MIN_S;
  return o;
}

int mocap_detect_options_validate(const mocap_detect_options *o, mocap_error *err) {
  if (!o) return mocap_error_set(err, MOCAP_E_INVALID, NULL, 0, "detect options: NULL");
  const struct {
    const char *name;
    double v;
  } pos[] = {{"still_window_s", o->still_window_s},   {"still_gyro_max", o->still_gyro_max},
             {"still_gyro_dev", o->still_gyro_dev},
             {"still_acc_dev", o->still_acc_dev},     {"still_min_s", o->still_min_s},
             {"stance_window_s", o->stance_window_s}, {"stance_gyro_max", o->stance_gyro_max},
             {"stance_acc_dev", o->stance_acc_dev},   {"stance_min_s", o->stance_min_s},
             {"fault_min_s", o->fault_min_s}};
  if (!(o->still_margin_s >= 0) || !isfinite(o->still_margin_s))
    return mocap_error_set(err, MOCAP_E_INVALID, NULL, 0, "detect options: still_margin_s must be >= 0 (got %g)",
                           o->still_margin_s);
  for (size_t i = 0; i < sizeof pos / sizeof pos[0]; ++i)
    if (!(pos[i].v > 0) || !isfinite(pos[i].v))
      return mocap_error_set(err, MOCAP_E_INVALID, NULL, 0, "detect options: %s must be a positive number (got %g)",
                             pos[i].name, pos[i].v);
  return MOCAP_OK;
}

size_t mocap__detect_samples(double seconds, double rate_hz, size_t min) {
  double n = ceil(seconds * rate_hz - 1e-9);
  size_t k = n > 0 && n < 1e15 ? (size_t)n : 0;
  return k < min ? min : k;
}

int mocap__detect_runs(const unsigned char *mask, size_t n, size_t min_len, mocap_intervals *out) {
  size_t cap = out->n;
  for (size_t k = 0; k < n;) {
    if (!mask[k]) {
      ++k;
      continue;
    }
    size_t b = k;
    while (k < n && mask[k]) ++k;
    if (k - b < min_len) continue;
    if (out->n == cap) {
      cap = cap ? 2 * cap : 8;
      mocap_interval *nv = realloc(out->v, cap * sizeof *nv);
      if (!nv) return MOCAP_E_NOMEM;
      out->v = nv;
    }
    out->v[out->n].begin = b;
    out->v[out->n].end = k;
    out->n++;
  }
  return MOCAP_OK;
}

int mocap_detect_in(const mocap_intervals *iv, size_t k) {
  if (!iv) return 0;
  /* Intervals are sorted and disjoint: binary search. */
  size_t lo = 0, hi = iv->n;
  while (lo < hi) {
    size_t mid = lo + (hi - lo) / 2;
    if (iv->v[mid].end <= k)
      lo = mid + 1;
    else
      hi = mid;
  }
  return lo < iv->n && iv->v[lo].begin <= k;
}

int mocap_detect_is_still(const mocap_detection *d, size_t s, size_t k) {
  return d && s < d->n_sensors && mocap_detect_in(&d->still[s], k);
}

size_t mocap_detect_covered(const mocap_intervals *iv) {
  size_t n = 0;
  for (size_t i = 0; iv && i < iv->n; ++i) n += iv->v[i].end - iv->v[i].begin;
  return n;
}

const char *mocap_fault_kind_name(mocap_fault_kind k) { return k == MOCAP_FAULT_SATURATED ? "saturated" : "constant"; }
const char *mocap_fault_channel_name(mocap_fault_channel c) { return c == MOCAP_FAULT_GYR ? "gyroscope" : "accelerometer"; }

void mocap_detect_destroy(mocap_detection **dp) {
  if (!dp || !*dp) return;
  mocap_detection *d = *dp;
  for (size_t s = 0; s < d->n_sensors; ++s) {
    if (d->still) free(d->still[s].v);
    if (d->stance) free(d->stance[s].v);
    if (d->faults) free(d->faults[s]);
  }
  free(d->still);
  free(d->stance);
  free(d->body_still.v);
  free(d->ground_contact);
  free(d->n_faults);
  free(d->faults);
  free(d);
  *dp = NULL;
}

/* Shrinks every run of mask by m samples at each end that is not an end of
 * the recording: the first and last still windows of a phase also hold the
 * start of the motion around it, which is too slow to fail the still test
 * yet fast enough to contradict a zero-rate prior. */
static void erode(unsigned char *mask, size_t n, size_t m) {
  for (size_t k = 0; k < n && m > 0;) {
    if (!mask[k]) {
      ++k;
      continue;
    }
    size_t b = k;
    while (k < n && mask[k]) ++k;
    const size_t lo = b > 0 ? b + m : b, hi = k < n ? (k > m ? k - m : 0) : k;
    for (size_t i = b; i < k; ++i) mask[i] = i >= lo && i < hi;
  }
}

/* Gravity as this recording's accelerometers measure it: the median of the
 * mean |f| over every sensor's still phases (scale errors of a few per cent
 * are common), MOCAP_DETECT_GRAVITY without a still phase. */
static double still_gravity(const mocap_recording *rec, const mocap_detection *d) {
  size_t n = 0;
  for (size_t s = 0; s < d->n_sensors; ++s) n += d->still[s].n;
  if (n == 0) return MOCAP_DETECT_GRAVITY;
  double *g = malloc(n * sizeof *g);
  if (!g) return MOCAP_DETECT_GRAVITY;
  size_t m = 0;
  for (size_t s = 0; s < d->n_sensors; ++s)
    for (size_t i = 0; i < d->still[s].n; ++i) {
      double f[3] = {0, 0, 0};
      const mocap_interval *iv = &d->still[s].v[i];
      for (size_t k = iv->begin; k < iv->end; ++k) mocap_vec3_add(f, MOCAP_REC_ACC(rec, s, k), f);
      g[m++] = mocap_vec3_norm(f) / (double)(iv->end - iv->begin);
    }
  /* insertion sort: a handful of phases */
  for (size_t i = 1; i < m; ++i)
    for (size_t j = i; j > 0 && g[j - 1] > g[j]; --j) {
      double t = g[j];
      g[j] = g[j - 1];
      g[j - 1] = t;
    }
  double med = m % 2 ? g[m / 2] : 0.5 * (g[m / 2 - 1] + g[m / 2]);
  free(g);
  return med;
}

int mocap_detect_run(const mocap_recording *rec, const mocap_body *body, const mocap_detect_options *opt_in,
                     mocap_detection **out, mocap_error *err) {
  if (!out || !rec) return mocap_error_set(err, MOCAP_E_INVALID, NULL, 0, "detect: NULL argument");
  *out = NULL;
  mocap_detect_options opt = opt_in ? *opt_in : mocap_detect_options_default();
  int st = mocap_detect_options_validate(&opt, err);
  if (st) return st;
  if (body && body->n_sensors != rec->n_sensors)
    return mocap_error_set(err, MOCAP_E_INVALID, rec->path, 0, "detect: the recording has %zu sensors, the body %zu",
                           rec->n_sensors, body->n_sensors);
  size_t ns = rec->n_sensors, n = rec->n_samples;
  mocap_detection *d = calloc(1, sizeof *d);
  unsigned char *mask = malloc(n + 1), *all = malloc(n + 1);
  char *seg = body ? calloc(body->n_segments + 1, 1) : NULL;
  if (!d || !mask || !all || (body && !seg)) goto nomem;
  d->n_sensors = ns;
  d->n_samples = n;
  d->rate_hz = rec->rate_hz;
  d->still = calloc(ns + 1, sizeof *d->still);
  d->stance = calloc(ns + 1, sizeof *d->stance);
  d->ground_contact = calloc(ns + 1, 1);
  d->n_faults = calloc(ns + 1, sizeof *d->n_faults);
  d->faults = calloc(ns + 1, sizeof *d->faults);
  if (!d->still || !d->stance || !d->ground_contact || !d->n_faults || !d->faults) goto nomem;
  memset(all, 1, n + 1);
  const size_t still_min = mocap__detect_samples(opt.still_min_s, rec->rate_hz, 2);
  const size_t margin = (size_t)floor(opt.still_margin_s * rec->rate_hz + 0.5);
  for (size_t s = 0; s < ns; ++s) {
    mocap__detect_still_mask(rec, s, &opt, mask);
    erode(mask, n, margin);
    for (size_t k = 0; k < n; ++k) all[k] &= mask[k];
    if (mocap__detect_runs(mask, n, still_min, &d->still[s])) goto nomem;
    if (mocap__detect_faults(rec, s, &opt, &d->faults[s], &d->n_faults[s])) goto nomem;
  }
  if (mocap__detect_runs(all, n, still_min, &d->body_still)) goto nomem;
  d->gravity = still_gravity(rec, d);
  if (body && mocap__detect_ground_segments(body, seg)) {
    const size_t stance_min = mocap__detect_samples(opt.stance_min_s, rec->rate_hz, 2);
    for (size_t s = 0; s < ns; ++s) {
      if (!seg[body->sensors[s].segment]) continue;
      d->ground_contact[s] = 1;
      mocap__detect_stance_mask(rec, s, &opt, d->gravity, mask);
      /* A still foot is a standing foot. */
      for (size_t i = 0; i < d->still[s].n; ++i)
        memset(mask + d->still[s].v[i].begin, 1, d->still[s].v[i].end - d->still[s].v[i].begin);
      if (mocap__detect_runs(mask, n, stance_min, &d->stance[s])) goto nomem;
    }
  }
  free(mask);
  free(all);
  free(seg);
  *out = d;
  return MOCAP_OK;
nomem:
  free(mask);
  free(all);
  free(seg);
  mocap_detect_destroy(&d);
  return mocap_error_set(err, MOCAP_E_NOMEM, NULL, 0, "detect: out of memory");
}
