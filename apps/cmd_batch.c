/* cmd_batch.c: `mocap batch`, `mocap solve` over many recordings (a manifest
 * or a directory) with worker threads, a memory cap, resumable outputs
 * (fingerprints) and shards for clusters (`mocap batch-merge`, which joins
 * the shards' summaries, is cmd_batch_merge.c). docs/batch.md is the user's description. */
#define _GNU_SOURCE
#include <dirent.h>
#include <errno.h>
#include <getopt.h>
#include <math.h>
#include <pthread.h>
#include <signal.h>
#include <stdlib.h>
#include <string.h>
#include <fcntl.h>
#include <poll.h>
#include <sys/stat.h>
#include <sys/wait.h>
#include <unistd.h>
#ifdef __linux__
#include <sys/prctl.h>
#endif

#include "app.h"
#include "batch.h"
#include "solve_job.h"
#include "solver_options.h"

/* Memory of one solve (docs/batch.md): the peak RSS of `mocap solve` (gn,
 * Riccati back end) grows with the optimisation steps (samples at the solve
 * rate) and, per step, with n = sensors + segments of the body: the problem,
 * the estimator and the solver's vectors as a n, and the Riccati back end's
 * store of the stages' factors as s n + b n^2, capped at its budget
 * (MOCAP_GN_RICCATI_FACTOR_BUDGET; beyond it the factors are re-computed in
 * chunks). Fitted to lower_body (n = 14: 22 + 48 kB per step) and
 * full_body (n = 40: 60 + 237 kB per step; the store along the kinematic
 * tree, docs/local_elimination.md), 151 to 7201 steps, rounded up. */
#define BATCH_BYTES_PER_STEP_N 1550.0   /* a: bytes per step per sensor or segment */
#define BATCH_STORE_PER_STEP_N 2150.0   /* s: store bytes per step per sensor or segment */
#define BATCH_STORE_PER_STEP_N2 100.0   /* b: store bytes per step per (sensor or segment)^2 */
#define BATCH_BYTES_BASE (18.0 * 1024 * 1024) /* per solve, independent of its size (the gn's 2 parts: docs/batch.md) */
/* The pipe of a worker process (--worker-fd). */
#define BATCH_WORKER_FD 3
/* Where the --max-memory cap defaults to none. */
#define BATCH_NO_CAP 0.0

static void help(void) {
  printf(
      "usage: mocap batch MANIFEST|DIR --out DIR [options]\n\n"
      "Solves every recording of a manifest, or every IMU recording under a directory,\n"
      "as `mocap solve` would, each into DIR/<recording stem>/ (docs/batch.md).\n\n"
      "  MANIFEST             TSV with a header: recording, body, [solver, rate, noise]\n"
      "  DIR                  every *_tracksys-imu_motion.tsv (or *_motion.tsv with\n"
      "                       ACCEL/GYRO channels) under DIR, sorted; needs --body\n"
      "  --out DIR            output folder (created)\n"
      "  --body FILE          body file or model name (for rows without one)\n"
      "  --jobs N             worker threads, each solve single-threaded (default: cores)\n"
      "  --shard I/N          only recordings whose 0-based index k has k %% N == I-1\n"
      "                       (1 <= I <= N); summary in batch_summary.shard-I-of-N.tsv\n"
      "  --force              redo recordings whose outputs are complete and current\n"
      "  --max-memory GB      start a solve only while the estimates of the running ones\n"
      "                       stay under GB (one larger than GB runs alone)\n"
      "  --solver S           gn (default) | ceres-al | ceres-penalty\n"
      "  --rate HZ|auto       optimisation rate; auto (default): the divisor of the IMU rate\n"
      "                       closest to %g Hz, the higher of two as close\n"
      "  --noise FILE         noise parameters (JSON) or mtw (default)\n"
      "  --max-iterations N   (default %d)\n"
      "  --no-fork            solve in the worker threads themselves, not in a child\n"
      "                       process each (needs a thread-safe BLAS; docs/batch.md)\n"
      "  -q, -v               quiet, verbose\n\n"
      "Writes DIR/<stem>/{joint_angles,segments,sensors}.tsv, summary.json, fingerprint\n"
      "and DIR/batch_summary.tsv. Exit status 0 if every recording is ok (or skipped),\n"
      "1 if any failed or did not converge, 2 bad usage, 130 interrupted.\n"
      "Merge shard summaries with `mocap batch-merge DIR`.\n",
      APP_RATE_AUTO_TARGET_HZ, MOCAP_GN_DEFAULT_MAX_ITERATIONS);
}

/* ---------------------------------------------------------------- state */

/* interrupted: a SIGINT or SIGTERM stopped its solve, or came before it
 * started (our choice: its own status, not a failure of the recording). */
