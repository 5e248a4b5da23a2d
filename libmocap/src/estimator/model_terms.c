/* model_terms.c: the paper's part of the MAP problem (Kok, Hol & Schoen 2014;
 * docs/model.md, "Terms"): the pre-integrated dynamics (6a-6c) of every
 * sensor, the sensors' placement on their segments (4a, 4b), the hinge terms
 * (5), the joint constraints (3), the mean-acceleration model (4.2) and the
 * relative-orientation prior of segments without a sensor. Also the problem's
 * blocks, in the order the solvers see them. */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "core/util.h"
#include "estimator/estimator_internal.h"
#include "mocap/anatomy.h"
#include "mocap/quat.h"

/* The half-range of motion (deg) at which a joint's relative-orientation
 * prior has the noise model's rel_ori: about the spine joints' (42.5). */
#define REL_ORI_REF_HALF_RANGE_DEG 45.0

/* S with S^T S = Sigma^{-1}: S = L^{-1}, Sigma = L L^T (n x n, row-major). */
static int sqrt_info(const double *Sigma, int n, double *S) {
  double L[81];
  memcpy(L, Sigma, (size_t)(n * n) * sizeof *L);
  for (int j = 0; j < n; ++j) {
    double d = L[j * n + j];
    for (int k = 0; k < j; ++k) d -= L[j * n + k] * L[j * n + k];
    if (!(d > 0)) return 0;
    d = sqrt(d);
    L[j * n + j] = d;
    for (int i = j + 1; i < n; ++i) {
      double v = L[i * n + j];
      for (int k = 0; k < j; ++k) v -= L[i * n + k] * L[j * n + k];
      L[i * n + j] = v / d;
    }
    for (int k = j + 1; k < n; ++k) L[j * n + k] = 0.0;
  }
  /* Invert the lower triangle. */
  memset(S, 0, (size_t)(n * n) * sizeof *S);
  for (int c = 0; c < n; ++c) {
    for (int i = 0; i < n; ++i) {
      double v = (i == c) ? 1.0 : 0.0;
      for (int k = 0; k < i; ++k) v -= L[i * n + k] * S[k * n + c];
      S[i * n + c] = v / L[i * n + i];
    }
  }
  return 1;
}

int mocap__est_preintegrate(mocap_estimator *e, const mocap_recording *rec, mocap_error *err) {
  const char *path = rec->path ? rec->path : "recording";
  const mocap_estimator_options *opt = &e->opt;
  /* The device's own increments (imu_input, docs/preintegration.md) or acc/gyr. */
  const int use_inc = opt->imu_input == MOCAP_IMU_INPUT_INCREMENTS ||
                      (opt->imu_input == MOCAP_IMU_INPUT_AUTO && rec->dq && rec->dv);
  if (use_inc && !(rec->dq && rec->dv))
    return mocap_error_set(err, MOCAP_E_INVALID, path, 0,
                           "imu_input is 'increments' but the recording has no DELTAQ/DELTAV channels");
  for (size_t s = 0; s < e->ns; ++s) {
    mocap_preint_options po = mocap_preint_options_default();
    po.imu_rate_hz = rec->rate_hz;
    po.opt_rate_hz = opt->rate_hz;
    memcpy(po.gyro_bias, e->bias0 + 3 * s, sizeof po.gyro_bias);
    po.gyro_noise_density = opt->noise.gyro_density;
    po.acc_noise_density = opt->noise.acc_density;
    int st = use_inc ? mocap_preint_compute_deltas(&po, MOCAP_REC_DQ(rec, s, 0), MOCAP_REC_DV(rec, s, 0),
                                                   rec->n_samples, &e->pi[s], err)
                     : mocap_preint_compute(&po, MOCAP_REC_GYR(rec, s, 0), MOCAP_REC_ACC(rec, s, 0), rec->n_samples,
                                            &e->pi[s], err);
    if (st) {
      char msg[MOCAP_ERROR_MAX];
      snprintf(msg, sizeof msg, "%s", err ? err->msg : "");
      return mocap_error_set(err, st, path, 0, "sensor '%s': %s", rec->sensor_names[s], msg);
    }
  }
  e->N = e->pi[0]->n_intervals + 1;
  return MOCAP_OK;
}

/* Whether interval t of sensor s overlaps one of its faults (detect.h). */
/* How long (s) the accelerometer (acc) and the gyroscope (gyr) of sensor s
 * are faulty inside interval t's samples. */
