/* estimator_internal.h (internal): the estimator's state, the layout of its
 * variables, and the pieces that build it (estimator.h, docs/model.md):
 *   estimator.c          options, create (the order of the steps below), the
 *                        estimate read back, the reports
 *   initial_point.c      first orientations and biases, the initial point
 *   model_terms.c        the paper's terms: dynamics, placement, hinge, joints,
 *                        mean acceleration, relative orientation
 *   motion_priors.c      the gauge priors and the priors the detected still and
 *                        stance phases support; the magnetometer term
 *   self_calibration.c   the calibration blocks, their priors, the estimated body
 *   blocks.c             the block accessor and the reset, for custom terms
 * None of them is seen by the solvers; they fill a mocap_problem. */
#ifndef MOCAP__ESTIMATOR_INTERNAL_H
#define MOCAP__ESTIMATOR_INTERNAL_H

#include <math.h>
#include <stddef.h>

#include "mocap/detect.h"
#include "mocap/estimator.h"
#include "mocap/preint.h"
#include "mocap/terms.h"

/* Per step: sensors p v q (10 each), the mean-acceleration state (3),
 * segments p q (7 each). After all steps: the biases (3 per sensor), the
 * calibration (q^{BS} 4 and offset 3 per sensor), the magnetic field each
 * sensor sees (3 per sensor). */
#define MOCAP__EST_SENSOR_DOF 10
#define MOCAP__EST_SEGMENT_DOF 7

/* Block indices of the problem, filled in order by the builders. */
typedef struct mocap__est_blocks {
  int *bp, *bv, *bq;  /* [N][ns] sensor p, v, q */
  int *bm;            /* [N] mean-acceleration state */
  int *gp, *gq;       /* [N][nseg] segment p, q */
  int *bb;            /* [ns] biases */
  int *cq, *cr;       /* [ns] calibration q^{BS}, offset (-1 when fixed) */
  int *mf;            /* [ns] the magnetic field each sensor sees (NULL when off) */
} mocap__est_blocks;

struct mocap_estimator {
  mocap_body *body;          /* a copy; its calibration is the prior mean of the self-calibration */
  mocap_estimator_options opt;
  size_t N;                  /* steps */
  double T;                  /* s */
  size_t k;                  /* IMU samples per step */
  size_t ns, nseg, nj;
  int ma_sensor;             /* sensor carrying the mean-acceleration state, -1 if none */
  size_t step_len;           /* doubles per step */
  double *x;                 /* all variables */
  mocap_preint **pi;         /* per sensor */
  double *q0;                /* per sensor first orientation of the initial point [4] */
  double *bias0;             /* per sensor initial bias [3] */
  char *start_still;         /* per sensor: step 0 lies in a still phase */
  double **filter_q;         /* per sensor: the orientation filter's q^{LS} at every sample [n][4], or NULL; freed once the initial point is made */
  mocap_detection *det;      /* what the recording showed (detect.h) */
  mocap_estimator_usage usage;
  double cal_sigma_ori_default, cal_sigma_off_default;
  mocap_problem *problem;
  mocap__est_blocks blocks;  /* the problem's block indices (mocap_estimator_block, blocks.c) */
  double *x0;                /* the initial point, for mocap_estimator_reset */
  /* term user data, owned here */
  mocap_term_dynamics *dyn;       /* [N-1][ns] */
  mocap_term_placement_pos *ppos; /* [ns] */
  mocap_term_placement_ori *pori; /* [ns] */
  mocap_term_hinge *hinge;        /* [nj] */
  mocap_term_joint *joint;        /* [nj] */
  mocap_term_ori_prior *oprior;   /* [ns] first orientation */
  mocap_term_vec_prior pprior, vprior, vprior_moving, ma_prior, vstance;
  mocap_term_vec_prior *bprior;   /* [ns] */
  mocap_term_mean_acc ma_dyn;
  mocap_term_rel_ori *rel;        /* [nseg] */
  mocap_term_rel_ori zrate;       /* zero rotation over an interval of a still phase */
  mocap_term_ori_prior *cal_qprior; /* [ns] */
  mocap_term_vec_prior *cal_rprior; /* [ns] */
  mocap_term_magnetometer *mag;   /* [N][ns] when the magnetometer term is on */
  mocap_loss mag_loss;
  int free_sensor;                /* the free-sensor model (a body without joints) */
  mocap_term_acc_prior acc_prior; /* the optional per-step acceleration prior */
};