typedef enum { ST_PENDING, ST_OK, ST_FAILED, ST_NOT_CONVERGED, ST_SKIPPED, ST_INTERRUPTED } item_status;
static const char *const status_names[] = {"pending", "ok", "failed", "not_converged", "skipped", "interrupted"};

typedef struct item_result {
  item_status status;
  int iterations;
  double rate_hz; /* the solve rate used; 0 when unknown */
  double final_cost, max_violation, wall_time_s;
  char solver[32];
  char message[1024];
} item_result;

typedef struct batch {
  const batch_list *list;
  size_t *todo; /* indices into list of this shard's items */
  size_t n_todo;
  item_result *res; /* per todo entry */
  const app_solve_settings *base;
  const char *noise;  /* the command line's --noise */
  const char *out;
  char summary_path[4096];
  int force;
  int in_process;   /* --no-fork */
  double cap_bytes; /* 0: none */
  /* Shared, under mu. */
  pthread_mutex_t mu;
  pthread_cond_t cv;
  size_t next;          /* next todo entry to hand out */
  unsigned long ticket_next, ticket_serve; /* solves start in ticket order */
  double used_bytes;
  int running;
  size_t done, failed, skipped;
  double t_start;
  int tty;
} batch;

static volatile sig_atomic_t g_stop = 0;
static void on_signal(int sig) {
  (void)sig;
  g_stop = 1;
}

/* ---------------------------------------------------------------- files */

/* Hashes a labelled file (its contents, or a marker when it is missing), so
 * that moving bytes between files changes the hash. Counts its lines. */
static uint64_t hash_file(uint64_t h, const char *label, const char *path, size_t *lines) {
  h = batch_fnv(h, label, strlen(label) + 1);
  size_t n = 0;
  char *buf = path ? app_read_all(path, &n) : NULL;
  if (!buf) return batch_fnv(h, "\377missing", 9);
  uint64_t len = n;
  h = batch_fnv(h, &len, sizeof len);
  h = batch_fnv(h, buf, n);
  if (lines) {
    size_t c = 0;
    for (size_t i = 0; i < n; ++i) c += buf[i] == '\n';
    *lines = c;
  }
  free(buf);
  return h;
}

static int is_file(const char *p) {
  struct stat st;
  return stat(p, &st) == 0 && S_ISREG(st.st_mode);
}

/* The IMU rate of a recording from its motion.json (SamplingFrequency), 0
 * when unknown. Only for the memory estimate. */
static double json_rate(const char *json) {
  char *t = app_read_all(json, NULL);
  double r = 0;
  const char *p = t ? strstr(t, "\"SamplingFrequency\"") : NULL;
  if (p && (p = strchr(p, ':'))) r = strtod(p + 1, NULL);
  free(t);
  return isfinite(r) && r > 0 ? r : 0;
}

/* A number after "key": in a summary.json, NAN when absent. */
static double json_number(const char *txt, const char *key) {
  char pat[128];
  snprintf(pat, sizeof pat, "\"%s\":", key);
  const char *p = txt ? strstr(txt, pat) : NULL;
  if (!p) return NAN;
  p += strlen(pat);
  while (*p == ' ') ++p;
  if (!strncmp(p, "true", 4)) return 1;
  if (!strncmp(p, "false", 5)) return 0;
  char *end;
  double v = strtod(p, &end);
  return end == p ? NAN : v;
}

static const char *const outputs[] = {"joint_angles.tsv", "segments.tsv", "sensors.tsv", "biases.tsv", "summary.json"};
#define N_OUTPUTS (sizeof outputs / sizeof outputs[0])

/* ---------------------------------------------------------------- summary */

static void clean_cell(char *dst, size_t cap, const char *s) {
  size_t k = 0;
  for (; s && *s && k + 1 < cap; ++s) dst[k++] = (*s == '\t' || *s == '\n' || *s == '\r') ? ' ' : *s;
  dst[k] = '\0';
}


/* Rewrites the summary atomically: every finished recording (all of them at
 * the end) in manifest order. Called under b->mu. */
static int write_batch_summary(batch *b, int final, mocap_error *err) {
  app_file f;
  if (app_file_open(&f, b->summary_path, err)) return -1;
  fputs(BATCH_SUMMARY_HEADER, f.fp);
  for (size_t t = 0; t < b->n_todo; ++t) {
    const item_result *r = &b->res[t];
    if (r->status == ST_PENDING && !final) continue;
    const batch_item *it = &b->list->items[b->todo[t]];
    char rec[4096], msg[2048], body[4096];
    clean_cell(rec, sizeof rec, it->recording);
    clean_cell(body, sizeof body, it->body);
    clean_cell(msg, sizeof msg, r->status == ST_PENDING ? "interrupted before it ran" : r->message);
    int has_out = r->status == ST_OK || r->status == ST_SKIPPED || r->status == ST_NOT_CONVERGED;
    fprintf(f.fp, "%s\t%s\t%s\t%.17g\t%s\t%d\t%.17g\t%.17g\t%.6f\t%s\t%s\n", rec,
            status_names[r->status == ST_PENDING ? ST_INTERRUPTED : r->status],
            r->solver[0] ? r->solver : b->base->solver, r->rate_hz, body, r->iterations, r->final_cost,
            r->max_violation, r->wall_time_s, has_out ? it->name : "", msg);
  }
  return app_file_commit(&f, err) ? -1 : 0;
}

