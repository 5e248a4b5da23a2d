/* motion_priors.c: the priors of the MAP problem (docs/model.md, "Priors and
 * when they are used"): the gauges (where L's origin, heading and, for a
 * moving start, velocity are), the first orientation as far as the data at
 * step 0 measure it, the gyroscope-bias prior, and what the detected still and
 * stance phases support: zero velocity and zero angular rate of a still
 * sensor, zero velocity of a foot in stance. Also the optional magnetometer
 * term. Each prior is added only where its assumption holds in the data;
 * none is a tight prior on a guess. */
#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "estimator/estimator_internal.h"
#include "mocap/quat.h"
#include "mocap/vec3.h"

static void vec_prior(mocap_term_vec_prior *p, double sigma) {
  memset(p, 0, sizeof *p);
  p->n = 3;
  for (int a = 0; a < 3; ++a) p->sigma[a] = sigma;
}

int mocap__est_prior_data(mocap_estimator *e, const mocap_recording *rec, mocap_error *err) {
  const mocap_noise *nz = &e->opt.noise;
  vec_prior(&e->pprior, nz->init_pos);
  vec_prior(&e->vprior, mocap__est_per_step(e, nz->init_vel));
  vec_prior(&e->vprior_moving, nz->init_vel_moving);
  vec_prior(&e->vstance, mocap__est_per_step(e, nz->stance_vel));
  mocap_quat_identity(e->zrate.q_rel);
  e->zrate.sigma = mocap__est_rate_interval(e, nz->still_rate);
  e->acc_prior.T = e->T;
  e->acc_prior.sigma = e->opt.acc_prior_sigma;
  const int mag_term = e->opt.use_magnetometer;
  if (mag_term && !rec->mag)
    return mocap_error_set(err, MOCAP_E_INVALID, rec->path ? rec->path : "recording", 0,
                           "the magnetometer term needs MAGN channels, which the recording does not have");
  for (size_t s = 0; s < e->ns; ++s) {
    /* First orientation: information diagonal in L (inclination, heading),
     * expressed in the sensor frame of the right perturbation. The
     * inclination is measured at step 0 only when the sensor is still there
     * (gravity is then the specific force); a moving start gets none. The
     * root sensor's heading defines L's x axis: a gauge, which measures
     * nothing and so is held as tightly as conditioning allows
     * (MOCAP_ESTIMATOR_GAUGE_HEADING; a loose one, 1 deg, let the whole body
     * turn about the vertical a little more at every iteration, a curved
     * direction along which the positions move on arcs: on the real S02
     * trial 24-26 iterations or none at 100 Hz, 13 with the gauge). The
     * others' headings come from the first magnetometer sample to several
     * degrees (the paper's one use of the magnetometer), or, without one,
     * are almost free (1 rad): the motion and the joints determine them. */
    mocap_term_ori_prior *op = &e->oprior[s];
    memcpy(op->q0, e->q0 + 4 * s, sizeof op->q0);
    const int root = (int)s == e->ma_sensor;
    const double si = e->start_still[s] ? 1.0 / nz->init_inclination : 0.0;
    const double sh = root ? 1.0 / MOCAP_ESTIMATOR_GAUGE_HEADING
                           : (rec->mag && !mag_term ? 1.0 / nz->init_heading : 1.0 /* rad: a weak regulariser */);
    double R[9], d[3] = {si, si, sh};
    mocap_quat_to_rotmat(op->q0, R);
    for (int i = 0; i < 3; ++i)
      for (int j = 0; j < 3; ++j) op->sqrt_info[3 * i + j] = d[i] * R[3 * i + j];
    /* The paper's bias prior; the still phases measure the bias through the
     * zero-rate priors and the dynamics, wherever they are. A free sensor
     * gets no zero-rate priors (below), so there its first still phase's
     * mean rate is the bias measurement itself (to ~0.01 deg/s in 1 s of
     * MTw noise): the prior is centred on it, MOCAP_ESTIMATOR_FREE_BIAS_STILL
     * wide. */
    vec_prior(&e->bprior[s], nz->gyro_bias);
    if (e->free_sensor && e->opt.use_still && e->det->still[s].n > 0) {
      for (int a = 0; a < 3; ++a) {
        e->bprior[s].mean[a] = e->bias0[3 * s + a];
        e->bprior[s].sigma[a] = MOCAP_ESTIMATOR_FREE_BIAS_STILL;
      }
      e->usage.still_bias_priors++;
    }
  }
  if (mag_term) {
    e->mag = calloc(e->N * e->ns + 1, sizeof *e->mag);
    if (!e->mag) return mocap_error_set(err, MOCAP_E_NOMEM, NULL, 0, "out of memory");
    for (size_t t = 0; t < e->N; ++t)
      for (size_t s = 0; s < e->ns; ++s) {
        mocap_term_magnetometer *m = &e->mag[t * e->ns + s];
        memcpy(m->m_meas, MOCAP_REC_MAG(rec, s, mocap__est_sample(e, t)), sizeof m->m_meas);
        m->sigma = mocap__est_per_step(e, nz->mag);
      }
    e->mag_loss.type = MOCAP_LOSS_CAUCHY;
    e->mag_loss.scale = MOCAP_ESTIMATOR_MAG_LOSS_SCALE;
    /* Each sensor's field in L as it sees it at the initial point. */
    for (size_t s = 0; s < e->ns; ++s)
      mocap_quat_rotate(mocap__est_sensor_q(e, 0, s), e->mag[s].m_meas, mocap__est_mag_field(e, s));
  }
  return MOCAP_OK;
}

