/* pose.h (internal): the body's segment poses over time (docs/simulator.md,
 * "Motion model"). With two recognisable legs (hip ball joint, knee hinge
 * about y, ankle ball joint, thigh and shank along -z) the motion plan drives
 * the pelvis and the feet, the legs follow by inverse kinematics and the rest
 * of the body by forward kinematics of joint angles; otherwise, and for the
 * jog, the former kinematic model of gait.c drives every joint (legacy.c). */
#ifndef MOCAP__POSE_H
#define MOCAP__POSE_H

#include <stddef.h>
#include "mocap/body.h"
#include "mocap/sim.h"
#include "sim/gait.h"
#include "sim/plan.h"

/* The former kinematic model (legacy.c): joint-angle waveforms, the pelvis
 * on a smooth path, the feet not pinned. */
typedef struct mocap__legacy {
  mocap__gait g;
  double z0;          /* standing root height */
  double anchor[3];   /* squat: the mean ankle centre, held fixed */
  int *ankles;
  size_t n_ankles;
  mocap__knot *base;  /* horizontal base path */
  size_t n_base;
} mocap__legacy;

typedef struct mocap__pose_diag {
  size_t n_clamped;   /* leg targets out of reach (0 by design) */
  double min_margin;  /* smallest reach margin of a leg, m */
  size_t n_swing_capped; /* swing legs at their length cap near toe off or heel strike */
} mocap__pose_diag;

typedef struct mocap__pose_model {
  const mocap_body *body;
  size_t nseg, nj;
  int *order;         /* joints, parents before children */
  int *kind, *side;   /* per joint (gait.h) */
  int legacy;
  mocap__legacy L;
  mocap__plan plan;
  int leg[2][3];      /* hip, knee, ankle joint of each leg (right, left) */
  int toe[2];         /* ballfoot joint or -1 */
  double thigh[2], shank[2]; /* lengths, m */
  double knee_axial;  /* rad: the tibia's internal rotation at deep flexion (mocap_sim_options) */
} mocap__pose_model;

/* Builds the model for a body and the options (motion, durations,
 * no_still_start). Errors: a body whose legs the planted-foot model cannot
 * move, a motion that needs legs on a body without them, no memory. */
int mocap__pose_init(mocap__pose_model *m, const mocap_body *body, const mocap_sim_options *opt,
                     mocap_error *err);
void mocap__pose_free(mocap__pose_model *m);

/* Segment positions [nseg][3] and orientations q^{LB} [nseg][4] at recording
 * time t; returns the activity in [0, 1] that scales the soft-tissue wobble
 * (0 whenever the body stands still). diag may be NULL. */
double mocap__pose_eval(const mocap__pose_model *m, double t, double *seg_p, double *seg_q,
                        mocap__pose_diag *diag);

/* Foot contact of leg f (0 right, 1 left) at recording time t: 1 and the
 * contact point in the foot frame, or 0 (swinging, or no planted feet). The
 * foot segment is m->body->joints[m->leg[f][2]].child. */
int mocap__pose_contact(const mocap__pose_model *m, int f, double t, double c_local[3]);

/* Forward kinematics of one joint with relative rotation qj: the child's
 * orientation and position from the parent's. */
void mocap__pose_fk_joint(const mocap_joint *jt, const double qj[4], double *seg_p, double *seg_q);

/* legacy.c */
int mocap__legacy_init(mocap__pose_model *m, const mocap_sim_options *opt, double t_end,
                       mocap_error *err);
void mocap__legacy_free(mocap__legacy *L);
double mocap__legacy_pose(const mocap__pose_model *m, double t, double *seg_p, double *seg_q);

#endif
