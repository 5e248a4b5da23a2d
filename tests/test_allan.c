/* test_allan.c: the allan module and `mocap allan`. The Allan deviation of
 * an exact ramp; white noise of known density and a rate random walk of known
 * K from an RNG recovered by the fit; the simulator's MTw noise densities
 * (read from its options, not written here) recovered from a simulated static
 * recording within 10 %; errors (too short, unknown sensor, bad options). */
#define _POSIX_C_SOURCE 200809L
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include <mocap/mocap.h>

#include "sim/rng.h"
#include "test_util.h"

/* The bar for the simulator's densities. */
#define TOL_SIM_DENSITY 0.10
/* White noise of 60 000 samples: the fit's N is good to ~1 %. */
#define TOL_WHITE 0.03
/* K rests on the few clusters of the longest cluster times. */
#define TOL_RRW 0.20
/* Exact arithmetic on a ramp. */
#define TOL_RAMP 1e-9
/* The shortest static recording that recovers every axis within 10 % with
 * margin (per-axis errors up to ~5 % at 20 s; docs/allan.md). */
#define SIM_STATIC_S 20.0

static double *white_plus_rrw(size_t n, double rate, double N, double K, uint64_t seed) {
  double *x = malloc(n * sizeof *x);
  mocap__rng rng;
  mocap__rng_seed(&rng, seed);
  double b = 0.0, dt = 1.0 / rate;
  for (size_t k = 0; k < n; ++k) {
    /* White noise of density N: standard deviation N sqrt(rate) per sample;
     * a rate random walk of K: increments K sqrt(dt). */
    x[k] = N * sqrt(rate) * mocap__rng_normal(&rng) + b;
    b += K * sqrt(dt) * mocap__rng_normal(&rng);
  }
  return x;
}

START_TEST(test_ramp_exact) {
  /* x = r t: theta is quadratic, every second difference is r tau^2, so
   * sigma(tau) = r tau / sqrt(2) exactly. */
  size_t n = 2000;
  double rate = 50.0, r = 0.3;
  double *x = malloc(n * sizeof *x);
  for (size_t k = 0; k < n; ++k) x[k] = r * (double)k / rate + 5.0;
  mocap_allan_options opt = mocap_allan_options_default();
  opt.min_duration_s = 1.0;
  size_t cap = mocap_allan_max_taus(n, &opt), nt = 0;
  double *tau = malloc(cap * sizeof *tau), *adev = malloc(cap * sizeof *adev);
  mocap_error err;
  ck_assert_int_eq(mocap_allan_deviation(x, n, 1, rate, &opt, tau, adev, &nt, &err), MOCAP_OK);
  ck_assert_uint_gt(nt, 20);
  ck_assert_uint_le(nt, cap);
  ck_assert_double_eq_tol(tau[0], 1.0 / rate, 1e-15);
  for (size_t i = 0; i < nt; ++i) {
    if (i) ck_assert_double_gt(tau[i], tau[i - 1]);
    ck_assert_double_le(tau[i], (double)n / rate / opt.min_clusters + 1e-12);
    ck_assert_double_eq_tol(adev[i] / (r * tau[i] / sqrt(2.0)), 1.0, TOL_RAMP);
  }
  free(x);
  free(tau);
  free(adev);
}
END_TEST

/* Deviation and fit of one signal. */
static mocap_allan_fit fit_signal(const double *x, size_t n, double rate) {
  mocap_allan_options opt = mocap_allan_options_default();
  size_t cap = mocap_allan_max_taus(n, &opt), nt = 0;
  double *tau = malloc(cap * sizeof *tau), *adev = malloc(cap * sizeof *adev);
  mocap_error err;
  mocap_allan_fit fit;
  ck_assert_int_eq(mocap_allan_deviation(x, n, 1, rate, &opt, tau, adev, &nt, &err), MOCAP_OK);
  ck_assert_int_eq(mocap_allan_fit_curve(tau, adev, nt, n, rate, &opt, &fit, &err), MOCAP_OK);
  free(tau);
  free(adev);
  return fit;
}

START_TEST(test_white_noise_density) {
  double rate = 100.0, N = 3e-3;
  size_t n = 60000;
  for (uint64_t seed = 1; seed <= 3; ++seed) {
    double *x = white_plus_rrw(n, rate, N, 0.0, seed);
    mocap_allan_fit f = fit_signal(x, n, rate);
    printf("white noise seed %d: N %.5g (truth %.5g, error %+.2f %%), K %.3g\n", (int)seed, f.white, N,
           100.0 * (f.white / N - 1.0), f.rate_rw);
    ck_assert_double_le(fabs(f.white / N - 1.0), TOL_WHITE);
    /* No rate random walk in white noise: K well under the white line at
     * the longest tau. */
    ck_assert_double_lt(f.rate_rw, 0.1 * N);
    /* The minimum of a white curve is at its long end. */
    ck_assert_double_gt(f.tau_bias, 100.0);
    free(x);
  }
}
END_TEST

