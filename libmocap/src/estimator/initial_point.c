/* initial_point.c: where the Gauss-Newton iteration starts (docs/model.md,
 * "The initial point"): each sensor's first orientation and initial gyroscope
 * bias from what the recording shows (a still start, a still phase later on,
 * or neither), then the kinematic initial point of every variable. Reads the
 * recording and the detection, writes the estimator's variables. */
#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "core/util.h"
#include "estimator/estimator_internal.h"
#include "mocap/quat.h"
#include "mocap/vec3.h"

/* q^{LS} from a specific force f (up, when still) and a magnetic direction m,
 * both in S (TRIAD): L's z is up, x is magnetic north (horizontal). Without a
 * magnetometer the heading is the horizontal part of the sensor's x axis. */
static void triad(const double f[3], const double *m, double q[4]) {
  double z[3], x[3], y[3], n = mocap_vec3_norm(f);
  mocap_vec3_scale(f, 1.0 / n, z);
  double ref[3] = {1, 0, 0};
  if (m) memcpy(ref, m, sizeof ref);
  double d = mocap_vec3_dot(ref, z);
  mocap_vec3_axpy(ref, -d, z, x);
  if (mocap_vec3_norm(x) < 1e-6) { /* field (or x) along gravity: pick any horizontal */
    double alt[3] = {0, 1, 0};
    d = mocap_vec3_dot(alt, z);
    mocap_vec3_axpy(alt, -d, z, x);
  }
  mocap_vec3_scale(x, 1.0 / mocap_vec3_norm(x), x);
  mocap_vec3_cross(z, x, y);
  /* Rows of R^{LS} are L's axes expressed in S. */
  double R[9] = {x[0], x[1], x[2], y[0], y[1], y[2], z[0], z[1], z[2]};
  mocap_quat_from_rotmat(R, q);
}

/* Means over samples [b, e) of sensor s: gyroscope, specific force and (if
 * present) field direction. */
static void means(const mocap_recording *rec, size_t s, size_t b, size_t e, double g[3], double f[3], double m[3]) {
  memset(g, 0, 3 * sizeof *g);
  memset(f, 0, 3 * sizeof *f);
  memset(m, 0, 3 * sizeof *m);
  const double w = 1.0 / (double)(e - b);
  for (size_t k = b; k < e; ++k)
    for (int a = 0; a < 3; ++a) {
      g[a] += MOCAP_REC_GYR(rec, s, k)[a] * w;
      f[a] += MOCAP_REC_ACC(rec, s, k)[a] * w;
      if (rec->mag) m[a] += MOCAP_REC_MAG(rec, s, k)[a] * w;
    }
}

/* The rotation about L's z that best turns the frame R_a onto R_b (both
 * R^{LX}): psi = atan2(sum (a_i x b_i)_z, sum a_i . b_i) over the horizontal
 * parts of their axes. */
static double heading_to(const double Ra[9], const double Rb[9]) {
  double s = 0.0, c = 0.0;
  for (int i = 0; i < 3; ++i) {
    const double ax = Ra[i], ay = Ra[3 + i], bx = Rb[i], by = Rb[3 + i];
    s += ax * by - ay * bx;
    c += ax * bx + ay * by;
  }
  return atan2(s, c);
}

/* The filter's first orientation q (q^{ES}, a heading of its own) turned
 * about the vertical so that L's x axis is magnetic north, as TRIAD makes it
 * for a still sensor: the field seen over the first
 * MOCAP_ESTIMATOR_MAG_START_S, rotated into E by the filter's orientations
 * and averaged, has its horizontal part along x. */
