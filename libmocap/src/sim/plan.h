/* plan.h (internal): the simulator's motion plan (docs/simulator.md, "Motion
 * model"). A plan is a timeline of activities (walk, turn on the spot, a block
 * of sit-to-stand repetitions, squats) separated by standing in the neutral
 * pose, plus the footsteps of both feet. Everything is a pure function of the
 * plan time t (s) and C^3 in t (septic smoothstep transitions), so the IMU
 * derivatives of the poses are continuous up to the jerk.
 *
 * Angles in rad unless a name says deg; positions in m in L (z up); feet and
 * legs are indexed 0 = right, 1 = left. */
#ifndef MOCAP__PLAN_H
#define MOCAP__PLAN_H

#include <stddef.h>
#include "mocap/sim.h"

/* Knees unlock from the locked neutral standing pose over this time at the
 * start of an activity and lock again at its end, s (choice). */
#define MOCAP__PLAN_UNLOCK_S 0.3

/* Septic smoothstep S(x) = 35x^4 - 84x^5 + 70x^6 - 20x^7 clamped to [0, 1]
 * (C^3), its derivative, and a C^3 bump: 0 outside (x0, x2), rising with S to
 * 1 at x1 and falling with S back to 0 at x2. */
double mocap__plan_S(double x);
double mocap__plan_dS(double x);
double mocap__plan_bump(double x, double x0, double x1, double x2);

/* 5-point Gauss-Legendre quadrature of a planar velocity v(ctx, t) over
 * [a, b] (the displacement). */
void mocap__plan_gl5(void (*v)(const void *ctx, double t, double out[2]), const void *ctx, double a,
                     double b, double out[2]);

/* One stance of a foot: it lands at t_hs (heel strike; -INF: it was already
 * standing), is flat from t_ff to t_ho (heel off) and leaves at t_to (toe off;
 * +INF: it stays). The swing that ends at this stance carries the fields
 * below it. */
typedef struct mocap__stance {
  double t_hs, t_ff, t_ho, t_to;
  double pos[3];   /* foot origin (ankle centre) while flat */
  double yaw;      /* heading of the foot (unwrapped) */
  double beta_p;   /* pitch, toes down, at toe off of the previous stance */
  double beta_n;   /* pitch, toes up, at this heel strike */
  double bend;     /* shortening of the swing leg in mid swing, m */
  /* The hip-to-ankle length of this leg and its first three time
   * derivatives at heel strike and at toe off (pose.c fills them). */
  double len_hs[4], len_to[4];
} mocap__stance;

enum { MOCAP__ACT_WALK = 0, MOCAP__ACT_TURN, MOCAP__ACT_STS, MOCAP__ACT_SQUAT };

/* A heading change of a walk: angle over [t, t + dur], smoothstep profile. */
typedef struct mocap__turn {
  double t, dur, angle;
} mocap__turn;

/* A knot of the pelvis height design (pose.c): height z at time t. */
typedef struct mocap__zknot {
  double t, z;
} mocap__zknot;

/* A knot of a walk path: the pelvis projection at time t. */
typedef struct mocap__knot {
  double t, x, y;
} mocap__knot;

typedef struct mocap__act {
  int kind;
  double t0, t1;        /* locked neutral standing at both ends */
  double x0[2], h0;     /* standing position and heading at t0 */
  double x1[2], h1;     /* ... at t1 */
  /* walk: the speed ramps up from tb0 (over MOCAP__PLAN_WALK_RAMP) and down
   * to 0 at tb1 (INF: never). */
  double tb0, tb1, speed;
  int osc_heading;      /* 1: the walk motion's heading oscillation */
  size_t turn0, n_turn; /* turns of this walk (plan->turns) */
  size_t knot0, n_knot; /* path knots (plan->knots) */
  double t_gs;          /* gait phase origin: a right heel strike */
  /* turn on the spot: the pelvis yaw moves by angle over [ts0, ts1] */
  double ts0, ts1, angle;
  /* sit-to-stand, squat: first movement at tr0, n_rep repetitions */
  double tr0;
  size_t n_rep;
  size_t zk0, n_zk;     /* pelvis height knots (walk, turn; pose.c) */
} mocap__act;