START_TEST(test_rate_random_walk) {
  double rate = 100.0, N = 1e-3, K = 2e-4;
  size_t n = 200000; /* 2000 s: the +1/2 slope from ~9 s to 500 s */
  for (uint64_t seed = 1; seed <= 3; ++seed) {
    double *x = white_plus_rrw(n, rate, N, K, 100 + seed);
    mocap_allan_fit f = fit_signal(x, n, rate);
    printf("rate random walk seed %d: K %.4g (truth %.4g, error %+.1f %%), N %.4g (error %+.2f %%)\n", (int)seed,
           f.rate_rw, K, 100.0 * (f.rate_rw / K - 1.0), f.white, 100.0 * (f.white / N - 1.0));
    ck_assert_double_le(fabs(f.rate_rw / K - 1.0), TOL_RRW);
    ck_assert_double_le(fabs(f.white / N - 1.0), TOL_WHITE);
    /* The minimum sits near where the two lines cross (sqrt(3) N / K). */
    ck_assert_double_gt(f.tau_bias, 0.3 * sqrt(3.0) * N / K);
    ck_assert_double_lt(f.tau_bias, 3.0 * sqrt(3.0) * N / K);
    free(x);
  }
}
END_TEST

static mocap_body *lower_body(void) {
  char *p = tu_src("models/lower_body.json");
  mocap_body *b = NULL;
  mocap_error err;
  ck_assert_int_eq(mocap_body_load(p, &b, &err), MOCAP_OK);
  free(p);
  return b;
}

START_TEST(test_simulated_static_densities) {
  mocap_body *body = lower_body();
  mocap_sim_options so = mocap_sim_options_default();
  so.motion = MOCAP_SIM_STATIC;
  so.duration_s = SIM_STATIC_S;
  so.imu_rate_hz = 100.0;
  so.noise = MOCAP_SIM_NOISE_MTW;
  so.seed = 7;
  mocap_sim_result *sim = NULL;
  mocap_error err;
  ck_assert_int_eq(mocap_sim_run(body, &so, &sim, &err), MOCAP_OK);
  mocap_allan_options opt = mocap_allan_options_default();
  mocap_allan_result *r = NULL;
  ck_assert_int_eq(mocap_allan_recording(sim->rec, NULL, &opt, &r, &err), MOCAP_OK);
  ck_assert_uint_eq(r->n_sensors, body->n_sensors);
  double worst_g = 0, worst_a = 0;
  for (size_t s = 0; s < r->n_sensors; ++s)
    for (int a = 0; a < 3; ++a) {
      double eg = fabs(r->gyr_fit[3 * s + (size_t)a].white / so.gyro_density - 1.0);
      double ea = fabs(r->acc_fit[3 * s + (size_t)a].white / so.acc_density - 1.0);
      if (eg > worst_g) worst_g = eg;
      if (ea > worst_a) worst_a = ea;
    }
  double mg = r->gyro_density / so.gyro_density - 1.0, ma = r->acc_density / so.acc_density - 1.0;
  printf("simulated static %.0f s: gyro density error mean %+.2f %% worst axis %.2f %%; acc mean %+.2f %% worst %.2f %%\n",
         SIM_STATIC_S, 100 * mg, 100 * worst_g, 100 * ma, 100 * worst_a);
  ck_assert_double_le(worst_g, TOL_SIM_DENSITY);
  ck_assert_double_le(worst_a, TOL_SIM_DENSITY);
  ck_assert_double_le(fabs(mg), TOL_SIM_DENSITY);
  ck_assert_double_le(fabs(ma), TOL_SIM_DENSITY);
  /* One sensor only. */
  mocap_allan_result *one = NULL;
  ck_assert_int_eq(mocap_allan_recording(sim->rec, body->sensors[2].name, &opt, &one, &err), MOCAP_OK);
  ck_assert_uint_eq(one->n_sensors, 1);
  ck_assert_str_eq(one->sensor_names[0], body->sensors[2].name);
  ck_assert_double_eq_tol(one->gyr_fit[1].white, r->gyr_fit[3 * 2 + 1].white, 1e-15);
  ck_assert_double_eq_tol(MOCAP_ALLAN_ACC(one, 0, 2)[3], MOCAP_ALLAN_ACC(r, 2, 2)[3], 1e-15);
  mocap_allan_destroy(&one);
  mocap_allan_destroy(&r);
  mocap_allan_destroy(&r); /* NULL is a no-op */
  mocap_sim_destroy(&sim);
  mocap_body_destroy(&body);
}
END_TEST

