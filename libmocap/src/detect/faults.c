/* faults.c: stretches where a sensor's accelerometer or gyroscope output is
 * stuck (the three axes repeat exactly) or saturated (an axis sits at its
 * extreme value, beyond what any IMU clips below, for two or more consecutive
 * samples), detect.h. Real outputs carry noise, so neither happens in data
 * that are fine. */
#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "detect/detect_internal.h"

static int push(mocap_fault **v, size_t *n, size_t b, size_t e, mocap_fault_kind kind, mocap_fault_channel ch,
                double value) {
  /* Capacity doubles at powers of two. */
  if ((*n & (*n - 1)) == 0) {
    size_t cap = *n ? 2 * *n : 1;
    mocap_fault *nv = realloc(*v, cap * sizeof *nv);
    if (!nv) return MOCAP_E_NOMEM;
    *v = nv;
  }
  mocap_fault f = {{b, e}, kind, ch, value};
  (*v)[(*n)++] = f;
  return MOCAP_OK;
}

static int channel_faults(const double *x, size_t n, double sat, size_t min_const, mocap_fault_channel ch,
                          mocap_fault **v, size_t *nf) {
  /* Constant: runs of exactly repeated 3-vectors. */
  for (size_t k = 0; k < n;) {
    size_t b = k++;
    while (k < n && memcmp(x + 3 * k, x + 3 * b, 3 * sizeof *x) == 0) ++k;
    if (k - b >= min_const && push(v, nf, b, k, MOCAP_FAULT_CONSTANT, ch, x[3 * b])) return MOCAP_E_NOMEM;
  }
  /* Saturated: per axis, at the recording's extreme, when that is beyond sat. */
  for (int a = 0; a < 3; ++a) {
    double hi = -INFINITY, lo = INFINITY;
    for (size_t k = 0; k < n; ++k) {
      hi = fmax(hi, x[3 * k + a]);
      lo = fmin(lo, x[3 * k + a]);
    }
    const double rail[2] = {hi, lo};
    for (int r = 0; r < 2; ++r) {
      if (!(fabs(rail[r]) >= sat) || !isfinite(rail[r])) continue;
      for (size_t k = 0; k < n;) {
        if (x[3 * k + a] != rail[r]) {
          ++k;
          continue;
        }
        size_t b = k;
        while (k < n && x[3 * k + a] == rail[r]) ++k;
        if (k - b >= 2 && push(v, nf, b, k, MOCAP_FAULT_SATURATED, ch, rail[r])) return MOCAP_E_NOMEM;
      }
    }
  }
  return MOCAP_OK;
}

static int by_begin(const void *a, const void *b) {
  const mocap_fault *x = a, *y = b;
  return x->range.begin < y->range.begin ? -1 : x->range.begin > y->range.begin;
}

int mocap__detect_faults(const mocap_recording *rec, size_t s, const mocap_detect_options *o, mocap_fault **v,
                         size_t *n) {
  const size_t min_const = mocap__detect_samples(o->fault_min_s, rec->rate_hz, 3);
  const size_t ns = rec->n_samples;
  if (channel_faults(MOCAP_REC_ACC(rec, s, 0), ns, MOCAP_DETECT_SAT_ACC, min_const, MOCAP_FAULT_ACC, v, n) ||
      channel_faults(MOCAP_REC_GYR(rec, s, 0), ns, MOCAP_DETECT_SAT_GYR, min_const, MOCAP_FAULT_GYR, v, n))
    return MOCAP_E_NOMEM;
  if (*n > 1) qsort(*v, *n, sizeof **v, by_begin);
  return MOCAP_OK;
}