static void magnetic_heading(const mocap_estimator *e, const mocap_recording *rec, size_t s, double q[4]) {
  const double *fq = e->filter_q[s];
  size_t n = (size_t)ceil(MOCAP_ESTIMATOR_MAG_START_S * rec->rate_hz);
  if (n < 1) n = 1;
  if (n > rec->n_samples) n = rec->n_samples;
  double mE[3] = {0, 0, 0}, m[3], qz[4], qn[4], axis[3] = {0, 0, 1};
  for (size_t k = 0; k < n; ++k) {
    mocap_quat_rotate(fq + 4 * k, MOCAP_REC_MAG(rec, s, k), m);
    mocap_vec3_add(mE, m, mE);
  }
  if (hypot(mE[0], mE[1]) < 1e-9) return; /* a vertical field: no heading, keep the filter's */
  mocap_quat_from_axis_angle(axis, -atan2(mE[1], mE[0]), qz);
  mocap_quat_mul(qz, q, qn);
  memcpy(q, qn, sizeof qn);
}

/* Biases, the pre-integration's linearisation point: the mean rate of the
 * sensor's first still phase (a constant bias is what the model says); for a
 * sensor never still, the orientation filter's mean bias estimate, and its
 * orientations kept for the initial point (filter_start.c). */
int mocap__est_initial_biases(mocap_estimator *e, const mocap_recording *rec) {
  for (size_t s = 0; s < e->ns; ++s) {
    double g[3], f[3], m[3];
    memset(e->bias0 + 3 * s, 0, 3 * sizeof(double));
    if (e->det->still[s].n == 0) {
      if (e->opt.init == MOCAP_INIT_KINEMATIC && mocap__est_filter_start(e, rec, s)) return MOCAP_E_NOMEM;
      continue;
    }
    const mocap_interval *iv = &e->det->still[s].v[0];
    means(rec, s, iv->begin, iv->end, g, f, m);
    memcpy(e->bias0 + 3 * s, g, sizeof g);
  }
  return MOCAP_OK;
}

int mocap__est_first_orientations(mocap_estimator *e, const mocap_recording *rec, mocap_error *err) {
  const char *path = rec->path ? rec->path : "recording";
  double *chain = mocap__malloc(e->N * 4 * sizeof *chain);
  if (!chain) return mocap_error_set(err, MOCAP_E_NOMEM, NULL, 0, "out of memory");
  double zero[3] = {0, 0, 0}, ident[4] = {1, 0, 0, 0};
  for (size_t s = 0; s < e->ns; ++s) {
    double g[3], f[3], m[3], q[4];
    const mocap_intervals *still = &e->det->still[s];
    e->start_still[s] = (char)mocap_detect_in(still, 0);
    if (still->n > 0) {
      /* TRIAD at the first still phase; when it is not at the start, the
       * gyroscope (less that phase's bias) carries it back to step 0. The
       * prior on the first orientation uses only what is measured at step 0
       * (motion_priors.c); this is the initial point. */
      const mocap_interval *iv = &still->v[0];
      means(rec, s, iv->begin, iv->end, g, f, m);
      triad(f, rec->mag ? m : NULL, q);
      size_t ts = (iv->begin + e->k - 1) / e->k; /* first step inside the phase */
      if (ts >= e->N) ts = e->N - 1;
      if (ts > 0) {
        double qc[4], qt[4];
        mocap_preint_chain(e->pi[s], zero, zero, ident, NULL, NULL, chain);
        mocap_quat_conj(chain + 4 * ts, qc);
        mocap_quat_mul(q, qc, qt);
        memcpy(q, qt, sizeof q);
      }
    } else if (e->filter_q[s]) {
      /* Never still: the orientation filter's first orientation, its
       * heading from the magnetometer when there is one (the heading prior,
       * motion_priors.c, is then init_heading wide around it); without one
       * the turn onto the root's heading below. */
      memcpy(q, e->filter_q[s], sizeof q);
      if (rec->mag) magnetic_heading(e, rec, s, q);
    } else {
      /* Neither: the first sample (the paper's way), as good as the motion
       * lets the accelerometer see gravity there. */
      memcpy(f, MOCAP_REC_ACC(rec, s, 0), sizeof f);
      if (rec->mag) memcpy(m, MOCAP_REC_MAG(rec, s, 0), sizeof m);
      if (mocap_vec3_norm(f) < 1e-3) {
        mocap__free(chain);
        return mocap_error_set(err, MOCAP_E_MODEL, path, 0, "sensor '%s': no gravity in its first accelerometer sample",
                               rec->sensor_names[s]);
      }
      triad(f, rec->mag ? m : NULL, q);
    }
    mocap_quat_normalize(q);
    memcpy(e->q0 + 4 * s, q, sizeof q);
    e->usage.start_still_sensors += (size_t)e->start_still[s];
  }
  mocap__free(chain);
  /* Without a magnetometer every sensor's heading above is its own x axis',
   * unrelated to the others'. The initial point then turns each segment to
   * face the way the root segment faces at step 0 (true of standing, sitting
   * and walking alike, to tens of degrees), so the joints start untwisted. */
  if (!rec->mag && e->ns > 0) {
    const mocap_body *B = e->body;
    double qr[4], Rr[9], qsb[4];
    const size_t r = (size_t)(e->ma_sensor >= 0 ? e->ma_sensor : 0);
    mocap_quat_conj(B->sensors[r].q_bs, qsb);
    mocap_quat_mul(e->q0 + 4 * r, qsb, qr);
    mocap_quat_to_rotmat(qr, Rr);
    for (size_t s = 0; s < e->ns; ++s) {
      if (s == r) continue;
      double qb[4], Rb[9], qz[4], qn[4], axis[3] = {0, 0, 1};
      mocap_quat_conj(B->sensors[s].q_bs, qsb);
      mocap_quat_mul(e->q0 + 4 * s, qsb, qb);
      mocap_quat_to_rotmat(qb, Rb);
      mocap_quat_from_axis_angle(axis, heading_to(Rb, Rr), qz);
      mocap_quat_mul(qz, e->q0 + 4 * s, qn);
      mocap_quat_normalize(qn);
      memcpy(e->q0 + 4 * s, qn, sizeof qn);
    }
  }
  return MOCAP_OK;
}

