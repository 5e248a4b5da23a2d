/* cmd_check_jacobians.c: `mocap check-jacobians`, every analytic Jacobian of
 * the estimator's problem against central differences, at the initial point
 * and at randomly perturbed points, summarised per term type; with
 * --plugin, also a user's terms from a shared object (estimator.h,
 * mocap_term_plugin_fn; docs/custom_terms.md). */
#define _GNU_SOURCE
#include <dlfcn.h>
#include <getopt.h>
#include <math.h>
#include <stdint.h>
#include <stdlib.h>
#include <string.h>

#include "app.h"

/* Perturbation scales: a random rotation vector of this standard deviation
 * per axis for quaternion blocks (rad), a random offset for vectors (their
 * units: m, m/s, rad/s, m/s^2). Small enough that the residuals stay of a
 * size where central differences are accurate to ~1e-8, large enough to move
 * every term away from its linearisation point. */
#define CJ_PERTURB_ROT 0.05
#define CJ_PERTURB_VEC 0.01
#define CJ_DEFAULT_POINTS 3
#define CJ_SIM_DURATION_S 4.0
#define CJ_SIM_IMU_RATE_HZ 120.0

static void help(void) {
  printf(
      "usage: mocap check-jacobians [options]\n\n"
      "Checks every analytic Jacobian of the estimator's problem against central\n"
      "differences, at the initial point and at N randomly perturbed points, and\n"
      "prints the worst relative error per term type.\n\n"
      "  --body FILE        body file or bundled model name (default lower_body)\n"
      "  --recording FILE   Motion-BIDS recording (_motion.tsv); default: a %g s\n"
      "                     simulated walk at %g Hz made in memory\n"
      "  --rate HZ          optimisation rate (default %g)\n"
      "  --points N         perturbed points besides the initial one (default %d)\n"
      "  --seed S           seed of the simulation and the perturbations (default 1)\n"
      "  --rel-step H       relative finite-difference step, only this one; by default\n"
      "                     a term that misses the tolerance at %g is checked again\n"
      "                     at %g times it and the smaller error counts, as\n"
      "                     mocap_check_cost does (round-off in heavily weighted rows)\n"
      "  --plugin LIB.so    also add and check the terms of a shared object that defines\n"
      "                     int %s(mocap_estimator *, mocap_error *)\n"
      "                     (docs/custom_terms.md)\n"
      "  -q, -v             quiet, verbose\n\n"
      "Exit status 0 if every relative error is <= %g, 1 otherwise.\n",
      CJ_SIM_DURATION_S, CJ_SIM_IMU_RATE_HZ, MOCAP_ESTIMATOR_DEFAULT_RATE_HZ, CJ_DEFAULT_POINTS, MOCAP_CHECK_REL_STEP,
      MOCAP_CHECK_AUTO_FACTOR, MOCAP_TERM_PLUGIN_SYMBOL, MOCAP_CHECK_TOL);
}

/* Term types, recognised by their callback. */
typedef struct {
  const char *name;
  mocap_cost_fn fn;
  int constraint;
  size_t count;
  double worst;
  int worst_point;
  int worst_term;
  mocap_check_result res;
} term_type;

static term_type types[] = {
    {.name = "dynamics (6)", .fn = mocap_term_dynamics_eval, .constraint = 0, .worst = -1, .worst_term = -1},
    {.name = "placement_pos (4a)", .fn = mocap_term_placement_pos_eval, .constraint = 0, .worst = -1, .worst_term = -1},
    {.name = "placement_ori (4b)", .fn = mocap_term_placement_ori_eval, .constraint = 0, .worst = -1, .worst_term = -1},
    {.name = "hinge (5)", .fn = mocap_term_hinge_eval, .constraint = 0, .worst = -1, .worst_term = -1},
    {.name = "ori_prior (4.1)", .fn = mocap_term_ori_prior_eval, .constraint = 0, .worst = -1, .worst_term = -1},
    {.name = "vec_prior", .fn = mocap_term_vec_prior_eval, .constraint = 0, .worst = -1, .worst_term = -1},
    {.name = "mean_acc (4.2)", .fn = mocap_term_mean_acc_eval, .constraint = 0, .worst = -1, .worst_term = -1},
    {.name = "rel_ori", .fn = mocap_term_rel_ori_eval, .constraint = 0, .worst = -1, .worst_term = -1},
    {.name = "joint (3), constraint", .fn = mocap_term_joint_eval, .constraint = 1, .worst = -1, .worst_term = -1},
    {.name = "other", .fn = NULL, .constraint = 0, .worst = -1, .worst_term = -1},
    {.name = "plugin", .fn = NULL, .constraint = 0, .worst = -1, .worst_term = -1},
};
static const size_t n_types = sizeof types / sizeof types[0];