typedef struct mocap__plan {
  mocap__act *act;
  size_t n_act, cap_act;
  mocap__turn *turns;
  size_t n_turns, cap_turns;
  mocap__knot *knots;
  size_t n_knots, cap_knots;
  mocap__stance *st[2];
  size_t n_st[2], cap_st[2];
  mocap__zknot *zk;     /* pelvis height design of the stepping activities */
  size_t n_zk;
  double hip[2][3];     /* hip joint centres in the pelvis frame (right, left) */
  double heel[3], ball[3]; /* contact points in the foot frame (soles at z = 0 when flat) */
  double x0[2], h0;     /* where the plan starts */
  double t_end;         /* plan time covered */
  double t_offset;      /* recording time 0 is plan time t_offset */
  double stride_s;      /* walking stride period */
} mocap__plan;

/* What the activities prescribe at one time (pose.c turns it into poses). */
typedef struct mocap__act_state {
  int kind;              /* MOCAP__ACT_* or -1 (standing) */
  const mocap__act *act; /* the activity, or NULL */
  double a;              /* knee unlock envelope: 0 locked neutral, 1 unlocked */
  double b;              /* walking envelope (speed, oscillations) */
  double pos[2], yaw;    /* pelvis origin projected on the ground, heading */
  double tilt, obliq, rot; /* pelvis tilt (forward +), obliquity, rotation about the heading */
  double knee[2];        /* knee targets (right, left) */
  double phase;          /* walk: gait phase of the right leg, cycles */
  double lean;           /* trunk flexion above the pelvis (spine), rad */
  double neck;           /* neck/head flexion compensating the lean, rad */
  double arm_fwd;        /* shoulder flexion forward, rad (both arms) */
  double elbow;          /* elbow flexion, rad (both) */
  double twist;          /* thorax rotation towards a turn, rad */
} mocap__act_state;

/* Builds the plan of a motion covering the recording of opt (duration,
 * standing_s, no_still_start). hip: the hip joint centres in the pelvis frame;
 * ball: the ball of the foot (the toe joint centre) in the foot frame, which
 * also sets the sole height. MOCAP_OK, MOCAP_E_NOMEM or MOCAP_E_INVALID (a
 * motion the plan does not know). */
int mocap__plan_build(mocap__plan *p, const mocap_sim_options *opt, const double hip[2][3],
                      const double ball[3], mocap_error *err);
void mocap__plan_free(mocap__plan *p);

/* The state of the activities at plan time t. */
void mocap__plan_state(const mocap__plan *p, double t, mocap__act_state *s);

/* The foot f at plan time t (feet.c). In contact the pose is final: the
 * contact point c_local (foot frame: the heel point until the heel rises,
 * then the ball of the foot) stays where it landed. In the swing the
 * orientation is final, and pose.c places the foot from the hip: pa and pb
 * are where the rocker poses about the old ball and the new heel would put
 * it, w blends them, bend shortens the leg; pos is their plain blend, which
 * is their plain blend. */
typedef struct mocap__foot_state {
  int contact;
  double q[4], pos[3];
  double yaw;             /* heading of the foot, rad (unwrapped along its track) */
  double c_local[3];
  double pa[3], pb[3], w, u, bend;
  double tau_to, tau_hs;  /* time since toe off, until heel strike (negative) */
  const double *len_to, *len_hs; /* the leg lengths at both ends (mocap__stance) */
} mocap__foot_state;
void mocap__plan_foot(const mocap__plan *p, int f, double t, mocap__foot_state *fs);

/* Footsteps (feet.c). Starts both feet standing at the plan's start; then
 * mocap__plan_step lands foot f at t_hs on pos/yaw, lifting it from its
 * current stance at t_to (heel off at t_ho). 0 or MOCAP_E_NOMEM. */
int mocap__plan_feet_init(mocap__plan *p);
int mocap__plan_step(mocap__plan *p, int f, double t_ho, double t_to, double t_hs, double t_ff,
                     const double pos[3], double yaw, const mocap__stance *swing);
/* The current (last) stance of foot f. */
const mocap__stance *mocap__plan_last_stance(const mocap__plan *p, int f);

#endif
