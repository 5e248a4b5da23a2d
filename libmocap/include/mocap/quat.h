/* quat.h: unit quaternions and rotations.
 *
 * Quaternions are Hamilton, stored [w, x, y, z]. q^{AB} maps vectors in frame B
 * to frame A: v^A = R(q^{AB}) v^B, and q^{AC} = q^{AB} (x) q^{BC}.
 * A rotation vector phi (rad) maps to the quaternion Exp(phi) =
 * [cos(|phi|/2), sin(|phi|/2) phi/|phi|]; the paper writes this exp(phi/2).
 * The tangent convention used everywhere in libmocap is right (local)
 * perturbation: q [+] delta = q (x) Exp(delta). */
#ifndef MOCAP_QUAT_H
#define MOCAP_QUAT_H

#include "mocap/export.h"

MOCAP_BEGIN_DECLS

#define MOCAP_PI 3.14159265358979323846
#define MOCAP_DEG2RAD (MOCAP_PI / 180.0)
#define MOCAP_RAD2DEG (180.0 / MOCAP_PI)

MOCAP_API void mocap_quat_identity(double q[4]);
/* out = a (x) b; out may alias a or b. */
MOCAP_API void mocap_quat_mul(const double a[4], const double b[4], double out[4]);
MOCAP_API void mocap_quat_conj(const double q[4], double out[4]);
/* Normalises q in place; returns its norm before (0 leaves q unchanged). */
MOCAP_API double mocap_quat_normalize(double q[4]);
/* out = R(q) v */
MOCAP_API void mocap_quat_rotate(const double q[4], const double v[3], double out[3]);
/* out = R(q)^T v */
MOCAP_API void mocap_quat_rotate_inv(const double q[4], const double v[3], double out[3]);
/* Row-major rotation matrix of a unit quaternion. */
MOCAP_API void mocap_quat_to_rotmat(const double q[4], double R[9]);
/* Unit quaternion (w >= 0) of a rotation matrix. */
MOCAP_API void mocap_quat_from_rotmat(const double R[9], double q[4]);
/* q = Exp(phi), phi a rotation vector in rad. */
MOCAP_API void mocap_quat_exp(const double phi[3], double q[4]);
/* phi = Log(q), |phi| <= pi (the sign of q does not matter). */
MOCAP_API void mocap_quat_log(const double q[4], double phi[3]);
/* Rotation of angle (rad) about a unit axis. */
MOCAP_API void mocap_quat_from_axis_angle(const double axis[3], double angle, double q[4]);
/* The angle in rad, in [0, pi], of the rotation from a to b. */
MOCAP_API double mocap_quat_angle_between(const double a[4], const double b[4]);
/* q [+] delta = q (x) Exp(delta). */
MOCAP_API void mocap_quat_plus(const double q[4], const double delta[3], double out[4]);
/* The 4x3 row-major Jacobian of q (x) Exp(delta) with respect to delta at
 * delta = 0: 0.5 * [ -x -y -z ; w -z y ; z w -x ; -y x w ]. */
MOCAP_API void mocap_quat_plus_jacobian(const double q[4], double J[12]);
/* Lifts an m x 3 tangent Jacobian J_t (row-major) to an m x 4 ambient one,
 * J_a = J_t * 4 plus_jacobian(q)^T, so that J_a * plus_jacobian(q) = J_t for a
 * unit q (the form cost callbacks return, problem.h). */
MOCAP_API void mocap_quat_lift_jacobian(const double q[4], const double *J_t, int m, double *J_a);
/* Right Jacobian of SO(3), Jr(phi), and its inverse (row-major 3x3):
 * Exp(phi + d) ~= Exp(phi) Exp(Jr(phi) d). */
MOCAP_API void mocap_so3_right_jacobian(const double phi[3], double J[9]);
MOCAP_API void mocap_so3_right_jacobian_inv(const double phi[3], double J[9]);

MOCAP_END_DECLS

#endif
