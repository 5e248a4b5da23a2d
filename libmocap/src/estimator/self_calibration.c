/* self_calibration.c: the sensor-to-segment calibration as unknowns of the
 * MAP problem (docs/model.md, "Self-calibration"; the paper's future work).
 * Each sensor's q^{BS} (and, with offsets, its offset r^B_S) becomes one
 * global block, constant over the recording, with a prior centred on the
 * body file's value: N(0, sigma^2) on the rotation vector from it, and on the
 * offset; sigma is the body's orientation_sigma / offset_sigma (written by
 * `mocap calibrate`) or noise.calib_ori / calib_offset. The joint constraints,
 * the hinge terms and the dynamics then estimate it jointly with the motion:
 * a segment frame is tied to its sensor only through the placement terms, so
 * a wrong q^{BS} shows as joint centres that move against the sensors'
 * accelerations and as knees that do not turn about their hinge. */
#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "core/util.h"
#include "estimator/estimator_internal.h"
#include "mocap/quat.h"
#include "mocap/vec3.h"

const char *mocap_selfcal_name(mocap_selfcal s) {
  switch (s) {
    case MOCAP_SELFCAL_FIXED: return "fixed";
    case MOCAP_SELFCAL_ROTATION: return "rotation";
    case MOCAP_SELFCAL_ROTATION_OFFSET: return "rotation+offset";
    default: return "auto";
  }
}

mocap_selfcal mocap__est_selfcal_mode(const mocap_body *body, mocap_selfcal requested) {
  if (requested != MOCAP_SELFCAL_AUTO) return requested;
  /* A body that states an uncertain calibration (standard deviations above
   * the certainty limits, as `mocap calibrate` writes them) gets it
   * estimated; a body that states none (a template, or mountings measured by
   * hand) or only tiny ones is taken as it is, the paper's assumption. */
  for (size_t s = 0; s < body->n_sensors; ++s) {
    const mocap_sensor *S = &body->sensors[s];
    if (S->ori_sigma > MOCAP_ESTIMATOR_CALIB_CERTAIN_ORI || S->offset_sigma > MOCAP_ESTIMATOR_CALIB_CERTAIN_OFFSET)
      return MOCAP_SELFCAL_ROTATION_OFFSET;
  }
  return MOCAP_SELFCAL_FIXED;
}

static double sigma_ori(const mocap_estimator *e, size_t s) {
  const double v = e->body->sensors[s].ori_sigma;
  return v > 0 ? v : e->opt.noise.calib_ori;
}
static double sigma_off(const mocap_estimator *e, size_t s) {
  const double v = e->body->sensors[s].offset_sigma;
  return v > 0 ? v : e->opt.noise.calib_offset;
}

/* Under AUTO every offset is estimated but only the uncertain rotations: a
 * sensor's rotation whose stated standard deviation is within
 * MOCAP_ESTIMATOR_CALIB_CERTAIN_ORI is held as given. The joint positions
 * fix the offsets well (to millimetres in simulation) but some rotations only
 * in part: the root's turn about the line through the hips changes no joint
 * position. Measured on the simulated 11-minute mixed recording, seed 2 (one
 * shank offset refused by `mocap calibrate`, so the template's, 5 cm): with
 * every rotation estimated, the pelvis's wandered from 0.29 to 2.97 deg off
 * the truth; with the certain ones held, none moved. */
/* The root sensor's rotation is held under AUTO too, whatever its stated
 * deviation: its turn about the vertical trades with the heading of the
 * whole body (the heading gauge is that sensor's, motion_priors.c), which no
 * IMU sees, and is told apart only by the pelvis's small tilts. Estimated,
 * it is a long curved valley: on the real S02 trial cut to 6 and 8 s of walk
 * with no still phase (calibrated from the quietest window, every rotation
 * 10 deg uncertain, now 20) the solve took 49 and more than 50 iterations; with the
 * root's held, 10 and 9, and the same knee angles within 0.05 deg
 * (docs/calibration.md, "Without a still phase"). */
static int ori_held(const mocap_estimator *e, size_t s) {
  return e->opt.self_calibration == MOCAP_SELFCAL_AUTO &&
         (sigma_ori(e, s) <= MOCAP_ESTIMATOR_CALIB_CERTAIN_ORI || (int)s == e->ma_sensor);
}
static int off_held(const mocap_estimator *e, size_t s) {
  (void)s;
  return e->usage.self_calibration != MOCAP_SELFCAL_ROTATION_OFFSET;
}

int mocap__est_calibration_data(mocap_estimator *e) {
  e->cal_qprior = mocap__calloc(e->ns + 1, sizeof *e->cal_qprior);
  e->cal_rprior = mocap__calloc(e->ns + 1, sizeof *e->cal_rprior);
  if (!e->cal_qprior || !e->cal_rprior) return MOCAP_E_NOMEM;
  for (size_t s = 0; s < e->ns; ++s) {
    const mocap_sensor *S = &e->body->sensors[s];
    mocap_term_ori_prior *q = &e->cal_qprior[s];
    memcpy(q->q0, S->q_bs, sizeof q->q0);
    memset(q->sqrt_info, 0, sizeof q->sqrt_info);
    for (int a = 0; a < 3; ++a) q->sqrt_info[4 * a] = 1.0 / sigma_ori(e, s); /* isotropic: any frame */
    mocap_term_vec_prior *r = &e->cal_rprior[s];
    r->n = 3;
    memcpy(r->mean, S->offset, 3 * sizeof(double));
    for (int a = 0; a < 3; ++a) r->sigma[a] = sigma_off(e, s);
  }
  return MOCAP_OK;
}