START_TEST(test_library_errors) {
  mocap_body *body = lower_body();
  mocap_sim_options so = mocap_sim_options_default();
  so.motion = MOCAP_SIM_STATIC;
  so.duration_s = 5.0;
  so.noise = MOCAP_SIM_NOISE_MTW;
  mocap_sim_result *sim = NULL;
  mocap_error err;
  ck_assert_int_eq(mocap_sim_run(body, &so, &sim, &err), MOCAP_OK);
  mocap_allan_options opt = mocap_allan_options_default();
  mocap_allan_result *r = NULL;
  ck_assert_int_eq(mocap_allan_recording(sim->rec, NULL, &opt, &r, &err), MOCAP_E_INVALID);
  ck_assert_ptr_null(r);
  ck_assert_ptr_nonnull(strstr(err.msg, "too short"));
  opt.min_duration_s = 1.0;
  ck_assert_int_eq(mocap_allan_recording(sim->rec, "no_such_imu", &opt, &r, &err), MOCAP_E_INVALID);
  ck_assert_ptr_nonnull(strstr(err.msg, "sensor 'no_such_imu'"));
  ck_assert_ptr_null(r);
  /* Options. */
  opt = mocap_allan_options_default();
  ck_assert_int_eq(mocap_allan_options_validate(&opt, &err), MOCAP_OK);
  opt.points_per_decade = 0;
  ck_assert_int_eq(mocap_allan_options_validate(&opt, &err), MOCAP_E_INVALID);
  ck_assert_ptr_nonnull(strstr(err.msg, "points_per_decade"));
  opt = mocap_allan_options_default();
  opt.min_clusters = 1.0;
  ck_assert_int_eq(mocap_allan_options_validate(&opt, &err), MOCAP_E_INVALID);
  ck_assert_ptr_nonnull(strstr(err.msg, "min_clusters"));
  /* A non-finite sample. */
  opt = mocap_allan_options_default();
  opt.min_duration_s = 1.0;
  double x[400], tau[64], adev[64];
  size_t nt;
  for (int k = 0; k < 400; ++k) x[k] = k % 3;
  x[17] = NAN;
  ck_assert_int_eq(mocap_allan_deviation(x, 400, 1, 100.0, &opt, tau, adev, &nt, &err), MOCAP_E_INVALID);
  ck_assert_ptr_nonnull(strstr(err.msg, "sample 17"));
  /* A curve too short to fit. */
  mocap_allan_fit f;
  double t2[2] = {0.1, 0.2}, a2[2] = {1, 1};
  ck_assert_int_eq(mocap_allan_fit_curve(t2, a2, 2, 1000, 100.0, &opt, &f, &err), MOCAP_E_INVALID);
  mocap_sim_destroy(&sim);
  mocap_body_destroy(&body);
}
END_TEST

