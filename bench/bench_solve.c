/* bench_solve.c: wall time and peak memory of the Gauss-Newton solve on
 * simulated data (docs/benchmarks.md). Each case runs in a child process so
 * its peak RSS is its own; times are medians over repetitions.
 *
 *   bench_solve [--reps N] [--body lower_body] [--linear-solver riccati|cholmod]
 *               [--case paper|walk37|scaling|fullbody|all] [--durations S,S,...]
 *               [--max-iterations N] [--no-curvature] [--verbose] [--mem-limit-gb G]
 *               [--threads N,N,...]
 *
 * "paper": 7 sensors, 10 s, optimisation at 10 Hz (Kok et al. 2014, sec. 6);
 * "walk37": 37 s walk at 30 Hz; "scaling": 10 s to 10 min at 30 Hz;
 * "fullbody": the full-body model (17 sensors, 23 segments) at 60 Hz for 1, 2,
 * 5 and 10 minutes (issue 6, docs/scale.md), IMU 120 Hz unless --imu-rate.
 * Each child process runs under an address-space limit (--mem-limit-gb,
 * default 12) so that a case too large for the machine fails with "out of
 * memory" instead of waking the OOM killer on a shared machine. The
 * full-body table also gives the solve's CPU time (on a shared machine the
 * wall time includes waiting for a core). --in-process runs the cases
 * without the child (for profilers; no peak memory then).
 * The IMU rate is 30 Hz for the paper's case (its data rate) and 60 Hz for the
 * others (the 30 Hz optimisation rate must divide it) unless --imu-rate.
 * --threads 1,2 runs every repetition once with each thread count of
 * mocap_gn_options.threads, alternating (1, 2, 1, 2, ...) in one process on
 * one simulated recording, and prints one row per thread count (medians of
 * their repetitions) and the speed-ups of the wall time over the first;
 * --threads N alone sets it (default 0: the cores). The full-body case runs
 * --reps repetitions when a list is given, else one. */
#define _POSIX_C_SOURCE 200809L
#define _DEFAULT_SOURCE /* getloadavg */
#include <mocap/mocap.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/resource.h>
#include <sys/wait.h>
#include <time.h>
#include <unistd.h>

#include "bench_util.h"

static double now_s(void) {
  struct timespec ts;
  clock_gettime(CLOCK_MONOTONIC, &ts);
  return (double)ts.tv_sec + 1e-9 * (double)ts.tv_nsec;
}

typedef struct {
  int threads;     /* mocap_gn_options.threads asked for, and used */
  int threads_used;
  double setup, solve, assemble, linear, search, gnsetup;
  double cpu_setup, cpu_solve; /* CPU times, medians (on a shared machine the wall time includes waiting) */
  int iterations, converged;
  double peak_mb;
  size_t steps, vars, workspace;
  int factorisations;
} result;

static const char *g_body = "lower_body";
static double g_imu_rate = 60.0;
static int g_imu_rate_given = 0;
static mocap_gn_linear_solver g_ls = MOCAP_GN_AUTO;
static int g_max_iter = MOCAP_GN_DEFAULT_MAX_ITERATIONS;
static int g_curvature = 1;
static int g_verbose = 0;
#define MAX_THREAD_COUNTS 8
static int g_threads[MAX_THREAD_COUNTS] = {MOCAP_GN_DEFAULT_THREADS};
static int g_n_threads = 1;

/* --verbose: one line per Gauss-Newton iteration on stderr. */
static int print_iteration(void *user, const mocap_gn_iteration *it) {
  (void)user;
  fprintf(stderr, "  iter %3d  cost %.9e  max |c| %.3e m  step %.3e  s %.3g  mu %.0e%s  fact %d  %.1f s\n", it->iteration,
          it->cost, it->max_violation, it->step_norm, it->step_size, it->damping, it->curvature ? " +curv" : "",
          it->factorisations, it->time_s);
  return 0;
}
static double g_mem_limit_gb = 12.0;
static double g_durations[16];
static int g_n_durations = 0;

/* One case: reps repetitions for each of the g_n_threads thread counts,
 * alternating, into out[0 .. g_n_threads). */
