/* device.h (internal): what an IMU's firmware does with its samples
 * (device.c): strapdown integration into increments over an output period,
 * and faults. */
#ifndef MOCAP__DEVICE_H
#define MOCAP__DEVICE_H

#include "mocap/sim.h"

/* A running strapdown integral from the start of an output period: q =
 * q^{S_0 S_t}, v = int R^{S_0 S} f dt (specific force, in S_0). */
typedef struct mocap__sdi {
  double q[4], v[3];
} mocap__sdi;

void mocap__sdi_reset(mocap__sdi *s);
/* One internal step of length h between samples (w0, f0) and (w1, f1),
 * taken as linear in between (second-order coning and sculling terms). */
void mocap__sdi_step(mocap__sdi *s, const double w0[3], const double f0[3], const double w1[3],
                     const double f1[3], double h);

/* Rails of a SATURATE fault: each axis becomes +-range with the sign of v. */
void mocap__fault_rails(double v[3], double range);

#endif
