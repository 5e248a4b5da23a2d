/* test_detect.c: the detect module (still phases, stance, faults, ground
 * contact) on synthetic recordings whose phases are known by construction,
 * and what the estimator and `mocap solve` make of them: no still phase is
 * reported, not an error; a fault is warned about with its time range and its
 * intervals trusted less. */
#include <check.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "mocap/detect.h"
#include "mocap/estimator.h"
#include "mocap/gn.h"
#include "mocap/recording.h"
#include "mocap/sim.h"
#include "sim/rng.h"
#include "test_util.h"

#define RATE 100.0
/* A detected phase edge may be off the constructed one by up to half a
 * still window (the window straddling it) plus a sample. */
#define EDGE_TOL_S (0.5 * MOCAP_DETECT_DEFAULT_STILL_WINDOW_S + 0.02)

static mocap_body *load(const char *rel) {
  char *p = tu_src(rel);
  mocap_body *b = NULL;
  mocap_error err;
  ck_assert_msg(mocap_body_load(p, &b, &err) == MOCAP_OK, "%s", err.msg);
  free(p);
  return b;
}

/* A recording of n samples for the body's sensors: every sensor at rest
 * (gravity along its z, a small bias, white noise) except where moving[k]
 * is set: then it turns at ~2 rad/s with an acceleration of ~3 m/s^2. */
static mocap_recording *synth(const mocap_body *b, size_t n, const unsigned char *moving, uint64_t seed) {
  const char **names = malloc(b->n_sensors * sizeof *names);
  for (size_t s = 0; s < b->n_sensors; ++s) names[s] = b->sensors[s].name;
  mocap_recording *r = NULL;
  ck_assert_int_eq(mocap_recording_create(b->n_sensors, n, RATE, names, 0, &r), MOCAP_OK);
  free(names);
  mocap__rng g;
  mocap__rng_seed(&g, seed);
  for (size_t s = 0; s < b->n_sensors; ++s)
    for (size_t k = 0; k < n; ++k) {
      double *w = MOCAP_REC_GYR(r, s, k), *f = MOCAP_REC_ACC(r, s, k);
      const double t = (double)k / RATE, m = moving && moving[k] ? 1.0 : 0.0;
      for (int a = 0; a < 3; ++a) {
        w[a] = 0.003 * (a + 1) + 0.002 * mocap__rng_normal(&g) + m * 2.0 * sin(6.0 * t + a);
        f[a] = 0.01 * mocap__rng_normal(&g) + m * 3.0 * cos(5.0 * t + a);
      }
      f[2] += 9.81;
    }
  return r;
}

static int near(double a, double b, double tol) { return fabs(a - b) <= tol; }

START_TEST(test_still_phases) {
  mocap_body *b = load("models/lower_body.json");
  /* still 0-3 s, moving 3-6 s, still 6-9 s, moving 9-10 s */
  const size_t n = 1000;
  unsigned char mv[1000];
  for (size_t k = 0; k < n; ++k) mv[k] = (k >= 300 && k < 600) || k >= 900;
  mocap_recording *r = synth(b, n, mv, 1);
  mocap_detection *d = NULL;
  mocap_error err;
  ck_assert_msg(mocap_detect_run(r, b, NULL, &d, &err) == MOCAP_OK, "%s", err.msg);
  for (size_t s = 0; s < b->n_sensors; ++s) {
    ck_assert_uint_eq(d->still[s].n, 2);
    const mocap_interval *a = &d->still[s].v[0], *c = &d->still[s].v[1];
    ck_assert_uint_eq(a->begin, 0);
    ck_assert(near((double)a->end / RATE, 3.0, EDGE_TOL_S));
    ck_assert(near((double)c->begin / RATE, 6.0, EDGE_TOL_S) && near((double)c->end / RATE, 9.0, EDGE_TOL_S));
    ck_assert(mocap_detect_is_still(d, s, 100) && !mocap_detect_is_still(d, s, 450));
    ck_assert_uint_eq(d->n_faults[s], 0);
  }
  ck_assert_uint_eq(d->body_still.n, 2);
  ck_assert(near(d->gravity, 9.81, 0.01));
  /* The feet are the ground-contact segments of the lower body; their still
   * phases are stance too. */
  for (size_t s = 0; s < b->n_sensors; ++s) {
    const int foot = strstr(b->sensors[s].name, "foot") != NULL;
    ck_assert_int_eq(d->ground_contact[s], foot);
    ck_assert(foot ? d->stance[s].n >= 2 : d->stance[s].n == 0);
  }
  mocap_detect_destroy(&d);
  ck_assert_ptr_null(d);
  mocap_detect_destroy(&d); /* NULL is a no-op */
  mocap_recording_destroy(&r);
  mocap_body_destroy(&b);
}
END_TEST