static void interval_faulty(const mocap_estimator *e, size_t s, size_t t, double *acc, double *gyr) {
  const size_t b = mocap__est_sample(e, t), end = mocap__est_sample(e, t + 1) + 1;
  const double dt = e->T / (double)e->k;
  *acc = *gyr = 0.0;
  for (size_t i = 0; i < e->det->n_faults[s]; ++i) {
    const mocap_fault *f = &e->det->faults[s][i];
    const size_t lo = f->range.begin > b ? f->range.begin : b, hi = f->range.end < end ? f->range.end : end;
    if (lo >= hi) continue;
    *(f->channel == MOCAP_FAULT_GYR ? gyr : acc) += (double)(hi - lo) * dt;
  }
}

int mocap__est_model_data(mocap_estimator *e, const mocap_recording *rec, mocap_error *err) {
  const char *path = rec->path ? rec->path : "recording";
  const mocap_noise *nz = &e->opt.noise;
  const mocap_body *B = e->body;
  /* A free sensor (estimator.h, docs/model.md "Single sensor"; our choice):
   * the orientation random walk of its gyroscope's motion-induced errors. */
  const double free_q2 = e->free_sensor ? e->opt.free_sensor.gyro_rw * e->opt.free_sensor.gyro_rw * e->T : 0.0;
  for (size_t s = 0; s < e->ns; ++s) {
    memcpy(e->ppos[s].offset, B->sensors[s].offset, sizeof e->ppos[s].offset);
    e->ppos[s].sigma = mocap__est_per_step(e, nz->placement_pos);
    memcpy(e->pori[s].q_bs, B->sensors[s].q_bs, sizeof e->pori[s].q_bs);
    e->pori[s].sigma = mocap__est_per_step(e, nz->placement_ori);
    for (size_t t = 0; t + 1 < e->N; ++t) {
      mocap_term_dynamics *dt = &e->dyn[t * e->ns + s];
      dt->iv = &e->pi[s]->iv[t];
      memcpy(dt->bias_lin, e->pi[s]->bias_lin, sizeof dt->bias_lin);
      /* Over a stuck or saturated stretch the increments are not
       * measurements: their model noise is that of an unknown motion. */
      /* Over a stuck or saturated stretch the samples are not
       * measurements: the increments are uncertain by an unknown motion over
       * the faulty time, MOCAP_ESTIMATOR_FAULT_ACC and _RATE at most. A
       * faulty accelerometer leaves the rotation increment measured; a faulty
       * gyroscope spoils the velocity and position increments too (the
       * specific force is rotated through the wrong orientations). */
      double fa, fg;
      interval_faulty(e, s, t, &fa, &fg);
      e->usage.fault_intervals += (size_t)(fa + fg > 0);
      const double ev = MOCAP_ESTIMATOR_FAULT_ACC * (fa + fg) + MOCAP_ESTIMATOR_FAULT_RATE * fg * MOCAP_G0,
                   eq = MOCAP_ESTIMATOR_FAULT_RATE * fg;
      const double sq = hypot(mocap__est_per_interval(e, nz->dyn_q), eq),
                   sv = hypot(mocap__est_per_interval(e, nz->dyn_v), ev),
                   sp = hypot(mocap__est_per_interval(e, nz->dyn_p), ev * e->T);
      double Sig[81];
      memcpy(Sig, e->pi[s]->cov + 81 * t, sizeof Sig);
      for (int a = 0; a < 3; ++a) {
        Sig[10 * a] += sq * sq + free_q2;
        Sig[10 * (a + 3)] += sv * sv;
        Sig[10 * (a + 6)] += sp * sp;
      }
      if (!sqrt_info(Sig, 9, dt->sqrt_info))
        return mocap_error_set(err, MOCAP_E_MODEL, path, 0,
                               "sensor '%s': dynamics covariance of interval %zu is not positive definite",
                               rec->sensor_names[s], t);
    }
    /* The square-root information holds all the terms need of them. */
    mocap_preint_drop_covariances(e->pi[s]);
  }
  for (size_t j = 0; j < e->nj; ++j) {
    const mocap_joint *J = &B->joints[j];
    memcpy(e->joint[j].r_m, J->parent_offset, sizeof e->joint[j].r_m);
    memcpy(e->joint[j].r_n, J->child_offset, sizeof e->joint[j].r_n);
    if (J->type == MOCAP_JOINT_HINGE && nz->hinge_axial == 0.0) {
      mocap_term_hinge_init(&e->hinge[j], J->axis, mocap__est_per_step(e, nz->hinge));
    } else if (J->type == MOCAP_JOINT_HINGE) {
      /* (choice) The child's long axis is its z: every segment of the
       * shipped models runs along -z from its proximal joint. */
      static const double long_axis[3] = {0.0, 0.0, 1.0};
      mocap_term_hinge_init_axial(&e->hinge[j], J->axis, long_axis, mocap__est_per_step(e, nz->hinge),
                                  mocap__est_per_step(e, nz->hinge_axial));
    }
  }
  e->ma_prior.n = 3;
  for (int a = 0; a < 3; ++a) e->ma_prior.sigma[a] = mocap__est_per_step(e, nz->mean_acc);
  e->ma_dyn.T = e->T;
  e->ma_dyn.alpha = e->T / nz->mean_acc_tau;
  e->ma_dyn.sigma = mocap__est_per_interval(e, nz->mean_acc_dyn);
  if (e->free_sensor) { /* its mean acceleration, as densities: the same at every rate (estimator.h) */
    e->ma_dyn.alpha = e->T / e->opt.free_sensor.mean_acc_tau;
    e->ma_dyn.sigma = e->opt.free_sensor.mean_acc_dyn * sqrt(e->T);
    for (int a = 0; a < 3; ++a) e->ma_prior.sigma[a] = e->opt.free_sensor.mean_acc / sqrt(e->T);
  }
  /* rel[n] belongs to the joint whose child is segment n. Its sigma is
   * rel_ori scaled by that joint's range of motion (anatomy.h: the mean
   * half-range of its three angles over REL_ORI_REF_HALF_RANGE_DEG), so that
   * where a chain of segments without a sensor lies between two sensors the
   * rotation goes mostly to the joints that move most (the shoulder, not
   * the clavicle, where the shoulders carry no sensor) (choice). */
  for (size_t j = 0; j < e->nseg; ++j) {
    mocap_quat_identity(e->rel[j].q_rel);
    double scale = 1.0;
    const int pj = e->body->segments[j].parent_joint;
    if (pj >= 0) {
      double lo, hi, sum = 0;
      int known = 0;
      for (int d = 0; d < 3; ++d)
        if (mocap_anatomy_range(e->body->joints[pj].name, d, &lo, &hi)) {
          sum += 0.5 * (hi - lo);
          ++known;
        }
      if (known == 3) scale = sum / 3.0 / REL_ORI_REF_HALF_RANGE_DEG;
    }
    e->rel[j].sigma = mocap__est_per_step(e, scale * nz->rel_ori);
  }
  return MOCAP_OK;
}