static void fmt_clock(char *buf, size_t cap, double s) {
  long t = (long)(s + 0.5);
  if (t >= 3600) snprintf(buf, cap, "%ld:%02ld:%02ld", t / 3600, (t / 60) % 60, t % 60);
  else snprintf(buf, cap, "%02ld:%02ld", t / 60, t % 60);
}

/* Progress after a finished recording (under b->mu). */
static void progress(batch *b, size_t t) {
  if (app_verbosity < 1) return;
  const item_result *r = &b->res[t];
  const batch_item *it = &b->list->items[b->todo[t]];
  double el = app_now() - b->t_start;
  const int bad = r->status == ST_FAILED || r->status == ST_NOT_CONVERGED;
  if (b->tty) {
    /* A failure's reason on a line of its own above the bar, which is then
     * drawn again below it (so it is never overwritten). */
    if (bad) fprintf(stderr, "\r\033[Kbatch: %s %s: %s\n", status_names[r->status], it->name, r->message);
    char e[32], l[32];
    const int width = 20;
    int fill = b->n_todo ? (int)(width * b->done / b->n_todo) : width;
    char bar[32];
    for (int i = 0; i < width; ++i) bar[i] = i < fill ? '#' : '.';
    bar[width] = '\0';
    fmt_clock(e, sizeof e, el);
    size_t solved = b->done - b->skipped;
    if (solved > 0 && b->done < b->n_todo) {
      fmt_clock(l + 1, sizeof l - 1, el / (double)b->done * (double)(b->n_todo - b->done));
      l[0] = '~';
    } else {
      snprintf(l, sizeof l, "%s", b->done == b->n_todo ? "00:00" : "?");
    }
    fprintf(stderr, "\r[%s] %zu/%zu done, %zu failed, %s elapsed, %s left\033[K", bar, b->done, b->n_todo,
            b->failed, e, l);
    if (b->done == b->n_todo) fputc('\n', stderr);
  } else {
    fprintf(stderr, "batch: %zu/%zu %s %s", b->done, b->n_todo, status_names[r->status], it->name);
    if (r->status == ST_OK || r->status == ST_NOT_CONVERGED)
      fprintf(stderr, " (%s at %g Hz, %d iterations, %.2f s)", r->solver, r->rate_hz, r->iterations, r->wall_time_s);
    if (bad) fprintf(stderr, ": %s", r->message);
    fputc('\n', stderr);
  }
  fflush(stderr);
}

/* ---------------------------------------------------------------- one job */

/* The fingerprint file's text: the hash of the inputs and settings, and
 * those settings in words (for a reader; only the whole text is compared). */
static void fingerprint(const batch *b, const batch_item *it, const app_solve_settings *set, const char *noise,
                        char *buf, size_t cap, size_t *lines) {
  char ch[4096], js[4096], settings[2048];
  mocap_error err;
  mocap_error_clear(&err);
  int side = mocap_recording_sidecars(it->recording, ch, js, sizeof ch, &err) == MOCAP_OK;
  uint64_t h = BATCH_FNV_OFFSET;
  h = hash_file(h, "motion.tsv", it->recording, lines);
  h = hash_file(h, "channels.tsv", side ? ch : NULL, NULL);
  h = hash_file(h, "motion.json", side ? js : NULL, NULL);
  h = hash_file(h, "body", it->body, NULL);
  if (noise && strcmp(noise, "mtw")) h = hash_file(h, "noise", noise, NULL);
  else h = batch_fnv(h, "noise\0mtw", 10);
  app_solve_settings_text(set, settings, sizeof settings);
  h = batch_fnv(h, settings, strlen(settings) + 1);
  h = batch_fnv(h, MOCAP_VERSION_STRING, sizeof MOCAP_VERSION_STRING);
  (void)b;
  snprintf(buf, cap, "fnv1a64 %016llx\nlibmocap %s\nsettings %s\nnoise %s\n", (unsigned long long)h,
           MOCAP_VERSION_STRING, settings, noise ? noise : "mtw");
}

/* 1 if DIR/name holds every output and the same fingerprint. */
static int up_to_date(const char *dir, const char *fp) {
  char p[4400];
  for (size_t k = 0; k < N_OUTPUTS; ++k) {
    snprintf(p, sizeof p, "%s/%s", dir, outputs[k]);
    if (!is_file(p)) return 0;
  }
  snprintf(p, sizeof p, "%s/fingerprint", dir);
  char *old = app_read_all(p, NULL);
  int same = old && !strcmp(old, fp);
  free(old);
  return same;
}