static term_type *type_of(mocap_cost_fn fn, int constraint) {
  for (size_t i = 0; i + 2 < n_types; ++i)
    if (types[i].fn == fn && types[i].constraint == constraint) return &types[i];
  return &types[n_types - 2];
}

/* The terms a plugin added: residual terms from plugin_res on and
 * constraints from plugin_con on (-1: no plugin). */
static int plugin_res = -1, plugin_con = -1;
static term_type *type_of_term(const mocap_term_info *ti, int k, int nr) {
  int is_con = k >= nr;
  if (plugin_res >= 0 && (is_con ? k - nr >= plugin_con : k >= plugin_res)) return &types[n_types - 1];
  return type_of(ti->fn, is_con);
}

/* Loads a plugin and lets it add its terms; *handle is the dlopen handle
 * (the caller closes it after the estimator is destroyed, which may hold
 * the plugin's terms). Returns 0, or -1 when reported. */
static int load_plugin(const char *path, mocap_estimator *est, void **handle) {
  /* A path without a slash would be searched in the library path; the user
   * means the file. */
  char buf[4096];
  snprintf(buf, sizeof buf, "%s%s", strchr(path, '/') ? "" : "./", path);
  void *h = dlopen(buf, RTLD_NOW | RTLD_LOCAL);
  if (!h) {
    const char *why = dlerror();
    app_failf("%s: cannot load the plugin: %s", path, why ? why : "unknown error");
    return -1;
  }
  *handle = h;
  mocap_term_plugin_fn reg;
  *(void **)&reg = dlsym(h, MOCAP_TERM_PLUGIN_SYMBOL); /* POSIX: a function pointer through void * */
  if (!reg) {
    app_failf("%s: the plugin does not define %s()", path, MOCAP_TERM_PLUGIN_SYMBOL);
    return -1;
  }
  mocap_problem *p = mocap_estimator_problem(est);
  plugin_res = mocap_problem_num_residual_blocks(p);
  plugin_con = mocap_problem_num_constraint_blocks(p);
  mocap_error err;
  mocap_error_clear(&err);
  int st = reg(est, &err);
  if (st != MOCAP_OK) {
    app_failf("%s: %s() failed: %s", path, MOCAP_TERM_PLUGIN_SYMBOL, err.msg[0] ? err.msg : mocap_status_string(st));
    return -1;
  }
  if (mocap_problem_num_residual_blocks(p) == plugin_res && mocap_problem_num_constraint_blocks(p) == plugin_con)
    app_info("note: %s added no terms\n", path);
  return 0;
}

/* splitmix64 and Box-Muller: a reproducible stream for the perturbations. */
static uint64_t rng_state;
static double rng_uniform(void) {
  uint64_t z = (rng_state += 0x9E3779B97F4A7C15ULL);
  z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9ULL;
  z = (z ^ (z >> 27)) * 0x94D049BB133111EBULL;
  z ^= z >> 31;
  return ((double)(z >> 11) + 0.5) / 9007199254740992.0;
}
static double rng_normal(void) {
  double u = rng_uniform(), v = rng_uniform();
  return sqrt(-2.0 * log(u)) * cos(2.0 * MOCAP_PI * v);
}

/* Checks every term at the current values; updates the per-type worst.
 * Returns 0, or -1 if a callback failed (reported). */
static int check_point(const mocap_problem *p, int point, double rel_step) {
  int nr = mocap_problem_num_residual_blocks(p), nc = mocap_problem_num_constraint_blocks(p);
  for (int k = 0; k < nr + nc; ++k) {
    mocap_term_info ti;
    int is_con = k >= nr;
    int st = is_con ? mocap_problem_constraint_info(p, k - nr, &ti) : mocap_problem_residual_info(p, k, &ti);
    if (st != MOCAP_OK) return app_failf("check-jacobians: term %d: cannot read it (%s)", k, mocap_status_string(st)), -1;
    double *params[MOCAP_PROBLEM_MAX_TERM_BLOCKS];
    int sizes[MOCAP_PROBLEM_MAX_TERM_BLOCKS];
    mocap_block_type btypes[MOCAP_PROBLEM_MAX_TERM_BLOCKS];
    for (int b = 0; b < ti.n_blocks; ++b) {
      mocap_block_info bi;
      mocap_problem_block_info(p, ti.blocks[b], &bi);
      params[b] = bi.values;
      sizes[b] = bi.size;
      btypes[b] = bi.type;
    }
    mocap_check_result r;
    if (mocap_check_cost(ti.fn, ti.user, ti.n_residuals, ti.n_blocks, sizes, btypes, params, rel_step, &r) != MOCAP_OK) {
      app_failf("check-jacobians: term %d (%s) at point %d: the callback failed", k, type_of_term(&ti, k, nr)->name,
                point);
      return -1;
    }
    term_type *tt = type_of_term(&ti, k, nr);
    if (point == 0) tt->count++;
    if (r.max_rel_error > tt->worst) {
      tt->worst = r.max_rel_error;
      tt->worst_point = point;
      tt->worst_term = k;
      tt->res = r;
    }
  }
  return 0;
}