#define TRY(expr)              \
  do {                         \
    int r_ = (expr);           \
    if (r_ < 0) return r_;     \
  } while (0)

int mocap__est_add_blocks(mocap_estimator *e, mocap__est_blocks *b) {
  mocap_problem *P = e->problem;
  const size_t N = e->N, ns = e->ns, nseg = e->nseg;
  for (size_t t = 0; t < N; ++t) {
    for (size_t s = 0; s < ns; ++s) {
      TRY(b->bp[t * ns + s] = mocap_problem_add_block(P, mocap__est_sensor_p(e, t, s), 3, MOCAP_BLOCK_EUCLIDEAN, (int)t));
      TRY(b->bv[t * ns + s] = mocap_problem_add_block(P, mocap__est_sensor_v(e, t, s), 3, MOCAP_BLOCK_EUCLIDEAN, (int)t));
      TRY(b->bq[t * ns + s] = mocap_problem_add_block(P, mocap__est_sensor_q(e, t, s), 4, MOCAP_BLOCK_QUATERNION, (int)t));
    }
    TRY(b->bm[t] = mocap_problem_add_block(P, mocap__est_mean_acc(e, t), 3, MOCAP_BLOCK_EUCLIDEAN, (int)t));
    if (!e->opt.use_mean_acc) TRY(mocap_problem_set_constant(P, b->bm[t], 1));
    for (size_t j = 0; j < nseg; ++j) {
      TRY(b->gp[t * nseg + j] = mocap_problem_add_block(P, mocap__est_seg_p(e, t, j), 3, MOCAP_BLOCK_EUCLIDEAN, (int)t));
      TRY(b->gq[t * nseg + j] = mocap_problem_add_block(P, mocap__est_seg_q(e, t, j), 4, MOCAP_BLOCK_QUATERNION, (int)t));
    }
  }
  for (size_t s = 0; s < ns; ++s)
    TRY(b->bb[s] = mocap_problem_add_block(P, mocap__est_bias(e, s), 3, MOCAP_BLOCK_EUCLIDEAN, MOCAP_STAGE_NONE));
  return MOCAP_OK;
}