/* The kinematic initial point (docs/model.md). */
int mocap__est_initialise(mocap_estimator *e) {
  const mocap_body *B = e->body;
  const size_t N = e->N;
  double *segq = mocap__malloc((e->nseg * 4 + 1) * sizeof *segq), *segp = mocap__malloc((e->nseg * 3 + 1) * sizeof *segp);
  double *chainq = mocap__malloc(N * 4 * sizeof *chainq);
  char *done = mocap__malloc(e->nseg + 1);
  /* The root sensor's position by dead reckoning from rest at the origin
   * when it starts still, for the first MOCAP_ESTIMATOR_DR_S seconds and then
   * held: over a few seconds it starts the solver metres closer to a walk
   * than the origin would; over minutes its quadratic drift (gravity leaking
   * through a fraction of a degree of tilt) would start it further away.
   * From a moving start the velocity is unknown, and the origin is kept. */
  const int dr = e->ma_sensor >= 0 && e->start_still[e->ma_sensor] &&
                 B->sensors[e->ma_sensor].segment == B->root && e->opt.init == MOCAP_INIT_KINEMATIC;
  double *rootp = dr ? mocap__malloc(N * 3 * sizeof *rootp) : NULL;
  if (!segq || !segp || !chainq || !done || (dr && !rootp)) {
    mocap__free(segq), mocap__free(segp), mocap__free(chainq), mocap__free(done), mocap__free(rootp);
    return MOCAP_E_NOMEM;
  }
  memset(e->x, 0, mocap__est_x_len(e) * sizeof *e->x);
  for (size_t s = 0; s < e->ns; ++s) {
    memcpy(mocap__est_bias(e, s), e->bias0 + 3 * s, 3 * sizeof(double));
    memcpy(mocap__est_cal_q(e, s), B->sensors[s].q_bs, 4 * sizeof(double));
    memcpy(mocap__est_cal_r(e, s), B->sensors[s].offset, 3 * sizeof(double));
  }
  for (size_t t = 0; t < N; ++t) {
    for (size_t s = 0; s < e->ns; ++s) mocap_quat_identity(mocap__est_sensor_q(e, t, s));
    for (size_t j = 0; j < e->nseg; ++j) mocap_quat_identity(mocap__est_seg_q(e, t, j));
  }
  if (e->opt.init == MOCAP_INIT_ZERO) {
    for (size_t s = 0; s < e->ns; ++s) memcpy(mocap__est_sensor_q(e, 0, s), e->q0 + 4 * s, 4 * sizeof(double));
    goto done;
  }
  /* Orientations: each sensor's gyroscope (less the initial bias) integrated
   * from its first orientation; a never-still sensor's from the filter. */
  double zero[3] = {0, 0, 0};
  for (size_t s = 0; s < e->ns; ++s) {
    if (e->filter_q[s])
      mocap__est_filter_orientations(e, s, chainq);
    else
      mocap_preint_chain(e->pi[s], zero, zero, e->q0 + 4 * s, NULL, NULL, chainq);
    for (size_t t = 0; t < N; ++t) memcpy(mocap__est_sensor_q(e, t, s), chainq + 4 * t, 4 * sizeof(double));
  }
  if (rootp) mocap_preint_chain(e->pi[e->ma_sensor], zero, zero, e->q0 + 4 * (size_t)e->ma_sensor, rootp, NULL, NULL);
  /* Segments from their first sensor; segments without one follow their
   * parent. Positions by forward kinematics from the root. */
  const size_t tdr = (size_t)(MOCAP_ESTIMATOR_DR_S / e->T);
  for (size_t t = 0; t < N; ++t) {
    for (size_t j = 0; j < e->nseg; ++j) mocap_quat_identity(segq + 4 * j);
    memset(done, 0, e->nseg);
    for (size_t s = 0; s < e->ns; ++s) {
      int j = B->sensors[s].segment;
      if (done[j]) continue;
      double qsb[4];
      mocap_quat_conj(B->sensors[s].q_bs, qsb);
      mocap_quat_mul(mocap__est_sensor_q(e, t, s), qsb, segq + 4 * j);
      done[j] = 1;
    }
    for (size_t k = 0; k < e->nj; ++k) {
      const mocap_joint *J = &B->joints[B->joint_order[k]];
      if (!done[J->child]) {
        memcpy(segq + 4 * J->child, segq + 4 * J->parent, 4 * sizeof(double));
        done[J->child] = 1;
      }
    }
    double root[3] = {0, 0, 0};
    if (rootp) {
      /* root origin = sensor position - R^{LB} r_S^B */
      const mocap_sensor *S = &B->sensors[e->ma_sensor];
      double r[3];
      mocap_quat_rotate(segq + 4 * S->segment, S->offset, r);
      mocap_vec3_sub(rootp + 3 * (t < tdr ? t : tdr < N ? tdr : N - 1), r, root);
    }
    mocap_body_forward_kinematics(B, segq, root, segp);
    for (size_t j = 0; j < e->nseg; ++j) {
      memcpy(mocap__est_seg_q(e, t, j), segq + 4 * j, 4 * sizeof(double));
      memcpy(mocap__est_seg_p(e, t, j), segp + 3 * j, 3 * sizeof(double));
    }
    for (size_t s = 0; s < e->ns; ++s) {
      int j = B->sensors[s].segment;
      double r[3];
      mocap_quat_rotate(segq + 4 * j, B->sensors[s].offset, r);
      mocap_vec3_add(segp + 3 * j, r, mocap__est_sensor_p(e, t, s));
    }
  }
  /* Velocities by central differences of those positions. */
  for (size_t s = 0; s < e->ns; ++s)
    for (size_t t = 0; t < N && N > 1; ++t) {
      size_t a = t > 0 ? t - 1 : 0, b = t + 1 < N ? t + 1 : N - 1;
      double d[3];
      mocap_vec3_sub(mocap__est_sensor_p(e, b, s), mocap__est_sensor_p(e, a, s), d);
      mocap_vec3_scale(d, 1.0 / ((double)(b - a) * e->T), mocap__est_sensor_v(e, t, s));
    }
done:
  mocap__free(rootp);
  mocap__free(segq);
  mocap__free(segp);
  mocap__free(chainq);
  mocap__free(done);
  return MOCAP_OK;
}
