/* gait.c: the simulator's kinematic motion model (docs/simulator.md). Every
 * angle and offset is an amplitude times the activity s(t), a C^3 septic
 * smoothstep, times a smooth periodic function of the gait phase, so poses are
 * C^3 in time and the simulated accelerations and jerks are continuous. */
#include "sim/gait.h"

#include <math.h>
#include <string.h>

#include "mocap/quat.h"

#define MOCAP__PI 3.14159265358979323846
#define MOCAP__RAD (MOCAP__PI / 180.0)

/* Concentrations of the periodic von Mises bumps (width ~ 1/(2 pi sqrt(k))
 * of a cycle); kept moderate so the signals stay smooth at 60 Hz sampling. */
#define VM_KNEE_LOAD 6.0
#define VM_KNEE_SWING 4.0
#define VM_ANKLE_DORSI 3.0
#define VM_ANKLE_PLANTAR 8.0
#define VM_TOE 6.0
/* Phases (fractions of a stride after heel strike) of the ankle and toe events. */
#define PH_ANKLE_DORSI 0.42
#define PH_ANKLE_PLANTAR 0.62
#define PH_TOE 0.58
#define PH_HIP_ABD 0.6

void mocap__gait_init(mocap__gait *g, mocap_sim_motion motion, double standing_s) {
  memset(g, 0, sizeof *g);
  g->motion = motion;
  g->standing_s = standing_s;
  g->ramp_s = MOCAP__GAIT_RAMP_S;
  switch (motion) {
    case MOCAP_SIM_WALK:
      g->cycle_hz = 1.0 / 1.1;
      g->speed = 1.3;
      g->turn_period_s = 40.0;
      g->turn_rad = MOCAP__PI;
      g->bob = 0.0125; /* 2.5 cm peak to peak */
      g->sway = 0.02;
      g->drop = 0.03;
      g->hip_mean = 10.0; g->hip_amp = 20.0; /* +30 / -10 deg */
      g->hip_abd = 4.0; g->hip_rot = 5.0;
      g->knee_base = 3.0; g->knee_load = 12.0; g->knee_load_phase = 0.15;
      g->knee_swing = 57.0; g->knee_swing_phase = 0.72;
      g->ankle_dorsi = 10.0; g->ankle_plantar = 18.0; g->toe_ext = 20.0;
      g->pelvis_tilt = 2.0; g->pelvis_obliq = 4.0; g->pelvis_rot = 5.0;
      g->trunk_lean = 0.0;
      g->arm_swing = 15.0; g->arm_abd = 5.0; g->elbow_mean = 20.0; g->elbow_amp = 8.0;
      break;
    case MOCAP_SIM_JOG:
      g->cycle_hz = 1.0 / 0.72;
      g->speed = 3.0;
      g->turn_period_s = 40.0;
      g->turn_rad = MOCAP__PI;
      g->bob = 0.03; /* 6 cm peak to peak */
      g->sway = 0.01;
      g->drop = 0.05;
      g->hip_mean = 12.0; g->hip_amp = 28.0;
      g->hip_abd = 5.0; g->hip_rot = 6.0;
      g->knee_base = 8.0; g->knee_load = 25.0; g->knee_load_phase = 0.12;
      g->knee_swing = 82.0; g->knee_swing_phase = 0.68;
      g->ankle_dorsi = 15.0; g->ankle_plantar = 22.0; g->toe_ext = 25.0;
      g->pelvis_tilt = 3.0; g->pelvis_obliq = 5.0; g->pelvis_rot = 8.0;
      g->trunk_lean = 8.0;
      g->arm_swing = 25.0; g->arm_abd = 8.0; g->elbow_mean = 80.0; g->elbow_amp = 10.0;
      break;
    case MOCAP_SIM_SQUAT:
      g->cycle_hz = 1.0 / 3.0;
      g->hip_amp = 90.0; g->hip_abd = 10.0;
      g->knee_swing = 100.0;
      g->ankle_dorsi = 25.0;
      g->pelvis_tilt = 15.0;
      g->trunk_lean = 15.0;
      g->arm_swing = 70.0; g->elbow_mean = 10.0;
      break;
    case MOCAP_SIM_STATIC:
    default:
      break;
  }
}

double mocap__gait_smoothstep(double x) {
  if (x <= 0.0) return 0.0;
  if (x >= 1.0) return 1.0;
  double x4 = x * x * x * x;
  return x4 * (35.0 + x * (-84.0 + x * (70.0 - 20.0 * x)));
}

double mocap__gait_smoothstep_integral(double x) {
  if (x <= 0.0) return 0.0;
  if (x >= 1.0) return 0.5 + (x - 1.0); /* int_0^1 = 7 - 14 + 10 - 2.5 = 0.5 */
  double x5 = x * x * x * x * x;
  return x5 * (7.0 + x * (-14.0 + x * (10.0 - 2.5 * x)));
}

