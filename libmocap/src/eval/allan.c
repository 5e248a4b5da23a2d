/* allan.c: overlapping Allan deviation over log-spaced cluster times and the
 * noise terms read off it (white noise N, bias instability B, rate random
 * walk K). The equations are in allan.h. Touches only its inputs and the
 * result it allocates. */
#include "mocap/allan.h"

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "core/util.h"

/* Passes of the reweighted fit (the first against the measured variances). */
#define MOCAP__ALLAN_FIT_PASSES 4

mocap_allan_options mocap_allan_options_default(void) {
  mocap_allan_options o;
  o.points_per_decade = MOCAP_ALLAN_POINTS_PER_DECADE;
  o.min_clusters = MOCAP_ALLAN_MIN_CLUSTERS;
  o.min_duration_s = MOCAP_ALLAN_MIN_DURATION_S;
  o.fit_min_samples = MOCAP_ALLAN_FIT_MIN_SAMPLES;
  return o;
}

int mocap_allan_options_validate(const mocap_allan_options *opt, mocap_error *err) {
  if (!opt) return mocap_error_set(err, MOCAP_E_INVALID, NULL, 0, "allan: no options");
  if (opt->points_per_decade < 1 || opt->points_per_decade > 1000)
    return mocap_error_set(err, MOCAP_E_INVALID, NULL, 0,
                           "allan: points_per_decade must be in [1, 1000] (got %d)", opt->points_per_decade);
  if (!(opt->min_clusters >= 2.0) || !isfinite(opt->min_clusters))
    return mocap_error_set(err, MOCAP_E_INVALID, NULL, 0, "allan: min_clusters must be >= 2 (got %g)",
                           opt->min_clusters);
  if (!(opt->min_duration_s > 0.0) || !isfinite(opt->min_duration_s))
    return mocap_error_set(err, MOCAP_E_INVALID, NULL, 0, "allan: min_duration_s must be > 0 (got %g)",
                           opt->min_duration_s);
  if (!(opt->fit_min_samples >= 1.0) || !isfinite(opt->fit_min_samples))
    return mocap_error_set(err, MOCAP_E_INVALID, NULL, 0, "allan: fit_min_samples must be >= 1 (got %g)",
                           opt->fit_min_samples);
  return MOCAP_OK;
}

/* The largest cluster size m for n samples. */
static size_t max_cluster(size_t n, const mocap_allan_options *opt) {
  double m = floor((double)n / opt->min_clusters);
  double half = floor(((double)n - 1.0) / 2.0);
  if (m > half) m = half;
  return m < 1.0 ? 0 : (size_t)m;
}

size_t mocap_allan_max_taus(size_t n, const mocap_allan_options *opt) {
  size_t mmax = max_cluster(n, opt);
  if (mmax == 0) return 0;
  /* At most points_per_decade per decade of m, plus the end points. */
  return (size_t)ceil(log10((double)mmax) * opt->points_per_decade) + 2;
}

int mocap_allan_deviation(const double *x, size_t n, size_t stride, double rate_hz,
                          const mocap_allan_options *opt, double *tau, double *adev, size_t *n_tau,
                          mocap_error *err) {
  *n_tau = 0;
  int st = mocap_allan_options_validate(opt, err);
  if (st) return st;
  if (!(rate_hz > 0.0) || !isfinite(rate_hz))
    return mocap_error_set(err, MOCAP_E_INVALID, NULL, 0, "allan: the sampling rate must be > 0 (got %g)", rate_hz);
  if (stride == 0) stride = 1;
  double duration = (double)n / rate_hz;
  if (duration < opt->min_duration_s || max_cluster(n, opt) < 1)
    return mocap_error_set(err, MOCAP_E_INVALID, NULL, 0,
                           "recording too short for an Allan analysis: %.3g s, at least %.3g s needed", duration,
                           opt->min_duration_s);
  /* theta_k = tau0 sum_{i<k} (x_i - mean): removing the mean (it does not
   * change sigma) keeps theta small, so the second differences below lose no
   * digits to a large bias or to gravity. */
  double mean = 0.0;
  for (size_t k = 0; k < n; ++k) {
    double v = x[k * stride];
    if (!isfinite(v)) return mocap_error_set(err, MOCAP_E_INVALID, NULL, 0, "allan: sample %zu is not finite", k);
    mean += v;
  }
  mean /= (double)n;
  double *theta = mocap__malloc((n + 1) * sizeof(double));
  if (!theta) return mocap_error_set(err, MOCAP_E_NOMEM, NULL, 0, "allan: out of memory");
  double tau0 = 1.0 / rate_hz;
  theta[0] = 0.0;
  for (size_t k = 0; k < n; ++k) theta[k + 1] = theta[k] + (x[k * stride] - mean) * tau0;

  size_t mmax = max_cluster(n, opt), cap = mocap_allan_max_taus(n, opt), out = 0;
  size_t last_m = 0;
  for (size_t i = 0; out < cap; ++i) {
    size_t m = (size_t)llround(pow(10.0, (double)i / opt->points_per_decade));
    if (m > mmax) break;
    if (m == last_m) continue; /* log spacing repeats small m */
    last_m = m;
    size_t terms = n + 1 - 2 * m;
    double sum = 0.0;
    for (size_t k = 0; k < terms; ++k) {
      double d = theta[k + 2 * m] - 2.0 * theta[k + m] + theta[k];
      sum += d * d;
    }
    double t = (double)m * tau0;
    tau[out] = t;
    adev[out] = sqrt(sum / (2.0 * t * t * (double)terms));
    ++out;
  }
  mocap__free(theta);
  *n_tau = out;
  return MOCAP_OK;
}