static int run_case(double duration, double rate, int reps, result *outs) {
  char path[4096];
  snprintf(path, sizeof path, "%s/models/%s.json", MOCAP_SOURCE_DIR, g_body);
  mocap_body *body = NULL;
  mocap_error err;
  if (mocap_body_load(path, &body, &err)) {
    fprintf(stderr, "bench: %s\n", err.msg);
    return 1;
  }
  mocap_sim_options so = mocap_sim_options_default();
  so.duration_s = duration;
  so.imu_rate_hz = g_imu_rate;
  so.noise = MOCAP_SIM_NOISE_MTW;
  so.seed = 1;
  mocap_sim_result *sim = NULL;
  if (mocap_sim_run(body, &so, &sim, &err)) {
    fprintf(stderr, "bench: %s\n", err.msg);
    return 1;
  }
  const size_t nr = (size_t)reps * (size_t)g_n_threads;
  double *ts = malloc(nr * sizeof *ts), *tv = malloc(nr * sizeof *tv);
  double *ta = malloc(nr * sizeof *ta), *tl = malloc(nr * sizeof *tl);
  double *tq = malloc(nr * sizeof *tq), *tg = malloc(nr * sizeof *tg);
  double *cs = malloc(nr * sizeof *cs), *cv = malloc(nr * sizeof *cv);
  for (int rr = 0; rr < reps * g_n_threads; ++rr) {
    /* Thread count j's repetitions at j * reps + r: medians per count below. */
    const int j = rr % g_n_threads, r = j * reps + rr / g_n_threads;
    result *out = &outs[j];
    mocap_estimator_options eo = mocap_estimator_options_default();
    eo.rate_hz = rate;
    eo.keep_initial_point = 0; /* as mocap solve: nothing here resets */
    mocap_estimator *e = NULL;
    double t0 = now_s(), c0 = bench_cpu_s();
    if (mocap_estimator_create(body, sim->rec, &eo, &e, &err)) {
      fprintf(stderr, "bench: %s\n", err.msg);
      return 1;
    }
    double t1 = now_s(), c1 = bench_cpu_s();
    mocap_gn_options go = mocap_gn_options_default();
    go.linear_solver = g_ls;
    go.max_iterations = g_max_iter;
    go.constraint_curvature = g_curvature;
    go.threads = g_threads[j];
    if (g_verbose) go.callback = print_iteration;
    mocap_gn_summary sum;
    int st = mocap_gn_solve(mocap_estimator_problem(e), &go, &sum, &err);
    double t2 = now_s(), c2 = bench_cpu_s();
    if (g_verbose)
      fprintf(stderr, "  %s after %d iterations, %d factorisations (%d corrected steps), final cost %.17g\n",
              sum.message, sum.iterations, sum.factorisations, sum.second_order_corrections, sum.final_cost);
    cs[r] = c1 - c0;
    cv[r] = c2 - c1;
    if (st != MOCAP_OK && st != MOCAP_NOT_CONVERGED) {
      fprintf(stderr, "bench: %s\n", err.msg);
      return 1;
    }
    ts[r] = t1 - t0;
    tv[r] = t2 - t1;
    ta[r] = sum.time_evaluate_s;
    tl[r] = sum.time_linear_s;
    tq[r] = sum.time_line_search_s;
    tg[r] = sum.time_setup_s;
    out->iterations = sum.iterations;
    out->converged = sum.converged;
    out->steps = mocap_estimator_num_steps(e);
    out->vars = sum.n_variables;
    out->workspace = sum.workspace_bytes;
    out->factorisations = sum.factorisations;
    out->threads = g_threads[j];
    out->threads_used = sum.threads;
    mocap_estimator_destroy(&e);
  }
  for (int j = 0; j < g_n_threads; ++j) {
    const size_t o = (size_t)j * (size_t)reps, n = (size_t)reps;
    result *out = &outs[j];
    qsort(ts + o, n, sizeof *ts, bench_cmp_double);
    qsort(tv + o, n, sizeof *tv, bench_cmp_double);
    qsort(ta + o, n, sizeof *ta, bench_cmp_double);
    qsort(tl + o, n, sizeof *tl, bench_cmp_double);
    qsort(tq + o, n, sizeof *tq, bench_cmp_double);
    qsort(tg + o, n, sizeof *tg, bench_cmp_double);
    qsort(cs + o, n, sizeof *cs, bench_cmp_double);
    qsort(cv + o, n, sizeof *cv, bench_cmp_double);
    if (g_n_threads > 1) {
      printf("  threads %d, solve wall s of the repetitions, sorted:", out->threads);
      for (size_t i = 0; i < n; ++i) printf(" %.3f", tv[o + i]);
      printf("\n");
    }
    out->cpu_setup = cs[o + n / 2];
    out->cpu_solve = cv[o + n / 2];
    out->setup = ts[o + n / 2];
    out->solve = tv[o + n / 2];
    out->assemble = ta[o + n / 2];
    out->linear = tl[o + n / 2];
    out->search = tq[o + n / 2];
    out->gnsetup = tg[o + n / 2];
  }
  free(ts), free(tv), free(ta), free(tl), free(tq), free(tg), free(cs), free(cv);
  mocap_sim_destroy(&sim);
  mocap_body_destroy(&body);
  return 0;
}

