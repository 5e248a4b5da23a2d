/* angles.h: joint angles, the one convention every output uses.
 *
 * For a joint with parent segment P and child segment C:
 *   R = (R^{L P})^T R^{L C} = R_y(flexion) R_x(abduction) R_z(rotation)
 * a Cardan Y-X-Z decomposition, in degrees. With segment frames x anterior,
 * y left, z up, knee flexion is positive and hip flexion is negative
 * (docs/conventions.md). Abduction is in [-90, 90].
 *
 * Joint-angle tables: `time`, then `<joint>.flexion`, `<joint>.abduction`,
 * `<joint>.rotation` for every joint in body-file order. */
#ifndef MOCAP_ANGLES_H
#define MOCAP_ANGLES_H

#include <stddef.h>
#include "mocap/export.h"
#include "mocap/status.h"
#include "mocap/body.h"
#include "mocap/table.h"

MOCAP_BEGIN_DECLS

/* Angles [flexion, abduction, rotation] in degrees of the relative rotation R. */
MOCAP_API void mocap_angles_from_rotmat(const double R[9], double deg[3]);
/* The same from the two segment orientations q^{LP}, q^{LC}. */
MOCAP_API void mocap_angles_joint(const double q_parent[4], const double q_child[4],
                                  double deg[3]);
/* The relative rotation of given angles (degrees): Ry(f) Rx(a) Rz(r). */
MOCAP_API void mocap_angles_to_quat(const double deg[3], double q[4]);

/* The joint-angle table of n_rows rows of segment orientations
 * seg_quat [row][segment][4]. */
MOCAP_API int mocap_angles_table(const mocap_body *body, size_t n_rows, const double *times,
                                 const double *seg_quat, mocap_table **out);

MOCAP_END_DECLS

#endif
