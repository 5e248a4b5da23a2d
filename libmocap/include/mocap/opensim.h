/* opensim.h: OpenSim / OpenSense files, written and read (docs/opensim.md).
 *
 * Orientations (.sto): the `_orientations.sto` that OpenSense's IMUPlacer and
 * IMUInverseKinematicsTool read (opensim-core STOFileAdapter /
 * DelimFileAdapter, DataType=Quaternion):
 *   DataRate=<Hz>
 *   DataType=Quaternion
 *   version=3
 *   OpenSimVersion=<x>
 *   endheader
 *   time<TAB><label><TAB>...
 *   <t><TAB>w,x,y,z<TAB>...
 * one column per item of a pose table, each cell a unit quaternion
 * [w, x, y, z] (Hamilton) mapping the item's frame to the file's world frame.
 * Labels: an item `<name>` (a segment, or a sensor `<name>_imu`) is written
 * as `<opensim body>_imu`, the OpenSim body of the Rajagopal (2015) model
 * where one corresponds (mocap_opensim_body_name: r_upper_leg -> femur_r,
 * ...), else the name itself; the reader maps labels back the same way, so a
 * segment table comes back with its own names.
 *
 * World frame of the file: MOCAP_OPENSIM_Z_UP writes q^{LB} as it is, in
 * libmocap's local frame (x anterior, y left, z up), as IMU vendors' exports
 * are; OpenSense's default sensor_to_opensim_rotations (-pi/2, 0, 0) then
 * turns it into OpenSim's ground (X forward, Y up, Z right).
 * MOCAP_OPENSIM_Y_UP writes q^{GB} = q^{GL} (x) q^{LB} with q^{GL} =
 * MOCAP_OPENSIM_Q_GL (that same rotation, -90 deg about x), for
 * sensor_to_opensim_rotations 0 0 0. The reader undoes the one it is told.
 *
 * Joint angles (.mot): OpenSim's motion file (Storage, version 1):
 *   <name>
 *   version=1
 *   nRows=<rows>
 *   nColumns=<columns, time included>
 *   inDegrees=yes
 *   endheader
 *   time<TAB><coordinate>...
 * with the coordinates of the Rajagopal (2015) full-body model (the model
 * OpenSense's examples use) that a pose table's segments determine: pelvis_*
 * (the root's orientation and position in OpenSim's ground), hip_flexion_r,
 * hip_adduction_r, hip_rotation_r, knee_angle_r, ankle_angle_r, mtp_angle_r,
 * the same with _l, lumbar_extension, lumbar_bending, lumbar_rotation (pelvis
 * to t8), arm_flex_r, arm_add_r, arm_rot_r (t8 to upper arm), elbow_flex_r and
 * _l. Each comes from the relative rotation of its two segments in OpenSim
 * axes, R = C R^{PC} C^T (C the axis change of MOCAP_OPENSIM_Q_GL),
 * decomposed as OpenSim's joints are, R = Rz(a1) Rx(a2) Ry(a3) (body-fixed
 * Z-X-Y), with Rajagopal's signs: positive = flexion at hip, knee, shoulder
 * and elbow, dorsiflexion at ankle and toes, extension at the lumbar joint,
 * adduction and internal rotation on both sides. The table in opensim_mot.c
 * and docs/opensim.md give each coordinate's formula.
 *
 * Ownership: the reader allocates the table; the caller destroys it. */
#ifndef MOCAP_OPENSIM_H
#define MOCAP_OPENSIM_H

#include <stddef.h>

#include "mocap/export.h"
#include "mocap/status.h"
#include "mocap/table.h"

MOCAP_BEGIN_DECLS

typedef enum mocap_opensim_axes {
  MOCAP_OPENSIM_Z_UP = 0, /* libmocap's local frame L (OpenSense rotation -pi/2 0 0) */
  MOCAP_OPENSIM_Y_UP = 1  /* OpenSim's ground G (OpenSense rotation 0 0 0) */
} mocap_opensim_axes;

/* q^{GL}: libmocap's local frame (x anterior, y left, z up) to OpenSim's
 * ground (X anterior, Y up, Z right), -90 deg about x:
 * [w, x, y, z] = [sqrt(1/2), -sqrt(1/2), 0, 0]. */
#define MOCAP_OPENSIM_Q_GL \
  { 0.70710678118654752440, -0.70710678118654752440, 0.0, 0.0 }
/* Suffix of an OpenSense IMU label. */
#define MOCAP_OPENSIM_IMU_SUFFIX "_imu"
/* Written as OpenSimVersion: the version whose file layout this follows. */
#define MOCAP_OPENSIM_VERSION "4.5"
/* Rows' time steps may differ from their mean by this fraction (DataRate is
 * one number). */
#define MOCAP_OPENSIM_RATE_RTOL 1e-6
/* A cell's quaternion norm may differ from 1 by this much (it is then
 * normalised); more is an error. */
#define MOCAP_OPENSIM_QUAT_NORM_TOL 1e-3

/* "z-up" / "y-up" to the enum; -1 if unknown. */
MOCAP_API int mocap_opensim_axes_parse(const char *s);

/* The Rajagopal body of one of libmocap's segment names (NULL if none), and
 * the segment of a body name (NULL if none). */
MOCAP_API const char *mocap_opensim_body_name(const char *segment);
MOCAP_API const char *mocap_opensim_segment_name(const char *body);

/* Writes every item of a pose table (columns <item>.qw .qx .qy .qz; other
 * columns are ignored) as an OpenSense orientations file, atomically,
 * numbers with 17 significant digits. Times must be evenly spaced
 * (MOCAP_OPENSIM_RATE_RTOL); DataRate is 1 / the mean step. Errors name the
 * table (poses_name, may be NULL) and the column or row. */
MOCAP_API int mocap_opensim_sto_write(const mocap_table *poses, const char *poses_name, mocap_opensim_axes axes,
                                      const char *path, mocap_error *err);

/* Reads an OpenSense orientations file (as written above, or by OpenSim)
 * into a table `time`, `<name>.qw .qx .qy .qz` per column, in libmocap's
 * local frame (axes says which frame the file is in). Strict: a missing
 * `endheader`, DataType other than Quaternion, a first column not `time`,
 * a repeated label, a row with a wrong number of fields, a cell that is not
 * four comma-separated finite numbers or not a unit quaternion, times not
 * increasing: each an error naming the file, the line and the column. */
MOCAP_API int mocap_opensim_sto_read(const char *path, mocap_opensim_axes axes, mocap_table **out, mocap_error *err);

/* Writes the Rajagopal coordinates that the segments of a pose table
 * determine (above) as an OpenSim .mot, atomically, in degrees (metres for
 * pelvis_tx/ty/tz, written only when the table has pelvis.px .py .pz), each
 * column unwrapped from row to row (multiples of 360 added). name is the
 * header's first line (NULL: "Coordinates"). An error when no coordinate can
 * be computed. */
MOCAP_API int mocap_opensim_mot_write(const mocap_table *segments, const char *segments_name, const char *name,
                                      const char *path, mocap_error *err);

MOCAP_END_DECLS

#endif
