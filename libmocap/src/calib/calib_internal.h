/* calib_internal.h (internal): the functional fits of the calib module
 * (Seel, Raisch & Schauer 2014) on samples gathered by calib.c. */
#ifndef MOCAP__CALIB_INTERNAL_H
#define MOCAP__CALIB_INTERNAL_H

#include <stddef.h>

#include "mocap/calib.h"

/* The samples of one joint: two sensors, one on each side, in their own
 * frames. Arrays are [n][3]: g angular rate (rad/s), dg its time derivative
 * (rad/s^2), a specific force (m/s^2). */
typedef struct mocap__calib_pair {
  size_t n;
  const double *g1, *dg1, *a1;
  const double *g2, *dg2, *a2;
} mocap__calib_pair;

/* Joint axis estimation (Seel et al. 2014, eq. 1): minimises
 *   sum_k (|g1_k x j1| - |g2_k x j2|)^2
 * over the unit vectors j1 (sensor 1 frame) and j2 (sensor 2 frame) by
 * Levenberg-Marquardt on the sphere (each update j <- normalise(j + B d), B an
 * orthonormal basis of the tangent plane, which has no pole singularity unlike
 * the paper's spherical coordinates). j1, j2 hold the start on entry and the
 * fit on return; their signs are arbitrary (the residual does not see them).
 * *rms is the RMS residual (rad/s). Returns the iterations used, or -1 if the
 * fit produced no finite result. */
int mocap__calib_fit_axis(const mocap__calib_pair *p, int max_iterations, double j1[3], double j2[3],
                          double *rms);

/* Joint position estimation (Seel et al. 2014, eq. 3): minimises
 *   sum_k (|a1_k + G1_k o1| - |a2_k + G2_k o2|)^2 + w^2 (|o1 - p1|^2 + |o2 - p2|^2),
 *   G o = g x (g x o) + dg/dt x o,
 * where o1, o2 are the joint centre seen from each sensor (sensor frames, m)
 * and p1, p2 the template's values (the prior holds what the data cannot see,
 * such as the position along a hinge axis). w = prior * sqrt(n). o1, o2 hold
 * the start on entry and the fit on return; *rms is the RMS of the data
 * residuals (m/s^2). Returns the iterations used, or -1. */
int mocap__calib_fit_position(const mocap__calib_pair *p, int max_iterations, double prior, const double p1[3],
                              const double p2[3], double o1[3], double o2[3], double *rms);

/* rigid.c: for a joint that does not move, the rotation psi about the
 * segment's z such that Rz(psi) R(q2) g2 = R(q1) g1 in the least-squares sense
 * (q1, q2 the two sensors' tilt-corrected q^{BS}), and *ratio the RMS of that
 * residual over the RMS rate (small: the segments turn together). Returns 0
 * where the rates are nearly vertical (they then say nothing of psi). */
/* A joint whose rigid residual is at most this (of the rate RMS) does not
 * move. Measured on the simulated full body, `mixed`, seeds 1-3: 0.11-0.16
 * for the wrists and clavicles, which do not move there; 0.50-0.55 for the
 * spine and neck, 0.63 the elbows, 0.67 the ankles, above 1 the rest. */
#define MOCAP_CALIB_RIGID_MAX_RATIO 0.3
int mocap__calib_rigid_yaw(const mocap__calib_pair *p, const double q1[4], const double q2[4], double *yaw,
                           double *ratio);

/* quiet.c: the window of len samples [*k0, *k1) whose busiest sensor turns
 * least (the mean gyroscope norm, rad/s, in *score): the stand-in for the
 * still phase of a recording that has none. Returns len, or 0 when the
 * recording is shorter (or *nomem = 1 when out of memory). */
size_t mocap__calib_quietest_window(const mocap_recording *rec, size_t len, size_t *k0, size_t *k1, double *score,
                                    int *nomem);

/* headings.c: the rotations of the vertical and heading steps.
 * mocap__calib_quat_yaw: the rotation by psi (rad) about e_z.
 * mocap__calib_tilt_corrected: the template's q^{BS} (q_tmpl) tilted by the
 * least rotation that maps the measured up direction u^S to the segment's
 * e_z. mocap__calib_triad: TRIAD at rest, q^{L'S} with L' z up (along u) and
 * x along the horizontal part of the field m; -1 if m is (nearly) vertical.
 * mocap__calib_walk_yaw: the walking direction seen by sensor s, integrated
 * from rest at the end of the still phase [k0, k1) (gyroscope bias its
 * still-phase mean, gravity gnorm) from the segment frame q_bs implies; its
 * mean horizontal velocity over the next window_s s is the body's forward
 * direction (the segment's x in the N-pose). Returns the rotation about z
 * that takes that velocity onto x, its speed (m/s) in *speed (0 if the
 * recording ends first). */
void mocap__calib_quat_yaw(double psi, double q[4]);
void mocap__calib_tilt_corrected(const double q_tmpl[4], const double u[3], double q[4]);
int mocap__calib_triad(const double u[3], const double m[3], double q[4]);
double mocap__calib_walk_yaw(const mocap_recording *rec, int s, size_t k0, size_t k1, const double q_bs[4],
                             double gnorm, double window_s, double *speed);
/* The first sensor of b on segment seg, or -1; the first sensor on the
 * nearest segment at or above seg that has one, or -1 (sensor_above). */
int mocap__calib_first_sensor_on(const mocap_body *b, int seg);
int mocap__calib_sensor_above(const mocap_body *b, int seg);

/* signs.c: turns by 180 deg about z the segments (the q^{BS} of their
 * sensors in b) whose replayed joint angles show them turned round, and the
 * whole body when it faces backwards; the still phase is [k0, k1) (the
 * gyroscope biases are its means; none when rep->still_quiet: a quiet
 * window that is not still says nothing of the biases). */
int mocap__calib_anatomical_signs(mocap_body *b, const mocap_recording *rec, size_t k0, size_t k1,
                                  mocap_calib_report *rep, const mocap_calib_options *opt);

/* plausibility.c: refuses offsets off the segment (the template's, tmpl,
 * kept), flags poor position fits, and sets every sensor's ori_sigma and
 * offset_sigma in b from how rep says it was calibrated. */
void mocap__calib_plausibility(const mocap_body *tmpl, mocap_body *b, mocap_calib_report *rep,
                               const mocap_calib_options *opt);

#endif
