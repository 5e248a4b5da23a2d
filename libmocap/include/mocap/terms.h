/* terms.h: the cost terms and constraints of Kok, Hol & Schoen (2014), each
 * one callback of the problem.h shape with an analytic Jacobian.
 *
 * Conventions for every term: quaternions Hamilton [w,x,y,z]; q^{LS} maps
 * sensor-frame vectors to the local frame L (z up, g^L = [0,0,-9.81] m/s^2);
 * q^{LB} likewise for a segment; positions in L in metres; velocities m/s;
 * gyroscope biases rad/s. Rotation residuals are Log(.) of a quaternion error,
 * a rotation vector in rad; "Jr" is the right Jacobian of SO(3). Jacobians are
 * returned with respect to the ambient parameters (quaternions lifted with
 * mocap_quat_lift_jacobian), so both solvers use them unchanged. Weighting is
 * by square-root information matrices S (upper triangular or full, row-major)
 * or standard deviations sigma: the residual returned is S e or e / sigma.
 *
 * The user data of a term is the struct named with it; the caller owns it and
 * must keep it alive while the problem exists. Terms only read it, so they
 * are safe to call from several threads at once. */
#ifndef MOCAP_TERMS_H
#define MOCAP_TERMS_H

#include "mocap/export.h"
#include "mocap/preint.h"

MOCAP_BEGIN_DECLS

/* ---- Dynamics, paper eq. (6a)-(6c) ------------------------------------------
 * Blocks: p_t(3) v_t(3) q_t(4) p_{t+T}(3) v_{t+T}(3) q_{t+T}(4) b(3) of one
 * sensor; 9 residuals r = S [e_q; e_v; e_p] (the order of the preint
 * covariance) with, in the sensor frame S_t,
 *   e_q = Log( dq(b)^c (x) q_t^c (x) q_{t+T} )
 *   e_v = R_t^T (v_{t+T} - v_t - T g^L) - dv(b)
 *   e_p = R_t^T (p_{t+T} - p_t - T v_t - T^2/2 g^L) - dp(b)
 * dq(b) = dq (x) Exp(J_q (b - b_lin)), dv(b) = dv + J_v (b - b_lin),
 * dp(b) = dp + J_p (b - b_lin): the first-order bias correction of the
 * pre-integration (preint.h), differentiated exactly. */
typedef struct mocap_term_dynamics {
  const mocap_preint_interval *iv;  /* increments of this sensor and interval */
  double bias_lin[3];               /* b_lin of the pre-integration */
  double sqrt_info[81];             /* S, 9x9 row-major */
} mocap_term_dynamics;
MOCAP_API int mocap_term_dynamics_eval(void *user, double **params, double *residuals, double **jacobians);

/* ---- Sensor position on its segment, eq. (4a) -------------------------------
 * Blocks: p_S(3) p_B(3) q_B(4); 3 residuals e = (p_S - p_B - R^{LB} r_S^B) / sigma. */
typedef struct mocap_term_placement_pos {
  double offset[3];   /* r_S^B, m, segment frame */
  double sigma;       /* m */
} mocap_term_placement_pos;
MOCAP_API int mocap_term_placement_pos_eval(void *user, double **params, double *residuals, double **jacobians);

/* ---- Sensor orientation on its segment, eq. (4b) ----------------------------
 * Blocks: q_S(4) q_B(4); 3 residuals e = Log( (q^{LB} (x) q^{BS})^c (x) q^{LS} ) / sigma. */
typedef struct mocap_term_placement_ori {
  double q_bs[4];
  double sigma;       /* rad */
} mocap_term_placement_ori;
MOCAP_API int mocap_term_placement_ori_eval(void *user, double **params, double *residuals, double **jacobians);

/* ---- The same with the calibration as parameters (self-calibration) --------
 * placement_pos_cal: blocks p_S(3) p_B(3) q_B(4) r(3), e = (p_S - p_B - R^{LB} r) / sigma
 * (the struct's offset unused). placement_ori_cal: blocks q_S(4) q_B(4) q_BS(4),
 * e = Log( (q^{LB} (x) q^{BS})^c (x) q^{LS} ) / sigma (the struct's q_bs unused).
 * q^{BS} and r are global blocks, constant over the recording, with priors
 * (mocap_term_ori_prior, mocap_term_vec_prior) from the calibration. */
MOCAP_API int mocap_term_placement_pos_cal_eval(void *user, double **params, double *residuals, double **jacobians);
MOCAP_API int mocap_term_placement_ori_cal_eval(void *user, double **params, double *residuals, double **jacobians);

/* ---- Hinge joint, eq. (5) ---------------------------------------------------
 * Blocks: q_m(4) (parent) q_n(4) (child); 2 residuals
 *   e = [n1^T; n3^T] R^{B_m L} R^{L B_n} n2 / sigma
 * n2 the hinge axis, n1, n3 completing a right-handed orthonormal basis
 * (mocap_term_hinge_init computes them).
 * With sigma_axial > 0 (mocap_term_hinge_init_axial) the two components are
 * weighed apart, in the child's frame, where they separate into the joint
 * coordinate system's (Grood & Suntay) rotations for any flexion: with
 * y_c = R^{B_n L} R^{L B_m} n2 (the parent's axis seen by the child), n3 the
 * child's long axis made orthogonal to n2 and n1 = n2 x n3,
 *   e = [n1^T y_c / sigma_axial; n3^T y_c / sigma],
 * the first the sine of the child's rotation about its long axis (the
 * knee's internal / external rotation, times the cosine of the second), the
 * second that of the rotation about the floating axis (ab- / adduction). */
