/* solve_job.c: the body of `mocap solve` as a reusable job (solve_job.h),
 * shared by `mocap solve` and `mocap batch`. Thread-safe: everything lives
 * in the job's own stack and heap, and errors come back in the result
 * instead of being printed. */
#define _POSIX_C_SOURCE 200809L
#include "solve_job.h"
#include "solve_uncertainty.h"
#include "solve_report.h"
#include "solver_options.h"

#include <math.h>
#include <stdarg.h>
#include <stdlib.h>
#include <string.h>

app_solve_settings app_solve_settings_default(void) {
  app_solve_settings s;
  memset(&s, 0, sizeof s);
  s.solver = "gn";
  s.rate_auto = 1;
  s.eo = mocap_estimator_options_default();
  s.go = mocap_gn_options_default();
  s.co = mocap_ceres_options_default();
  return s;
}

int app_solve_settings_set_solver(app_solve_settings *s, const char *name) {
  if (!strcmp(name, "ceres-al")) s->co.constraints = MOCAP_CERES_AL, s->solver = "ceres-al";
  else if (!strcmp(name, "ceres-penalty")) s->co.constraints = MOCAP_CERES_PENALTY, s->solver = "ceres-penalty";
  else if (!strcmp(name, "gn")) s->solver = "gn";
  else return -1;
  return 0;
}

void app_solve_settings_derive(app_solve_settings *s) {
  s->co.max_iterations = s->go.max_iterations > 1 ? 4 * s->go.max_iterations : 1;
  s->co.constraint_tol = s->go.constraint_tol;
}

void app_solve_settings_text(const app_solve_settings *s, char *buf, size_t cap) {
  const mocap_estimator_options *e = &s->eo;
  const mocap_gn_options *g = &s->go;
  const mocap_ceres_options *c = &s->co;
  size_t k = 0;
#define ST_ADD(...)                                                       \
  do {                                                                    \
    if (k < cap) k += (size_t)snprintf(buf + k, cap - k, __VA_ARGS__);    \
  } while (0)
  char rate[32];
  if (s->rate_auto) snprintf(rate, sizeof rate, "auto");
  else snprintf(rate, sizeof rate, "%.17g", e->rate_hz);
  ST_ADD("solver=%s rate=%s hinge=%d mean_acc=%d init=%d still=%d stance=%d mag=%d selfcal=%d imu_input=%d", s->solver,
         rate, e->use_hinge, e->use_mean_acc, (int)e->init, e->use_still, e->use_stance, e->use_magnetometer,
         (int)e->self_calibration, (int)e->imu_input);
  /* The noise parameters are hashed as bytes by the caller (the file); the
   * solver's own settings follow. */
  if (!strcmp(s->solver, "gn"))
    ST_ADD(" max_it=%d ctol=%.17g stol=%.17g rctol=%.17g rotol=%.17g damping=%.17g armijo=%.17g bt=%.17g mbt=%d ls=%d"
           " ftol=%.17g soc=%d curv=%d",
           g->max_iterations, g->constraint_tol, g->step_tol, g->rel_cost_tol, g->rotation_step_tol, g->damping,
           g->armijo, g->backtrack, g->max_backtracks, (int)g->linear_solver, g->function_tol,
           g->second_order_correction, g->constraint_curvature);
  else
    ST_ADD(" ls=%d lib=%d tr=%d max_it=%d ftol=%.17g gtol=%.17g ptol=%.17g cons=%d pw=%.17g ctol=%.17g al=%.17g,%.17g,"
           "%.17g,%.17g,%d",
           (int)c->linear_solver, (int)c->sparse_library, (int)c->trust_region, c->max_iterations, c->function_tol,
           c->gradient_tol, c->parameter_tol, (int)c->constraints, c->penalty_weight, c->constraint_tol,
           c->al_initial_penalty, c->al_penalty_growth, c->al_violation_decrease, c->al_max_penalty, c->al_max_outer);
#undef ST_ADD
}

/* ---------------------------------------------------------------- history */

