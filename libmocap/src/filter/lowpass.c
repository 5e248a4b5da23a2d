/* lowpass.c: the 2nd-order Butterworth low-pass of lowpass.h, by the
 * bilinear transform with the cut-off pre-warped. */
#include "filter/lowpass.h"

#include <math.h>
#include <string.h>

static const double PI = 3.14159265358979323846;

void mocap__lowpass_init(mocap__lowpass *lp, int ch, double tau, double ts) {
  memset(lp, 0, sizeof *lp);
  lp->ch = ch < 1 ? 1 : ch > MOCAP__LOWPASS_MAX_CH ? MOCAP__LOWPASS_MAX_CH : ch;
  const double fc = sqrt(2.0) / (2.0 * PI * tau);
  const double K = tan(PI * fc * ts), r2 = sqrt(2.0);
  const double norm = 1.0 / (1.0 + r2 * K + K * K);
  lp->b0 = K * K * norm;
  lp->b1 = 2.0 * lp->b0;
  lp->b2 = lp->b0;
  lp->a1 = 2.0 * (K * K - 1.0) * norm;
  lp->a2 = (1.0 - r2 * K + K * K) * norm;
  lp->n_warm = (size_t)floor(tau / ts + 0.5);
  if (lp->n_warm < 1) lp->n_warm = 1;
}

void mocap__lowpass_reset(mocap__lowpass *lp) {
  memset(lp->s, 0, sizeof lp->s);
  memset(lp->sum, 0, sizeof lp->sum);
  lp->n = 0;
}

void mocap__lowpass_step(mocap__lowpass *lp, const double *x, double *y) {
  if (lp->n < lp->n_warm) {
    ++lp->n;
    for (int c = 0; c < lp->ch; ++c) {
      lp->sum[c] += x[c];
      y[c] = lp->sum[c] / (double)lp->n;
    }
    if (lp->n == lp->n_warm) /* the steady state of a constant input at the mean */
      for (int c = 0; c < lp->ch; ++c) {
        lp->s[c][1] = (lp->b2 - lp->a2) * y[c];
        lp->s[c][0] = (lp->b1 - lp->a1) * y[c] + lp->s[c][1];
      }
    return;
  }
  for (int c = 0; c < lp->ch; ++c) {
    const double xi = x[c], yi = lp->b0 * xi + lp->s[c][0];
    lp->s[c][0] = lp->b1 * xi - lp->a1 * yi + lp->s[c][1];
    lp->s[c][1] = lp->b2 * xi - lp->a2 * yi;
    y[c] = yi;
  }
}

void mocap__lowpass_filtfilt(double *x, size_t n, int ch, double tau, double ts) {
  mocap__lowpass lp;
  mocap__lowpass_init(&lp, ch, tau, ts);
  for (size_t k = 0; k < n; ++k) mocap__lowpass_step(&lp, x + k * (size_t)ch, x + k * (size_t)ch);
  mocap__lowpass_reset(&lp);
  for (size_t k = n; k-- > 0;) mocap__lowpass_step(&lp, x + k * (size_t)ch, x + k * (size_t)ch);
}