/* Runs one case in a child; its result and peak RSS come back through a pipe. */
static int g_in_process = 0;
static int child_case(double duration, double rate, int reps, result *out) {
  if (g_in_process) { /* for profilers (valgrind): no fork, no limit */
    memset(out, 0, (size_t)g_n_threads * sizeof *out);
    return run_case(duration, rate, reps, out);
  }
  int fd[2];
  if (pipe(fd)) return 1;
  fflush(stdout); /* or the child prints the parent's buffered lines again */
  pid_t pid = fork();
  if (pid == 0) {
    close(fd[0]);
    struct rlimit lim;
    lim.rlim_cur = lim.rlim_max = (rlim_t)(g_mem_limit_gb * 1073741824.0);
    setrlimit(RLIMIT_AS, &lim);
    result r[MAX_THREAD_COUNTS];
    memset(r, 0, sizeof r);
    int st = run_case(duration, rate, reps, r);
    struct rusage ru;
    getrusage(RUSAGE_SELF, &ru);
    for (int j = 0; j < g_n_threads; ++j) r[j].peak_mb = (double)ru.ru_maxrss / 1024.0; /* of all counts */
    fflush(stdout);
    const ssize_t len = (ssize_t)((size_t)g_n_threads * sizeof *r);
    if (write(fd[1], r, (size_t)len) != len) st = 1;
    _exit(st);
  }
  close(fd[1]);
  const ssize_t len = (ssize_t)((size_t)g_n_threads * sizeof *out);
  ssize_t got = read(fd[0], out, (size_t)len);
  close(fd[0]);
  int status = 0;
  waitpid(pid, &status, 0);
  return (got == len && WIFEXITED(status) && WEXITSTATUS(status) == 0) ? 0 : 1;
}

/* The machine's load average and the threading environment, for the record
 * (the machine is shared: docs/benchmarks.md). */
static void print_load(const char *when) {
  double la[3] = {0, 0, 0};
  const char *wp = getenv("OMP_WAIT_POLICY"), *nt = getenv("OMP_NUM_THREADS");
  if (getloadavg(la, 3) < 0) la[0] = la[1] = la[2] = -1;
  printf("load average at the %s: %.2f %.2f %.2f (OMP_NUM_THREADS=%s, OMP_WAIT_POLICY=%s)\n", when, la[0], la[1], la[2],
         nt ? nt : "unset", wp ? wp : "unset");
}

static void header(void) {
  printf("| case | threads | duration s | rate Hz | steps | variables | iterations | setup ms | solve ms | total ms | solver setup ms | assembly ms | linear ms | line search ms | ms/step/iter | peak MB | total CPU ms |\n");
  printf("|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|\n");
}

/* The threads column: asked for (0: the cores) and used. */
static const char *threads_text(const result *r) {
  static char buf[32]; /* the benchmark's own, single-threaded output */
  if (r->threads == r->threads_used) snprintf(buf, sizeof buf, "%d", r->threads_used);
  else snprintf(buf, sizeof buf, "%d (asked %d)", r->threads_used, r->threads);
  return buf;
}