/* Solves the weighted least-squares problem min sum_i w_i (sum_j a_j phi_j(tau_i) / s_i - 1)^2
 * on the subset `mask` of the three terms phi = {1/tau, 1, tau}, the
 * residuals (model - var) / den relative to den (the measured variance, then
 * the model's); returns the residual, or -1 if the subset's system is
 * singular. */
static double fit_subset(const double *tau, const double *var, const double *den, const double *w, size_t n,
                         unsigned mask, double a[3]) {
  int idx[3], k = 0;
  for (int j = 0; j < 3; ++j)
    if (mask & (1u << j)) idx[k++] = j;
  double M[3][4] = {{0}};
  for (size_t i = 0; i < n; ++i) {
    double phi[3] = {1.0 / tau[i], 1.0, tau[i]};
    double row[3];
    for (int r = 0; r < k; ++r) row[r] = phi[idx[r]] / den[i];
    for (int r = 0; r < k; ++r) {
      for (int c = 0; c < k; ++c) M[r][c] += w[i] * row[r] * row[c];
      M[r][3] += w[i] * row[r] * var[i] / den[i];
    }
  }
  /* Gauss-Jordan with partial pivoting on the k x k normal equations, after
   * scaling to a unit diagonal (the columns differ by decades of tau). */
  double scale[3];
  for (int r = 0; r < k; ++r) {
    if (!(M[r][r] > 0.0)) return -1.0;
    scale[r] = 1.0 / sqrt(M[r][r]);
  }
  for (int r = 0; r < k; ++r) {
    for (int c = 0; c < k; ++c) M[r][c] *= scale[r] * scale[c];
    M[r][3] *= scale[r];
  }
  for (int c = 0; c < k; ++c) {
    int p = c;
    for (int r = c + 1; r < k; ++r)
      if (fabs(M[r][c]) > fabs(M[p][c])) p = r;
    if (fabs(M[p][c]) < 1e-12) return -1.0;
    for (int q = 0; q < 4; ++q) {
      double t = M[c][q];
      M[c][q] = M[p][q];
      M[p][q] = t;
    }
    for (int r = 0; r < k; ++r) {
      if (r == c) continue;
      double f = M[r][c] / M[c][c];
      for (int q = c; q < 4; ++q) M[r][q] -= f * M[c][q];
    }
  }
  a[0] = a[1] = a[2] = 0.0;
  for (int r = 0; r < k; ++r) a[idx[r]] = M[r][3] / M[r][r] * scale[r];
  double res = 0.0;
  for (size_t i = 0; i < n; ++i) {
    double model = a[0] / tau[i] + a[1] + a[2] * tau[i];
    double d = (model - var[i]) / den[i];
    res += w[i] * d * d;
  }
  return res;
}