static double estimate_bytes(const batch_item *it, const app_solve_settings *set, size_t lines) {
  mocap_body *body = NULL;
  mocap_error err;
  mocap_error_clear(&err);
  if (mocap_body_load(it->body, &body, &err) != MOCAP_OK) return BATCH_BYTES_BASE;
  const double nodes = (double)(body->n_sensors + body->n_segments);
  mocap_body_destroy(&body);
  char js[4096];
  double imu = 0;
  if (mocap_recording_sidecars(it->recording, NULL, js, sizeof js, &err) == MOCAP_OK) imu = json_rate(js);
  double rows = lines > 1 ? (double)(lines - 1) : 0;
  double rate = set->rate_auto ? app_rate_auto(imu, NULL) : set->eo.rate_hz;
  double steps = imu > 0 ? rows * rate / imu + 1 : rows;
  double store = steps * (BATCH_STORE_PER_STEP_N * nodes + BATCH_STORE_PER_STEP_N2 * nodes * nodes);
  return BATCH_BYTES_BASE + steps * BATCH_BYTES_PER_STEP_N * nodes + fmin(store, (double)MOCAP_GN_RICCATI_FACTOR_BUDGET);
}

/* The solve of one recording in a process of its own: `mocap batch` starts
 * itself again (fork and exec, the only safe way from a threaded process)
 * in its hidden worker mode (--worker-fd, below), which runs the same
 * app_solve_job_run and writes the app_solve_result through a pipe. So the
 * machine's BLAS need not be thread-safe, and a solve that crashes fails its
 * recording only. With --no-fork the job runs in this thread. A SIGINT or
 * SIGTERM of the batch is passed on, and the solve stops at its next
 * iteration. */
static int run_isolated(const app_solve_job *job, const app_solve_settings *set, app_solve_result *sr,
                        int in_process) {
  if (in_process) return app_solve_job_run(job, sr);
  /* Everything the child needs is built before the fork. */
  char rate[64], maxit[32], fdbuf[16];
  if (set->rate_auto) snprintf(rate, sizeof rate, "auto");
  else snprintf(rate, sizeof rate, "%.17g", set->eo.rate_hz);
  snprintf(maxit, sizeof maxit, "%d", set->go.max_iterations);
  snprintf(fdbuf, sizeof fdbuf, "%d", BATCH_WORKER_FD);
  char *args[] = {"mocap", "batch", "--worker-fd", fdbuf, "--body", (char *)job->body_path, "--recording",
                  (char *)job->recording, "--out", (char *)job->out, "--solver", (char *)set->solver, "--rate",
                  rate, "--noise", (char *)(job->noise_path ? job->noise_path : "mtw"), "--max-iterations", maxit,
                  "-q", NULL};
  int fd[2];
  if (pipe2(fd, O_CLOEXEC) != 0) return app_solve_job_run(job, sr);
  const pid_t parent = getpid();
  pid_t pid = fork();
  if (pid < 0) {
    close(fd[0]);
    close(fd[1]);
    return app_solve_job_run(job, sr);
  }
  if (pid == 0) { /* async-signal-safe calls only until exec */
    if (fd[1] != BATCH_WORKER_FD) dup2(fd[1], BATCH_WORKER_FD); /* the copy is not close-on-exec */
    else fcntl(BATCH_WORKER_FD, F_SETFD, 0);
#ifdef __linux__
    prctl(PR_SET_PDEATHSIG, SIGKILL); /* dies with a killed batch */
    if (getppid() != parent) _exit(1);
#endif
    execv("/proc/self/exe", args);
    _exit(127);
  }
  (void)parent;
  close(fd[1]);
  char *p = (char *)sr;
  size_t got = 0;
  int signalled = 0;
  while (got < sizeof *sr) {
    struct pollfd pf = {fd[0], POLLIN, 0};
    int k = poll(&pf, 1, 200);
    if (g_stop && !signalled) {
      kill(pid, SIGTERM);
      signalled = 1;
    }
    if (k <= 0) continue;
    ssize_t n = read(fd[0], p + got, sizeof *sr - got);
    if (n < 0 && errno == EINTR) continue;
    if (n <= 0) break;
    got += (size_t)n;
  }
  close(fd[0]);
  int st = 0;
  while (waitpid(pid, &st, 0) < 0 && errno == EINTR) {
  }
  if (got == sizeof *sr) {
    sr->message[sizeof sr->message - 1] = sr->solver_message[sizeof sr->solver_message - 1] = '\0';
    return sr->exit_code;
  }
  memset(sr, 0, sizeof *sr);
  sr->final_cost = sr->max_violation = NAN;
  if (WIFSIGNALED(st))
    snprintf(sr->message, sizeof sr->message, "%s: the solve died (%s)", job->recording, strsignal(WTERMSIG(st)));
  else
    snprintf(sr->message, sizeof sr->message, "%s: the solve ended without a result (exit status %d)",
             job->recording, WIFEXITED(st) ? WEXITSTATUS(st) : -1);
  return sr->exit_code = APP_EXIT_INPUT;
}