/* A fidget (a short burst above still_gyro_dev) splits a still phase; a slow
 * steady turn above still_gyro_max is not rest. */
START_TEST(test_fidget_and_slow_turn) {
  mocap_body *b = load("models/lower_body.json");
  const size_t n = 600;
  mocap_recording *r = synth(b, n, NULL, 2);
  for (size_t k = 290; k < 300; ++k) MOCAP_REC_GYR(r, 0, k)[0] += 0.09; /* sensor 0: a 0.1 s twitch */
  for (size_t k = 0; k < n; ++k) MOCAP_REC_GYR(r, 1, k)[2] += 0.2;      /* sensor 1: turning at 0.2 rad/s */
  mocap_detection *d = NULL;
  mocap_error err;
  ck_assert_int_eq(mocap_detect_run(r, b, NULL, &d, &err), MOCAP_OK);
  ck_assert_uint_eq(d->still[0].n, 2);
  ck_assert(!mocap_detect_is_still(d, 0, 295));
  ck_assert_uint_eq(d->still[1].n, 0);
  ck_assert_uint_eq(d->still[2].n, 1);
  ck_assert_uint_eq(d->body_still.n, 0);
  mocap_detect_destroy(&d);
  mocap_recording_destroy(&r);
  mocap_body_destroy(&b);
}
END_TEST

/* A foot that stops briefly between steps is in stance, not still. */
START_TEST(test_stance) {
  mocap_body *b = load("models/lower_body.json");
  const size_t n = 400;
  unsigned char mv[400];
  for (size_t k = 0; k < n; ++k) mv[k] = !((k >= 100 && k < 125) || (k >= 250 && k < 275)); /* two 0.25 s stops */
  mocap_recording *r = synth(b, n, mv, 3);
  mocap_detection *d = NULL;
  mocap_error err;
  ck_assert_int_eq(mocap_detect_run(r, b, NULL, &d, &err), MOCAP_OK);
  const int foot = mocap_body_find_sensor(b, "r_foot_imu"), thigh = mocap_body_find_sensor(b, "r_upper_leg_imu");
  ck_assert_uint_eq(d->still[foot].n, 0); /* shorter than a still phase */
  ck_assert_uint_eq(d->stance[foot].n, 2);
  ck_assert(mocap_detect_in(&d->stance[foot], 110) && mocap_detect_in(&d->stance[foot], 260));
  ck_assert(!mocap_detect_in(&d->stance[foot], 180));
  ck_assert_uint_eq(d->stance[thigh].n, 0);
  ck_assert_uint_le(mocap_detect_covered(&d->stance[foot]), 50);
  mocap_detect_destroy(&d);
  mocap_recording_destroy(&r);
  mocap_body_destroy(&b);
}
END_TEST

