/* calib.c: mocap_calib_run (calib.h): still phase, vertical, functional or
 * magnetometer heading, functional sensor offsets, segment lengths, and the
 * JSON report. Reads the template, the recording and the joint centres;
 * writes only the new body, the report and (on request) the report file. */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "calib/calib_internal.h"
#include "core/util.h"
#include "io/atomic.h"
#include "mocap/calib.h"
#include "mocap/quat.h"
#include "mocap/vec3.h"

/* A still-phase mean specific force outside [G_MIN, G_MAX] m/s^2 cannot be
 * gravity: the sensor is not at rest, or its data are not in m/s^2. */
#define CALIB_G_MIN 7.0
#define CALIB_G_MAX 12.5
/* The dominant flexion axis of a ball joint, in both segment frames. */
static const double BALL_FLEXION_AXIS[3] = {0.0, 1.0, 0.0};

mocap_calib_options mocap_calib_options_default(void) {
  mocap_calib_options o;
  memset(&o, 0, sizeof o);
  o.pose = MOCAP_CALIB_POSE_NPOSE;
  o.still_given = 0;
  o.require_still = 0;
  o.still_window_s = MOCAP_CALIB_DEFAULT_STILL_WINDOW_S;
  o.still_min_s = MOCAP_CALIB_DEFAULT_STILL_MIN_S;
  o.still_gyro_max = MOCAP_CALIB_DEFAULT_STILL_GYRO_MAX;
  o.still_acc_var_max = MOCAP_CALIB_DEFAULT_STILL_ACC_VAR_MAX;
  o.height_m = 0.0;
  o.template_height_m = MOCAP_CALIB_DEFAULT_TEMPLATE_HEIGHT_M;
  o.functional = 1;
  o.motion_gyro_min = MOCAP_CALIB_DEFAULT_MOTION_GYRO_MIN;
  o.motion_min_s = MOCAP_CALIB_DEFAULT_MOTION_MIN_S;
  o.axis_max_rms = MOCAP_CALIB_DEFAULT_AXIS_MAX_RMS;
  o.max_samples = MOCAP_CALIB_DEFAULT_MAX_SAMPLES;
  o.max_iterations = MOCAP_CALIB_DEFAULT_MAX_ITERATIONS;
  o.offset_prior = MOCAP_CALIB_DEFAULT_OFFSET_PRIOR;
  o.walk_window_s = MOCAP_CALIB_DEFAULT_WALK_WINDOW_S;
  o.walk_min_speed = MOCAP_CALIB_DEFAULT_WALK_MIN_SPEED;
  return o;
}

int mocap_calib_options_validate(const mocap_calib_options *o, mocap_error *err) {
  if (!o) return mocap_error_set(err, MOCAP_E_INVALID, NULL, 0, "calibration options: NULL");
#define POS(f)                                                                                         \
  if (!(o->f > 0) || !isfinite(o->f))                                                                 \
    return mocap_error_set(err, MOCAP_E_INVALID, NULL, 0, "calibration options: " #f " must be > 0 (got %g)", \
                           (double)o->f);
  POS(still_window_s)
  POS(still_min_s)
  POS(still_gyro_max)
  POS(still_acc_var_max)
  POS(template_height_m)
  POS(motion_gyro_min)
  POS(motion_min_s)
  POS(axis_max_rms)
  POS(offset_prior)
  POS(walk_window_s)
  POS(walk_min_speed)
#undef POS
  if (o->pose != MOCAP_CALIB_POSE_NPOSE)
    return mocap_error_set(err, MOCAP_E_INVALID, NULL, 0, "calibration options: pose: only the N-pose is known");
  if (!(o->height_m >= 0) || !isfinite(o->height_m))
    return mocap_error_set(err, MOCAP_E_INVALID, NULL, 0, "calibration options: height_m must be >= 0 (got %g)",
                           o->height_m);
  if (o->max_samples < 10)
    return mocap_error_set(err, MOCAP_E_INVALID, NULL, 0, "calibration options: max_samples must be >= 10");
  if (o->max_iterations < 1)
    return mocap_error_set(err, MOCAP_E_INVALID, NULL, 0, "calibration options: max_iterations must be >= 1");
  if (o->still_given && (!isfinite(o->still_t0) || !isfinite(o->still_t1) || o->still_t0 < 0 ||
                         o->still_t1 <= o->still_t0))
    return mocap_error_set(err, MOCAP_E_INVALID, NULL, 0,
                           "calibration options: still range: need 0 <= T0 < T1 (got %g:%g)", o->still_t0,
                           o->still_t1);
  return MOCAP_OK;
}

const char *mocap_calib_heading_name(mocap_calib_heading h) {
  switch (h) {
    case MOCAP_CALIB_HEADING_FUNCTIONAL: return "functional";
    case MOCAP_CALIB_HEADING_MAGNETOMETER: return "magnetometer";
    case MOCAP_CALIB_HEADING_TEMPLATE: return "template";
  }
  return "?";
}

void mocap_calib_report_destroy(mocap_calib_report **rp) {
  if (!rp || !*rp) return;
  mocap__free((*rp)->sensors);
  mocap__free(*rp);
  *rp = NULL;
}

/* ---- still phase ---------------------------------------------------------- */

/* Longest run of samples whose centred window (still_window_s) is still for
 * every sensor: all gyroscope norms below still_gyro_max, trace of the
 * accelerometer covariance below still_acc_var_max. [*k0, *k1) is the run;
 * returns its length. */