/* Moves every free block: quaternions by a random rotation (right
 * perturbation, q (x) Exp(delta)), vectors by a random offset. */
static void perturb(mocap_problem *p) {
  int nb = mocap_problem_num_blocks(p);
  for (int b = 0; b < nb; ++b) {
    mocap_block_info bi;
    if (mocap_problem_block_info(p, b, &bi) != MOCAP_OK || bi.constant) continue;
    if (bi.type == MOCAP_BLOCK_QUATERNION) {
      double d[3] = {CJ_PERTURB_ROT * rng_normal(), CJ_PERTURB_ROT * rng_normal(), CJ_PERTURB_ROT * rng_normal()};
      mocap_quat_plus(bi.values, d, bi.values);
      mocap_quat_normalize(bi.values);
    } else {
      for (int i = 0; i < bi.size; ++i) bi.values[i] += CJ_PERTURB_VEC * rng_normal();
    }
  }
}

/* Copies every block's values to or from buf (save = 1: to buf). */
static void save_restore(mocap_problem *p, double *buf, int save) {
  int nb = mocap_problem_num_blocks(p);
  size_t off = 0;
  for (int b = 0; b < nb; ++b) {
    mocap_block_info bi;
    if (mocap_problem_block_info(p, b, &bi) != MOCAP_OK) continue;
    if (save) memcpy(buf + off, bi.values, (size_t)bi.size * sizeof *buf);
    else memcpy(bi.values, buf + off, (size_t)bi.size * sizeof *buf);
    off += (size_t)bi.size;
  }
}