/* The still interval of sensor s that holds sample k, or NULL. */
static const mocap_interval *still_at(const mocap_estimator *e, size_t s, size_t k) {
  const mocap_intervals *iv = &e->det->still[s];
  for (size_t i = 0; i < iv->n; ++i)
    if (iv->v[i].begin <= k && k < iv->v[i].end) return &iv->v[i];
  return NULL;
}

#define ADD(expr)       \
  do {                  \
    int r_ = (expr);    \
    if (r_ < 0) return r_; \
  } while (0)

int mocap__est_add_priors(mocap_estimator *e, const mocap__est_blocks *b) {
  mocap_problem *P = e->problem;
  const size_t N = e->N, ns = e->ns;
  /* Zero velocity and zero rate in the still phases, except for a free
   * sensor (no body, docs/model.md "Single sensor"): a box or a hand at rest
   * is tapped and nudged inside what the detector calls still, and there
   * those priors fight the gyroscope (measured on BROAD's tapping trial:
   * 3.19 deg and no convergence in 50 iterations with them, 0.246 deg in 5
   * without); its mean-acceleration model holds the inclination instead. */
  const int rest_priors = e->opt.use_still && !e->free_sensor;
  for (size_t s = 0; s < ns; ++s) {
    int b1[1] = {b->bq[s]};
    ADD(mocap_problem_add_residual(P, mocap_term_ori_prior_eval, &e->oprior[s], 3, 1, b1, NULL));
    int b2[1] = {b->bb[s]};
    ADD(mocap_problem_add_residual(P, mocap_term_vec_prior_eval, &e->bprior[s], 3, 1, b2, NULL));
  }
  if (e->ma_sensor >= 0) {
    /* The origin of L, and the velocity gauge: a constant velocity of the
     * whole body (a Galilean boost) changes no inertial measurement. A still
     * start fixes it with its zero-velocity priors below; a moving start gets
     * a wide prior on the root's first velocity, the pace of a person. */
    const size_t r = (size_t)e->ma_sensor;
    int b1[1] = {b->bp[r]};
    memcpy(e->pprior.mean, mocap__est_sensor_p(e, 0, r), 3 * sizeof(double));
    ADD(mocap_problem_add_residual(P, mocap_term_vec_prior_eval, &e->pprior, 3, 1, b1, NULL));
    if (!e->start_still[r] || !rest_priors) {
      int b2[1] = {b->bv[r]};
      mocap_term_vec_prior *g = e->start_still[r] ? &e->vprior : &e->vprior_moving;
      ADD(mocap_problem_add_residual(P, mocap_term_vec_prior_eval, g, 3, 1, b2, NULL));
      e->usage.root_moving_start = !e->start_still[r];
    }
  }
  for (size_t s = 0; s < ns; ++s) {
    for (size_t t = 0; t < N; ++t) {
      const size_t k = mocap__est_sample(e, t);
      const mocap_interval *iv = rest_priors ? still_at(e, s, k) : NULL;
      int bv[1] = {b->bv[t * ns + s]};
      if (iv) {
        /* Still: zero velocity at the step, and zero rotation over the
         * interval when it ends inside the same still phase. */
        ADD(mocap_problem_add_residual(P, mocap_term_vec_prior_eval, &e->vprior, 3, 1, bv, NULL));
        e->usage.still_velocity_terms++;
        if (t + 1 < N && mocap__est_sample(e, t + 1) < iv->end) {
          int b2[2] = {b->bq[t * ns + s], b->bq[(t + 1) * ns + s]};
          ADD(mocap_problem_add_residual(P, mocap_term_rel_ori_eval, &e->zrate, 3, 2, b2, NULL));
          e->usage.still_rate_terms++;
        }
      } else if (e->opt.use_stance && mocap_detect_in(&e->det->stance[s], k)) {
        ADD(mocap_problem_add_residual(P, mocap_term_vec_prior_eval, &e->vstance, 3, 1, bv, NULL));
        e->usage.stance_terms++;
      }
      if (e->opt.acc_prior_sigma > 0 && t + 1 < N) {
        /* The per-step acceleration prior (docs/model.md, "Single sensor";
         * off by default: measured, it did not beat the mean acceleration). */
        const mocap_loss *lo = e->opt.acc_prior_loss.type == MOCAP_LOSS_NONE ? NULL : &e->opt.acc_prior_loss;
        int b2[2] = {b->bv[t * ns + s], b->bv[(t + 1) * ns + s]};
        ADD(mocap_problem_add_residual(P, mocap_term_acc_prior_eval, &e->acc_prior, 3, 2, b2, lo));
      }
      if (e->mag) {
        int b2[2] = {b->bq[t * ns + s], b->mf[s]};
        ADD(mocap_problem_add_residual(P, mocap_term_magnetometer_eval, &e->mag[t * ns + s], 3, 2, b2, &e->mag_loss));
        e->usage.mag_terms++;
      }
    }
  }
  return MOCAP_OK;
}
