/* anatomy.h: the anatomical range of motion of each joint angle, in
 * libmocap's joint-angle convention (angles.h, docs/conventions.md), and a
 * check of a joint-angle table against it.
 *
 * The table (docs/anatomy.md) gives, per kind of joint (hip, knee, ankle,
 * ball of foot, lumbar and thoracic spine joints, neck and head, clavicle,
 * shoulder, elbow, wrist), the range of flexion, abduction and rotation of
 * the right side in degrees, from the usual clinical ranges of motion with a
 * margin of about 10 degrees; the left side is its mirror image (abduction
 * and rotation negated). A joint is matched by its name without the side
 * prefix "r_" / "l_" (r_knee -> knee, l5s1 -> a spine joint); a joint of no
 * known kind has no range and is not checked. */
#ifndef MOCAP_ANATOMY_H
#define MOCAP_ANATOMY_H

#include <stddef.h>
#include "mocap/export.h"
#include "mocap/status.h"
#include "mocap/body.h"
#include "mocap/table.h"

MOCAP_BEGIN_DECLS

/* The range [lo, hi] (degrees) of angle dof (0 flexion, 1 abduction, 2
 * rotation) of the named joint: 1 when the joint is of a known kind, else 0. */
MOCAP_API int mocap_anatomy_range(const char *joint, int dof, double *lo, double *hi);

/* One joint angle's values against its range. */
typedef struct mocap_anatomy_angle {
  int joint;                /* body joint index */
  int dof;                  /* 0 flexion, 1 abduction, 2 rotation */
  int known;                /* the joint has a range */
  double lo, hi;            /* its range, degrees */
  double min, max;          /* the values seen */
  double p01, p99;          /* their 1st and 99th percentiles */
  size_t outside;           /* rows outside [lo, hi] */
  double first_s, last_s;   /* times of the first and last such row (NAN if none) */
} mocap_anatomy_angle;

/* Checks every angle column of a joint-angle table (angles.h layout: a
 * `time` column, then <joint>.flexion/.abduction/.rotation) of the body:
 * *out gets 3 n_joints entries (joint-major) the caller frees with free(),
 * and *n_outside the number of angles with a row outside their range. */
MOCAP_API int mocap_anatomy_check(const mocap_body *body, const mocap_table *angles, mocap_anatomy_angle **out,
                                  size_t *n_outside, mocap_error *err);

MOCAP_END_DECLS

#endif