static size_t detect_still(const mocap_recording *rec, const mocap_calib_options *o, size_t *k0, size_t *k1,
                           int *nomem) {
  size_t n = rec->n_samples;
  size_t half = (size_t)(0.5 * o->still_window_s * rec->rate_hz);
  if (half < 1) half = 1;
  unsigned char *still = mocap__malloc(n);
  double *pre = mocap__calloc((n + 1) * 7, sizeof(double));
  *k0 = *k1 = 0;
  if (!still || !pre) {
    mocap__free(still);
    mocap__free(pre);
    *nomem = 1;
    return 0;
  }
  memset(still, 1, n);
  for (size_t s = 0; s < rec->n_sensors; s++) {
    for (size_t k = 0; k < n; k++) {
      const double *a = MOCAP_REC_ACC(rec, s, k), *g = MOCAP_REC_GYR(rec, s, k);
      double *p = pre + 7 * k, *q = pre + 7 * (k + 1);
      for (int i = 0; i < 3; i++) {
        q[i] = p[i] + a[i];
        q[3 + i] = p[3 + i] + a[i] * a[i];
      }
      q[6] = p[6] + (mocap_vec3_norm(g) >= o->still_gyro_max ? 1.0 : 0.0);
    }
    for (size_t k = 0; k < n; k++) {
      size_t lo = k >= half ? k - half : 0, hi = k + half + 1 < n ? k + half + 1 : n;
      double m = (double)(hi - lo);
      const double *p = pre + 7 * lo, *q = pre + 7 * hi;
      double var = 0;
      for (int i = 0; i < 3; i++) {
        double mean = (q[i] - p[i]) / m;
        var += (q[3 + i] - p[3 + i]) / m - mean * mean;
      }
      if (q[6] - p[6] > 0.5 || var >= o->still_acc_var_max) still[k] = 0;
    }
  }
  size_t best = 0, run = 0;
  for (size_t k = 0; k < n; k++) {
    run = still[k] ? run + 1 : 0;
    if (run > best) {
      best = run;
      *k1 = k + 1;
      *k0 = k + 1 - run;
    }
  }
  mocap__free(still);
  mocap__free(pre);
  return best;
}

/* ---- the driver ------------------------------------------------------------ */

/* What one joint's functional fits found (joints with a sensor on both sides). */
typedef struct joint_fit {
  int sp, sc;            /* sensor indices on the parent and child segment, or -1 */
  int across;            /* sp is on the nearest segment above the parent (which has none) */
  int rigid;             /* the joint does not move (rigid.c): the child's heading is the parent's */
  double rigid_yaw, rigid_ratio;
  double axis_rel;       /* axis_rms over the rate RMS of its samples */
  size_t n;              /* samples used */
  int axis_ok;
  double jp[3], jc[3];   /* axis in each sensor frame, signs matched to the template */
  double axis_rms;
  int pos_ok;
  double op[3], oc[3];   /* joint centre from each sensor, sensor frames */
  double pos_rms;
} joint_fit;

static void append_name(char *buf, size_t cap, const char *name) {
  size_t len = strlen(buf);
  snprintf(buf + len, cap - len, "%s%s", len ? "," : "", name);
}

/* Gathers the motion samples of a sensor pair into ws (9 arrays of [n][3]),
 * evenly thinned to at most max_samples; returns n. */
static size_t gather_pair(const mocap_recording *rec, const mocap_calib_options *o, size_t still0, size_t still1,
                          int s1, int s2, double *ws, size_t cap, mocap__calib_pair *p) {
  size_t N = rec->n_samples, count = 0;
  for (size_t k = 1; k + 1 < N; k++) {
    if (k >= still0 && k < still1) continue;
    if (mocap_vec3_norm(MOCAP_REC_GYR(rec, s1, k)) > o->motion_gyro_min ||
        mocap_vec3_norm(MOCAP_REC_GYR(rec, s2, k)) > o->motion_gyro_min)
      count++;
  }
  size_t stride = count > o->max_samples ? (count + o->max_samples - 1) / o->max_samples : 1;
  double *g1 = ws, *dg1 = ws + 3 * cap, *a1 = ws + 6 * cap, *g2 = ws + 9 * cap, *dg2 = ws + 12 * cap,
         *a2 = ws + 15 * cap;
  size_t n = 0, seen = 0;
  double h = 0.5 * rec->rate_hz;
  for (size_t k = 1; k + 1 < N && n < cap; k++) {
    if (k >= still0 && k < still1) continue;
    if (!(mocap_vec3_norm(MOCAP_REC_GYR(rec, s1, k)) > o->motion_gyro_min ||
          mocap_vec3_norm(MOCAP_REC_GYR(rec, s2, k)) > o->motion_gyro_min))
      continue;
    if (seen++ % stride) continue;
    for (int i = 0; i < 3; i++) {
      g1[3 * n + i] = MOCAP_REC_GYR(rec, s1, k)[i];
      g2[3 * n + i] = MOCAP_REC_GYR(rec, s2, k)[i];
      dg1[3 * n + i] = h * (MOCAP_REC_GYR(rec, s1, k + 1)[i] - MOCAP_REC_GYR(rec, s1, k - 1)[i]);
      dg2[3 * n + i] = h * (MOCAP_REC_GYR(rec, s2, k + 1)[i] - MOCAP_REC_GYR(rec, s2, k - 1)[i]);
      a1[3 * n + i] = MOCAP_REC_ACC(rec, s1, k)[i];
      a2[3 * n + i] = MOCAP_REC_ACC(rec, s2, k)[i];
    }
    n++;
  }
  p->n = n;
  p->g1 = g1, p->dg1 = dg1, p->a1 = a1, p->g2 = g2, p->dg2 = dg2, p->a2 = a2;
  return count;
}