int cmd_check_jacobians(int argc, char **argv) {
  static const struct option longopts[] = {{"body", required_argument, 0, 'b'},
                                           {"recording", required_argument, 0, 'r'},
                                           {"rate", required_argument, 0, 'R'},
                                           {"points", required_argument, 0, 'p'},
                                           {"seed", required_argument, 0, 's'},
                                           {"rel-step", required_argument, 0, 'H'},
                                           {"plugin", required_argument, 0, 'P'},
                                           APP_COMMON_LONGOPTS,
                                           {0, 0, 0, 0}};
  const char *body_arg = "lower_body", *rec_arg = NULL, *plugin_arg = NULL;
  mocap_estimator_options eo = mocap_estimator_options_default();
  unsigned long long points = CJ_DEFAULT_POINTS, seed = 1;
  double rel_step = MOCAP_CHECK_STEP_AUTO;
  int c;
  optind = 1;
  opterr = 0;
  while ((c = getopt_long(argc, argv, ":hqv", longopts, NULL)) != -1) {
    switch (c) {
      case 'b': body_arg = optarg; break;
      case 'r': rec_arg = optarg; break;
      case 'R':
        if (app_parse_positive("check-jacobians", "--rate", "a rate in Hz", optarg, &eo.rate_hz)) return APP_EXIT_USAGE;
        break;
      case 'p':
        if (app_parse_u64(optarg, &points) || points > 1000)
          return app_usage("check-jacobians", "--points: expected a whole number 0..1000, got '%s'", optarg);
        break;
      case 's':
        if (app_parse_u64(optarg, &seed))
          return app_usage("check-jacobians", "--seed: expected a whole number >= 0, got '%s'", optarg);
        break;
      case 'H':
        if (app_parse_double(optarg, &rel_step) || !(rel_step > 0) || rel_step > 0.1)
          return app_usage("check-jacobians", "--rel-step: expected a step in (0, 0.1], got '%s'", optarg);
        break;
      case 'P': plugin_arg = optarg; break;
      APP_COMMON_CASES("check-jacobians", help)
    }
  }
  if (optind < argc) return app_usage("check-jacobians", "unexpected argument '%s'", argv[optind]);

  mocap_error err;
  mocap_error_clear(&err);
  if (mocap_estimator_options_validate(&eo, &err) != MOCAP_OK) return app_usage("check-jacobians", "%s", err.msg);
  mocap_body *body = app_load_body(body_arg);
  if (!body) return APP_EXIT_INPUT;
  mocap_recording *rec = NULL;
  mocap_sim_result *sim = NULL;
  mocap_estimator *est = NULL;
  double *saved = NULL;
  void *plugin = NULL;
  int rc = APP_EXIT_OK;
  const mocap_recording *use = NULL;
  if (rec_arg) {
    if (mocap_recording_load(rec_arg, body, &rec, &err) != MOCAP_OK) {
      rc = app_fail(&err);
      goto done;
    }
    use = rec;
  } else {
    mocap_sim_options so = mocap_sim_options_default();
    so.motion = MOCAP_SIM_WALK;
    so.duration_s = CJ_SIM_DURATION_S;
    so.imu_rate_hz = CJ_SIM_IMU_RATE_HZ;
    so.noise = MOCAP_SIM_NOISE_MTW;
    so.seed = (uint64_t)seed;
    if (mocap_sim_run(body, &so, &sim, &err) != MOCAP_OK) {
      rc = app_fail(&err);
      goto done;
    }
    use = sim->rec;
  }
  if (mocap_estimator_create(body, use, &eo, &est, &err) != MOCAP_OK) {
    rc = app_fail(&err);
    goto done;
  }
  if (plugin_arg && load_plugin(plugin_arg, est, &plugin) != 0) {
    rc = APP_EXIT_INPUT;
    goto done;
  }
  mocap_problem *p = mocap_estimator_problem(est);
  int nb = mocap_problem_num_blocks(p);
  size_t total = 0;
  for (int b = 0; b < nb; ++b) {
    mocap_block_info bi;
    if (mocap_problem_block_info(p, b, &bi) == MOCAP_OK) total += (size_t)bi.size;
  }
  saved = malloc((total + 1) * sizeof *saved);
  if (!saved) {
    rc = app_failf("check-jacobians: out of memory");
    goto done;
  }
  save_restore(p, saved, 1);
  rng_state = (uint64_t)seed ^ 0x6A09E667F3BCC909ULL;
  app_info("checking %d residual and %d constraint blocks of %s (%zu steps at %g Hz) at %llu+1 points\n",
           mocap_problem_num_residual_blocks(p), mocap_problem_num_constraint_blocks(p),
           rec_arg ? rec_arg : "a simulated walk", mocap_estimator_num_steps(est), eo.rate_hz, points);
  double overall = 0.0, single = 0.0;
  for (unsigned long long k = 0; k <= points; ++k) {
    if (k > 0) {
      save_restore(p, saved, 0);
      perturb(p);
    }
    /* The problem's own checker, with the same step rule; the verdict
     * comes from the per-term checks below, which also give the per-type
     * breakdown. */
    mocap_check_result all;
    int worst_term = -1;
    if (mocap_problem_check_jacobians(p, rel_step, &all, &worst_term) != MOCAP_OK) {
      rc = app_failf("check-jacobians: a callback failed at point %llu (term %d)", k, worst_term);
      goto done;
    }
    if (all.max_rel_error > single) single = all.max_rel_error;
    if (app_verbosity > 1)
      app_info("point %llu: worst relative error %.3e (term %d)\n", k, all.max_rel_error, worst_term);
    if (check_point(p, (int)k, rel_step) != 0) {
      rc = APP_EXIT_INPUT;
      goto done;
    }
  }
  save_restore(p, saved, 0);

  app_info("%-24s %8s %14s %6s\n", "term", "count", "worst rel err", "point");
  term_type *worst = NULL;
  for (size_t i = 0; i < n_types; ++i) {
    term_type *t = &types[i];
    if (t->count == 0) continue;
    app_info("%-24s %8zu %14.3e %6d\n", t->name, t->count, t->worst, t->worst_point);
    if (!worst || t->worst > worst->worst) worst = t;
  }
  if (worst) overall = worst->worst;
  if (app_verbosity > 1) app_info("worst by mocap_problem_check_jacobians: %.3e\n", single);
  if (overall > MOCAP_CHECK_TOL) {
    rc = app_failf("check-jacobians: %s term %d at point %d: relative error %.3e > %g (block %d, row %d, column %d: "
                   "analytic %.9g, numeric %.9g)",
                   worst ? worst->name : "?", worst ? worst->worst_term : -1, worst ? worst->worst_point : -1, overall,
                   MOCAP_CHECK_TOL, worst ? worst->res.worst_block : -1, worst ? worst->res.worst_row : -1,
                   worst ? worst->res.worst_col : -1, worst ? worst->res.analytic : 0.0,
                   worst ? worst->res.numeric : 0.0);
  } else {
    app_info("all Jacobians agree with central differences: worst relative error %.3e <= %g\n", overall,
             MOCAP_CHECK_TOL);
  }
done:
  free(saved);
  mocap_estimator_destroy(&est);
  if (plugin) dlclose(plugin);
  mocap_sim_destroy(&sim);
  mocap_recording_destroy(&rec);
  mocap_body_destroy(&body);
  return rc;
}