/* The hidden worker mode: one job, its result written to fd. */
static int worker_main(int fd, const char *body, const char *rec, const char *out, const char *noise,
                       app_solve_settings *set) {
  struct sigaction sa;
  memset(&sa, 0, sizeof sa);
  sa.sa_handler = on_signal;
  sigemptyset(&sa.sa_mask);
  sigaction(SIGINT, &sa, NULL);
  sigaction(SIGTERM, &sa, NULL);
  app_solve_settings_derive(set);
  app_solve_job job;
  memset(&job, 0, sizeof job);
  job.body_path = body;
  job.recording = rec;
  job.noise_path = noise;
  job.settings = set;
  job.out = out;
  job.cancel = &g_stop;
  app_solve_result r;
  int rc = app_solve_job_run(&job, &r);
  const char *p = (const char *)&r;
  size_t left = sizeof r;
  while (left > 0) {
    ssize_t k = write(fd, p, left);
    if (k < 0 && errno == EINTR) continue;
    if (k <= 0) return APP_EXIT_INPUT;
    p += k;
    left -= (size_t)k;
  }
  close(fd);
  return rc;
}

/* Does todo entry t: skip it, or solve it into DIR/<name>.tmp-<pid> and
 * rename that into place. Returns with b->res[t] filled. */