/* One record of summary.json's "history" (docs/cli.md, "summary.json"):
 * cost is the problem's own cost f at the iterate, for every solver the
 * same quantity as final_cost (Ceres's cost, which includes the constraint
 * residuals' penalty or augmented-Lagrangian terms, is ceres_cost); the last
 * record, "final": true, is the point the solver returned. The Ceres
 * solvers have no line-search step (NAN: null). */
typedef struct hist_row {
  int iteration;           /* gn: its iteration number; Ceres: all solves counted together */
  int outer, inner;        /* Ceres: outer and Ceres iteration; gn: -1 */
  double cost, max_violation, step_norm, step_size, gradient, time_s;
  int successful;          /* Ceres: step accepted */
  double damping;          /* gn: the step's Levenberg damping */
  int factorisations;      /* gn: factorisations so far */
  int curvature;           /* gn: the step had the constraint curvature */
  double ceres_cost;       /* Ceres: its cost with the constraint residuals; NAN for gn */
  int final;               /* the returned point, after the last iteration */
} hist_row;

typedef struct job_ctx {
  const app_solve_job *job;
  hist_row *rows;
  size_t n, cap;
  double t0;
  int oom;
} job_ctx;

static hist_row *hist_push(job_ctx *c) {
  if (c->n == c->cap) {
    size_t cap = c->cap ? 2 * c->cap : 64;
    hist_row *r = realloc(c->rows, cap * sizeof *r);
    if (!r) {
      c->oom = 1;
      return NULL;
    }
    c->rows = r;
    c->cap = cap;
  }
  return &c->rows[c->n++];
}

static int cancelled(const job_ctx *c) { return c->job->cancel && *c->job->cancel; }

static int gn_cb(void *user, const mocap_gn_iteration *it) {
  job_ctx *c = user;
  if (c->job->print_progress)
    fprintf(stderr, "  iter %3d  cost %.9e  max |c| %.3e m  step %.3e  s %.3g  mu %.0e%s  fact %d  damped stages %d  %.3f s\n",
            it->iteration, it->cost, it->max_violation, it->step_norm, it->step_size, it->damping,
            it->curvature ? " +curv" : "", it->factorisations, it->stages_damped, it->time_s);
  hist_row *r = hist_push(c);
  if (r)
    *r = (hist_row){it->iteration, -1, -1, it->cost, it->max_violation, it->step_norm, it->step_size, NAN, it->time_s, 1,
                    it->damping, it->factorisations, it->curvature, NAN, 0};
  return cancelled(c);
}

static int ceres_cb(void *user, const mocap_ceres_iteration *it) {
  job_ctx *c = user;
  if (c->job->print_progress)
    fprintf(stderr, "  outer %2d  iter %3d  cost %.9e  |g| %.3e  step %.3e  %s  %.3f s\n", it->outer_iteration,
            it->iteration, it->cost, it->gradient_max_norm, it->step_norm, it->step_is_successful ? "ok " : "rej",
            it->time_s);
  hist_row *r = hist_push(c);
  if (r)
    *r = (hist_row){(int)c->n - 1, it->outer_iteration, it->iteration, it->objective, it->max_violation, it->step_norm, NAN,
                    it->gradient_max_norm, app_now() - c->t0, it->step_is_successful, NAN, -1, 0, it->cost, 0};
  return cancelled(c);
}

static void json_num(FILE *f, double v) {
  if (isfinite(v)) fprintf(f, "%.17g", v);
  else fputs("null", f);
}