int mocap_allan_fit_curve(const double *tau, const double *adev, size_t n_tau, size_t n_samples,
                          double rate_hz, const mocap_allan_options *opt, mocap_allan_fit *fit,
                          mocap_error *err) {
  memset(fit, 0, sizeof *fit);
  int st = mocap_allan_options_validate(opt, err);
  if (st) return st;
  if (n_tau < 3 || !(rate_hz > 0.0))
    return mocap_error_set(err, MOCAP_E_INVALID, NULL, 0, "allan: a fit needs at least 3 points (got %zu)", n_tau);
  /* Bias instability: the minimum of the whole curve. */
  size_t imin = 0;
  for (size_t i = 0; i < n_tau; ++i) {
    if (!(adev[i] > 0.0) || !isfinite(adev[i]) || !(tau[i] > 0.0))
      return mocap_error_set(err, MOCAP_E_INVALID, NULL, 0, "allan: point %zu of the curve is not positive", i);
    if (adev[i] < adev[imin]) imin = i;
  }
  fit->bias_instability = adev[imin] / MOCAP_ALLAN_BIAS_FACTOR;
  fit->tau_bias = tau[imin];

  double *var = mocap__malloc(4 * n_tau * sizeof(double));
  if (!var) return mocap_error_set(err, MOCAP_E_NOMEM, NULL, 0, "allan: out of memory");
  double *w = var + n_tau, *tt = w + n_tau, *den = tt + n_tau;
  size_t n = 0;
  double tau_lo = opt->fit_min_samples / rate_hz;
  for (size_t i = 0; i < n_tau; ++i) {
    if (tau[i] < tau_lo * (1.0 - 1e-9)) continue;
    tt[n] = tau[i];
    var[n] = adev[i] * adev[i];
    /* About n_samples / m independent clusters stand behind the point; the
     * variance of the estimate falls as their number. */
    w[n] = (double)n_samples / (tau[i] * rate_hz);
    ++n;
  }
  if (n < 3) {
    mocap__free(var);
    return mocap_error_set(err, MOCAP_E_INVALID, NULL, 0,
                           "allan: fewer than 3 cluster times of at least %g samples", opt->fit_min_samples);
  }
  /* Relative residuals against the measured variances favour the points
   * that came out low, and so bias the fit low; a few passes that measure the
   * residuals against the previous fit's model instead remove that
   * (iteratively reweighted least squares). */
  memcpy(den, var, n * sizeof(double));
  double best = -1.0, a_best[3] = {0, 0, 0};
  for (int pass = 0; pass < MOCAP__ALLAN_FIT_PASSES; ++pass) {
    best = -1.0;
    for (unsigned mask = 1; mask < 8; ++mask) {
      double a[3];
      double r = fit_subset(tt, var, den, w, n, mask, a);
      if (r < 0.0 || a[0] < 0.0 || a[1] < 0.0 || a[2] < 0.0) continue;
      if (best < 0.0 || r < best) {
        best = r;
        memcpy(a_best, a, sizeof a);
      }
    }
    if (best < 0.0) break;
    for (size_t i = 0; i < n; ++i) {
      double model = a_best[0] / tt[i] + a_best[1] + a_best[2] * tt[i];
      den[i] = model > 0.0 ? model : var[i];
    }
  }
  mocap__free(var);
  if (best < 0.0) return mocap_error_set(err, MOCAP_E_INTERNAL, NULL, 0, "allan: the noise fit failed");
  /* sigma^2 = N^2 / tau: N = sigma(1 s). sigma^2 = K^2 tau / 3: K = sigma(3 s). */
  fit->white = sqrt(a_best[0] / MOCAP_ALLAN_TAU_WHITE);
  /* At tau = 3 s the +1/2 line is K sqrt(3 / 3) = K. */
  fit->rate_rw = sqrt(a_best[2] * MOCAP_ALLAN_TAU_RRW);
  return MOCAP_OK;
}

void mocap_allan_destroy(mocap_allan_result **res) {
  if (!res || !*res) return;
  mocap_allan_result *r = *res;
  mocap__free_strings(r->sensor_names, r->n_sensors);
  mocap__free(r->tau);
  mocap__free(r->gyr_adev);
  mocap__free(r->acc_adev);
  mocap__free(r->gyr_fit);
  mocap__free(r->acc_fit);
  mocap__free(r);
  *res = NULL;
}