START_TEST(test_app) {
  char *dir = tu_mkdtemp(), *err = NULL;
  ck_assert_int_eq(tu_run_app(&err, "simulate -q --body lower_body --motion static --duration %g --seed 2 --out %s/sim",
                              SIM_STATIC_S, dir),
                   0);
  free(err);
  char rec[4096], out[4096], png[4096];
  snprintf(rec, sizeof rec, "%s/sim/sub-sim_task-static_tracksys-imu_motion.tsv", dir);
  snprintf(out, sizeof out, "%s/allan", dir);
  snprintf(png, sizeof png, "%s/allan.png", dir);
  ck_assert_int_eq(tu_run_app(&err, "allan -q --recording %s --body lower_body --out %s --plot %s", rec, out, png), 0);
  free(err);
  /* noise.json is what `mocap solve --noise` takes, with the measured densities. */
  char *np = tu_path(out, "noise.json");
  mocap_noise nz, def = mocap_noise_default();
  mocap_error e;
  ck_assert_int_eq(mocap_noise_load(np, &nz, &e), MOCAP_OK);
  mocap_sim_options so = mocap_sim_options_default();
  ck_assert_double_le(fabs(nz.gyro_density / so.gyro_density - 1.0), TOL_SIM_DENSITY);
  ck_assert_double_le(fabs(nz.acc_density / so.acc_density - 1.0), TOL_SIM_DENSITY);
  ck_assert_double_eq(nz.dyn_v, def.dyn_v);
  ck_assert_double_eq(nz.rel_ori, def.rel_ori);
  /* allan.tsv: tau then 6 curves per sensor, falling like 1/sqrt(tau). */
  char *tp = tu_path(out, "allan.tsv");
  mocap_table *t = NULL;
  ck_assert_int_eq(mocap_table_read(tp, &t, &e), MOCAP_OK);
  ck_assert_uint_eq(t->n_cols, 1 + 7 * 6);
  ck_assert_int_eq(mocap_table_find(t, "tau"), 0);
  int c = mocap_table_find(t, "r_lower_leg_imu.gyr_y");
  ck_assert_int_gt(c, 0);
  ck_assert_double_lt(*mocap_table_at(t, t->n_rows - 1, (size_t)c), 0.2 * *mocap_table_at(t, 0, (size_t)c));
  mocap_table_destroy(&t);
  char *fp = tu_path(out, "allan_fit.tsv"), *ft = tu_read_file(fp);
  ck_assert_ptr_nonnull(ft);
  ck_assert_ptr_nonnull(strstr(ft, "l_foot_imu\tacc_z\tm/s^2\t"));
  free(ft);
  char *pt = tu_read_file(png);
  ck_assert_ptr_nonnull(pt);
  ck_assert(memcmp(pt, "\x89PNG\r\n\x1a\n", 8) == 0);
  free(pt);
  /* The solver takes the file. */
  ck_assert_int_eq(tu_run_app(&err, "simulate -q --body lower_body --motion walk --duration 4 --imu-rate 60 --out %s/walk", dir), 0);
  free(err);
  ck_assert_int_eq(tu_run_app(&err, "solve -q --body lower_body --recording %s/walk/sub-sim_task-walk_tracksys-imu_motion.tsv --noise %s --out %s/solve",
                              dir, np, dir),
                   0);
  free(err);

  /* One sensor: 6 curves, and its own densities in noise.json. */
  char one[4096];
  snprintf(one, sizeof one, "%s/one", dir);
  ck_assert_int_eq(tu_run_app(&err, "allan -q --recording %s --body lower_body --out %s --sensor r_foot_imu --plot %s/one.svg", rec, one, dir), 0);
  free(err);
  char *op = tu_path(one, "allan.tsv");
  ck_assert_int_eq(mocap_table_read(op, &t, &e), MOCAP_OK);
  ck_assert_uint_eq(t->n_cols, 7);
  ck_assert_int_eq(mocap_table_find(t, "r_foot_imu.acc_z"), 6);
  mocap_table_destroy(&t);
  free(op);
  snprintf(one, sizeof one, "%s/one.svg", dir);
  char *svg = tu_read_file(one);
  ck_assert_ptr_nonnull(svg);
  ck_assert_ptr_nonnull(strstr(svg, "<svg"));
  free(svg);

  /* Errors: unknown sensor, too short, bad figure type; nothing written. */
  char bad[4096];
  snprintf(bad, sizeof bad, "%s/bad", dir);
  ck_assert_int_eq(tu_run_app(&err, "allan --recording %s --body lower_body --out %s --sensor nope", rec, bad), 1);
  tu_assert_one_line_error(err, "'nope'");
  free(err);
  ck_assert_int_eq(tu_run_app(&err, "simulate -q --body lower_body --motion static --duration 4 --out %s/short", dir), 0);
  free(err);
  ck_assert_int_eq(tu_run_app(&err, "allan --recording %s/short/sub-sim_task-static_tracksys-imu_motion.tsv --body lower_body --out %s",
                              dir, bad),
                   1);
  tu_assert_one_line_error(err, "too short");
  free(err);
  ck_assert_int_eq(tu_run_app(&err, "allan --recording %s --body lower_body --out %s --plot %s/x.jpg", rec, bad, dir), 2);
  tu_assert_one_line_error(err, "x.jpg");
  free(err);
  ck_assert_int_eq(tu_run_app(&err, "allan --recording %s --body lower_body", rec), 2);
  tu_assert_one_line_error(err, "--out");
  free(err);
  ck_assert(!tu_exists(bad));
  free(np);
  free(tp);
  free(fp);
  free(dir);
}
END_TEST

int main(void) {
  Suite *s = suite_create("allan");
  TCase *tc = tcase_create("allan");
  tcase_set_timeout(tc, 120);
  tcase_add_test(tc, test_ramp_exact);
  tcase_add_test(tc, test_white_noise_density);
  tcase_add_test(tc, test_rate_random_walk);
  tcase_add_test(tc, test_simulated_static_densities);
  tcase_add_test(tc, test_library_errors);
  tcase_add_test(tc, test_app);
  suite_add_tcase(s, tc);
  return tu_run_suite(s);
}