static void row(const char *name, double dur, double rate, const result *r) {
  printf("| %s | %s | %.0f | %.0f | %zu | %zu | %d%s | %.1f | %.1f | %.1f | %.1f | %.1f | %.1f | %.1f | %.4f | %.0f | %.1f |\n", name, threads_text(r), dur,
         rate, r->steps, r->vars, r->iterations, r->converged ? "" : " (not converged)", 1e3 * r->setup, 1e3 * r->solve,
         1e3 * (r->setup + r->solve), 1e3 * r->gnsetup, 1e3 * r->assemble, 1e3 * r->linear, 1e3 * r->search,
         1e3 * r->solve / ((double)r->steps * (r->iterations + 1)), r->peak_mb, 1e3 * (r->cpu_setup + r->cpu_solve));
  fflush(stdout);
}

/* The rows of one case, one per thread count, and the speed-ups. */
static void rows(const char *name, double dur, double rate, const result *r) {
  for (int j = 0; j < g_n_threads; ++j) row(name, dur, rate, &r[j]);
  for (int j = 1; j < g_n_threads; ++j)
    printf("|  | speed-up %d -> %d threads (solve wall, medians) | %.2f |\n", r[0].threads_used, r[j].threads_used,
           r[0].solve / r[j].solve);
}

static void fb_header(void) {
  printf("| minutes | threads | steps | variables | iterations | factorisations | setup s | solve s | solve CPU s | assembly s | linear s | CPU s per iteration | CPU ms/step/iteration | wall s per iteration | solver workspace MB | peak MB | peak MB per minute |\n");
  printf("|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|\n");
}

static void fb_row(double dur, const result *r) {
  int ni = r->iterations > 0 ? r->iterations : 1;
  printf("| %.0f | %s | %zu | %zu | %d%s | %d | %.2f | %.2f | %.2f | %.2f | %.2f | %.2f | %.3f | %.2f | %.0f | %.0f | %.0f |\n",
         dur / 60.0, threads_text(r), r->steps, r->vars, r->iterations, r->converged ? "" : " (not converged)",
         r->factorisations, r->setup, r->solve, r->cpu_solve, r->assemble, r->linear, r->cpu_solve / ni,
         1e3 * r->cpu_solve / ni / (double)r->steps, r->solve / ni, (double)r->workspace / 1048576.0, r->peak_mb,
         r->peak_mb / (dur / 60.0));
  fflush(stdout);
}