int mocap_allan_recording(const mocap_recording *rec, const char *sensor, const mocap_allan_options *opt,
                          mocap_allan_result **out, mocap_error *err) {
  *out = NULL;
  int st = mocap_allan_options_validate(opt, err);
  if (st) return st;
  const char *file = rec->path;
  size_t first = 0, count = rec->n_sensors;
  if (sensor) {
    count = 0;
    for (size_t s = 0; s < rec->n_sensors; ++s)
      if (!strcmp(rec->sensor_names[s], sensor)) {
        first = s;
        count = 1;
      }
    if (!count) return mocap_error_set(err, MOCAP_E_INVALID, file, 0, "sensor '%s' is not in the recording", sensor);
  }
  if (count == 0) return mocap_error_set(err, MOCAP_E_INVALID, file, 0, "the recording has no sensors");
  if (!(rec->rate_hz > 0.0) || !isfinite(rec->rate_hz))
    return mocap_error_set(err, MOCAP_E_INVALID, file, 0, "SamplingFrequency must be > 0 (got %g)", rec->rate_hz);
  double duration = (double)rec->n_samples / rec->rate_hz;
  if (duration < opt->min_duration_s)
    return mocap_error_set(err, MOCAP_E_INVALID, file, 0,
                           "recording too short for an Allan analysis: %.3g s, at least %.3g s needed", duration,
                           opt->min_duration_s);
  size_t cap = mocap_allan_max_taus(rec->n_samples, opt);
  mocap_allan_result *r = mocap__calloc(1, sizeof *r);
  if (!r) return mocap_error_set(err, MOCAP_E_NOMEM, NULL, 0, "allan: out of memory");
  r->n_sensors = count;
  r->n_samples = rec->n_samples;
  r->rate_hz = rec->rate_hz;
  r->sensor_names = mocap__copy_strings((const char *const *)rec->sensor_names + first, count);
  r->tau = mocap__calloc(cap + 1, sizeof(double));
  r->gyr_adev = mocap__calloc(count * 3 * cap + 1, sizeof(double));
  r->acc_adev = mocap__calloc(count * 3 * cap + 1, sizeof(double));
  r->gyr_fit = mocap__calloc(count * 3, sizeof(mocap_allan_fit));
  r->acc_fit = mocap__calloc(count * 3, sizeof(mocap_allan_fit));
  if (!r->sensor_names || !r->tau || !r->gyr_adev || !r->acc_adev || !r->gyr_fit || !r->acc_fit) {
    mocap_allan_destroy(&r);
    return mocap_error_set(err, MOCAP_E_NOMEM, NULL, 0, "allan: out of memory");
  }
  /* Every curve has the same cluster times: compute into a stride of cap,
   * then pack to n_tau. */
  double *tau = mocap__malloc((cap + 1) * sizeof(double));
  if (!tau) {
    mocap_allan_destroy(&r);
    return mocap_error_set(err, MOCAP_E_NOMEM, NULL, 0, "allan: out of memory");
  }
  size_t n_tau = 0;
  double gsum = 0.0, asum = 0.0;
  for (size_t s = 0; s < count && st == MOCAP_OK; ++s) {
    size_t si = first + s;
    for (int a = 0; a < 3 && st == MOCAP_OK; ++a) {
      for (int kind = 0; kind < 2 && st == MOCAP_OK; ++kind) {
        const double *x = kind == 0 ? MOCAP_REC_GYR(rec, si, 0) + a : MOCAP_REC_ACC(rec, si, 0) + a;
        double *dst = (kind == 0 ? r->gyr_adev : r->acc_adev) + (s * 3 + (size_t)a) * cap;
        mocap_allan_fit *fit = (kind == 0 ? r->gyr_fit : r->acc_fit) + s * 3 + (size_t)a;
        st = mocap_allan_deviation(x, rec->n_samples, 3, rec->rate_hz, opt, tau, dst, &n_tau, err);
        if (st == MOCAP_OK)
          st = mocap_allan_fit_curve(tau, dst, n_tau, rec->n_samples, rec->rate_hz, opt, fit, err);
        if (st != MOCAP_OK) {
          char msg[MOCAP_ERROR_MAX];
          snprintf(msg, sizeof msg, "%s", err ? err->msg : "");
          st = mocap_error_set(err, st, file, 0, "%s %s axis %c: %s", r->sensor_names[s],
                               kind == 0 ? "gyroscope" : "accelerometer", "xyz"[a], msg);
        } else {
          *(kind == 0 ? &gsum : &asum) += fit->white;
        }
      }
    }
  }
  if (st == MOCAP_OK) {
    r->n_tau = n_tau;
    memcpy(r->tau, tau, n_tau * sizeof(double));
    /* Pack [curve][cap] to [curve][n_tau] in place (n_tau <= cap, forward). */
    for (size_t c = 0; c < count * 3; ++c) {
      memmove(r->gyr_adev + c * n_tau, r->gyr_adev + c * cap, n_tau * sizeof(double));
      memmove(r->acc_adev + c * n_tau, r->acc_adev + c * cap, n_tau * sizeof(double));
    }
    r->gyro_density = gsum / (double)(count * 3);
    r->acc_density = asum / (double)(count * 3);
    *out = r;
  } else {
    mocap_allan_destroy(&r);
  }
  mocap__free(tau);
  return st;
}