START_TEST(test_faults) {
  mocap_body *b = load("models/lower_body.json");
  const size_t n = 500;
  unsigned char mv[500];
  for (size_t k = 0; k < n; ++k) mv[k] = k >= 100;
  mocap_recording *r = synth(b, n, mv, 4);
  /* sensor 2: gyroscope stuck over samples 200-259; sensor 3: accelerometer
   * x clipped at 16 g over 300-304 */
  for (size_t k = 200; k < 260; ++k) memcpy(MOCAP_REC_GYR(r, 2, k), MOCAP_REC_GYR(r, 2, 199), 3 * sizeof(double));
  for (size_t k = 300; k < 305; ++k) MOCAP_REC_ACC(r, 3, k)[0] = 16.0 * MOCAP_G0;
  mocap_detection *d = NULL;
  mocap_error err;
  ck_assert_int_eq(mocap_detect_run(r, b, NULL, &d, &err), MOCAP_OK);
  ck_assert_uint_eq(d->n_faults[2], 1);
  ck_assert_int_eq(d->faults[2][0].kind, MOCAP_FAULT_CONSTANT);
  ck_assert_int_eq(d->faults[2][0].channel, MOCAP_FAULT_GYR);
  ck_assert_uint_eq(d->faults[2][0].range.begin, 199);
  ck_assert_uint_eq(d->faults[2][0].range.end, 260);
  ck_assert_uint_eq(d->n_faults[3], 1);
  ck_assert_int_eq(d->faults[3][0].kind, MOCAP_FAULT_SATURATED);
  ck_assert_int_eq(d->faults[3][0].channel, MOCAP_FAULT_ACC);
  ck_assert_uint_eq(d->faults[3][0].range.begin, 300);
  ck_assert_uint_eq(d->faults[3][0].range.end, 305);
  ck_assert_double_eq(d->faults[3][0].value, 16.0 * MOCAP_G0);
  ck_assert_str_eq(mocap_fault_kind_name(MOCAP_FAULT_SATURATED), "saturated");
  ck_assert_str_eq(mocap_fault_channel_name(MOCAP_FAULT_GYR), "gyroscope");
  ck_assert_uint_eq(d->n_faults[0], 0);
  mocap_detect_destroy(&d);
  mocap_recording_destroy(&r);
  mocap_body_destroy(&b);
}
END_TEST

START_TEST(test_ground_contact_and_options) {
  mocap_body *full = load("models/full_body.json");
  mocap_recording *r = synth(full, 200, NULL, 5);
  mocap_detection *d = NULL;
  mocap_error err;
  ck_assert_int_eq(mocap_detect_run(r, full, NULL, &d, &err), MOCAP_OK);
  for (size_t s = 0; s < full->n_sensors; ++s)
    ck_assert_int_eq(d->ground_contact[s], strstr(full->sensors[s].name, "foot") != NULL);
  mocap_detect_destroy(&d);
  /* Without a body nothing is ground-contact. */
  ck_assert_int_eq(mocap_detect_run(r, NULL, NULL, &d, &err), MOCAP_OK);
  for (size_t s = 0; s < full->n_sensors; ++s) ck_assert_int_eq(d->ground_contact[s], 0);
  mocap_detect_destroy(&d);
  mocap_detect_options o = mocap_detect_options_default();
  ck_assert_int_eq(mocap_detect_options_validate(&o, &err), MOCAP_OK);
  o.stance_gyro_max = -1;
  ck_assert_int_eq(mocap_detect_run(r, full, &o, &d, &err), MOCAP_E_INVALID);
  ck_assert(strstr(err.msg, "stance_gyro_max") != NULL);
  ck_assert_ptr_null(d);
  mocap_recording_destroy(&r);
  mocap_body_destroy(&full);
}
END_TEST

/* The estimator on a recording with no still phase: no zero-velocity,
 * zero-rate or first-inclination priors, a wide velocity gauge; with a fault,
 * its intervals' model noise inflated. */