static void run_one(batch *b, size_t t) {
  const batch_item *it = &b->list->items[b->todo[t]];
  item_result *r = &b->res[t];
  r->final_cost = r->max_violation = NAN;
  app_solve_settings set = *b->base;
  if (it->solver) app_solve_settings_set_solver(&set, it->solver);
  if (it->rate_hz > 0) set.eo.rate_hz = it->rate_hz, set.rate_auto = 0;
  app_solve_settings_derive(&set);
  snprintf(r->solver, sizeof r->solver, "%s", set.solver);
  const char *noise = it->noise ? it->noise : b->noise;
  char fp[4096], dst[4200], tmp[4300], p[4400];
  size_t lines = 0;
  /* Each input is read twice, for the fingerprint and by the solve: a FIFO
   * or a terminal would give the second reader nothing. */
  {
    char ch[4096], js[4096];
    const char *in[5] = {it->recording, NULL, NULL, it->body, noise && strcmp(noise, "mtw") ? noise : NULL};
    mocap_error e;
    if (mocap_recording_sidecars(it->recording, ch, js, sizeof ch, &e) == MOCAP_OK) in[1] = ch, in[2] = js;
    for (int k = 0; k < 5; ++k) {
      struct stat sb;
      if (in[k] && stat(in[k], &sb) == 0 && !S_ISREG(sb.st_mode)) {
        r->status = ST_FAILED;
        snprintf(r->message, sizeof r->message,
                 "%s: not a regular file (mocap batch reads each input twice, for its fingerprint and to solve)",
                 in[k]);
        return;
      }
    }
  }
  fingerprint(b, it, &set, noise, fp, sizeof fp, &lines);
  snprintf(dst, sizeof dst, "%s/%s", b->out, it->name);
  if (!b->force && up_to_date(dst, fp)) {
    snprintf(p, sizeof p, "%s/summary.json", dst);
    char *js = app_read_all(p, NULL);
    r->status = ST_SKIPPED;
    r->iterations = (int)json_number(js, "iterations");
    r->final_cost = json_number(js, "final_cost");
    r->max_violation = json_number(js, "max_constraint_violation");
    r->wall_time_s = json_number(js, "wall_time_s");
    r->rate_hz = json_number(js, "rate_hz");
    snprintf(r->message, sizeof r->message, "up to date");
    free(js);
    return;
  }
  /* Memory: solves start in the order they queued, each once the estimates
   * of the running ones leave room (or when none runs). */
  double est = estimate_bytes(it, &set, lines);
  pthread_mutex_lock(&b->mu);
  unsigned long ticket = b->ticket_next++;
  while (!g_stop && (ticket != b->ticket_serve ||
                     (b->cap_bytes > 0 && b->running > 0 && b->used_bytes + est > b->cap_bytes))) {
    struct timespec ts;
    clock_gettime(CLOCK_REALTIME, &ts);
    ts.tv_nsec += 200000000L;
    if (ts.tv_nsec >= 1000000000L) ts.tv_sec += 1, ts.tv_nsec -= 1000000000L;
    pthread_cond_timedwait(&b->cv, &b->mu, &ts);
  }
  b->ticket_serve++;
  pthread_cond_broadcast(&b->cv);
  if (g_stop) {
    pthread_mutex_unlock(&b->mu);
    r->status = ST_PENDING;
    return;
  }
  if (app_verbosity > 1)
    fprintf(stderr, "batch: start %s (estimate %.1f MiB, %.1f MiB in use by %d running)\n", it->name, est / 1048576.0,
            b->used_bytes / 1048576.0, b->running);
  b->used_bytes += est;
  b->running++;
  pthread_mutex_unlock(&b->mu);

  snprintf(tmp, sizeof tmp, "%s.tmp-%ld", dst, (long)getpid());
  batch_remove_tree(tmp);
  app_solve_job job;
  memset(&job, 0, sizeof job);
  job.body_path = it->body;
  job.recording = it->recording;
  job.noise_path = noise ? noise : "mtw";
  job.settings = &set;
  job.out = tmp;
  job.cancel = &g_stop;
  app_solve_result sr;
  int rc = run_isolated(&job, &set, &sr, b->in_process);
  r->iterations = sr.iterations;
  r->rate_hz = sr.rate_hz;
  r->final_cost = sr.final_cost;
  r->max_violation = sr.max_violation;
  r->wall_time_s = rc == APP_EXIT_INPUT ? sr.total_s : sr.wall_time_s;
  mocap_error err;
  mocap_error_clear(&err);
  if (rc == APP_EXIT_OK) {
    /* The fingerprint last, inside the temporary folder: a folder in place
     * with a fingerprint is always complete. */
    app_file f;
    snprintf(p, sizeof p, "%s/fingerprint", tmp);
    if (app_file_open(&f, p, &err) == MOCAP_OK) {
      fputs(fp, f.fp);
      app_file_commit(&f, &err);
    }
  }
  if (rc != APP_EXIT_INPUT && !err.msg[0]) {
    /* One exchange: the folder in place is the old one or the new one, never
     * none; the old one is then removed from the temporary name. */
    if (app_dir_exchange(tmp, dst, &err) == MOCAP_OK) batch_remove_tree(tmp);
  }
  if (rc == APP_EXIT_INPUT || err.msg[0]) {
    batch_remove_tree(tmp);
    r->status = g_stop ? ST_INTERRUPTED : ST_FAILED;
    snprintf(r->message, sizeof r->message, "%s", rc == APP_EXIT_INPUT ? sr.message : err.msg);
    /* A folder from an earlier run does not belong to these inputs any more,
     * unless this run was only interrupted. */
    if (!g_stop) batch_remove_tree(dst);
  } else if (rc == APP_EXIT_NOT_CONVERGED) {
    r->status = ST_NOT_CONVERGED;
    snprintf(r->message, sizeof r->message, "did not converge: %s", sr.solver_message);
  } else {
    r->status = ST_OK;
    snprintf(r->message, sizeof r->message, "%s", sr.solver_message);
  }
  pthread_mutex_lock(&b->mu);
  b->used_bytes -= est;
  b->running--;
  pthread_cond_broadcast(&b->cv);
  pthread_mutex_unlock(&b->mu);
}

static void *worker(void *arg) {
  batch *b = arg;
  for (;;) {
    pthread_mutex_lock(&b->mu);
    if (g_stop || b->next >= b->n_todo) {
      pthread_mutex_unlock(&b->mu);
      return NULL;
    }
    size_t t = b->next++;
    pthread_mutex_unlock(&b->mu);
    run_one(b, t);
    pthread_mutex_lock(&b->mu);
    if (b->res[t].status != ST_PENDING) {
      b->done++;
      if (b->res[t].status == ST_FAILED || b->res[t].status == ST_NOT_CONVERGED) b->failed++;
      if (b->res[t].status == ST_SKIPPED) b->skipped++;
      mocap_error err;
      mocap_error_clear(&err);
      if (write_batch_summary(b, 0, &err)) fprintf(stderr, "mocap: %s\n", err.msg);
      progress(b, t);
    }
    pthread_mutex_unlock(&b->mu);
  }
}

/* Removes DIR/<name>.tmp-* left by a killed run, for this shard's names only
 * (other shards may be writing theirs into the same DIR right now). */
static void clean_stale(const batch *b) {
  DIR *d = opendir(b->out);
  if (!d) return;
  struct dirent *e;
  char p[4400];
  while ((e = readdir(d))) {
    const char *m = strstr(e->d_name, ".tmp-");
    if (!m) continue;
    size_t n = (size_t)(m - e->d_name);
    for (size_t t = 0; t < b->n_todo; ++t) {
      const char *name = b->list->items[b->todo[t]].name;
      if (strlen(name) == n && !strncmp(name, e->d_name, n)) {
        snprintf(p, sizeof p, "%s/%s", b->out, e->d_name);
        batch_remove_tree(p);
        break;
      }
    }
  }
  closedir(d);
}