/* Joint offsets: scaled to the height, then the measured joint centres. */
static int set_lengths(mocap_body *b, const mocap_channels *jc, const mocap_calib_options *o,
                       mocap_calib_report *rep, mocap_error *err) {
  rep->length_scale = 1.0;
  if (o->height_m > 0) {
    double f = o->height_m / o->template_height_m;
    rep->length_scale = f;
    for (size_t j = 0; j < b->n_joints; j++)
      for (int i = 0; i < 3; i++) {
        b->joints[j].parent_offset[i] *= f;
        b->joints[j].child_offset[i] *= f;
      }
  }
  if (!jc) return MOCAP_OK;
  /* Each joint's length is the mean distance between its POS tracked point
   * and that of the joint above it (over the rows where both are finite); a
   * child of the root takes half the distance to its mirror joint (r_/l_). */
  const char *jn = o->joint_centres_name ? o->joint_centres_name : "joint centres";
  int used = 0;
  for (size_t j = 0; j < b->n_joints; j++) {
    mocap_joint *J = &b->joints[j];
    const char *name = J->name;
    char alt[128], other[128];
    /* The toe marker stands for the ball of the foot. */
    const char *bf = strstr(name, "ballfoot");
    if (bf) {
      snprintf(alt, sizeof alt, "%.*stoe", (int)(bf - name), name);
      name = alt;
    }
    int cx = mocap_channels_find(jc, name, "POS", "x");
    if (cx < 0) continue;
    int pj = b->segments[J->parent].parent_joint, half = 0;
    const char *pname;
    if (pj >= 0) {
      pname = b->joints[pj].name;
    } else {
      if (strncmp(J->name, "r_", 2) && strncmp(J->name, "l_", 2)) continue;
      snprintf(other, sizeof other, "%c_%s", J->name[0] == 'r' ? 'l' : 'r', J->name + 2);
      pname = other;
      half = 1;
    }
    int px = mocap_channels_find(jc, pname, "POS", "x");
    if (px < 0) continue;
    int cy = mocap_channels_find(jc, name, "POS", "y"), cz = mocap_channels_find(jc, name, "POS", "z");
    int py = mocap_channels_find(jc, pname, "POS", "y"), pz = mocap_channels_find(jc, pname, "POS", "z");
    if (cy < 0 || cz < 0 || py < 0 || pz < 0) continue;
    double sum = 0;
    size_t m = 0;
    for (size_t k = 0; k < jc->n_samples; k++) {
      const double *row = jc->data + k * jc->n_channels;
      double d[3] = {row[cx] - row[px], row[cy] - row[py], row[cz] - row[pz]};
      double dn = mocap_vec3_norm(d);
      if (isfinite(dn)) sum += dn, m++;
    }
    if (m == 0) continue;
    double len = sum / (double)m;
    if (half) len *= 0.5;
    if (!(len > 0.01 && len < 2.0))
      return mocap_error_set(err, MOCAP_E_PARSE, jn, 0,
                             "POS %s: mean distance %.4f m to '%s' is not a body dimension (metres?)", name,
                             len, pname);
    double *po = J->parent_offset;
    double cur = mocap_vec3_norm(po);
    if (cur > 0)
      mocap_vec3_scale(po, len / cur, po);
    used++;
  }
  if (used == 0)
    return mocap_error_set(err, MOCAP_E_PARSE, jn, 0,
                           "no POS channels (x, y, z) named after the body's joints (e.g. r_hip, r_knee)");
  rep->lengths_from_joint_centres = used;
  return MOCAP_OK;
}