/* The "history" array: one object per solver iteration, in order. */
static void write_history(FILE *f, const job_ctx *c) {
  fputs(",\n  \"history\": [", f);
  for (size_t i = 0; i < c->n; ++i) {
    const hist_row *r = &c->rows[i];
    fprintf(f, "%s\n    {\"iteration\": %d", i ? "," : "", r->iteration);
    if (r->final) {
      fputs(", \"final\": true, \"cost\": ", f);
      json_num(f, r->cost);
      fputs(", \"max_constraint_violation\": ", f);
      json_num(f, r->max_violation);
      fputs(", \"time_s\": ", f);
      json_num(f, r->time_s);
      fputc('}', f);
      continue;
    }
    if (r->outer >= 0) fprintf(f, ", \"outer_iteration\": %d, \"ceres_iteration\": %d", r->outer, r->inner);
    fputs(", \"cost\": ", f);
    json_num(f, r->cost);
    if (r->outer >= 0) {
      fputs(", \"ceres_cost\": ", f);
      json_num(f, r->ceres_cost);
    }
    fputs(", \"max_constraint_violation\": ", f);
    json_num(f, r->max_violation);
    fputs(", \"step_norm\": ", f);
    json_num(f, r->step_norm);
    fputs(", \"step_size\": ", f);
    json_num(f, r->step_size);
    if (r->outer >= 0) {
      fputs(", \"gradient_max_norm\": ", f);
      json_num(f, r->gradient);
      fprintf(f, ", \"step_is_successful\": %s", r->successful ? "true" : "false");
    } else {
      fputs(", \"damping\": ", f);
      json_num(f, r->damping);
      fprintf(f, ", \"factorisations\": %d, \"curvature\": %s", r->factorisations, r->curvature ? "true" : "false");
    }
    fputs(", \"time_s\": ", f);
    json_num(f, r->time_s);
    fputc('}', f);
  }
  fputs(c->n ? "\n  ]\n}\n" : "]\n}\n", f);
}

/* summary.json of the Ceres solvers: the gn's fields where they apply, plus
 * the outer (AL) iterations, the Ceres iterations in total and the final
 * penalty weight. */
static int write_ceres_summary(const char *path, const char *solver, const mocap_ceres_options *o,
                               const mocap_ceres_summary *s, const mocap_estimator *e, double duration, double rate,
                               double setup_s, const char *body, const char *rec, const mocap_recording *r,
                               const mocap_body *b, const mocap_table *ja, const job_ctx *c, mocap_error *err) {
  app_file out;
  if (app_file_open(&out, path, err)) return err ? err->status : MOCAP_E_IO;
  FILE *f = out.fp;
  char msg[2 * MOCAP_CERES_MESSAGE_MAX], jb[8192], jr[8192];
  app_json_escape(s->message, msg, sizeof msg);
  fprintf(f,
          "{\n  \"solver\": \"%s\",\n  \"linear_solver\": \"%s\",\n  \"converged\": %s,\n  \"status\": \"%s\",\n"
          "  \"message\": \"%s\",\n  \"iterations\": %d,\n  \"outer_iterations\": %d,\n  \"ceres_iterations\": %d,\n"
          "  \"final_penalty\": %.17g,\n  \"initial_cost\": %.17g,\n  \"final_cost\": %.17g,\n"
          "  \"max_constraint_violation\": %.17g,\n  \"wall_time_s\": %.6f,\n  \"setup_time_s\": %.6f,\n"
          "  \"linear_time_s\": %.6f,\n  \"residual_time_s\": %.6f,\n  \"jacobian_time_s\": %.6f,\n"
          "  \"preprocess_time_s\": %.6f,\n  \"threads\": %d,\n  \"ceres_version\": \"%s\",\n  \"variables\": %zu,\n"
          "  \"residuals\": %zu,\n  \"constraints\": %zu,\n  \"steps\": %zu,\n  \"rate_hz\": %.17g,\n"
          "  \"duration_s\": %.17g,\n  \"body\": \"%s\",\n  \"recording\": \"%s\"",
          solver, mocap_ceres_linear_solver_name(o->linear_solver), s->converged ? "true" : "false",
          mocap_status_string(s->status), msg, s->iterations, s->outer_iterations, s->iterations, s->final_penalty,
          s->initial_cost, s->final_cost, s->max_violation, s->wall_time_s, setup_s, s->time_linear_s,
          s->time_residual_s, s->time_jacobian_s, s->time_preprocess_s, o->threads, mocap_ceres_version(),
          s->n_variables, s->n_residuals, s->n_constraints, mocap_estimator_num_steps(e), rate, duration,
          app_json_escape(body, jb, sizeof jb), app_json_escape(rec, jr, sizeof jr));
  app_solve_report_json(f, e, r, b, ja);
  write_history(f, c);
  return app_file_commit(&out, err);
}

