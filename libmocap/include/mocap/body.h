/* body.h: the biomechanical model (body file).
 *
 * A body is a tree of segments connected by joints, with IMUs (sensors) on
 * segments. It is read from a JSON body file (docs/formats.md):
 *
 *   { "name": "...",
 *     "segments": [ {"name": "pelvis", "radius": 0.12}, ... ],
 *     "joints": [ {"name": "r_knee", "parent": "r_upper_leg", "child": "r_lower_leg",
 *                  "parent_offset": [0,0,-0.45], "child_offset": [0,0,0],
 *                  "type": "hinge", "axis": [0,1,0]} ],
 *     "sensors": [ {"name": "r_lower_leg_imu", "segment": "r_lower_leg",
 *                   "offset": [0.03,0,-0.2], "orientation": [w,x,y,z],
 *                   "orientation_sigma": 0.09, "offset_sigma": 0.02} ] }
 *
 * Frames: segment frames have x anterior, y left, z up in the neutral pose.
 * Offsets are in metres in the named segment's frame. A sensor's orientation is
 * q^{BS} (sensor-frame vectors to segment frame), Hamilton [w,x,y,z].
 * Optional: a segment's "radius" (m, > 0: the distance from its long axis to
 * its skin surface, for plausibility checks of sensor offsets and for the
 * simulator's mountings); a sensor's "orientation_sigma" (rad) and
 * "offset_sigma" (m) (> 0: the standard deviation of its calibration, written
 * by `mocap calibrate`; the solver's self-calibration puts its priors there).
 * Absent means unknown (0 in the structs). Extra fields are allowed and
 * ignored.
 *
 * Validation: unique names; known segments; joints form a tree rooted at one
 * segment (every other segment is the child of exactly one joint, no cycles,
 * all connected); hinge joints have a non-zero axis (normalised on load, in a
 * way that cannot overflow); quaternions are unit within MOCAP_BODY_UNIT_TOL;
 * every sensor on a segment; offsets within MOCAP_BODY_MAX_OFFSET_M of the
 * segment's origin; at most MOCAP_BODY_MAX_SEGMENTS segments and joints and
 * MOCAP_BODY_MAX_SENSORS sensors.
 *
 * Ownership: mocap_body_load allocates the body; mocap_body_destroy frees it
 * and sets the pointer to NULL (NULL is a no-op). The body keeps no pointer to
 * the caller's data. */
#ifndef MOCAP_BODY_H
#define MOCAP_BODY_H

#include <stddef.h>
#include "mocap/export.h"
#include "mocap/status.h"

MOCAP_BEGIN_DECLS

/* How far from unit norm a quaternion in a body file may be. */
#define MOCAP_BODY_UNIT_TOL 1e-6
/* Limits of a body file (docs/hardening.md): segments (and so joints), and
 * sensors; a larger array is an error naming the limit. */
#define MOCAP_BODY_MAX_SEGMENTS 1000000
#define MOCAP_BODY_MAX_SENSORS 10000
/* Plausibility: every offset (joint centres, sensor positions) within this
 * distance of its segment's origin, and a segment's radius and a sensor's
 * offset_sigma at most this (m); a sensor's orientation_sigma at most pi
 * (rad). */
#define MOCAP_BODY_MAX_OFFSET_M 10.0
#define MOCAP_BODY_MAX_ORI_SIGMA 3.14159265358979323846

typedef enum mocap_joint_type { MOCAP_JOINT_BALL = 0, MOCAP_JOINT_HINGE = 1 } mocap_joint_type;

typedef struct mocap_segment {
  char *name;
  int parent_joint;   /* index of the joint whose child this is; -1 for the root */
  double radius;      /* m, distance from the long axis to the skin; 0 = unknown */
} mocap_segment;

typedef struct mocap_joint {
  char *name;
  int parent;                /* segment index */
  int child;                 /* segment index */
  double parent_offset[3];   /* joint centre in the parent frame, m */
  double child_offset[3];    /* joint centre in the child frame, m */
  mocap_joint_type type;
  double axis[3];            /* hinge axis (unit) in both segment frames; 0 for ball */
} mocap_joint;

typedef struct mocap_sensor {
  char *name;
  int segment;               /* segment index */
  double offset[3];          /* sensor origin in the segment frame, m */
  double q_bs[4];            /* q^{BS}, unit, [w,x,y,z] */
  double ori_sigma;          /* rad, standard deviation of q^{BS} from its calibration; 0 = unknown */
  double offset_sigma;       /* m, standard deviation of offset from its calibration; 0 = unknown */
} mocap_sensor;

typedef struct mocap_body {
  char *name;
  char *path;                /* the file it was read from, or NULL */
  size_t n_segments, n_joints, n_sensors;
  mocap_segment *segments;
  mocap_joint *joints;
  mocap_sensor *sensors;
  int root;                  /* root segment index */
  int *joint_order;          /* n_joints joint indices, parents before children */
} mocap_body;

/* Reads and validates a body file. On failure returns a negative status,
 * fills err with "<path>: <field>: <what is wrong>" (with ":<line>" for JSON
 * syntax errors) and leaves *out NULL. */
MOCAP_API int mocap_body_load(const char *path, mocap_body **out, mocap_error *err);

/* The same from JSON text in memory; name is used in messages (may be NULL). */
MOCAP_API int mocap_body_parse(const char *json, const char *name, mocap_body **out,
                               mocap_error *err);

/* Writes a body file (atomically: a temporary file renamed into place). */
MOCAP_API int mocap_body_save(const mocap_body *body, const char *path, mocap_error *err);

/* A deep copy (for calibration, which edits offsets and orientations). */
MOCAP_API int mocap_body_copy(const mocap_body *body, mocap_body **out);

MOCAP_API void mocap_body_destroy(mocap_body **body);

/* Index of the named segment / joint / sensor, or -1. */
MOCAP_API int mocap_body_find_segment(const mocap_body *body, const char *name);
MOCAP_API int mocap_body_find_joint(const mocap_body *body, const char *name);
MOCAP_API int mocap_body_find_sensor(const mocap_body *body, const char *name);

/* Forward kinematics: given each segment's orientation q^{LB} ([n_segments][4])
 * and the root segment's position, fills every segment's position
 * ([n_segments][3]) so that all joints are exactly connected. */
MOCAP_API void mocap_body_forward_kinematics(const mocap_body *body, const double *seg_quat,
                                             const double root_pos[3], double *seg_pos);

MOCAP_END_DECLS

#endif
