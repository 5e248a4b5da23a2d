/* vec3.h: small fixed-size vector and 3x3 matrix helpers.
 * Matrices are row-major double[9]; all functions allow out to alias inputs. */
#ifndef MOCAP_VEC3_H
#define MOCAP_VEC3_H

#include "mocap/export.h"

MOCAP_BEGIN_DECLS

MOCAP_API double mocap_vec3_dot(const double a[3], const double b[3]);
MOCAP_API double mocap_vec3_norm(const double a[3]);
MOCAP_API void mocap_vec3_cross(const double a[3], const double b[3], double out[3]);
MOCAP_API void mocap_vec3_add(const double a[3], const double b[3], double out[3]);
MOCAP_API void mocap_vec3_sub(const double a[3], const double b[3], double out[3]);
MOCAP_API void mocap_vec3_scale(const double a[3], double s, double out[3]);
/* out = a + s * b */
MOCAP_API void mocap_vec3_axpy(const double a[3], double s, const double b[3], double out[3]);

/* skew(a) b = a x b */
MOCAP_API void mocap_mat3_skew(const double a[3], double out[9]);
MOCAP_API void mocap_mat3_identity(double out[9]);
MOCAP_API void mocap_mat3_mul(const double a[9], const double b[9], double out[9]);
/* out = a^T b */
MOCAP_API void mocap_mat3_tmul(const double a[9], const double b[9], double out[9]);
MOCAP_API void mocap_mat3_transpose(const double a[9], double out[9]);
MOCAP_API void mocap_mat3_mulv(const double a[9], const double v[3], double out[3]);
/* out = a^T v */
MOCAP_API void mocap_mat3_tmulv(const double a[9], const double v[3], double out[3]);

MOCAP_END_DECLS

#endif