int main(int argc, char **argv) {
  int reps = 5;
  const char *which = "all";
  for (int i = 1; i < argc; ++i) {
    if (!strcmp(argv[i], "--reps") && i + 1 < argc) reps = atoi(argv[++i]);
    else if (!strcmp(argv[i], "--case") && i + 1 < argc) which = argv[++i];
    else if (!strcmp(argv[i], "--body") && i + 1 < argc) g_body = argv[++i];
    else if (!strcmp(argv[i], "--imu-rate") && i + 1 < argc) g_imu_rate = atof(argv[++i]), g_imu_rate_given = 1;
    else if (!strcmp(argv[i], "--max-iterations") && i + 1 < argc) g_max_iter = atoi(argv[++i]);
    else if (!strcmp(argv[i], "--in-process")) g_in_process = 1;
    else if (!strcmp(argv[i], "--no-curvature")) g_curvature = 0;
    else if (!strcmp(argv[i], "--verbose")) g_verbose = 1;
    else if (!strcmp(argv[i], "--mem-limit-gb") && i + 1 < argc) g_mem_limit_gb = atof(argv[++i]);
    else if (!strcmp(argv[i], "--threads") && i + 1 < argc) {
      g_n_threads = 0;
      for (char *tok = strtok(argv[++i], ","); tok && g_n_threads < MAX_THREAD_COUNTS; tok = strtok(NULL, ","))
        g_threads[g_n_threads++] = atoi(tok);
      if (g_n_threads == 0) g_threads[g_n_threads++] = MOCAP_GN_DEFAULT_THREADS;
    }
    else if (!strcmp(argv[i], "--durations") && i + 1 < argc) {
      char *p = argv[++i], *end = NULL;
      g_n_durations = 0;
      while (*p && g_n_durations < 16) {
        double d = strtod(p, &end);
        if (end == p || !(d > 0)) break;
        g_durations[g_n_durations++] = d;
        p = *end == ',' ? end + 1 : end;
      }
    }
    else if (!strcmp(argv[i], "--linear-solver") && i + 1 < argc) {
      ++i;
      g_ls = !strcmp(argv[i], "cholmod") ? MOCAP_GN_CHOLMOD : !strcmp(argv[i], "riccati") ? MOCAP_GN_RICCATI : MOCAP_GN_AUTO;
    } else {
      fprintf(stderr, "usage: bench_solve [--reps N] [--case paper|walk37|scaling|fullbody|all] [--body NAME] [--imu-rate HZ] [--linear-solver riccati|cholmod] [--max-iterations N] [--no-curvature] [--verbose] [--durations S,S,...] [--mem-limit-gb G] [--in-process] [--threads N,N,...]\n");
      return 2;
    }
  }
  if (reps < 1) reps = 1;
  print_load("start");
  printf("libmocap bench_solve: body %s, IMU %g Hz (paper's case: 30 Hz), MTw noise, seed 1, linear solver %s, median of %d, at most %d iterations\n\n",
         g_body, g_imu_rate, mocap_gn_linear_solver_name(g_ls), reps, g_max_iter);
  if (strcmp(which, "fullbody")) header();
  result r[MAX_THREAD_COUNTS];
  int bad = 0;
  if (!strcmp(which, "paper") || !strcmp(which, "all")) {
    /* The paper's data: 30 Hz increments from the sensors' own 600 Hz
     * strapdown, optimised at 10 Hz (unless --imu-rate was given). */
    double keep = g_imu_rate;
    if (!g_imu_rate_given) g_imu_rate = 30.0;
    if (child_case(10, 10, reps, r) == 0) rows("paper (7 sensors, 10 s, 10 Hz)", 10, 10, r); else bad = 1;
    g_imu_rate = keep;
  }
  if (!strcmp(which, "walk37") || !strcmp(which, "all")) {
    if (child_case(37, 30, reps, r) == 0) rows("walk 37 s at 30 Hz", 37, 30, r); else bad = 1;
  }
  if (!strcmp(which, "scaling") || !strcmp(which, "all")) {
    const double d0[] = {10, 30, 60, 120, 300, 600};
    const double *d = g_n_durations ? g_durations : d0;
    size_t nd = g_n_durations ? (size_t)g_n_durations : sizeof d0 / sizeof d0[0];
    for (size_t i = 0; i < nd; ++i) {
      int rr = d[i] > 100 ? 1 : reps;
      if (child_case(d[i], 30, rr, r) == 0) rows("scaling", d[i], 30, r); else bad = 1;
    }
  }
  if (!strcmp(which, "fullbody")) {
    /* Issue 6: the full body at a 60 Hz optimisation rate, one repetition. */
    const double d0[] = {60, 120, 300, 600};
    const double *d = g_n_durations ? g_durations : d0;
    size_t nd = g_n_durations ? (size_t)g_n_durations : sizeof d0 / sizeof d0[0];
    const char *keep_body = g_body;
    double keep_rate = g_imu_rate;
    g_body = "full_body";
    if (!g_imu_rate_given) g_imu_rate = 120.0;
    printf("\nfull body, optimisation at 60 Hz, IMU %g Hz, address-space limit %g GB per case\n\n", g_imu_rate,
           g_mem_limit_gb);
    fb_header();
    for (size_t i = 0; i < nd; ++i) {
      if (child_case(d[i], 60, g_n_threads > 1 ? reps : 1, r) == 0) {
        for (int j = 0; j < g_n_threads; ++j) fb_row(d[i], &r[j]);
        for (int j = 1; j < g_n_threads; ++j)
          printf("|  | speed-up %d -> %d threads (solve wall, medians): %.2f |\n", r[0].threads_used, r[j].threads_used,
                 r[0].solve / r[j].solve);
      } else {
        printf("| %.0f | failed (see stderr: out of memory under the limit?) |\n", d[i] / 60.0);
        bad = 1;
      }
    }
    g_body = keep_body;
    g_imu_rate = keep_rate;
  }
  print_load("end");
  return bad;
}
