/* filter_internal.h (internal): the pieces of the online filter that the
 * offline smoother shares (orientation_filter.c). */
#ifndef MOCAP__FILTER_INTERNAL_H
#define MOCAP__FILTER_INTERNAL_H

#include <stddef.h>

#include "mocap/filter.h"

/* Below this |horizontal part| the sensor's x axis is taken as vertical and
 * its y axis defines the heading instead. */
#define MOCAP__FILTER_TRIAD_MIN 1e-6
/* Below this (1 + u_z) / 2 the estimated up points down: turn by pi about x. */
#define MOCAP__FILTER_FLIP_MIN 1e-12

/* q^{EI} at the first sample (I = S): E's z along acc, E's x the horizontal
 * part of the sensor's x axis. */
void mocap__filter_initial_heading(const double acc[3], double q_ei[4]);
/* The smallest rotation (about a horizontal axis) taking the unit u to e_z. */
void mocap__filter_tilt_to_vertical(const double u[3], double c[4]);
/* Caps every variance of the 3x3 P at var_max, keeping P PSD. */
void mocap__filter_cap_covariance(double P[9], double var_max);
/* Fills err for a non-finite sample or a zero specific force (sample k). */
int mocap__filter_check_sample(const double *gyr, const double *acc, size_t k, mocap_error *err);
/* Runs f (reset first) over n samples, forward or backward in time (then
 * with the rates negated, and the bias written back with its sign for
 * forward time); fills any of quat [n][4], bias [n][3], cov [n][9], rest [n]
 * that is not NULL. */
int mocap__filter_pass(mocap_filter *f, size_t n, const double *gyr, const double *acc, int reverse, double *quat,
                       double *bias, double *cov, unsigned char *rest, mocap_error *err);

#endif