START_TEST(test_estimator_uses_detection) {
  mocap_body *b = load("models/lower_body.json");
  mocap_sim_options so = mocap_sim_options_default();
  so.duration_s = 6.0;
  so.imu_rate_hz = 60.0;
  so.noise = MOCAP_SIM_NOISE_MTW;
  mocap_sim_result *res = NULL;
  mocap_error err;
  ck_assert_msg(mocap_sim_run(b, &so, &res, &err) == MOCAP_OK, "%s", err.msg);
  /* Drop the standing start: 3.5 s in, the walk is under way. */
  mocap_recording *src = res->rec, *r = NULL;
  const size_t k0 = 210, n = src->n_samples - k0;
  ck_assert_int_eq(mocap_recording_create(src->n_sensors, n, src->rate_hz, (const char *const *)src->sensor_names, 1, &r),
                   MOCAP_OK);
  for (size_t s = 0; s < src->n_sensors; ++s) {
    memcpy(MOCAP_REC_ACC(r, s, 0), MOCAP_REC_ACC(src, s, k0), n * 3 * sizeof(double));
    memcpy(MOCAP_REC_GYR(r, s, 0), MOCAP_REC_GYR(src, s, k0), n * 3 * sizeof(double));
    memcpy(MOCAP_REC_MAG(r, s, 0), MOCAP_REC_MAG(src, s, k0), n * 3 * sizeof(double));
  }
  for (size_t k = 60; k < 70; ++k) memcpy(MOCAP_REC_GYR(r, 1, k), MOCAP_REC_GYR(r, 1, 59), 3 * sizeof(double));
  if (getenv("MOCAP_TEST_KEEP")) mocap_recording_write(r, getenv("MOCAP_TEST_KEEP"), "sub-x_task-walk_tracksys-imu", &err);
  mocap_estimator *e = NULL;
  ck_assert_msg(mocap_estimator_create(b, r, NULL, &e, &err) == MOCAP_OK, "%s", err.msg);
  mocap_estimator_usage u;
  mocap_estimator_usage_get(e, &u);
  ck_assert_uint_eq(u.start_still_sensors, 0);
  ck_assert_uint_eq(u.still_velocity_terms, 0);
  ck_assert_uint_eq(u.still_rate_terms, 0);
  ck_assert_int_eq(u.root_moving_start, 1);
  ck_assert_int_eq(u.self_calibration, MOCAP_SELFCAL_FIXED);
  /* the stuck stretch (samples 59-69 at 60 Hz, steps of 2) touches 6 intervals */
  ck_assert_uint_ge(u.fault_intervals, 5);
  ck_assert_uint_le(u.fault_intervals, 7);
  const mocap_detection *d = mocap_estimator_detection(e);
  ck_assert_uint_eq(d->n_faults[1], 1);
  mocap_gn_summary sum;
  int st = mocap_gn_solve(mocap_estimator_problem(e), NULL, &sum, &err);
  ck_assert_msg(st == MOCAP_OK || st == MOCAP_NOT_CONVERGED, "%s", err.msg);
  ck_assert(isfinite(sum.final_cost));
  mocap_estimator_destroy(&e);

  /* The app: exit 0 or 3 (never 1), a note about the missing still phase and
   * a warning naming the stuck stretch with its times. */
  char *dir = tu_mkdtemp(), *out = NULL;
  ck_assert_int_eq(mocap_recording_write(r, dir, "sub-x_task-walk_tracksys-imu", &err), MOCAP_OK);
  char cmd[8192];
  snprintf(cmd, sizeof cmd,
           "{ '%s' solve --body lower_body --recording %s/sub-x_task-walk_tracksys-imu_motion.tsv --out %s/o "
           ">%s/stdout.txt; echo $? >%s/rc.txt; }",
           MOCAP_APP, dir, dir, dir, dir);
  ck_assert_int_eq(tu_run(cmd, &out), 0);
  char *p = tu_path(dir, "rc.txt"), *rc = tu_read_file(p);
  ck_assert_msg(rc && (rc[0] == '0' || rc[0] == '3'), "exit status %s", rc ? rc : "?");
  free(p);
  ck_assert_msg(out && strstr(out, "warning") && strstr(out, "gyroscope constant from 0.983 to 1.167 s"), "stderr: %s",
                out ? out : "");
  p = tu_path(dir, "stdout.txt");
  char *so_txt = tu_read_file(p);
  ck_assert_msg(so_txt && strstr(so_txt, "no still phase in the recording"), "stdout: %s", so_txt ? so_txt : "");
  free(p);
  p = tu_path(dir, "o/summary.json");
  char *js = tu_read_file(p);
  ck_assert(js && strstr(js, "\"detection\"") && strstr(js, "\"kind\": \"constant\"") &&
            strstr(js, "\"root_moving_start\": true"));
  free(p);
  free(js), free(so_txt), free(rc), free(out);
  snprintf(cmd, sizeof cmd, "rm -rf -- '%s'", dir);
  ck_assert_int_eq(tu_run(cmd, NULL), 0);
  free(dir);
  mocap_recording_destroy(&r);
  mocap_sim_destroy(&res);
  mocap_body_destroy(&b);
}
END_TEST

int main(void) {
  Suite *s = suite_create("detect");
  TCase *tc = tcase_create("detect");
  tcase_set_timeout(tc, 120);
  tcase_add_test(tc, test_still_phases);
  tcase_add_test(tc, test_fidget_and_slow_turn);
  tcase_add_test(tc, test_stance);
  tcase_add_test(tc, test_faults);
  tcase_add_test(tc, test_ground_contact_and_options);
  tcase_add_test(tc, test_estimator_uses_detection);
  suite_add_tcase(s, tc);
  return tu_run_suite(s);
}