int mocap__est_add_model_terms(mocap_estimator *e, const mocap__est_blocks *b) {
  mocap_problem *P = e->problem;
  const mocap_body *B = e->body;
  const size_t N = e->N, ns = e->ns, nseg = e->nseg;
  char *has_sensor = mocap__calloc(nseg + 1, 1);
  if (!has_sensor) return MOCAP_E_NOMEM;
  for (size_t s = 0; s < ns; ++s) has_sensor[B->sensors[s].segment] = 1;
  int st = MOCAP_OK;
#define ADD(expr)        \
  do {                   \
    int r_ = (expr);     \
    if (r_ < 0) {        \
      st = r_;           \
      goto out;          \
    }                    \
  } while (0)
  for (size_t t = 0; t < N; ++t) {
    for (size_t s = 0; s < ns; ++s) {
      const size_t j = (size_t)B->sensors[s].segment;
      if (b->cr[s] >= 0) {
        int b4[4] = {b->bp[t * ns + s], b->gp[t * nseg + j], b->gq[t * nseg + j], b->cr[s]};
        ADD(mocap_problem_add_residual(P, mocap_term_placement_pos_cal_eval, &e->ppos[s], 3, 4, b4, NULL));
      } else {
        int b3[3] = {b->bp[t * ns + s], b->gp[t * nseg + j], b->gq[t * nseg + j]};
        ADD(mocap_problem_add_residual(P, mocap_term_placement_pos_eval, &e->ppos[s], 3, 3, b3, NULL));
      }
      if (b->cq[s] >= 0) {
        int b3[3] = {b->bq[t * ns + s], b->gq[t * nseg + j], b->cq[s]};
        ADD(mocap_problem_add_residual(P, mocap_term_placement_ori_cal_eval, &e->pori[s], 3, 3, b3, NULL));
      } else {
        int b2[2] = {b->bq[t * ns + s], b->gq[t * nseg + j]};
        ADD(mocap_problem_add_residual(P, mocap_term_placement_ori_eval, &e->pori[s], 3, 2, b2, NULL));
      }
      if (t + 1 < N) {
        int b7[7] = {b->bp[t * ns + s],       b->bv[t * ns + s],       b->bq[t * ns + s], b->bp[(t + 1) * ns + s],
                     b->bv[(t + 1) * ns + s], b->bq[(t + 1) * ns + s], b->bb[s]};
        ADD(mocap_problem_add_residual(P, mocap_term_dynamics_eval, &e->dyn[t * ns + s], 9, 7, b7, NULL));
      }
    }
    if (e->opt.use_mean_acc && e->ma_sensor >= 0) {
      int b1[1] = {b->bm[t]};
      ADD(mocap_problem_add_residual(P, mocap_term_vec_prior_eval, &e->ma_prior, 3, 1, b1, NULL));
      if (t + 1 < N) {
        const size_t s = (size_t)e->ma_sensor;
        int b4[4] = {b->bv[t * ns + s], b->bv[(t + 1) * ns + s], b->bm[t], b->bm[t + 1]};
        ADD(mocap_problem_add_residual(P, mocap_term_mean_acc_eval, &e->ma_dyn, 3, 4, b4, NULL));
      }
    }
    for (size_t jj = 0; jj < e->nj; ++jj) {
      const mocap_joint *J = &B->joints[jj];
      const size_t m = (size_t)J->parent, n = (size_t)J->child;
      if (J->type == MOCAP_JOINT_HINGE && e->opt.use_hinge) {
        int b2[2] = {b->gq[t * nseg + m], b->gq[t * nseg + n]};
        ADD(mocap_problem_add_residual(P, mocap_term_hinge_eval, &e->hinge[jj], 2, 2, b2, NULL));
      }
      /* Every joint with no sensor on one side (choice): a segment without a
       * sensor is then held between both neighbours, not only its parent, and
       * a chain of them shares the rotation evenly (the neck between t8 and
       * the head; tied to t8 alone, the head's flexion all went to c1head, 6
       * deg RMSE on the simulated full body). */
      if (!has_sensor[n] || !has_sensor[m]) {
        int b2[2] = {b->gq[t * nseg + m], b->gq[t * nseg + n]};
        ADD(mocap_problem_add_residual(P, mocap_term_rel_ori_eval, &e->rel[n], 3, 2, b2, NULL));
      }
      int b4[4] = {b->gp[t * nseg + m], b->gq[t * nseg + m], b->gp[t * nseg + n], b->gq[t * nseg + n]};
      ADD(mocap_problem_add_constraint(P, mocap_term_joint_eval, &e->joint[jj], 3, 4, b4));
    }
  }
#undef ADD
out:
  mocap__free(has_sensor);
  return st;
}
