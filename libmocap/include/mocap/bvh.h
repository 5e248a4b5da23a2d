/* bvh.h: Biovision Hierarchy (BVH) motion files, read and written.
 *
 * Reading: a HIERARCHY of ROOT / JOINT / End Site blocks, each with an
 * OFFSET and (except End Sites) CHANNELS naming any of Xposition Yposition
 * Zposition Xrotation Yrotation Zrotation in any order; then MOTION with
 * `Frames: N`, `Frame Time: dt` and N lines of numbers, one per channel.
 *
 * Pose of a frame (the BVH convention, as Blender and MotionBuilder read it):
 * a joint's local rotation is the product of its rotation channels in the
 * order listed, each about the parent-fixed axis of that name after the ones
 * before it (intrinsic), angles in degrees:
 *   CHANNELS 3 Zrotation Xrotation Yrotation  ->  R_local = Rz(z) Rx(x) Ry(y);
 * its local translation is OFFSET plus its position channels (a root with a
 * zero OFFSET, the usual case and all this library writes, reads the same
 * in the readings where position channels replace the OFFSET). Then
 *   R_j = R_parent(j) R_local_j,   p_j = p_parent(j) + R_parent(j) T_local_j,
 * in the file's world frame (usually Y up) and length unit.
 *
 * Writing (mocap_bvh_write): one BVH joint per body segment, named like it,
 * in the body tree; the root segment has 6 channels (Xposition Yposition
 * Zposition Zrotation Xrotation Yrotation), every other 3 (Zrotation
 * Xrotation Yrotation), the ZXY order of the CMU and MotionBuilder files that
 * every importer reads (Blender reads any order). A joint sits at the
 * segment's proximal joint centre (the root at the root segment's origin),
 * its OFFSET is parent_offset - (the parent's own child_offset), so the rest
 * pose is libmocap's neutral pose. Leaf segments end in an End Site that
 * continues the incoming bone by MOCAP_BVH_END_SITE_FRACTION of its length.
 *
 * Axes: BVH files are written Y up, like MVN Studio's: BVH X = libmocap y
 * (left), BVH Y = z (up), BVH Z = x (anterior). Vectors map as
 * v^{BVH} = R(q^{W L}) v^{L} with the quaternion MOCAP_BVH_Q_WL (a cyclic
 * permutation of the axes, a proper rotation) and orientations as
 * q^{BVH} = q^{WL} (x) q (x) q^{LW}; mocap_bvh_to_local undoes it, so a BVH
 * read back gives libmocap's segment orientations and joint angles.
 *
 * Ownership: mocap_bvh_load allocates; mocap_bvh_destroy frees and NULLs
 * (NULL is a no-op). Nothing keeps a pointer to the caller's data. */
#ifndef MOCAP_BVH_H
#define MOCAP_BVH_H

#include <stddef.h>

#include "mocap/body.h"
#include "mocap/export.h"
#include "mocap/status.h"
#include "mocap/table.h"

MOCAP_BEGIN_DECLS

/* q^{WL}: libmocap axes (x anterior, y left, z up) to BVH axes (X left,
 * Y up, Z anterior), a rotation of -120 deg about (1,1,1)/sqrt(3):
 * [w, x, y, z] = [1/2, -1/2, -1/2, -1/2]. */
#define MOCAP_BVH_Q_WL \
  { 0.5, -0.5, -0.5, -0.5 }
/* A leaf's End Site continues its incoming bone by this fraction. */
#define MOCAP_BVH_END_SITE_FRACTION 0.25
/* Default length unit of written files: centimetres per metre. */
#define MOCAP_BVH_DEFAULT_UNITS_PER_M 100.0
/* Frame times of a segment table may differ from their mean by this
 * fraction of it (BVH has one frame time). */
#define MOCAP_BVH_FRAME_TIME_RTOL 1e-6

typedef enum mocap_bvh_channel {
  MOCAP_BVH_XPOS = 0,
  MOCAP_BVH_YPOS,
  MOCAP_BVH_ZPOS,
  MOCAP_BVH_XROT,
  MOCAP_BVH_YROT,
  MOCAP_BVH_ZROT
} mocap_bvh_channel;

typedef struct mocap_bvh_joint {
  char *name;
  int parent;           /* joint index, -1 for the root */
  double offset[3];     /* OFFSET, file units, in the parent's frame */
  int n_channels;       /* 0..6 */
  int channel[6];       /* mocap_bvh_channel of each, in file order */
  size_t first_channel; /* column of its first channel in a frame */
  int has_end_site;
  double end_offset[3]; /* the End Site's OFFSET, if any */
} mocap_bvh_joint;

typedef struct mocap_bvh {
  size_t n_joints; /* ROOT and JOINTs, in file order (parents first) */
  mocap_bvh_joint *joints;
  size_t n_channels; /* numbers per frame */
  size_t n_frames;
  double frame_time; /* s */
  double *motion;    /* row-major n_frames x n_channels, as in the file */
  char *path;        /* the file it came from, or NULL */
} mocap_bvh;

/* Reads a BVH file. Errors name the file and line ("x.bvh:12: JOINT 'Knee':
 * expected 3 numbers after OFFSET"); *out stays NULL. Several roots are not
 * supported (an error). */
MOCAP_API int mocap_bvh_load(const char *path, mocap_bvh **out, mocap_error *err);
/* The same from text in memory; name is used in messages (may be NULL). */
MOCAP_API int mocap_bvh_parse(const char *text, const char *name, mocap_bvh **out, mocap_error *err);
MOCAP_API void mocap_bvh_destroy(mocap_bvh **bvh);

/* Index of the named joint, or -1. */
MOCAP_API int mocap_bvh_find_joint(const mocap_bvh *bvh, const char *name);

/* Global orientations quat [n_joints][4] (q^{W j}, [w,x,y,z]) and positions
 * pos [n_joints][3] (file units; may be NULL) of every joint in frame k,
 * in the file's world frame. */
MOCAP_API int mocap_bvh_frame_pose(const mocap_bvh *bvh, size_t k, double *quat, double *pos);

/* An orientation in BVH axes back to libmocap axes:
 * q^{L} = q^{LW} (x) q^{BVH} (x) q^{WL}. in and out may alias. */
MOCAP_API void mocap_bvh_to_local(const double q_bvh[4], double q_local[4]);

/* Writes segments (a pose table, table.h: `time`, `<seg>.qw .qx .qy .qz`
 * for every body segment, and the root's `.px .py .pz` if present, else the
 * root stays at the origin) as a BVH of the body's tree, atomically.
 * units_per_m scales lengths (100: centimetres; <= 0 means the default).
 * Times must be evenly spaced (MOCAP_BVH_FRAME_TIME_RTOL); frame k is the
 * table's row k. Euler angles are unwrapped from frame to frame (a multiple
 * of 360 deg added) so importers interpolate smoothly. Errors name the
 * table (segments_name, may be NULL) and the missing column or bad row. */
MOCAP_API int mocap_bvh_write(const mocap_body *body, const mocap_table *segments, const char *segments_name,
                              double units_per_m, const char *path, mocap_error *err);

MOCAP_END_DECLS

#endif
