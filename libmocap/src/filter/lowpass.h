/* lowpass.h (internal): the 2nd-order Butterworth low-pass of the
 * orientation filter, for up to MOCAP__LOWPASS_MAX_CH channels, with a
 * warm-up: over its first tau seconds the output is the running mean of the
 * input so far, and then the filter starts in the steady state of that mean,
 * so a filter started on a constant (or still) signal has no transient. */
#ifndef MOCAP__FILTER_LOWPASS_H
#define MOCAP__FILTER_LOWPASS_H

#include <stddef.h>

#define MOCAP__LOWPASS_MAX_CH 9

typedef struct mocap__lowpass {
  int ch;
  double b0, b1, b2, a1, a2;                 /* y = (b0 + b1 z^-1 + b2 z^-2) / (1 + a1 z^-1 + a2 z^-2) x */
  double s[MOCAP__LOWPASS_MAX_CH][2];        /* direct form II transposed */
  double sum[MOCAP__LOWPASS_MAX_CH];         /* warm-up sums */
  size_t n, n_warm;                          /* samples seen; warm-up length */
} mocap__lowpass;

/* Cut-off f_c = sqrt(2) / (2 pi tau) (docs/filter.md), sample interval ts. */
void mocap__lowpass_init(mocap__lowpass *lp, int ch, double tau, double ts);
void mocap__lowpass_reset(mocap__lowpass *lp);
/* One sample: x[ch] in, y[ch] out (x == y allowed). */
void mocap__lowpass_step(mocap__lowpass *lp, const double *x, double *y);
/* Zero-phase filtering of n samples of ch channels ([n][ch], in place):
 * forward, then backward over the result, each with its warm-up. */
void mocap__lowpass_filtfilt(double *x, size_t n, int ch, double tau, double ts);

#endif