int mocap__est_add_calibration(mocap_estimator *e, mocap__est_blocks *b) {
  mocap_problem *P = e->problem;
  const mocap_selfcal mode = e->usage.self_calibration;
  for (size_t s = 0; s < e->ns; ++s) {
    b->cq[s] = b->cr[s] = -1;
    if (mode == MOCAP_SELFCAL_FIXED) continue;
    /* Both blocks exist whenever the calibration is estimated (the placement
     * terms read them); a part held as given is a constant block without
     * its prior. */
    int k = mocap_problem_add_block(P, mocap__est_cal_q(e, s), 4, MOCAP_BLOCK_QUATERNION, MOCAP_STAGE_NONE);
    if (k < 0) return k;
    b->cq[s] = k;
    int b1[1] = {k}, st;
    if (ori_held(e, s)) {
      if ((st = mocap_problem_set_constant(P, k, 1))) return st;
    } else {
      if ((st = mocap_problem_add_residual(P, mocap_term_ori_prior_eval, &e->cal_qprior[s], 3, 1, b1, NULL)) < 0)
        return st;
      e->usage.selfcal_rotations++;
    }
    if (mode != MOCAP_SELFCAL_ROTATION_OFFSET) continue;
    k = mocap_problem_add_block(P, mocap__est_cal_r(e, s), 3, MOCAP_BLOCK_EUCLIDEAN, MOCAP_STAGE_NONE);
    if (k < 0) return k;
    b->cr[s] = k;
    b1[0] = k;
    if (off_held(e, s)) {
      if ((st = mocap_problem_set_constant(P, k, 1))) return st;
    } else {
      if ((st = mocap_problem_add_residual(P, mocap_term_vec_prior_eval, &e->cal_rprior[s], 3, 1, b1, NULL)) < 0)
        return st;
      e->usage.selfcal_offsets++;
    }
  }
  return MOCAP_OK;
}

int mocap_estimator_body(const mocap_estimator *e, mocap_body **out) {
  if (!e || !out) return MOCAP_E_INVALID;
  int st = mocap_body_copy(e->body, out);
  if (st) return st;
  for (size_t s = 0; s < e->ns; ++s) {
    mocap_sensor *S = &(*out)->sensors[s];
    const mocap_selfcal mode = e->usage.self_calibration;
    if (mode != MOCAP_SELFCAL_FIXED) {
      memcpy(S->q_bs, mocap__est_cal_q(e, s), sizeof S->q_bs);
      mocap_quat_normalize(S->q_bs);
      S->ori_sigma = sigma_ori(e, s);
    }
    if (mode == MOCAP_SELFCAL_ROTATION_OFFSET) {
      memcpy(S->offset, mocap__est_cal_r(e, s), sizeof S->offset);
      S->offset_sigma = sigma_off(e, s);
    }
  }
  return MOCAP_OK;
}

/* With the calibration fixed, the data's pull on it: the mean over the steps
 * of the sensor-to-segment residuals, the rotation (sensor frame) and the
 * offset (segment frame) by which the segments sit off their sensors on
 * average. Soft tissue averages out; a wrong calibration does not. */
static void fixed_pull(const mocap_estimator *e, size_t s, double *rot, double *off) {
  const mocap_sensor *S = &e->body->sensors[s];
  double mr[3] = {0, 0, 0}, mp[3] = {0, 0, 0};
  for (size_t t = 0; t < e->N; ++t) {
    const double *qb = mocap__est_seg_q(e, t, (size_t)S->segment), *pb = mocap__est_seg_p(e, t, (size_t)S->segment);
    double qp[4], E[4], phi[3], d[3], r[3], dl[3];
    mocap_quat_mul(qb, S->q_bs, qp);
    mocap_quat_conj(qp, qp);
    mocap_quat_mul(qp, mocap__est_sensor_q(e, t, s), E);
    mocap_quat_log(E, phi);
    mocap_vec3_add(mr, phi, mr);
    mocap_quat_rotate(qb, S->offset, r);
    mocap_vec3_sub(mocap__est_sensor_p(e, t, s), pb, d);
    mocap_vec3_sub(d, r, dl);
    mocap_quat_rotate_inv(qb, dl, d);
    mocap_vec3_add(mp, d, mp);
  }
  *rot = mocap_vec3_norm(mr) / (double)e->N;
  *off = mocap_vec3_norm(mp) / (double)e->N;
}

int mocap_estimator_calibration_change(const mocap_estimator *e, size_t s, mocap_calib_change *out) {
  if (!e || !out || s >= e->ns) return MOCAP_E_INVALID;
  memset(out, 0, sizeof *out);
  const mocap_sensor *S = &e->body->sensors[s];
  const mocap_selfcal mode = e->usage.self_calibration;
  if (mode == MOCAP_SELFCAL_FIXED || ori_held(e, s) || off_held(e, s)) {
    fixed_pull(e, s, &out->ori_rad, &out->offset_m);
    out->ori_sigmas = out->ori_rad / sigma_ori(e, s);
    out->offset_sigmas = out->offset_m / sigma_off(e, s);
    if (mode == MOCAP_SELFCAL_FIXED) return MOCAP_OK;
  }
  if (!ori_held(e, s)) {
    double c[4], d[4], phi[3];
    mocap_quat_conj(S->q_bs, c);
    mocap_quat_mul(c, mocap__est_cal_q(e, s), d);
    mocap_quat_log(d, phi);
    out->ori_rad = mocap_vec3_norm(phi);
    out->ori_sigmas = out->ori_rad / sigma_ori(e, s);
  }
  if (!off_held(e, s)) {
    double d[3];
    mocap_vec3_sub(mocap__est_cal_r(e, s), S->offset, d);
    out->offset_m = mocap_vec3_norm(d);
    out->offset_sigmas = out->offset_m / sigma_off(e, s);
  }
  return MOCAP_OK;
}