typedef struct mocap_term_hinge {
  double n1[3], n2[3], n3[3];
  double sigma;
  double sigma_axial; /* 0 (mocap_term_hinge_init): the isotropic term above */
} mocap_term_hinge;
MOCAP_API void mocap_term_hinge_init(mocap_term_hinge *t, const double axis[3], double sigma);
/* The anisotropic hinge: long_axis is the child's long axis in its frame
 * (not parallel to axis, else the isotropic basis is kept and the two
 * components weighed as above all the same). */
MOCAP_API void mocap_term_hinge_init_axial(mocap_term_hinge *t, const double axis[3], const double long_axis[3],
                                           double sigma, double sigma_axial);
MOCAP_API int mocap_term_hinge_eval(void *user, double **params, double *residuals, double **jacobians);

/* ---- Orientation prior, section 4.1 -----------------------------------------
 * Blocks: q(4); 3 residuals e = S Log( q0^c (x) q ). Used for each sensor's
 * first orientation (from its first accelerometer and magnetometer sample). */
typedef struct mocap_term_ori_prior {
  double q0[4];
  double sqrt_info[9];  /* S, 3x3 row-major, in the frame of q (right perturbation) */
} mocap_term_ori_prior;
MOCAP_API int mocap_term_ori_prior_eval(void *user, double **params, double *residuals, double **jacobians);

/* ---- Euclidean prior (first position, gyroscope bias, mean acceleration) ----
 * Blocks: x(n); n residuals e_i = (x_i - mean_i) / sigma_i, n <= 16. */
typedef struct mocap_term_vec_prior {
  int n;
  double mean[16];
  double sigma[16];
} mocap_term_vec_prior;
MOCAP_API int mocap_term_vec_prior_eval(void *user, double **params, double *residuals, double **jacobians);

/* ---- Mean acceleration against gravity leakage, section 4.2 (our choice) ----
 * The mean-acceleration state m_t (m/s^2, L frame) of one sensor is a
 * first-order low-pass of its acceleration a_t = (v_{t+T} - v_t) / T:
 *   m_{t+T} = (1 - alpha) m_t + alpha a_t + w,   alpha = T / tau
 * Blocks: v_t(3) v_{t+T}(3) m_t(3) m_{t+T}(3); 3 residuals
 *   e = (m_{t+T} - (1 - alpha) m_t - alpha (v_{t+T} - v_t) / T) / sigma.
 * A mocap_term_vec_prior m_t ~ N(0, sigma_a^2) on every m_t then says "the
 * mean acceleration is about zero" (docs/model.md). */
typedef struct mocap_term_mean_acc {
  double T;       /* s */
  double alpha;   /* T / tau */
  double sigma;   /* m/s^2 */
} mocap_term_mean_acc;
MOCAP_API int mocap_term_mean_acc_eval(void *user, double **params, double *residuals, double **jacobians);

/* ---- Magnetometer (optional, our addition) -----------------------------------
 * Blocks: q = q^{LS}(4) m(3), m the magnetic field direction in L as this
 * sensor sees it (a global block, about unit; its heading relative to L is
 * free, so the term measures the sensor's heading changes); 3 residuals
 *   e = (R^{SL} m - m_meas) / sigma
 * m_meas the measured unit field direction in S (mean over the step's
 * samples, normalised). Used with a Cauchy loss: indoor fields are disturbed
 * near steel and floors, and a disturbed sample must not pull the heading. */
typedef struct mocap_term_magnetometer {
  double m_meas[3];
  double sigma;
} mocap_term_magnetometer;
MOCAP_API int mocap_term_magnetometer_eval(void *user, double **params, double *residuals, double **jacobians);

/* ---- Joint connection, eq. (3): an equality constraint ----------------------
 * Blocks: p_m(3) q_m(4) p_n(3) q_n(4); 3 rows
 *   c = p_m + R^{L B_m} r_k^{B_m} - p_n - R^{L B_n} r_k^{B_n}   (m). */
typedef struct mocap_term_joint {
  double r_m[3];  /* joint centre in B_m (parent) */
  double r_n[3];  /* joint centre in B_n (child) */
} mocap_term_joint;
MOCAP_API int mocap_term_joint_eval(void *user, double **params, double *residuals, double **jacobians);

/* ---- Relative orientation prior between two segments (our addition) --------
 * Blocks: q_m(4) q_n(4); 3 residuals e = Log( q_rel^c (x) q_m^c (x) q_n ) / sigma.
 * Keeps segments without a sensor (spine, neck, toes in the full body)
 * determined: their rotation relative to a neighbour stays near q_rel. */
typedef struct mocap_term_rel_ori {
  double q_rel[4];
  double sigma;
} mocap_term_rel_ori;
MOCAP_API int mocap_term_rel_ori_eval(void *user, double **params, double *residuals, double **jacobians);

/* ---- Acceleration prior of one sensor (our addition) -------------------------
 * Blocks: v_t(3) v_{t+T}(3); 3 residuals e = (v_{t+T} - v_t) / (T sigma):
 * the sensor's mean acceleration over the step is about zero, so its
 * specific force is about gravity and the accelerometer holds the
 * inclination (a body without joints; docs/terms.md). Used with a robust
 * loss. */
typedef struct mocap_term_acc_prior {
  double T;       /* s */
  double sigma;   /* m/s^2 */
} mocap_term_acc_prior;
MOCAP_API int mocap_term_acc_prior_eval(void *user, double **params, double *residuals, double **jacobians);

MOCAP_END_DECLS

#endif