int mocap_calib_run(const mocap_body *tmpl, const mocap_recording *rec, const mocap_channels *jcent,
                    const mocap_calib_options *opt, mocap_body **out_body, mocap_calib_report **out_report,
                    mocap_error *err) {
  if (out_body) *out_body = NULL;
  if (out_report) *out_report = NULL;
  if (!tmpl || !rec || !opt || !out_body || !out_report)
    return mocap_error_set(err, MOCAP_E_INVALID, NULL, 0, "mocap_calib_run: NULL argument");
  int rc = mocap_calib_options_validate(opt, err);
  if (rc != MOCAP_OK) return rc;
  const char *rp = rec->path ? rec->path : "recording";
  if (rec->n_sensors != tmpl->n_sensors)
    return mocap_error_set(err, MOCAP_E_INVALID, rp, 0, "holds %zu sensors, the body %zu", rec->n_sensors,
                           tmpl->n_sensors);
  for (size_t s = 0; s < rec->n_sensors; s++)
    if (strcmp(rec->sensor_names[s], tmpl->sensors[s].name))
      return mocap_error_set(err, MOCAP_E_INVALID, rp, 0, "sensor %zu is '%s', the body's is '%s'", s,
                             rec->sensor_names[s], tmpl->sensors[s].name);
  double dur = rec->n_samples > 0 ? (double)(rec->n_samples - 1) / rec->rate_hz : 0.0;
  size_t min_still = (size_t)ceil(opt->still_min_s * rec->rate_hz);
  if (rec->n_samples < min_still || rec->n_samples < 3)
    return mocap_error_set(err, MOCAP_E_PARSE, rp, 0,
                           "recording too short: %.2f s, calibration needs at least %.2f s standing still", dur,
                           opt->still_min_s);

  /* 1. The still phase; without one (and unless require_still), the
   * quietest window stands in for it (quiet.c). */
  size_t k0, k1;
  int detected = !opt->still_given, quiet = 0;
  double quiet_gyro = 0.0;
  if (opt->still_given) {
    if (opt->still_t1 > dur + 0.5 / rec->rate_hz)
      return mocap_error_set(err, MOCAP_E_PARSE, rp, 0, "still range %g:%g s: the recording ends at %.2f s",
                             opt->still_t0, opt->still_t1, dur);
    k0 = (size_t)ceil(opt->still_t0 * rec->rate_hz - 1e-9);
    k1 = (size_t)floor(opt->still_t1 * rec->rate_hz + 1e-9) + 1;
    if (k1 > rec->n_samples) k1 = rec->n_samples;
    if (k1 <= k0 + 1)
      return mocap_error_set(err, MOCAP_E_PARSE, rp, 0, "still range %g:%g s holds fewer than 2 samples",
                             opt->still_t0, opt->still_t1);
  } else {
    int nomem = 0;
    size_t len = detect_still(rec, opt, &k0, &k1, &nomem);
    if (nomem) return mocap_error_set(err, MOCAP_E_NOMEM, NULL, 0, "calibration: out of memory");
    if (len < min_still && !opt->require_still) {
      size_t longest = len;
      quiet = mocap__calib_quietest_window(rec, min_still, &k0, &k1, &quiet_gyro, &nomem) > 0;
      if (nomem) return mocap_error_set(err, MOCAP_E_NOMEM, NULL, 0, "calibration: out of memory");
      if (quiet && opt->log)
        opt->log(opt->log_user,
                 "no still phase (no %.2f s where every gyroscope norm stays below %g rad/s; longest %.2f s): the "
                 "quietest %.2f s, %.2f-%.2f s (mean gyroscope norm up to %.2f rad/s), stands in for the N-pose; "
                 "the orientations are uncertain (%.0f deg), for the solve to estimate",
                 opt->still_min_s, opt->still_gyro_max, (double)longest / rec->rate_hz,
                 (double)(k1 - k0) / rec->rate_hz, (double)k0 / rec->rate_hz, (double)(k1 - 1) / rec->rate_hz,
                 quiet_gyro, MOCAP_CALIB_SIGMA_ORI_QUIET * MOCAP_RAD2DEG);
      if (quiet) len = k1 - k0;
    }
    if (len < min_still)
      return mocap_error_set(err, MOCAP_E_PARSE, rp, 0,
                             "no still phase found: no %.2f s where every sensor's gyroscope norm stays below "
                             "%g rad/s and accelerometer variance below %g (m/s^2)^2 (longest %.2f s); give it "
                             "as a time range",
                             opt->still_min_s, opt->still_gyro_max, opt->still_acc_var_max,
                             (double)len / rec->rate_hz);
  }

  size_t ns = tmpl->n_sensors;
  mocap_calib_report *rep = mocap__calloc(1, sizeof *rep);
  mocap_body *b = NULL;
  joint_fit *fits = mocap__calloc(tmpl->n_joints ? tmpl->n_joints : 1, sizeof *fits);
  double *up = mocap__calloc(ns ? 3 * ns : 1, sizeof(double));
  double *ws = NULL;
  size_t cap = opt->max_samples + 1;
  if (!rep || !fits || !up || (rep->sensors = mocap__calloc(ns ? ns : 1, sizeof *rep->sensors)) == NULL ||
      mocap_body_copy(tmpl, &b) != MOCAP_OK || (ws = mocap__calloc(18 * cap, sizeof(double))) == NULL) {
    rc = mocap_error_set(err, MOCAP_E_NOMEM, NULL, 0, "calibration: out of memory");
    goto fail;
  }
  rep->n_sensors = ns;
  rep->still_detected = detected;
  rep->still_quiet = quiet;
  rep->still_quiet_gyro = quiet_gyro;
  rep->still_t0 = (double)k0 / rec->rate_hz;
  rep->still_t1 = (double)(k1 - 1) / rec->rate_hz;
  rep->still_samples = k1 - k0;

  /* 2. The vertical of each sensor. */
  for (size_t s = 0; s < ns; s++) {
    mocap_calib_sensor_report *sr = &rep->sensors[s];
    double m[3] = {0, 0, 0};
    for (size_t k = k0; k < k1; k++) mocap_vec3_add(m, MOCAP_REC_ACC(rec, s, k), m);
    mocap_vec3_scale(m, 1.0 / (double)(k1 - k0), m);
    double r2 = 0;
    for (size_t k = k0; k < k1; k++) {
      double d[3];
      mocap_vec3_sub(MOCAP_REC_ACC(rec, s, k), m, d);
      r2 += mocap_vec3_dot(d, d);
    }
    sr->still_acc_norm = mocap_vec3_norm(m);
    sr->still_residual = sqrt(r2 / (double)(k1 - k0));
    sr->axis_rms = -1;
    sr->position_rms = -1;
    if (quiet && !(sr->still_acc_norm > CALIB_G_MIN && sr->still_acc_norm < CALIB_G_MAX) && sr->still_acc_norm > 0) {
      /* A sensor that moves: its mean specific force is gravity plus its
       * mean acceleration there; only the direction is taken. */
      if (opt->log)
        opt->log(opt->log_user, "%s: mean specific force %.3f m/s^2 over the quiet window is not gravity: its direction "
                                "taken as the vertical",
                 tmpl->sensors[s].name, sr->still_acc_norm);
    } else if (!(sr->still_acc_norm > CALIB_G_MIN && sr->still_acc_norm < CALIB_G_MAX)) {
      rc = mocap_error_set(err, MOCAP_E_PARSE, rp, 0,
                           "%s: mean specific force %.3f m/s^2 over the still phase %.2f-%.2f s is not gravity "
                           "(expected %g-%g)",
                           tmpl->sensors[s].name, sr->still_acc_norm, rep->still_t0, rep->still_t1, CALIB_G_MIN,
                           CALIB_G_MAX);
      goto fail;
    }
    mocap_vec3_scale(m, 1.0 / sr->still_acc_norm, up + 3 * s);
    /* Default: the template, tilted onto the measured vertical. */
    mocap__calib_tilt_corrected(tmpl->sensors[s].q_bs, up + 3 * s, b->sensors[s].q_bs);
    sr->heading = MOCAP_CALIB_HEADING_TEMPLATE;
  }

  /* 3. Segment lengths (the position priors below use them). */
  rc = set_lengths(b, jcent, opt, rep, err);
  if (rc != MOCAP_OK) goto fail;

  /* 3b. The root's heading from the walking direction (walk_yaw). The root
   * hardly rotates, so its axis fit is poorly conditioned; but it carries
   * the body forward. */
  int root_s = mocap__calib_first_sensor_on(tmpl, tmpl->root), walk_ok = 0;
  if (opt->functional && root_s >= 0 && !quiet) {
    double speed, yaw = mocap__calib_walk_yaw(rec, root_s, k0, k1, b->sensors[root_s].q_bs, rep->sensors[root_s].still_acc_norm,
                                 opt->walk_window_s, &speed);
    rep->walk_speed = speed;
    if (speed >= opt->walk_min_speed) {
      walk_ok = 1;
      double qz[4], qn[4];
      mocap__calib_quat_yaw(yaw, qz);
      mocap_quat_mul(qz, b->sensors[root_s].q_bs, qn);
      mocap_quat_normalize(qn);
      memcpy(b->sensors[root_s].q_bs, qn, sizeof qn);
      mocap_calib_sensor_report *sr = &rep->sensors[root_s];
      sr->heading = MOCAP_CALIB_HEADING_FUNCTIONAL;
      snprintf(sr->heading_joints, sizeof sr->heading_joints, "walking direction");
    }
  }

  /* 4. Reference orientations, for the starts and the signs of the axis
   * fits. The residual of the axis fit cannot tell j from -j, and a wrong
   * sign turns a heading by half a turn; real sensors sit far from the
   * template's guess (60-140 deg on the real trial). The reference only has
   * to be right within 90 deg about the vertical. In order of preference:
   *  - the walking direction each sensor sees (walk_yaw; magnetometer-free);
   *  - the magnetometer: TRIAD at the still phase, every segment facing the
   *    way the root segment does (qmag, also the fall-back heading of step 7);
   *  - the tilt-corrected template. */
  double *qref = mocap__calloc(ns ? 4 * ns : 1, sizeof(double));
  double *qmag = mocap__calloc(ns ? 4 * ns : 1, sizeof(double));
  double *qtilt = mocap__calloc(ns ? 4 * ns : 1, sizeof(double));
  unsigned char *mag_ok = mocap__calloc(ns ? ns : 1, 1);
  if (!qref || !qmag || !qtilt || !mag_ok) {
    mocap__free(qref);
    mocap__free(qmag);
    mocap__free(qtilt);
    mocap__free(mag_ok);
    rc = mocap_error_set(err, MOCAP_E_NOMEM, NULL, 0, "calibration: out of memory");
    goto fail;
  }
  if (rec->mag && root_s >= 0) {
    double mr[3] = {0, 0, 0}, qls[4];
    for (size_t k = k0; k < k1; k++) mocap_vec3_add(mr, MOCAP_REC_MAG(rec, root_s, k), mr);
    if (mocap__calib_triad(up + 3 * root_s, mr, qls) == 0) {
      /* q^{L'B} of the root segment: a rotation about z (both map up to e_z). */
      double qsb[4], qlb[4], xb[3] = {1, 0, 0}, xl[3];
      mocap_quat_conj(b->sensors[root_s].q_bs, qsb);
      mocap_quat_mul(qls, qsb, qlb);
      mocap_quat_rotate(qlb, xb, xl);
      double qbl[4];
      mocap__calib_quat_yaw(-atan2(xl[1], xl[0]), qbl);
      for (size_t s = 0; s < ns; s++) {
        if ((int)s == root_s) continue; /* the reference itself */
        double m[3] = {0, 0, 0}, q[4];
        for (size_t k = k0; k < k1; k++) mocap_vec3_add(m, MOCAP_REC_MAG(rec, s, k), m);
        if (mocap__calib_triad(up + 3 * s, m, q) != 0) continue;
        mocap_quat_mul(qbl, q, qmag + 4 * s);
        mocap_quat_normalize(qmag + 4 * s);
        mag_ok[s] = 1;
      }
    }
  }
  for (size_t s = 0; s < ns; s++) {
    memcpy(qref + 4 * s, mag_ok[s] ? qmag + 4 * s : b->sensors[s].q_bs, 4 * sizeof(double));
    if (!opt->functional || (int)s == root_s || quiet) continue; /* walk_yaw integrates from rest */
    double speed, yaw = mocap__calib_walk_yaw(rec, (int)s, k0, k1, b->sensors[s].q_bs, rep->sensors[s].still_acc_norm,
                                 opt->walk_window_s, &speed);
    if (speed < opt->walk_min_speed) continue;
    double qz[4];
    mocap__calib_quat_yaw(yaw, qz);
    mocap_quat_mul(qz, b->sensors[s].q_bs, qref + 4 * s);
    mocap_quat_normalize(qref + 4 * s);
    if (opt->log && mag_ok[s])
      opt->log(opt->log_user, "%s: walking-direction reference %.1f deg from the magnetometer's (%.2f m/s)",
               tmpl->sensors[s].name, mocap_quat_angle_between(qmag + 4 * s, qref + 4 * s) * MOCAP_RAD2DEG,
               speed);
  }

  /* 5. Joint axes. A child whose parent segment has no sensor (the head
   * under the neck) is paired with the nearest sensor above it; such a fit
   * only serves the child's heading (the joints between add up). The
   * tilt-corrected orientations are kept for the joints that do not move. */
  size_t nj = tmpl->n_joints;
  double motion_max = 0;
  for (size_t s = 0; s < ns; s++) memcpy(qtilt + 4 * s, b->sensors[s].q_bs, 4 * sizeof(double));
  for (size_t j = 0; j < nj; j++) {
    joint_fit *f = &fits[j];
    const mocap_joint *J = &tmpl->joints[j];
    f->sp = mocap__calib_first_sensor_on(tmpl, J->parent);
    f->sc = mocap__calib_first_sensor_on(tmpl, J->child);
    if (f->sp < 0 && f->sc >= 0) f->across = (f->sp = mocap__calib_sensor_above(tmpl, J->parent)) >= 0;
    if (!opt->functional || f->sp < 0 || f->sc < 0) continue;
    mocap__calib_pair pr;
    size_t count = gather_pair(rec, opt, k0, k1, f->sp, f->sc, ws, cap, &pr);
    f->n = pr.n;
    double ms = (double)count / rec->rate_hz;
    if (ms > motion_max) motion_max = ms;
    if (ms < opt->motion_min_s) continue;
    if (mocap__calib_rigid_yaw(&pr, qtilt + 4 * f->sp, qtilt + 4 * f->sc, &f->rigid_yaw, &f->rigid_ratio) &&
        f->rigid_ratio <= MOCAP_CALIB_RIGID_MAX_RATIO) {
      f->rigid = 1;
      if (opt->log)
        opt->log(opt->log_user,
                 "%s: the segments turn together (residual %.3f of the rate RMS): the joint does not move, its axis "
                 "is not fitted",
                 J->name, f->rigid_ratio);
      continue;
    }
    const double *ax = J->type == MOCAP_JOINT_HINGE ? J->axis : BALL_FLEXION_AXIS;
    double jp0[3], jc0[3];
    mocap_quat_rotate_inv(qref + 4 * f->sp, ax, jp0);
    mocap_quat_rotate_inv(qref + 4 * f->sc, ax, jc0);
    /* Seel's cost has local minima: start from the template's axes and from
     * every pair of sensor axes, keep the best. */
    int found = 0;
    for (int st = -1; st < 9; st++) {
      double a1[3] = {0, 0, 0}, a2[3] = {0, 0, 0}, r;
      if (st < 0) {
        memcpy(a1, jp0, sizeof a1);
        memcpy(a2, jc0, sizeof a2);
      } else {
        a1[st / 3] = 1.0;
        a2[st % 3] = 1.0;
      }
      if (mocap__calib_fit_axis(&pr, opt->max_iterations, a1, a2, &r) < 0) continue;
      if (!found || r < f->axis_rms - 1e-9) {
        memcpy(f->jp, a1, sizeof a1);
        memcpy(f->jc, a2, sizeof a2);
        f->axis_rms = r;
        found = 1;
      }
    }
    if (!found) continue;
    /* The fit cannot see the signs: take those of the reference. */
    if (mocap_vec3_dot(f->jp, jp0) < 0) mocap_vec3_scale(f->jp, -1, f->jp);
    if (mocap_vec3_dot(f->jc, jc0) < 0) mocap_vec3_scale(f->jc, -1, f->jc);
    /* Accepted when the residual is small against the motion itself. */
    double g2 = 0;
    for (size_t k = 0; k < pr.n; k++)
      g2 += 0.5 * (mocap_vec3_dot(pr.g1 + 3 * k, pr.g1 + 3 * k) + mocap_vec3_dot(pr.g2 + 3 * k, pr.g2 + 3 * k));
    double grms = sqrt(g2 / (double)pr.n);
    f->axis_rel = f->axis_rms / grms;
    f->axis_ok = f->axis_rms <= opt->axis_max_rms * grms;
    if (opt->log)
      opt->log(opt->log_user, "axis fit %s: %zu samples, RMS %.4f rad/s = %.3f of the rate RMS %.3f rad/s%s",
               J->name, pr.n, f->axis_rms, f->axis_rms / grms, grms, f->axis_ok ? "" : " (rejected)");
  }
  rep->motion_s = motion_max;

  /* 6. Headings: hinge joints first, else the parent joint, else the child
   * joints (the root), else the one fit across a segment without a sensor,
   * on either side, that fits best (the trunk: the spine's twist spoils the
   * fit to the pelvis, 3-10 deg off in simulation, the neck's to the head
   * does not); the least-squares rotation about e_z that maps the
   * tilt-corrected axes onto the segment's axes. */
  for (size_t s = 0; s < ns && opt->functional; s++) {
    int seg = tmpl->sensors[s].segment;
    if (mocap__calib_first_sensor_on(tmpl, seg) != (int)s) continue;
    mocap_calib_sensor_report *sr = &rep->sensors[s];
    if ((int)s == root_s && walk_ok) continue;
    int best_across = -1;
    for (size_t j = 0; j < nj; j++)
      if (fits[j].across && fits[j].axis_ok && (tmpl->joints[j].child == seg || tmpl->sensors[fits[j].sp].segment == seg) &&
          (best_across < 0 || fits[j].axis_rel < fits[best_across].axis_rel))
        best_across = (int)j;
    for (int pass = 0; pass < 4; pass++) {
      double sx = 0, sy = 0, mean[3] = {0, 0, 0}, rms2 = 0;
      int used = 0;
      for (size_t j = 0; j < nj; j++) {
        const mocap_joint *J = &tmpl->joints[j];
        joint_fit *f = &fits[j];
        if (!f->axis_ok) continue;
        if (f->across != (pass == 3) || (pass == 3 && (int)j != best_across)) continue;
        int is_child = J->child == seg, is_parent = J->parent == seg || (f->across && tmpl->sensors[f->sp].segment == seg);
        if (!is_child && !is_parent) continue;
        if (pass == 0 && J->type != MOCAP_JOINT_HINGE) continue;
        if (pass == 1 && !is_child) continue;
        if (pass == 2 && !is_parent) continue;
        const double *ax = J->type == MOCAP_JOINT_HINGE ? J->axis : BALL_FLEXION_AXIS;
        const double *js = is_child ? f->jc : f->jp;
        double w[3];
        mocap_quat_rotate(b->sensors[s].q_bs, js, w);
        /* Rotation about z taking (w_x, w_y) onto (ax_x, ax_y). */
        sx += w[0] * ax[0] + w[1] * ax[1];
        sy += w[0] * ax[1] - w[1] * ax[0];
        mocap_vec3_add(mean, js, mean);
        rms2 += f->axis_rms * f->axis_rms;
        append_name(sr->heading_joints, sizeof sr->heading_joints, J->name);
        used++;
      }
      if (!used) continue;
      if (!(sx * sx + sy * sy > 1e-12)) {
        sr->heading_joints[0] = 0;
        break;
      }
      double qz[4], q[4];
      mocap__calib_quat_yaw(atan2(sy, sx), qz);
      mocap_quat_mul(qz, b->sensors[s].q_bs, q);
      mocap_quat_normalize(q);
      memcpy(b->sensors[s].q_bs, q, sizeof q);
      mocap_vec3_scale(mean, 1.0 / mocap_vec3_norm(mean), sr->axis);
      sr->axis_rms = sqrt(rms2 / used);
      sr->heading = MOCAP_CALIB_HEADING_FUNCTIONAL;
      break;
    }
  }

  /* 7. The magnetometer for the rest, else the tilt-corrected template. */
  for (size_t s = 0; s < ns; s++) {
    if (rep->sensors[s].heading == MOCAP_CALIB_HEADING_FUNCTIONAL || !mag_ok[s]) continue;
    memcpy(b->sensors[s].q_bs, qmag + 4 * s, 4 * sizeof(double));
    rep->sensors[s].heading = MOCAP_CALIB_HEADING_MAGNETOMETER;
  }
  mocap__free(qref);
  mocap__free(qmag);
  mocap__free(mag_ok);

  /* 7a. Across a joint that does not move, the child's heading is its
   * parent's (both share one frame in the N-pose), parents first. */
  for (size_t i = 0; i < nj && opt->functional; i++) {
    const size_t j = (size_t)tmpl->joint_order[i];
    const joint_fit *f = &fits[j];
    if (!f->rigid || mocap__calib_first_sensor_on(tmpl, tmpl->joints[j].child) != f->sc) continue;
    double d[4], qc[4], qz[4], q[4];
    mocap_quat_conj(qtilt + 4 * f->sp, qc);
    mocap_quat_mul(b->sensors[f->sp].q_bs, qc, d); /* the parent's heading since the tilt: a rotation about z */
    mocap__calib_quat_yaw(2.0 * atan2(d[3], d[0]) + f->rigid_yaw, qz);
    mocap_quat_mul(qz, qtilt + 4 * f->sc, q);
    mocap_quat_normalize(q);
    memcpy(b->sensors[f->sc].q_bs, q, sizeof q);
    mocap_calib_sensor_report *sr = &rep->sensors[f->sc];
    sr->heading = MOCAP_CALIB_HEADING_FUNCTIONAL;
    snprintf(sr->heading_joints, sizeof sr->heading_joints, "%s (rigid)", tmpl->joints[j].name);
    sr->axis_rms = -1;
  }
  mocap__free(qtilt);

  /* 7b. The half-turns no axis fit can see (signs.c). */
  if ((rc = mocap__calib_anatomical_signs(b, rec, k0, k1, rep, opt)) != MOCAP_OK) {
    rc = mocap_error_set(err, rc, NULL, 0, "calibration: out of memory");
    goto fail;
  }

  /* 8. Sensor offsets from the joint centres (Seel's position fit) with the
   * calibrated orientations; priors are the template's offsets. */
  for (size_t j = 0; j < nj && opt->functional; j++) {
    joint_fit *f = &fits[j];
    const mocap_joint *J = &b->joints[j];
    if (f->sp < 0 || f->sc < 0 || f->across) continue;
    mocap__calib_pair pr;
    size_t count = gather_pair(rec, opt, k0, k1, f->sp, f->sc, ws, cap, &pr);
    if ((double)count / rec->rate_hz < opt->motion_min_s) continue;
    double d[3], pp[3], pc[3];
    mocap_vec3_sub(J->parent_offset, tmpl->sensors[f->sp].offset, d);
    mocap_quat_rotate_inv(b->sensors[f->sp].q_bs, d, pp);
    mocap_vec3_sub(J->child_offset, tmpl->sensors[f->sc].offset, d);
    mocap_quat_rotate_inv(b->sensors[f->sc].q_bs, d, pc);
    memcpy(f->op, pp, sizeof pp);
    memcpy(f->oc, pc, sizeof pc);
    if (mocap__calib_fit_position(&pr, opt->max_iterations, opt->offset_prior, pp, pc, f->op, f->oc,
                                  &f->pos_rms) < 0)
      continue;
    f->pos_ok = 1;
  }
  for (size_t s = 0; s < ns; s++) {
    int seg = tmpl->sensors[s].segment;
    mocap_calib_sensor_report *sr = &rep->sensors[s];
    if (opt->functional && mocap__calib_first_sensor_on(tmpl, seg) == (int)s) {
      /* The proximal joint, or for the root the mean over its child joints. */
      double sum[3] = {0, 0, 0}, rms2 = 0;
      int used = 0;
      for (int pass = 0; pass < 2 && !used; pass++)
        for (size_t j = 0; j < nj; j++) {
          const mocap_joint *J = &b->joints[j];
          const joint_fit *f = &fits[j];
          if (!f->pos_ok) continue;
          double r[3], v[3];
          if (pass == 0 && J->child == seg) {
            mocap_quat_rotate(b->sensors[s].q_bs, f->oc, v);
            mocap_vec3_sub(J->child_offset, v, r);
          } else if (pass == 1 && J->parent == seg && seg == tmpl->root) {
            mocap_quat_rotate(b->sensors[s].q_bs, f->op, v);
            mocap_vec3_sub(J->parent_offset, v, r);
          } else {
            continue;
          }
          mocap_vec3_add(sum, r, sum);
          rms2 += f->pos_rms * f->pos_rms;
          append_name(sr->offset_joints, sizeof sr->offset_joints, J->name);
          used++;
        }
      if (used) {
        mocap_vec3_scale(sum, 1.0 / used, b->sensors[s].offset);
        sr->offset_functional = 1;
        sr->position_rms = sqrt(rms2 / used);
      }
    }
    memcpy(sr->offset, b->sensors[s].offset, sizeof sr->offset);
    memcpy(sr->q_bs, b->sensors[s].q_bs, sizeof sr->q_bs);
    sr->change_deg = mocap_quat_angle_between(tmpl->sensors[s].q_bs, b->sensors[s].q_bs) * MOCAP_RAD2DEG;
    double d[3];
    mocap_vec3_sub(b->sensors[s].offset, tmpl->sensors[s].offset, d);
    sr->offset_change = mocap_vec3_norm(d);
  }

  mocap__calib_plausibility(tmpl, b, rep, opt);
  if (quiet)
    for (size_t s = 0; s < ns; s++) b->sensors[s].ori_sigma = fmax(b->sensors[s].ori_sigma, MOCAP_CALIB_SIGMA_ORI_QUIET);
  mocap__free(fits);
  mocap__free(up);
  mocap__free(ws);
  *out_body = b;
  *out_report = rep;
  return MOCAP_OK;

fail:
  mocap__free(fits);
  mocap__free(up);
  mocap__free(ws);
  mocap_body_destroy(&b);
  mocap_calib_report_destroy(&rep);
  return rc;
}

