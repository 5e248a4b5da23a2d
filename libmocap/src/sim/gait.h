/* gait.h (internal): the simulator's kinematic motion model, pure functions of
 * time (docs/simulator.md). Joint angles are in the convention of angles.h
 * (R = Ry(flexion) Rx(abduction) Rz(rotation), degrees; hip and elbow flexion
 * negative, knee flexion positive, ankle plantarflexion positive) and are
 * produced for the right side; the left side is the mirror image (abduction
 * and rotation negated) half a stride later. Time t in s. */
#ifndef MOCAP__GAIT_H
#define MOCAP__GAIT_H

#include <stddef.h>
#include "mocap/sim.h"

/* Joint kinds, recognised by name with the "r_"/"l_" prefix stripped. */
typedef enum mocap__gait_joint {
  MOCAP__GJ_UNKNOWN = 0,
  MOCAP__GJ_HIP, MOCAP__GJ_KNEE, MOCAP__GJ_ANKLE, MOCAP__GJ_BALLFOOT,
  MOCAP__GJ_L5S1, MOCAP__GJ_L4L3, MOCAP__GJ_L1T12, MOCAP__GJ_T9T8, MOCAP__GJ_T1C7,
  MOCAP__GJ_C1HEAD, MOCAP__GJ_C7SHOULDER, MOCAP__GJ_SHOULDER, MOCAP__GJ_ELBOW,
  MOCAP__GJ_WRIST
} mocap__gait_joint;

/* Side of a joint: right, left, or neither (spine). */
enum { MOCAP__SIDE_NONE = 0, MOCAP__SIDE_RIGHT = 1, MOCAP__SIDE_LEFT = 2 };

/* Duration of the activity ramp after standing, s. */
#define MOCAP__GAIT_RAMP_S 1.5

/* The parameters of one motion (filled by mocap__gait_init). Angles in
 * degrees, anatomical sense (flexion forward positive) unless noted. */
typedef struct mocap__gait {
  mocap_sim_motion motion;
  double standing_s, ramp_s;
  double cycle_hz;          /* strides (or squats) per second at full activity */
  double speed;             /* forward pelvis speed, m/s */
  double turn_period_s;     /* heading h = turn/2 (1 - cos(2 pi tau / period)) */
  double turn_rad;
  double bob, sway, drop;   /* pelvis: vertical amplitude, lateral amplitude, mean drop, m */
  double hip_mean, hip_amp; /* hip flexion = mean + amp cos(2 pi phi) */
  double hip_abd, hip_rot;
  double knee_base, knee_load, knee_load_phase, knee_swing, knee_swing_phase;
  double ankle_dorsi, ankle_plantar, toe_ext;
  double pelvis_tilt, pelvis_obliq, pelvis_rot;
  double trunk_lean;        /* forward spine flexion, spread over the lumbar joints */
  double arm_swing, arm_abd, elbow_mean, elbow_amp;
} mocap__gait;

void mocap__gait_init(mocap__gait *g, mocap_sim_motion motion, double standing_s);

/* Septic smoothstep 35x^4 - 84x^5 + 70x^6 - 20x^7, clamped to [0, 1]:
 * C^3 at both ends. */
double mocap__gait_smoothstep(double x);
/* Its integral from 0 to x (x clamped at 0; linear beyond 1, slope 1). */
double mocap__gait_smoothstep_integral(double x);

/* Activity s(t) in [0, 1]: 0 while standing, ramps up, then 1 (0 always for
 * the static motion). */
double mocap__gait_activity(const mocap__gait *g, double t);
/* Activity time tau(t) = int_0^t s, s. */
double mocap__gait_activity_time(const mocap__gait *g, double t);
/* Gait phase in cycles, cycle_hz * tau(t). */
double mocap__gait_phase(const mocap__gait *g, double t);
/* Heading of travel (rad, about +z of L, 0 = +x). */
double mocap__gait_heading(const mocap__gait *g, double t);
/* Horizontal pelvis base velocity [vx, vy] in L, m/s. */
void mocap__gait_velocity(const mocap__gait *g, double t, double v[2]);

/* The kind and side of a joint from its name ("r_knee" -> KNEE, RIGHT). */
mocap__gait_joint mocap__gait_joint_kind(const char *name, int *side);

/* Joint angles (degrees, angles.h convention) of a joint kind and side at t. */
void mocap__gait_joint_angles(const mocap__gait *g, mocap__gait_joint kind, int side, double t,
                              double deg[3]);

/* The pelvis at t: orientation q^{L pelvis} [w,x,y,z] (heading, then gait
 * rotation, tilt, obliquity) and the offset of the pelvis from its base
 * point, in L: lateral sway, vertical bob and drop (add the standing height). */
void mocap__gait_pelvis(const mocap__gait *g, double t, double q[4], double offset[3]);

/* For tests: mocap_sim_run with an explicit finite-difference step (s) for
 * the IMU derivatives (sim.c; the default is MOCAP__SIM_FD_STEP). */
int mocap__sim_run_fd(const mocap_body *body, const mocap_sim_options *opt, double fd_step,
                      mocap_sim_result **out, mocap_error *err);

#endif