double mocap__gait_activity(const mocap__gait *g, double t) {
  if (g->motion == MOCAP_SIM_STATIC) return 0.0;
  return mocap__gait_smoothstep((t - g->standing_s) / g->ramp_s);
}

double mocap__gait_activity_time(const mocap__gait *g, double t) {
  if (g->motion == MOCAP_SIM_STATIC) return 0.0;
  return g->ramp_s * mocap__gait_smoothstep_integral((t - g->standing_s) / g->ramp_s);
}

double mocap__gait_phase(const mocap__gait *g, double t) {
  return g->cycle_hz * mocap__gait_activity_time(g, t);
}

double mocap__gait_heading(const mocap__gait *g, double t) {
  if (g->turn_period_s <= 0.0) return 0.0;
  double tau = mocap__gait_activity_time(g, t);
  /* Heading rate ~ sin(2 pi tau / P): curves left for half a period (a turn
   * of turn_rad), then right back, so the path bends both ways. */
  return 0.5 * g->turn_rad * (1.0 - cos(2.0 * MOCAP__PI * tau / g->turn_period_s));
}

void mocap__gait_velocity(const mocap__gait *g, double t, double v[2]) {
  double sp = g->speed * mocap__gait_activity(g, t);
  double h = mocap__gait_heading(g, t);
  v[0] = sp * cos(h);
  v[1] = sp * sin(h);
}

mocap__gait_joint mocap__gait_joint_kind(const char *name, int *side) {
  static const struct {
    const char *name;
    mocap__gait_joint kind;
  } table[] = {
      {"hip", MOCAP__GJ_HIP},         {"knee", MOCAP__GJ_KNEE},
      {"ankle", MOCAP__GJ_ANKLE},     {"ballfoot", MOCAP__GJ_BALLFOOT},
      {"l5s1", MOCAP__GJ_L5S1},       {"l4l3", MOCAP__GJ_L4L3},
      {"l1t12", MOCAP__GJ_L1T12},     {"t9t8", MOCAP__GJ_T9T8},
      {"t1c7", MOCAP__GJ_T1C7},       {"c1head", MOCAP__GJ_C1HEAD},
      {"c7shoulder", MOCAP__GJ_C7SHOULDER}, {"shoulder", MOCAP__GJ_SHOULDER},
      {"elbow", MOCAP__GJ_ELBOW},     {"wrist", MOCAP__GJ_WRIST},
  };
  int sd = MOCAP__SIDE_NONE;
  if (!name) name = "";
  if (strncmp(name, "r_", 2) == 0) {
    sd = MOCAP__SIDE_RIGHT;
    name += 2;
  } else if (strncmp(name, "l_", 2) == 0) {
    sd = MOCAP__SIDE_LEFT;
    name += 2;
  }
  if (side) *side = sd;
  for (size_t i = 0; i < sizeof table / sizeof table[0]; ++i)
    if (strcmp(name, table[i].name) == 0) {
      /* Limb joints need a side and spine joints must not have one. */
      int limb = table[i].kind == MOCAP__GJ_HIP || table[i].kind == MOCAP__GJ_KNEE ||
                 table[i].kind == MOCAP__GJ_ANKLE || table[i].kind == MOCAP__GJ_BALLFOOT ||
                 table[i].kind == MOCAP__GJ_C7SHOULDER || table[i].kind == MOCAP__GJ_SHOULDER ||
                 table[i].kind == MOCAP__GJ_ELBOW || table[i].kind == MOCAP__GJ_WRIST;
      if (limb != (sd != MOCAP__SIDE_NONE)) break;
      return table[i].kind;
    }
  if (side) *side = MOCAP__SIDE_NONE;
  return MOCAP__GJ_UNKNOWN;
}

/* Periodic von Mises bump of height 1 at phase mu (cycles). */
static double vm(double phi, double mu, double kappa) {
  return exp(kappa * (cos(2.0 * MOCAP__PI * (phi - mu)) - 1.0));
}

static double cyc(double phi) { return cos(2.0 * MOCAP__PI * phi); }
static double syc(double phi) { return sin(2.0 * MOCAP__PI * phi); }

/* Squat depth in [0, 1]: 0 standing, 1 at the bottom. */
static double squat_depth(const mocap__gait *g, double t) {
  double phi = mocap__gait_phase(g, t);
  return mocap__gait_activity(g, t) * 0.5 * (1.0 - cyc(phi));
}