static int write_summary(const char *path, const char *solver, const mocap_gn_summary *s, const mocap_estimator *e,
                         double duration, double rate, double setup_s, const char *body, const char *rec,
                         const mocap_recording *r, const mocap_body *b, const mocap_table *ja, const job_ctx *c,
                         mocap_error *err) {
  char jb[8192], jr[8192];
  app_file out;
  if (app_file_open(&out, path, err)) return err ? err->status : MOCAP_E_IO;
  FILE *f = out.fp;
  fprintf(f,
          "{\n  \"solver\": \"%s\",\n  \"linear_solver\": \"%s\",\n  \"converged\": %s,\n  \"status\": \"%s\",\n"
          "  \"message\": \"%s\",\n  \"iterations\": %d,\n  \"factorisations\": %d,\n  \"initial_cost\": %.17g,\n  \"final_cost\": %.17g,\n"
          "  \"max_constraint_violation\": %.17g,\n  \"wall_time_s\": %.6f,\n  \"setup_time_s\": %.6f,\n"
          "  \"assembly_time_s\": %.6f,\n  \"linear_time_s\": %.6f,\n  \"line_search_time_s\": %.6f,\n  \"variables\": %zu,\n  \"residuals\": %zu,\n"
          "  \"constraints\": %zu,\n  \"steps\": %zu,\n  \"rate_hz\": %.17g,\n  \"duration_s\": %.17g,\n"
          "  \"workspace_bytes\": %zu,\n  \"final_damping\": %.17g,\n  \"threads\": %d,\n  \"body\": \"%s\",\n"
          "  \"recording\": \"%s\"",
          solver, mocap_gn_linear_solver_name(s->linear_solver), s->converged ? "true" : "false",
          mocap_status_string(s->status), s->message ? s->message : "", s->iterations, s->factorisations, s->initial_cost,
          s->final_cost,
          s->max_violation, s->wall_time_s, setup_s, s->time_evaluate_s, s->time_linear_s, s->time_line_search_s, s->n_variables,
          s->n_residuals, s->n_constraints, mocap_estimator_num_steps(e), rate, duration, s->workspace_bytes, s->final_damping,
          s->threads, app_json_escape(body, jb, sizeof jb), app_json_escape(rec, jr, sizeof jr));
  app_solve_report_json(f, e, r, b, ja);
  write_history(f, c);
  return app_file_commit(&out, err);
}

static int job_fail(app_solve_result *res, const char *fmt, ...) __attribute__((format(printf, 2, 3)));
static int job_fail(app_solve_result *res, const char *fmt, ...) {
  va_list ap;
  va_start(ap, fmt);
  vsnprintf(res->message, sizeof res->message, fmt, ap);
  va_end(ap);
  return res->exit_code = APP_EXIT_INPUT;
}