/* ---- the report file ---------------------------------------------------------- */

static void json_string(FILE *fp, const char *s) {
  fputc('"', fp);
  for (; s && *s; s++) {
    unsigned char c = (unsigned char)*s;
    if (c == '"' || c == '\\') fprintf(fp, "\\%c", c);
    else if (c < 0x20) fprintf(fp, "\\u%04x", c);
    else fputc(c, fp);
  }
  fputc('"', fp);
}

static void json_vec(FILE *fp, const double *v, int n) {
  fputc('[', fp);
  for (int i = 0; i < n; i++) fprintf(fp, "%s%.10g", i ? ", " : "", v[i]);
  fputc(']', fp);
}

int mocap_calib_report_write(const mocap_calib_report *rep, const mocap_body *body, const char *path,
                             mocap_error *err) {
  if (!rep || !body || !path || rep->n_sensors != body->n_sensors)
    return mocap_error_set(err, MOCAP_E_INVALID, NULL, 0, "mocap_calib_report_write: bad arguments");
  mocap__atomic_file f;
  int rc = mocap__atomic_open(&f, path, err);
  if (rc != MOCAP_OK) return rc;
  FILE *fp = f.fp;
  fprintf(fp,
          "{\n  \"still_phase\": {\"detected\": %s, \"quiet_window\": %s, \"quiet_gyro_rad_s\": %.6g, \"t0_s\": %.6g, "
          "\"t1_s\": %.6g, \"samples\": %zu},\n",
          rep->still_detected ? "true" : "false", rep->still_quiet ? "true" : "false", rep->still_quiet_gyro,
          rep->still_t0, rep->still_t1, rep->still_samples);
  fprintf(fp, "  \"motion_s\": %.6g,\n  \"length_scale\": %.10g,\n  \"lengths_from_joint_centres\": %d,\n",
          rep->motion_s, rep->length_scale, rep->lengths_from_joint_centres);
  fprintf(fp, "  \"anatomical_fraction\": %.6g,\n", rep->anatomical_fraction);
  fprintf(fp, "  \"sensors\": [\n");
  for (size_t s = 0; s < rep->n_sensors; s++) {
    const mocap_calib_sensor_report *r = &rep->sensors[s];
    fprintf(fp, "    {\"name\": ");
    json_string(fp, body->sensors[s].name);
    fprintf(fp, ", \"segment\": ");
    json_string(fp, body->segments[body->sensors[s].segment].name);
    fprintf(fp, ",\n     \"still_acc_norm\": %.8g, \"still_residual\": %.6g,\n     \"heading\": ", r->still_acc_norm,
            r->still_residual);
    json_string(fp, mocap_calib_heading_name(r->heading));
    fprintf(fp, ", \"heading_joints\": ");
    json_string(fp, r->heading_joints);
    fprintf(fp, ", \"axis\": ");
    json_vec(fp, r->axis, 3);
    fprintf(fp, ", \"axis_rms\": %.6g,\n     \"offset_functional\": %s, \"offset_joints\": ", r->axis_rms,
            r->offset_functional ? "true" : "false");
    json_string(fp, r->offset_joints);
    fprintf(fp, ", \"position_rms\": %.6g,\n     \"offset\": ", r->position_rms);
    json_vec(fp, r->offset, 3);
    fprintf(fp, ", \"orientation\": ");
    json_vec(fp, r->q_bs, 4);
    fprintf(fp, ",\n     \"orientation_change_deg\": %.6g, \"offset_change_m\": %.6g", r->change_deg, r->offset_change);
    fprintf(fp, ",\n     \"offset_axis_distance_m\": %.6g, \"offset_limit_m\": %.6g, \"offset_refused\": %s, \"poor_fit\": %s",
            r->offset_axis_distance, r->offset_limit, r->offset_refused ? "true" : "false", r->poor_fit ? "true" : "false");
    fprintf(fp, ", \"half_turned\": %s", r->half_turned ? "true" : "false");
    fprintf(fp, ",\n     \"orientation_sigma_deg\": %.6g, \"offset_sigma_m\": %.6g}%s\n",
            body->sensors[s].ori_sigma * MOCAP_RAD2DEG, body->sensors[s].offset_sigma, s + 1 < rep->n_sensors ? "," : "");
  }
  fprintf(fp, "  ]\n}\n");
  return mocap__atomic_commit(&f, err);
}