void mocap__gait_joint_angles(const mocap__gait *g, mocap__gait_joint kind, int side, double t,
                              double deg[3]) {
  deg[0] = deg[1] = deg[2] = 0.0;
  if (g->motion == MOCAP_SIM_STATIC || kind == MOCAP__GJ_UNKNOWN) return;
  double s = mocap__gait_activity(g, t);
  if (s == 0.0) return;
  /* f: flexion in the angles.h sense; a, r: right-side abduction/rotation in
   * the angles.h sense (right abduction is a negative x rotation, right
   * internal rotation a positive z rotation). */
  double f = 0.0, a = 0.0, r = 0.0;
  if (g->motion == MOCAP_SIM_SQUAT) {
    double d = squat_depth(g, t);
    switch (kind) {
      case MOCAP__GJ_HIP: f = -g->hip_amp * d; a = -g->hip_abd * d; break;
      case MOCAP__GJ_KNEE: f = g->knee_swing * d; break;
      case MOCAP__GJ_ANKLE: f = -g->ankle_dorsi * d; break;
      case MOCAP__GJ_L5S1: case MOCAP__GJ_L4L3: case MOCAP__GJ_L1T12: case MOCAP__GJ_T9T8:
        f = 0.25 * g->trunk_lean * d; break;
      case MOCAP__GJ_T1C7: f = -0.5 * (g->trunk_lean + g->pelvis_tilt) * d; break;
      case MOCAP__GJ_SHOULDER: f = -g->arm_swing * d; break;
      case MOCAP__GJ_ELBOW: f = -g->elbow_mean * d; break;
      default: break;
    }
  } else {
    double phi = mocap__gait_phase(g, t);
    double ps = phi + (side == MOCAP__SIDE_LEFT ? 0.5 : 0.0);
    switch (kind) {
      case MOCAP__GJ_HIP:
        f = -(g->hip_mean + g->hip_amp * cyc(ps));
        a = -g->hip_abd * cyc(ps - PH_HIP_ABD);
        r = g->hip_rot * syc(ps);
        break;
      case MOCAP__GJ_KNEE:
        f = g->knee_base + g->knee_load * vm(ps, g->knee_load_phase, VM_KNEE_LOAD) +
            g->knee_swing * vm(ps, g->knee_swing_phase, VM_KNEE_SWING);
        break;
      case MOCAP__GJ_ANKLE:
        f = -g->ankle_dorsi * vm(ps, PH_ANKLE_DORSI, VM_ANKLE_DORSI) +
            g->ankle_plantar * vm(ps, PH_ANKLE_PLANTAR, VM_ANKLE_PLANTAR);
        break;
      case MOCAP__GJ_BALLFOOT: f = -g->toe_ext * vm(ps, PH_TOE, VM_TOE); break;
      case MOCAP__GJ_L5S1: case MOCAP__GJ_L4L3: case MOCAP__GJ_L1T12: case MOCAP__GJ_T9T8:
        /* The spine shares the lean and turns the thorax back against the
         * pelvis rotation. */
        f = 0.25 * g->trunk_lean;
        r = -0.25 * g->pelvis_rot * cyc(ps);
        break;
      case MOCAP__GJ_SHOULDER:
        /* Arms swing opposite to the leg of the same side. */
        f = -g->arm_swing * cyc(ps + 0.5);
        a = -g->arm_abd;
        break;
      case MOCAP__GJ_ELBOW: f = -(g->elbow_mean + g->elbow_amp * cyc(ps + 0.5)); break;
      default: break;
    }
    f *= s;
    a *= s;
    r *= s;
  }
  deg[0] = f;
  /* The left side is the mirror image through the sagittal plane (y -> -y),
   * which keeps y rotations and negates x and z rotations. */
  deg[1] = side == MOCAP__SIDE_LEFT ? -a : a;
  deg[2] = side == MOCAP__SIDE_LEFT ? -r : r;
}

static void quat_axis(int axis, double angle, double q[4]) {
  q[0] = cos(0.5 * angle);
  q[1] = q[2] = q[3] = 0.0;
  q[1 + axis] = sin(0.5 * angle);
}

void mocap__gait_pelvis(const mocap__gait *g, double t, double q[4], double offset[3]) {
  double h = mocap__gait_heading(g, t);
  double s = mocap__gait_activity(g, t);
  double rot = 0.0, tilt = 0.0, obliq = 0.0, lat = 0.0, up = 0.0;
  if (g->motion == MOCAP_SIM_SQUAT) {
    tilt = g->pelvis_tilt * squat_depth(g, t);
  } else if (g->motion != MOCAP_SIM_STATIC && s > 0.0) {
    double phi = mocap__gait_phase(g, t);
    rot = s * g->pelvis_rot * cyc(phi);      /* right side forward at right heel strike */
    tilt = s * g->pelvis_tilt * cyc(2.0 * phi);
    obliq = -s * g->pelvis_obliq * syc(phi); /* swing side drops */
    lat = -s * g->sway * syc(phi);           /* towards the stance leg */
    up = -s * (g->bob * cyc(2.0 * phi) + g->drop); /* lowest at double support */
  }
  double qz[4], qy[4], qx[4], t1[4];
  quat_axis(2, h + rot * MOCAP__RAD, qz);
  quat_axis(1, tilt * MOCAP__RAD, qy);
  quat_axis(0, obliq * MOCAP__RAD, qx);
  mocap_quat_mul(qz, qy, t1);
  mocap_quat_mul(t1, qx, q);
  offset[0] = -sin(h) * lat;
  offset[1] = cos(h) * lat;
  offset[2] = up;
}