int app_solve_job_run(const app_solve_job *job, app_solve_result *res) {
  memset(res, 0, sizeof *res);
  res->final_cost = res->max_violation = NAN;
  const double tjob = app_now();
  const app_solve_settings *set = job->settings;
  mocap_estimator_options eo = set->eo;
  mocap_gn_options go = set->go;
  mocap_ceres_options co = set->co;
  const int use_ceres = strcmp(set->solver, "gn") != 0;
  job_ctx ctx = {job, NULL, 0, 0, 0.0, 0};
  go.callback = gn_cb;
  go.callback_user = &ctx;
  co.callback = ceres_cb;
  co.callback_user = &ctx;
  if (!use_ceres && go.max_iterations > 0) {
    /* Sized once, so the callback does not allocate during the solve. */
    ctx.rows = malloc(((size_t)go.max_iterations + 2) * sizeof *ctx.rows);
    ctx.cap = ctx.rows ? (size_t)go.max_iterations + 2 : 0;
  }

  mocap_error err;
  mocap_error_clear(&err);
  mocap_body *body = NULL;
  mocap_recording *rec = NULL;
  mocap_estimator *est = NULL;
  mocap_table *ja = NULL, *seg = NULL, *sen = NULL;
  app_uncertainty unc;
  memset(&unc, 0, sizeof unc);
  if (job->noise_path && strcmp(job->noise_path, "mtw")) {
    if (mocap_noise_load(job->noise_path, &eo.noise, &err) != MOCAP_OK) goto fail;
  } else if (job->noise_path) {
    eo.noise = mocap_estimator_options_default().noise;
  }
  if (mocap_estimator_options_validate(&eo, &err) != MOCAP_OK) goto fail;
  if (use_ceres && mocap_ceres_options_validate(&co, &err) != MOCAP_OK) goto fail;
  if (mocap_body_load(job->body_path, &body, &err) != MOCAP_OK) goto fail;
  double t0 = app_now();
  if (mocap_recording_load(job->recording, body, &rec, &err) != MOCAP_OK) goto fail;
  if (set->rate_auto) {
    int k = 0;
    eo.rate_hz = app_rate_auto(rec->rate_hz, &k);
    if (job->print_info) app_info("rate: auto, %g Hz (the IMU's %g Hz / %d)\n", eo.rate_hz, rec->rate_hz, k);
  }
  res->rate_hz = eo.rate_hz;
  eo.keep_initial_point = 0; /* a solve job never resets the estimator */
  if (mocap_estimator_create(body, rec, &eo, &est, &err) != MOCAP_OK) goto fail;
  if (job->print_info)
    for (size_t i = 0; i < rec->n_ignored; ++i)
      app_info("note: tracked point '%s' is not a sensor of the body; ignored\n", rec->ignored[i]);
  if (job->print_info && rec->dq && eo.imu_input != MOCAP_IMU_INPUT_RAW)
    app_info("IMU input: device increments (DELTAQ/DELTAV)\n");
  app_solve_report_before(est, rec, job->print_info);
  res->setup_s = app_now() - t0;
  res->steps = mocap_estimator_num_steps(est);
  mocap_gn_summary sum;
  mocap_ceres_summary csum;
  memset(&sum, 0, sizeof sum);
  memset(&csum, 0, sizeof csum);
  if (job->uncertainty && !use_ceres && app_uncertainty_request(est, &unc, &go, &err)) goto fail;
  ctx.t0 = app_now();
  int st = use_ceres ? mocap_ceres_solve(mocap_estimator_problem(est), &co, &csum, &err)
                     : mocap_gn_solve(mocap_estimator_problem(est), &go, &sum, &err);
  if (use_ceres) { /* the fields the report shares with gn */
    sum.converged = csum.converged;
    sum.iterations = csum.iterations;
    sum.message = csum.message;
    sum.final_cost = csum.final_cost;
    sum.max_violation = csum.max_violation;
    sum.wall_time_s = csum.wall_time_s;
  }
  {
    /* The returned point closes the history (the callbacks see each
     * iterate before its step). */
    hist_row *r = hist_push(&ctx);
    if (r)
      *r = (hist_row){ctx.n > 1 ? ctx.rows[ctx.n - 2].iteration + 1 : 0, -1, -1, sum.final_cost, sum.max_violation, NAN,
                      NAN, NAN, app_now() - ctx.t0, 1, NAN, -1, 0, NAN, 1};
  }
  res->converged = sum.converged;
  res->iterations = sum.iterations;
  res->outer_iterations = use_ceres ? csum.outer_iterations : 1;
  res->final_cost = sum.final_cost;
  res->max_violation = sum.max_violation;
  res->wall_time_s = sum.wall_time_s;
  snprintf(res->solver_message, sizeof res->solver_message, "%s", sum.message ? sum.message : "");
  if (job->cancel && *job->cancel) {
    job_fail(res, "%s: interrupted", job->recording);
    goto done;
  }
  if (st != MOCAP_OK && st != MOCAP_NOT_CONVERGED) goto fail;
  app_solve_report_after(est, rec, job->print_info);
  if (ctx.oom) {
    mocap_error_set(&err, MOCAP_E_NOMEM, job->out, 0, "out of memory for the iteration history");
    goto fail;
  }
  double duration = (double)(rec->n_samples - 1) / rec->rate_hz;
  char path[4096];
  int tst = 0;
  if (app_mkdir_p(job->out, &err) || (tst = mocap_estimator_joint_angles(est, &ja)) ||
      (tst = mocap_estimator_segments(est, &seg)) || (tst = mocap_estimator_sensors(est, &sen))) {
    if (err.msg[0]) goto fail;
    job_fail(res, "%s: cannot build the output tables: %s", job->out, mocap_status_string(tst));
    goto done;
  }
  app_solve_report_anatomy(body, ja, job->print_info);
  /* The biases, the frame of the poses and the velocities (solve_outputs.c). */
  double fq[4], ft[3];
  if (app_solve_outputs_biases(est, sen, job->out, &err) ||
      app_solve_outputs_frame(job->outputs, est, body, seg, &sen, fq, ft, &err))
    goto fail;
  if (job->print_info && job->outputs && job->outputs->frame != APP_FRAME_ROOT)
    app_info("frame %s: turned by %.3f deg about z, moved by (%.4f, %.4f, %.4f) m\n",
             job->outputs->frame == APP_FRAME_FIRST_POSE ? "first-pose" : "reference-aligned",
             2 * atan2(fq[3], fq[0]) / MOCAP_DEG2RAD, ft[0], ft[1], ft[2]);
  const struct { const char *name; mocap_table *t; } outs[3] = {
      {"joint_angles.tsv", ja}, {"segments.tsv", seg}, {"sensors.tsv", sen}};
  for (int i = 0; i < 3; ++i) {
    snprintf(path, sizeof path, "%s/%s", job->out, outs[i].name);
    if (mocap_table_write(outs[i].t, path, 0, &err)) goto fail;
  }
  if (job->uncertainty && !use_ceres && app_uncertainty_write(est, &unc, job->out, &err)) goto fail;
  /* The estimated calibration, as a body file a later solve can reuse. */
  mocap_estimator_usage usage;
  mocap_estimator_usage_get(est, &usage);
  if (usage.self_calibration != MOCAP_SELFCAL_FIXED) {
    mocap_body *cal = NULL;
    snprintf(path, sizeof path, "%s/body.json", job->out);
    if (mocap_estimator_body(est, &cal)) {
      mocap_error_set(&err, MOCAP_E_NOMEM, job->out, 0, "out of memory for the calibrated body");
      goto fail;
    }
    int bst = mocap_body_save(cal, path, &err);
    mocap_body_destroy(&cal);
    if (bst) goto fail;
  }
  snprintf(path, sizeof path, "%s/summary.json", job->out);
  const char *bname = body->path ? body->path : job->body_display ? job->body_display : job->body_path;
  if (use_ceres ? write_ceres_summary(path, set->solver, &co, &csum, est, duration, eo.rate_hz, res->setup_s, bname,
                                      job->recording, rec, body, ja, &ctx, &err)
                : write_summary(path, set->solver, &sum, est, duration, eo.rate_hz, res->setup_s, bname,
                                job->recording, rec, body, ja, &ctx, &err))
    goto fail;
  res->exit_code = sum.converged ? APP_EXIT_OK : APP_EXIT_NOT_CONVERGED;
  goto done;
fail:
  job_fail(res, "%s", err.msg[0] ? err.msg : "unknown error");
done:
  res->total_s = app_now() - tjob;
  free(ctx.rows);
  app_uncertainty_free(&unc);
  mocap_table_destroy(&ja);
  mocap_table_destroy(&seg);
  mocap_table_destroy(&sen);
  mocap_estimator_destroy(&est);
  mocap_recording_destroy(&rec);
  mocap_body_destroy(&body);
  return res->exit_code;
}