static int is_dir(const char *p) {
  struct stat st;
  return stat(p, &st) == 0 && S_ISDIR(st.st_mode);
}

int cmd_batch(int argc, char **argv) {
  static const struct option longopts[] = {{"out", required_argument, 0, 'o'},
                                           {"body", required_argument, 0, 'b'},
                                           {"jobs", required_argument, 0, 'j'},
                                           {"shard", required_argument, 0, 'S'},
                                           {"force", no_argument, 0, 'f'},
                                           {"max-memory", required_argument, 0, 'm'},
                                           {"solver", required_argument, 0, 's'},
                                           {"rate", required_argument, 0, 'R'},
                                           {"noise", required_argument, 0, 'n'},
                                           {"max-iterations", required_argument, 0, 'I'},
                                           {"no-fork", no_argument, 0, 'F'},
                                           {"worker-fd", required_argument, 0, 'W'},
                                           {"recording", required_argument, 0, 'r'},
                                           APP_COMMON_LONGOPTS,
                                           {0, 0, 0, 0}};
  /* Each solve single-threaded: CHOLMOD's OpenMP and OpenBLAS read their
   * thread counts when the libraries load, so when the user set none, set 1
   * and start again (once: the variable is then set). */
  app_single_threaded_libraries(argc, argv);
  const char *out = NULL, *body_arg = NULL, *noise = NULL;
  app_solve_settings set = app_solve_settings_default();
  set.go.threads = 1; /* each solve single-threaded: the workers are the batch's threads */
  long jobs = sysconf(_SC_NPROCESSORS_ONLN);
  unsigned long long shard_i = 0, shard_n = 0;
  int force = 0, in_process = 0, worker_fd = -1;
  const char *worker_rec = NULL;
  double cap_gb = BATCH_NO_CAP;
  int c;
  optind = 1;
  opterr = 0;
  while ((c = getopt_long(argc, argv, ":hqv", longopts, NULL)) != -1) {
    unsigned long long u;
    switch (c) {
      case 'o': out = optarg; break;
      case 'b': body_arg = optarg; break;
      case 'n': noise = optarg; break;
      case 'f': force = 1; break;
      case 'F': in_process = 1; break;
      case 'r': worker_rec = optarg; break;
      case 'W':
        if (app_parse_u64(optarg, &u) || u > 1024) return app_usage("batch", "--worker-fd: expected a descriptor");
        worker_fd = (int)u;
        break;
      case 'j':
        if (app_parse_u64(optarg, &u) || u < 1 || u > 1024)
          return app_usage("batch", "--jobs: expected a whole number >= 1, got '%s'", optarg);
        jobs = (long)u;
        break;
      case 'S': {
        char *slash = strchr(optarg, '/');
        char a[64];
        if (!slash || (size_t)(slash - optarg) >= sizeof a)
          return app_usage("batch", "--shard: expected I/N with 1 <= I <= N, got '%s'", optarg);
        memcpy(a, optarg, (size_t)(slash - optarg));
        a[slash - optarg] = '\0';
        if (app_parse_u64(a, &shard_i) || app_parse_u64(slash + 1, &shard_n) || shard_n < 1 || shard_i < 1 ||
            shard_i > shard_n || shard_n > 1000000)
          return app_usage("batch", "--shard: expected I/N with 1 <= I <= N, got '%s'", optarg);
        break;
      }
      case 'm':
        if (app_parse_positive("batch", "--max-memory", "GB", optarg, &cap_gb)) return APP_EXIT_USAGE;
        break;
      case 's':
        if (app_solve_settings_set_solver(&set, optarg))
          return app_usage("batch", "--solver: unknown solver '%s' (gn, ceres-al, ceres-penalty)", optarg);
        break;
      case 'R':
      case 'I': {
        /* The shared solver options' parsing (solver_options.c); batch
         * takes these two for every solver, so their flags are not checked. */
        app_solver_flags seen = {0};
        const int st = app_solver_option("batch", c == 'R' ? APP_OPT_RATE : APP_OPT_MAX_ITERATIONS, optarg, &set, &seen);
        if (st) return st;
        break;
      }
      APP_COMMON_CASES("batch", help)
    }
  }
  if (worker_fd >= 0) {
    if (!body_arg || !worker_rec || !out) return app_usage("batch", "--worker-fd needs --body, --recording and --out");
    return worker_main(worker_fd, body_arg, worker_rec, out, noise, &set);
  }
  if (worker_rec) return app_usage("batch", "--recording: batch reads a manifest or a directory (one recording: mocap solve)");
  if (optind >= argc) return app_usage("batch", "a manifest or a directory is required");
  if (optind + 1 < argc) return app_usage("batch", "unexpected argument '%s'", argv[optind + 1]);
  const char *input = argv[optind];
  if (!out) return app_usage("batch", "--out is required");
  if (jobs < 1) jobs = 1;
  const int from_dir = is_dir(input);
  if (from_dir && !body_arg) return app_usage("batch", "--body is required with a directory");

  char msg[8192];
  batch_list list;
  if ((from_dir ? batch_dir_scan(input, body_arg, &list, msg, sizeof msg)
                : batch_manifest_read(input, body_arg, &list, msg, sizeof msg)) ||
      batch_assign_names(&list, input, msg, sizeof msg)) {
    batch_list_free(&list);
    return app_failf("%s", msg);
  }
  mocap_error err;
  mocap_error_clear(&err);
  if (app_mkdir_p(out, &err)) {
    batch_list_free(&list);
    return app_fail(&err);
  }

  batch b;
  memset(&b, 0, sizeof b);
  b.list = &list;
  b.base = &set;
  b.noise = noise;
  b.out = out;
  b.force = force;
  b.in_process = in_process;
  b.cap_bytes = cap_gb * 1e9;
  b.tty = isatty(STDERR_FILENO);
  b.todo = malloc((list.n ? list.n : 1) * sizeof *b.todo);
  b.res = calloc(list.n ? list.n : 1, sizeof *b.res);
  if (!b.todo || !b.res) {
    free(b.todo);
    free(b.res);
    batch_list_free(&list);
    return app_failf("%s: out of memory", input);
  }
  for (size_t k = 0; k < list.n; ++k)
    if (!shard_n || k % shard_n == shard_i - 1) b.todo[b.n_todo++] = k;
  if (shard_n)
    snprintf(b.summary_path, sizeof b.summary_path, "%s/batch_summary.shard-%llu-of-%llu.tsv", out, shard_i, shard_n);
  else
    snprintf(b.summary_path, sizeof b.summary_path, "%s/batch_summary.tsv", out);
  clean_stale(&b);
  pthread_mutex_init(&b.mu, NULL);
  pthread_cond_init(&b.cv, NULL);

  struct sigaction sa, old_int, old_term;
  memset(&sa, 0, sizeof sa);
  sa.sa_handler = on_signal;
  sigemptyset(&sa.sa_mask);
  g_stop = 0;
  sigaction(SIGINT, &sa, &old_int);
  sigaction(SIGTERM, &sa, &old_term);

  if (jobs > (long)b.n_todo) jobs = b.n_todo ? (long)b.n_todo : 1;
  app_info("batch: %zu recordings%s, %ld jobs -> %s\n", b.n_todo, shard_n ? " in this shard" : "", jobs,
           b.summary_path);
  b.t_start = app_now();
  pthread_t *th = calloc((size_t)jobs, sizeof *th);
  long started = 0;
  if (th)
    for (; started < jobs; ++started)
      if (pthread_create(&th[started], NULL, worker, &b) != 0) break;
  if (started == 0) worker(&b); /* no thread could start: work in this one */
  for (long k = 0; k < started; ++k) pthread_join(th[k], NULL);
  free(th);
  sigaction(SIGINT, &old_int, NULL);
  sigaction(SIGTERM, &old_term, NULL);

  int rc = APP_EXIT_OK;
  if (write_batch_summary(&b, 1, &err)) rc = app_fail(&err);
  size_t n_ok = 0, n_failed = 0, n_nc = 0, n_skipped = 0, n_pending = 0;
  for (size_t t = 0; t < b.n_todo; ++t) switch (b.res[t].status) {
      case ST_OK: ++n_ok; break;
      case ST_SKIPPED: ++n_skipped; break;
      case ST_NOT_CONVERGED: ++n_nc; break;
      case ST_FAILED: ++n_failed; break;
      default: ++n_pending; break; /* interrupted, or never started */
    }
  if (b.tty && app_verbosity >= 1 && b.done < b.n_todo) fputc('\n', stderr);
  app_info("batch: %zu ok, %zu skipped, %zu failed, %zu not converged%s in %.1f s; summary %s\n", n_ok, n_skipped,
           n_failed, n_nc, n_pending ? ", the rest interrupted" : "", app_now() - b.t_start, b.summary_path);
  if (rc == APP_EXIT_OK && (n_failed || n_nc || n_pending)) rc = APP_EXIT_INPUT;
  if (g_stop) {
    fprintf(stderr, "mocap: batch interrupted; %zu of %zu recordings done, summary in %s\n", b.done, b.n_todo,
            b.summary_path);
    rc = 130;
  }
  pthread_mutex_destroy(&b.mu);
  pthread_cond_destroy(&b.cv);
  free(b.todo);
  free(b.res);
  batch_list_free(&list);
  return rc;
}