static inline double *mocap__est_sensor_p(const mocap_estimator *e, size_t t, size_t s) {
  return e->x + t * e->step_len + s * MOCAP__EST_SENSOR_DOF;
}
static inline double *mocap__est_sensor_v(const mocap_estimator *e, size_t t, size_t s) {
  return mocap__est_sensor_p(e, t, s) + 3;
}
static inline double *mocap__est_sensor_q(const mocap_estimator *e, size_t t, size_t s) {
  return mocap__est_sensor_p(e, t, s) + 6;
}
static inline double *mocap__est_mean_acc(const mocap_estimator *e, size_t t) {
  return e->x + t * e->step_len + e->ns * MOCAP__EST_SENSOR_DOF;
}
static inline double *mocap__est_seg_p(const mocap_estimator *e, size_t t, size_t j) {
  return e->x + t * e->step_len + e->ns * MOCAP__EST_SENSOR_DOF + 3 + j * MOCAP__EST_SEGMENT_DOF;
}
static inline double *mocap__est_seg_q(const mocap_estimator *e, size_t t, size_t j) {
  return mocap__est_seg_p(e, t, j) + 3;
}
static inline double *mocap__est_bias(const mocap_estimator *e, size_t s) { return e->x + e->N * e->step_len + 3 * s; }
static inline double *mocap__est_cal_q(const mocap_estimator *e, size_t s) {
  return e->x + e->N * e->step_len + 3 * e->ns + 4 * s;
}
static inline double *mocap__est_cal_r(const mocap_estimator *e, size_t s) {
  return e->x + e->N * e->step_len + 7 * e->ns + 3 * s;
}
static inline double *mocap__est_mag_field(const mocap_estimator *e, size_t s) {
  return e->x + e->N * e->step_len + 10 * e->ns + 3 * s;
}
/* Doubles of all variables. */
static inline size_t mocap__est_x_len(const mocap_estimator *e) { return e->N * e->step_len + 13 * e->ns; }

/* The per-step and per-interval values of mocap_noise are stated at the
 * rate MOCAP_ESTIMATOR_NOISE_REF_RATE_HZ and scaled to the solve's step T so
 * that the information per second does not depend on the rate: a prior
 * applied at every step (placement, hinge, zero velocity, ...) gets
 * sigma sqrt(T_ref / T), model noise added to every interval sigma
 * sqrt(T / T_ref) (a random walk), and a rate over an interval (the zero-
 * rate prior) sigma sqrt(T T_ref). */
static inline double mocap__est_per_step(const mocap_estimator *e, double sigma) {
  return sigma * sqrt(1.0 / (MOCAP_ESTIMATOR_NOISE_REF_RATE_HZ * e->T));
}
static inline double mocap__est_per_interval(const mocap_estimator *e, double sigma) {
  return sigma * sqrt(e->T * MOCAP_ESTIMATOR_NOISE_REF_RATE_HZ);
}
static inline double mocap__est_rate_interval(const mocap_estimator *e, double rate_sigma) {
  return rate_sigma * sqrt(e->T / MOCAP_ESTIMATOR_NOISE_REF_RATE_HZ);
}

/* The IMU sample of step t. */
static inline size_t mocap__est_sample(const mocap_estimator *e, size_t t) { return t * e->k; }

/* initial_point.c: biases first (the pre-integration's linearisation point),
 * then, after the pre-integration, the first orientations and the point. */
int mocap__est_initial_biases(mocap_estimator *e, const mocap_recording *rec);
int mocap__est_first_orientations(mocap_estimator *e, const mocap_recording *rec, mocap_error *err);
int mocap__est_initialise(mocap_estimator *e);
/* filter_start.c: a never-still sensor's bias and orientations from the
 * offline orientation filter (e->filter_q[s] and e->bias0; kept as they were
 * when the filter refuses the data), and its trajectory turned onto q0. */
int mocap__est_filter_start(mocap_estimator *e, const mocap_recording *rec, size_t s);
void mocap__est_filter_orientations(mocap_estimator *e, size_t s, double *traj);
/* model_terms.c */
int mocap__est_preintegrate(mocap_estimator *e, const mocap_recording *rec, mocap_error *err);
int mocap__est_model_data(mocap_estimator *e, const mocap_recording *rec, mocap_error *err);
int mocap__est_add_blocks(mocap_estimator *e, mocap__est_blocks *b);
int mocap__est_add_model_terms(mocap_estimator *e, const mocap__est_blocks *b);
/* motion_priors.c */
int mocap__est_prior_data(mocap_estimator *e, const mocap_recording *rec, mocap_error *err);
int mocap__est_add_priors(mocap_estimator *e, const mocap__est_blocks *b);
/* self_calibration.c */
mocap_selfcal mocap__est_selfcal_mode(const mocap_body *body, mocap_selfcal requested);
int mocap__est_calibration_data(mocap_estimator *e);
int mocap__est_add_calibration(mocap_estimator *e, mocap__est_blocks *b);

/* blocks.c; blocks_free is in estimator.c, next to its allocation. */
void mocap__est_blocks_free(mocap__est_blocks *b);
int mocap__est_keep_initial_point(mocap_estimator *e);

#endif
