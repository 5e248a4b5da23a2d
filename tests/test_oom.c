/* test_oom.c: every allocation fails in turn (the CHOLMOD habit). For each
 * scenario the library's allocations are counted once (n), then for every k
 * in 1..n a child process runs the scenario with the k-th allocation failing
 * (mocap_set_allocator) and checks:
 *  - the call returns MOCAP_E_NOMEM with a message that says "out of
 *    memory", or succeeds with exactly the result of the run without
 *    failures (a failure the code may absorb, such as giving back a tail);
 *  - every allocation of the library was freed (counted by the allocator),
 *    and LeakSanitizer finds nothing where it runs (the ASan build);
 *  - nothing crashed (a signal in the child fails the test, with the stack of
 *    the allocation that was failed).
 * Scenarios: a body load (with the optional radius and sigma fields), a
 * recording load (with and without a body, magnetometer and increments), an
 * import (MT Manager and DOT files, both mapping formats, the writers), an
 * estimator create (D1) plus 3 Gauss-Newton iterations on it, a Ceres solve
 * (3 iterations, 2 outer), one batch row (the manifest and the job of
 * `mocap batch`) and the detectors on the lower body's walk (still phases,
 * stance, faults). D1 (the estimator's
 * initial point) and D2 (a channels.tsv line-number array that fails to
 * grow) are regression scenarios of their own. The numbers of k tried are
 * printed (docs/hardening.md has them). */
#define _GNU_SOURCE
#include <dirent.h>
#include <dlfcn.h>
#include <errno.h>
#include <execinfo.h>
#include <fcntl.h>
#include <math.h>
#include <signal.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <sys/wait.h>
#include <unistd.h>

#include <mocap/mocap.h>

#include "batch.h"
#include "solve_job.h"
#include "test_util.h"

/* ------------------------------------------------------------ the allocator */

#define OOM_MAGIC 0x6d6f636170616c6cULL
#define OOM_STACK 32
/* Failures of a scenario whose allocation stack is printed in full. */
#define OOM_STACKS_SHOWN 6

typedef struct oom_hdr {
  uint64_t magic;
  size_t size;
} oom_hdr; /* 16 bytes: the block after it keeps malloc's alignment */

static long g_count;    /* allocations so far */
static long g_fail_at;  /* the one that fails (0: none) */
static long g_live;     /* blocks not freed */
static int g_failed;    /* the failure happened */
static int g_stack_fd = -1; /* where the child writes the failed allocation's stack */
/* LeakSanitizer runs in the child after every k of every scenario (in the
 * sanitizer build). The test's allocator counts only the library's own
 * blocks: CHOLMOD, Ceres and BLAS (the solver scenarios), the apps' code (the
 * batch row) and the C library allocate behind it, so only LeakSanitizer
 * sees their leaks. A check scans every global and every heap block of the
 * process: about 50 ms of CPU in a freshly forked child, which takes a page
 * fault on each page of the sanitizer runtimes' large zeroed globals, and
 * about 30 ms when the parent has run one check before forking (sweep_from),
 * so that the children inherit those pages mapped. OOM_LSAN_STRIDE=N checks
 * after every N-th k only (by hand, to go faster). */
static long g_lsan_stride = 1;
/* Where each scenario's sweep (a process of Check's) adds its totals, read
 * by main for the line of totals: "<k tried> <broke the contract>\n". */
static int g_totals_fd = -1;

static int fail_now(void) {
  if (++g_count != g_fail_at) return 0;
  g_failed = 1;
  if (g_stack_fd >= 0) {
    void *pc[OOM_STACK];
    int n = backtrace(pc, OOM_STACK);
    ssize_t w = write(g_stack_fd, pc, (size_t)n * sizeof *pc);
    (void)w;
  }
  return 1;
}

static void *wrap(oom_hdr *h, size_t n) {
  if (!h) return NULL;
  h->magic = OOM_MAGIC;
  h->size = n;
  ++g_live;
  return h + 1;
}

static oom_hdr *header_of(void *p) {
  oom_hdr *h = (oom_hdr *)p - 1;
  if (h->magic != OOM_MAGIC) {
    fprintf(stderr, "oom: a block the library's allocator did not give out was freed through it\n");
    abort();
  }
  return h;
}

static void *t_malloc(size_t n) { return fail_now() ? NULL : wrap(malloc(sizeof(oom_hdr) + n), n); }

static void *t_calloc(size_t n, size_t size) {
  if (size && n > (SIZE_MAX - sizeof(oom_hdr)) / size) return NULL;
  return fail_now() ? NULL : wrap(calloc(1, sizeof(oom_hdr) + n * size), n * size);
}

static void *t_realloc(void *p, size_t n) {
  if (!p) return t_malloc(n);
  oom_hdr *h = header_of(p);
  if (fail_now()) return NULL;
  oom_hdr *nh = realloc(h, sizeof(oom_hdr) + n);
  if (!nh) return NULL;
  nh->size = n;
  return nh + 1;
}

static void t_free(void *p) {
  if (!p) return;
  oom_hdr *h = header_of(p);
  h->magic = 0;
  --g_live;
  free(h);
}

/* The sanitizers' interfaces, where they are linked in. */
extern int __lsan_do_recoverable_leak_check(void) __attribute__((weak));
extern void __sanitizer_symbolize_pc(void *pc, const char *fmt, char *out, size_t n) __attribute__((weak));

/* ------------------------------------------------------------ scenarios */

/* A scenario runs once with the counting allocator. It returns its status;
 * with status 0 it fills a digest of its result (FNV-1a over the bytes that
 * matter), which must equal that of the run without failures. msg receives
 * the error message. */
typedef int (*scenario_fn)(uint64_t *digest, char *msg, size_t cap);

static uint64_t fnv(uint64_t h, const void *p, size_t n) {
  const unsigned char *c = p;
  for (size_t i = 0; i < n; ++i) h = (h ^ c[i]) * 0x100000001b3ULL;
  return h;
}
#define FNV0 0xcbf29ce484222325ULL

static char *g_dir;       /* scratch folder with the inputs */
static char g_body[4096], g_rec[4096], g_rec72[4096], g_mtm[4096], g_dot[4096], g_map_tsv[4096],
    g_map_xml[4096], g_manifest[4096], g_two_body[4096], g_lower_body[4096], g_lower_rec[4096];

static int fail_msg(const mocap_error *e, char *msg, size_t cap, int st) {
  snprintf(msg, cap, "%s", e->msg);
  return st;
}

static uint64_t digest_table(uint64_t h, const mocap_table *t) {
  h = fnv(h, &t->n_rows, sizeof t->n_rows);
  h = fnv(h, &t->n_cols, sizeof t->n_cols);
  for (size_t c = 0; c < t->n_cols; ++c) h = fnv(h, t->names[c], strlen(t->names[c]) + 1);
  return fnv(h, t->data, t->n_rows * t->n_cols * sizeof *t->data);
}

static uint64_t digest_body(uint64_t h, const mocap_body *b) {
  h = fnv(h, b->name, strlen(b->name) + 1);
  for (size_t i = 0; i < b->n_segments; ++i) {
    h = fnv(h, b->segments[i].name, strlen(b->segments[i].name) + 1);
    h = fnv(h, &b->segments[i].radius, sizeof(double));
  }
  for (size_t i = 0; i < b->n_joints; ++i) {
    const mocap_joint *j = &b->joints[i];
    h = fnv(h, j->name, strlen(j->name) + 1);
    h = fnv(h, j->parent_offset, sizeof j->parent_offset);
    h = fnv(h, j->child_offset, sizeof j->child_offset);
    h = fnv(h, j->axis, sizeof j->axis);
    h = fnv(h, &b->joint_order[i], sizeof(int));
  }
  for (size_t i = 0; i < b->n_sensors; ++i) {
    const mocap_sensor *s = &b->sensors[i];
    h = fnv(h, s->name, strlen(s->name) + 1);
    h = fnv(h, s->offset, sizeof s->offset);
    h = fnv(h, s->q_bs, sizeof s->q_bs);
    h = fnv(h, &s->ori_sigma, sizeof(double));
    h = fnv(h, &s->offset_sigma, sizeof(double));
  }
  return h;
}

static uint64_t digest_recording(uint64_t h, const mocap_recording *r) {
  size_t n = r->n_sensors * r->n_samples;
  h = fnv(h, &n, sizeof n);
  for (size_t s = 0; s < r->n_sensors; ++s) h = fnv(h, r->sensor_names[s], strlen(r->sensor_names[s]) + 1);
  for (size_t s = 0; s < r->n_ignored; ++s) h = fnv(h, r->ignored[s], strlen(r->ignored[s]) + 1);
  h = fnv(h, r->acc, 3 * n * sizeof(double));
  h = fnv(h, r->gyr, 3 * n * sizeof(double));
  if (r->mag) h = fnv(h, r->mag, 3 * n * sizeof(double));
  if (r->dq) h = fnv(h, r->dq, 4 * n * sizeof(double));
  if (r->dv) h = fnv(h, r->dv, 3 * n * sizeof(double));
  return h;
}

static int sc_body(uint64_t *d, char *msg, size_t cap) {
  mocap_body *b = NULL, *c = NULL;
  mocap_error e = {0, ""};
  int st = mocap_body_load(g_body, &b, &e);
  if (st) return fail_msg(&e, msg, cap, st);
  /* The copy (calibration's way of editing a body) has its own paths. */
  st = mocap_body_copy(b, &c);
  if (st) {
    mocap_body_destroy(&b);
    snprintf(msg, cap, "mocap_body_copy: %s", mocap_status_string(st));
    return st;
  }
  *d = digest_body(digest_body(FNV0, b), c);
  mocap_body_destroy(&b);
  mocap_body_destroy(&c);
  return 0;
}

static int load_rec(const char *path, int with_body, uint64_t *d, char *msg, size_t cap) {
  mocap_body *b = NULL;
  mocap_recording *r = NULL;
  mocap_error e = {0, ""};
  int st = with_body ? mocap_body_load(g_body, &b, &e) : MOCAP_OK;
  if (!st) st = mocap_recording_load(path, b, &r, &e);
  if (!st) *d = fnv(digest_recording(*d, r), &st, 0);
  mocap_recording_destroy(&r);
  mocap_body_destroy(&b);
  return st ? fail_msg(&e, msg, cap, st) : 0;
}

/* With the body, then without it and with the channel view in the same
 * reading (mocap_recording_load_with_channels). */
static int sc_recording(uint64_t *d, char *msg, size_t cap) {
  *d = FNV0;
  int st = load_rec(g_rec, 1, d, msg, cap);
  if (st) return st;
  mocap_channels *ch = NULL;
  mocap_recording *r = NULL;
  mocap_error e = {0, ""};
  st = mocap_recording_load_with_channels(g_rec, NULL, &r, &ch, &e);
  if (!st) {
    *d = digest_recording(*d, r);
    *d = fnv(*d, ch->data, ch->n_channels * ch->n_samples * sizeof(double));
  }
  mocap_recording_destroy(&r);
  mocap_channels_destroy(&ch);
  return st ? fail_msg(&e, msg, cap, st) : 0;
}

/* D2: 72 channels, so channels.tsv's line-number array grows twice. */
static int sc_d2(uint64_t *d, char *msg, size_t cap) {
  *d = FNV0;
  return load_rec(g_rec72, 0, d, msg, cap);
}

static int sc_import(uint64_t *d, char *msg, size_t cap) {
  mocap_error e = {0, ""};
  mocap_body *b = NULL;
  mocap_import_mapping *m[2] = {NULL, NULL};
  mocap_import_result *res = NULL;
  int st = mocap_body_parse(tu_two_body_json, "two.json", &b, &e);
  if (!st) st = mocap_import_mapping_load(g_map_tsv, &m[0], &e);
  if (!st) st = mocap_import_mapping_load(g_map_xml, &m[1], &e);
  *d = FNV0;
  const char *paths[2] = {g_mtm, g_dot};
  for (int i = 0; i < 2 && !st; ++i) {
    mocap_import_options o = mocap_import_options_default();
    st = mocap_import_run(paths, NULL, 2, m[i], b, &o, &res, &e);
    if (st) break;
    *d = digest_recording(*d, res->rec);
    char out[4200];
    snprintf(out, sizeof out, "%s/imp%d", g_dir, (int)getpid());
    if (mkdir(out, 0777) != 0 && errno != EEXIST) {
      st = mocap_error_set(&e, MOCAP_E_IO, out, 0, "cannot create: %s", strerror(errno));
      break;
    }
    st = mocap_recording_write(res->rec, out, "sub-01_task-x_tracksys-imu", &e);
    char ori[4300];
    snprintf(ori, sizeof ori, "%s/ori.tsv", out);
    if (!st) st = mocap_import_write_device_orientation(res, b, ori, &e);
    mocap_import_result_destroy(&res);
  }
  mocap_import_result_destroy(&res);
  mocap_import_mapping_destroy(&m[0]);
  mocap_import_mapping_destroy(&m[1]);
  mocap_body_destroy(&b);
  return st ? fail_msg(&e, msg, cap, st) : 0;
}

/* Body and recording loaded, the estimator built: the initial point's
 * segment table goes into the digest (D1: a failed allocation must not
 * change it silently). */
static int make_estimator(mocap_body **b, mocap_recording **r, mocap_estimator **est, uint64_t *d, mocap_error *e) {
  mocap_estimator_options eo = mocap_estimator_options_default();
  eo.rate_hz = 10;
  int st = mocap_body_load(g_body, b, e);
  if (!st) st = mocap_recording_load(g_rec, *b, r, e);
  if (!st) st = mocap_estimator_create(*b, *r, &eo, est, e);
  mocap_table *t = NULL;
  if (!st && (st = mocap_estimator_segments(*est, &t)) != MOCAP_OK)
    mocap_error_set(e, st, NULL, 0, "mocap_estimator_segments: %s", mocap_status_string(st));
  if (!st) *d = digest_table(*d, t);
  mocap_table_destroy(&t);
  return st;
}

static int sc_d1(uint64_t *d, char *msg, size_t cap) {
  mocap_body *b = NULL;
  mocap_recording *r = NULL;
  mocap_estimator *est = NULL;
  mocap_error e = {0, ""};
  *d = FNV0;
  int st = make_estimator(&b, &r, &est, d, &e);
  mocap_estimator_destroy(&est);
  mocap_recording_destroy(&r);
  mocap_body_destroy(&b);
  return st ? fail_msg(&e, msg, cap, st) : 0;
}

/* The solver scenarios start from an estimator built beforehand (D1 sweeps
 * its construction), so that only the solve's own allocations are failed
 * and each child does not rebuild it. */
static struct {
  mocap_body *body;
  mocap_recording *rec;
  mocap_estimator *est;
  mocap_body *lower; /* the whole lower body and its walk, for the detectors */
  mocap_recording *lower_rec;
} g_prep;

static void prepare(void) {
  mocap_error e = {0, ""};
  uint64_t d = FNV0;
  ck_assert_msg(make_estimator(&g_prep.body, &g_prep.rec, &g_prep.est, &d, &e) == MOCAP_OK, "%s", e.msg);
  ck_assert_msg(mocap_body_load(g_lower_body, &g_prep.lower, &e) == MOCAP_OK, "%s", e.msg);
  ck_assert_msg(mocap_recording_load(g_lower_rec, g_prep.lower, &g_prep.lower_rec, &e) == MOCAP_OK, "%s", e.msg);
}

static void release(void) {
  mocap_estimator_destroy(&g_prep.est);
  mocap_recording_destroy(&g_prep.rec);
  mocap_body_destroy(&g_prep.body);
  mocap_recording_destroy(&g_prep.lower_rec);
  mocap_body_destroy(&g_prep.lower);
}

static uint64_t digest_intervals(uint64_t h, const mocap_intervals *iv) {
  h = fnv(h, &iv->n, sizeof iv->n);
  return iv->n ? fnv(h, iv->v, iv->n * sizeof *iv->v) : h;
}

/* The detectors (still phases, stance of the feet, faults) on the lower
 * body's walk: a failed allocation must not read as a recording without
 * rest or stance (which would silently leave priors out). */
static int sc_detect(uint64_t *d, char *msg, size_t cap) {
  mocap_error e = {0, ""};
  mocap_detect_options o = mocap_detect_options_default();
  mocap_detection *det = NULL;
  int st = mocap_detect_run(g_prep.lower_rec, g_prep.lower, &o, &det, &e);
  *d = FNV0;
  if (!st) {
    *d = digest_intervals(*d, &det->body_still);
    for (size_t s = 0; s < det->n_sensors; ++s) {
      *d = digest_intervals(*d, &det->still[s]);
      *d = digest_intervals(*d, &det->stance[s]);
      *d = fnv(*d, &det->ground_contact[s], 1);
      *d = fnv(*d, &det->n_faults[s], sizeof det->n_faults[s]);
    }
  }
  mocap_detect_destroy(&det);
  return st ? fail_msg(&e, msg, cap, st) : 0;
}

static int solved_digest(int st, double cost, uint64_t *d, mocap_error *e) {
  if (st == MOCAP_NOT_CONVERGED) st = MOCAP_OK;
  if (st) return st;
  *d = fnv(FNV0, &cost, sizeof cost);
  mocap_table *t = NULL;
  if ((st = mocap_estimator_segments(g_prep.est, &t)))
    mocap_error_set(e, st, NULL, 0, "mocap_estimator_segments: %s", mocap_status_string(st));
  else
    *d = digest_table(*d, t);
  mocap_table_destroy(&t);
  return st;
}

static int sc_gn(uint64_t *d, char *msg, size_t cap) {
  mocap_error e = {0, ""};
  mocap_gn_options go = mocap_gn_options_default();
  go.max_iterations = 3;
  mocap_gn_summary sum;
  memset(&sum, 0, sizeof sum);
  int st = mocap_gn_solve(mocap_estimator_problem(g_prep.est), &go, &sum, &e);
  st = solved_digest(st, sum.final_cost, d, &e);
  return st ? fail_msg(&e, msg, cap, st) : 0;
}

/* The posterior uncertainty at the prepared point (mocap_gn_marginals and
 * the joint angles' standard deviations). */
static int sc_marginals(uint64_t *d, char *msg, size_t cap) {
  mocap_error e = {0, ""};
  mocap_body *b = NULL;
  int st = mocap_estimator_body(g_prep.est, &b);
  if (st) return fail_msg(&e, msg, cap, mocap_error_set(&e, st, NULL, 0, "mocap_estimator_body: %s", mocap_status_string(st)));
  const size_t N = mocap_estimator_num_steps(g_prep.est), ns = b->n_segments, dd = 9 * ns * ns;
  mocap_body_destroy(&b);
  int *blocks = malloc(N * ns * sizeof *blocks);
  size_t *start = malloc((N + 1) * sizeof *start);
  double *cov = malloc(N * dd * sizeof *cov);
  ck_assert(blocks && start && cov);
  for (size_t t = 0; t <= N; ++t) start[t] = t * ns;
  mocap_table *sd = NULL;
  mocap_gn_options go = mocap_gn_options_default();
  if ((st = mocap_estimator_segment_quat_blocks(g_prep.est, blocks)))
    mocap_error_set(&e, st, NULL, 0, "segment_quat_blocks: %s", mocap_status_string(st));
  if (!st) st = mocap_gn_marginals(mocap_estimator_problem(g_prep.est), &go, N, start, blocks, cov, &e);
  if (!st && (st = mocap_estimator_joint_angle_std(g_prep.est, cov, &sd)))
    mocap_error_set(&e, st, NULL, 0, "joint_angle_std: %s", mocap_status_string(st));
  if (!st) *d = digest_table(FNV0, sd);
  mocap_table_destroy(&sd);
  free(blocks), free(start), free(cov);
  return st ? fail_msg(&e, msg, cap, st) : 0;
}

static int sc_ceres(uint64_t *d, char *msg, size_t cap) {
  mocap_error e = {0, ""};
  mocap_ceres_options co = mocap_ceres_options_default();
  co.max_iterations = 3;
  co.al_max_outer = 2;
  mocap_ceres_summary sum;
  memset(&sum, 0, sizeof sum);
  int st = mocap_ceres_solve(mocap_estimator_problem(g_prep.est), &co, &sum, &e);
  st = solved_digest(st, sum.final_cost, d, &e);
  return st ? fail_msg(&e, msg, cap, st) : 0;
}

/* One row of `mocap batch`: the manifest read, then the row's solve job
 * (loading, 3 iterations, the four outputs) into a folder of its own. */
static int sc_batch(uint64_t *d, char *msg, size_t cap) {
  batch_list list;
  char m[1024];
  if (batch_manifest_read(g_manifest, NULL, &list, m, sizeof m)) {
    snprintf(msg, cap, "%s", m);
    return strstr(m, "out of memory") ? MOCAP_E_NOMEM : MOCAP_E_PARSE;
  }
  app_solve_settings set = app_solve_settings_default();
  set.eo.rate_hz = 10;
  set.go.max_iterations = 3;
  app_solve_settings_derive(&set);
  char out[4200];
  snprintf(out, sizeof out, "%s/batch%d", g_dir, (int)getpid());
  app_solve_job job;
  memset(&job, 0, sizeof job);
  job.body_path = list.items[0].body;
  job.recording = list.items[0].recording;
  job.noise_path = "mtw";
  job.settings = &set;
  job.out = out;
  app_solve_result res;
  int rc = app_solve_job_run(&job, &res);
  batch_list_free(&list);
  if (rc == APP_EXIT_INPUT) {
    snprintf(msg, cap, "%s", res.message);
    return strstr(res.message, "out of memory") ? MOCAP_E_NOMEM : MOCAP_E_INVALID;
  }
  *d = fnv(FNV0, &res.final_cost, sizeof res.final_cost);
  return 0;
}

/* ------------------------------------------------------------ the sweep */

/* The k-th allocation fails in a child: 0 when the contract holds. */
/* The frames of a stack of program counters as text ("function file:line"),
 * symbolised by the sanitizer runtime where it is linked in, else by
 * addr2line; up to the scenario runner. Returns the number of frames. */
static int symbolise(void *const *pc, int n, char frames[][512]) {
  int k = 0;
  for (int i = 1; i < n; ++i) {
    char *line = frames[k];
    line[0] = '\0';
    if (__sanitizer_symbolize_pc) {
      __sanitizer_symbolize_pc(pc[i], "%F %L", line, 512);
    } else {
      Dl_info info;
      if (dladdr(pc[i], &info) && info.dli_fname) {
        char cmd[1400];
        snprintf(cmd, sizeof cmd, "addr2line -f -C -p -e '%s' %#lx 2>/dev/null", info.dli_fname,
                 (unsigned long)((char *)pc[i] - (char *)info.dli_fbase - 1));
        FILE *p = popen(cmd, "r");
        if (p) {
          if (!fgets(line, 512, p)) line[0] = '\0';
          pclose(p);
        }
        line[strcspn(line, "\n")] = '\0';
      }
    }
    if (!strncmp(line, "in ", 3)) memmove(line, line + 3, strlen(line + 3) + 1); /* the sanitizer's "%F" */
    if (!line[0]) snprintf(line, 512, "?");
    ++k;
    if (strstr(line, "run_k ")) break;
  }
  return k;
}

typedef struct sweep_stats {
  long bad;  /* broke the contract */
  int shown; /* stacks printed in full */
} sweep_stats;

/* The k-th allocation fails in a child: 0 when the contract holds. The
 * child writes what went wrong to msg_fd and the failed allocation's stack
 * to stack_fd; the parent decides what to print. */
/* Open file descriptors of this process (a leaked FILE leaves one). */
static int open_fds(void) {
  DIR *d = opendir("/proc/self/fd");
  int n = 0;
  if (!d) return 0;
  while (readdir(d)) ++n;
  closedir(d);
  return n;
}

static void run_k(scenario_fn fn, long k, uint64_t want, int *stack_fd, int *msg_fd, long lsan_stride,
                  sweep_stats *stats) {
  fflush(NULL);
  pid_t pid = fork();
  ck_assert_int_ge(pid, 0);
  if (pid == 0) {
    /* What the child says (a sanitizer's report too) goes to the parent,
     * which shows it. */
    dup2(msg_fd[1], STDERR_FILENO);
    g_stack_fd = stack_fd[1];
    g_count = 0;
    g_fail_at = k;
    g_failed = 0;
    long live0 = g_live;
    int fds0 = open_fds();
    char msg[2048] = "";
    uint64_t dig = 0;
    int st = fn(&dig, msg, sizeof msg);
    char out[4096] = "";
    size_t n = 0;
#define SAY(...) n += (size_t)snprintf(out + n, n < sizeof out ? sizeof out - n : 0, __VA_ARGS__)
    if (!g_failed)
      SAY("no allocation failed (the scenario allocates less than before); ");
    else if (st == MOCAP_OK && dig != want)
      SAY("succeeded with a different result (a failure was swallowed); ");
    else if (st != MOCAP_OK && (st != MOCAP_E_NOMEM || !strstr(msg, "out of memory")))
      SAY("status %d (%s), message '%s' (expected MOCAP_E_NOMEM, 'out of memory'); ", st, mocap_status_string(st), msg);
    if (g_live != live0) SAY("%ld block(s) of the library's allocator not freed; ", g_live - live0);
    if (open_fds() != fds0) SAY("%d file descriptor(s) left open; ", open_fds() - fds0);
    if (k % lsan_stride == 0 && __lsan_do_recoverable_leak_check && __lsan_do_recoverable_leak_check())
      SAY("LeakSanitizer found a leak; ");
#undef SAY
    if (n) fputs(out, stderr);
    _exit(n ? 1 : 0);
  }
  int status = 0;
  while (waitpid(pid, &status, 0) < 0 && errno == EINTR) {
  }
  void *pc[OOM_STACK];
  ssize_t got = read(stack_fd[0], pc, sizeof pc);
  static char msg[1 << 16];
  ssize_t m = read(msg_fd[0], msg, sizeof msg - 256);
  msg[m > 0 ? m : 0] = '\0';
  char drain[4096];
  while (read(stack_fd[0], drain, sizeof drain) > 0 || read(msg_fd[0], drain, sizeof drain) > 0) {
  }
  if (WIFEXITED(status) && WEXITSTATUS(status) == 0) return;
  if (WIFSIGNALED(status))
    snprintf(msg + strlen(msg), sizeof msg - strlen(msg), "the child died (%s)", strsignal(WTERMSIG(status)));
  char frames[OOM_STACK][512];
  int n = symbolise(pc, got > 0 ? (int)(got / (ssize_t)sizeof *pc) : 0, frames);
  stats->bad++;
  fprintf(stderr, "  k=%ld: %s\n", k, msg);
  if (++stats->shown <= OOM_STACKS_SHOWN) {
    fprintf(stderr, "  k=%ld: the failed allocation:\n", k);
    for (int i = 0; i < n; ++i) fprintf(stderr, "    #%d %s\n", i + 1, frames[i]);
  }
}

/* The run without failures, in a child too: the parent must not run the
 * solvers itself, because CHOLMOD's OpenMP (GNU libgomp) leaves a thread
 * team behind that a forked child would wait for forever. */
typedef struct reference {
  int status;
  long n, leaked;
  uint64_t digest;
  char msg[1024];
} reference;

static reference run_reference(scenario_fn fn) {
  reference ref;
  memset(&ref, 0, sizeof ref);
  int fd[2];
  ck_assert_int_eq(pipe(fd), 0);
  fflush(NULL);
  pid_t pid = fork();
  ck_assert_int_ge(pid, 0);
  if (pid == 0) {
    close(fd[0]);
    g_count = 0;
    g_fail_at = 0;
    long live0 = g_live;
    ref.status = fn(&ref.digest, ref.msg, sizeof ref.msg);
    ref.n = g_count;
    ref.leaked = g_live - live0;
    ssize_t w = write(fd[1], &ref, sizeof ref);
    _exit(w == (ssize_t)sizeof ref ? 0 : 1);
  }
  close(fd[1]);
  ssize_t got = read(fd[0], &ref, sizeof ref);
  close(fd[0]);
  int status = 0;
  while (waitpid(pid, &status, 0) < 0 && errno == EINTR) {
  }
  ck_assert_msg(got == (ssize_t)sizeof ref && WIFEXITED(status) && WEXITSTATUS(status) == 0,
                "the run without failures died");
  ref.msg[sizeof ref.msg - 1] = '\0';
  return ref;
}

/* Counts the scenario's allocations, then fails each in turn. With
 * prepared, the state it starts from (an estimator) is built first, in the
 * parent; every child starts from it. */
static void sweep_from(const char *name, scenario_fn fn, int prepared) {
  if (prepared) prepare();
  reference ref = run_reference(fn);
  ck_assert_msg(ref.status == MOCAP_OK, "%s: the run without failures failed: %s", name, ref.msg);
  ck_assert_msg(ref.leaked == 0, "%s: %ld block(s) not freed without any failure", name, ref.leaked);
  const long n = ref.n;
  const uint64_t want = ref.digest;
  if (getenv("OOM_VERBOSE")) fprintf(stderr, "oom: %s: %ld allocations to fail in turn\n", name, n);
  int sfd[2], mfd[2];
  ck_assert_int_eq(pipe2(sfd, O_NONBLOCK), 0);
  ck_assert_int_eq(pipe2(mfd, O_NONBLOCK), 0);
  sweep_stats stats;
  memset(&stats, 0, sizeof stats);
  /* One check in the parent: the state every child starts from has no
   * leak, and the children inherit the pages it touched (see
   * g_lsan_stride). */
  if (__lsan_do_recoverable_leak_check)
    ck_assert_msg(__lsan_do_recoverable_leak_check() == 0, "%s: LeakSanitizer finds a leak before the sweep", name);
  for (long k = 1; k <= n; ++k) run_k(fn, k, want, sfd, mfd, g_lsan_stride, &stats);
  close(sfd[0]);
  close(sfd[1]);
  close(mfd[0]);
  close(mfd[1]);
  if (prepared) release();
  printf("oom: %-10s %5ld allocations, k = 1..%ld tried, %ld broke the contract (LeakSanitizer after %s)\n", name,
         n, n, stats.bad,
         !__lsan_do_recoverable_leak_check ? "no k: not linked in"
         : g_lsan_stride == 1              ? "every k"
                                           : "every OOM_LSAN_STRIDE-th k");
  fflush(stdout);
  if (g_totals_fd >= 0) {
    char line[64];
    int len = snprintf(line, sizeof line, "%ld %ld\n", n, stats.bad);
    ck_assert_int_eq(write(g_totals_fd, line, (size_t)len), len);
  }
  ck_assert_msg(stats.bad == 0, "%s: %ld of %ld injected allocation failures broke the contract (above)", name,
                stats.bad, n);
}

static void sweep(const char *name, scenario_fn fn) { sweep_from(name, fn, 0); }

/* ------------------------------------------------------------ inputs */

static void write_inputs(void) {
  g_dir = tu_mkdtemp();
  mocap_error e = {0, ""};
  /* The right leg of the lower body (a ball hip, a hinge knee, three
   * sensors) with every optional field: radii and calibration sigmas. Small,
   * so that the sweeps stay short; every kind of term is in it. */
  snprintf(g_body, sizeof g_body, "%s/body.json", g_dir);
  ck_assert_int_eq(
      tu_write_file(g_body,
                    "{\"name\": \"right_leg\", \"segments\": [{\"name\": \"pelvis\", \"radius\": 0.13},\n"
                    "  {\"name\": \"r_upper_leg\", \"radius\": 0.08}, {\"name\": \"r_lower_leg\", \"radius\": 0.05}],\n"
                    " \"joints\": [{\"name\": \"r_hip\", \"parent\": \"pelvis\", \"child\": \"r_upper_leg\",\n"
                    "   \"parent_offset\": [0, -0.0835625, 0], \"child_offset\": [0, 0, 0], \"type\": \"ball\"},\n"
                    "  {\"name\": \"r_knee\", \"parent\": \"r_upper_leg\", \"child\": \"r_lower_leg\",\n"
                    "   \"parent_offset\": [0, 0, -0.42875], \"child_offset\": [0, 0, 0], \"type\": \"hinge\", \"axis\": [0, 1, 0]}],\n"
                    " \"sensors\": [{\"name\": \"pelvis_imu\", \"segment\": \"pelvis\", \"offset\": [-0.11, 0, 0.05],\n"
                    "   \"orientation\": [0.7071067811865476, 0, -0.7071067811865476, 0], \"orientation_sigma\": 0.05,\n"
                    "   \"offset_sigma\": 0.01},\n"
                    "  {\"name\": \"r_upper_leg_imu\", \"segment\": \"r_upper_leg\", \"offset\": [0, -0.08, -0.21],\n"
                    "   \"orientation\": [0.5, 0.5, -0.5, 0.5], \"orientation_sigma\": 0.05, \"offset_sigma\": 0.01},\n"
                    "  {\"name\": \"r_lower_leg_imu\", \"segment\": \"r_lower_leg\", \"offset\": [0, -0.05, -0.17],\n"
                    "   \"orientation\": [0.5, 0.5, -0.5, 0.5], \"orientation_sigma\": 0.05, \"offset_sigma\": 0.01}]}\n"),
      0);
  mocap_body *b = NULL;
  ck_assert_msg(mocap_body_load(g_body, &b, &e) == MOCAP_OK, "%s", e.msg);

  /* 3 s at 60 Hz (the simulator starts with 2.5 s standing), with
   * magnetometer and device increments: the walk of the whole lower body
   * (the simulator's planted-foot model needs both legs), of which the
   * recording keeps the three sensors of this body (same mountings). */
  mocap_body *lower = NULL;
  char lower_path[4096];
  snprintf(lower_path, sizeof lower_path, "%s/models/lower_body.json", MOCAP_SOURCE_DIR);
  ck_assert_msg(mocap_body_load(lower_path, &lower, &e) == MOCAP_OK, "%s", e.msg);
  mocap_sim_options so = mocap_sim_options_default();
  so.duration_s = 3.0;
  so.imu_rate_hz = 60;
  so.seed = 3;
  mocap_sim_result *res = NULL;
  ck_assert_msg(mocap_sim_run(lower, &so, &res, &e) == MOCAP_OK, "%s", e.msg);
  const mocap_recording *all = res->rec;
  const char *names3[3];
  size_t from[3];
  for (size_t s = 0; s < 3; ++s) {
    names3[s] = b->sensors[s].name;
    from[s] = all->n_sensors;
    for (size_t a = 0; a < all->n_sensors; ++a)
      if (!strcmp(all->sensor_names[a], names3[s])) from[s] = a;
    ck_assert_msg(from[s] < all->n_sensors, "lower_body has no sensor '%s'", names3[s]);
  }
  mocap_recording *r = NULL;
  ck_assert_int_eq(mocap_recording_create(3, all->n_samples, all->rate_hz, names3, 1, &r), MOCAP_OK);
  for (size_t k = 0; k < all->n_samples; ++k)
    for (size_t s = 0; s < 3; ++s) {
      static const double north[3] = {1.0, 0.0, 0.0}; /* a field when the simulation has none */
      memcpy(MOCAP_REC_ACC(r, s, k), MOCAP_REC_ACC(all, from[s], k), 3 * sizeof(double));
      memcpy(MOCAP_REC_GYR(r, s, k), MOCAP_REC_GYR(all, from[s], k), 3 * sizeof(double));
      memcpy(MOCAP_REC_MAG(r, s, k), all->mag ? MOCAP_REC_MAG(all, from[s], k) : north, 3 * sizeof(double));
    }
  ck_assert_int_eq(mocap_recording_add_deltas(r), MOCAP_OK);
  snprintf(g_lower_body, sizeof g_lower_body, "%s", lower_path);
  ck_assert_msg(mocap_recording_write(all, g_dir, "sub-3_task-walk_tracksys-imu", &e) == MOCAP_OK, "%s", e.msg);
  snprintf(g_lower_rec, sizeof g_lower_rec, "%s/sub-3_task-walk_tracksys-imu_motion.tsv", g_dir);
  ck_assert_msg(mocap_recording_write(r, g_dir, "sub-1_task-walk_tracksys-imu", &e) == MOCAP_OK, "%s", e.msg);
  snprintf(g_rec, sizeof g_rec, "%s/sub-1_task-walk_tracksys-imu_motion.tsv", g_dir);
  mocap_recording_destroy(&r);

  /* 12 sensors of 6 channels: 72 channels (D2). */
  {
    const char *names[12] = {"s0", "s1", "s2", "s3", "s4", "s5", "s6", "s7", "s8", "s9", "s10", "s11"};
    mocap_recording *w = NULL;
    ck_assert_int_eq(mocap_recording_create(12, 5, 50, names, 0, &w), MOCAP_OK);
    for (size_t i = 0; i < 3 * 12 * 5; ++i) w->acc[i] = (double)(i % 7) - 3.0;
    ck_assert_msg(mocap_recording_write(w, g_dir, "sub-2_task-x_tracksys-imu", &e) == MOCAP_OK, "%s", e.msg);
    snprintf(g_rec72, sizeof g_rec72, "%s/sub-2_task-x_tracksys-imu_motion.tsv", g_dir);
    mocap_recording_destroy(&w);
  }
  mocap_sim_destroy(&res);
  mocap_body_destroy(&lower);
  mocap_body_destroy(&b);

  /* Import: an MT Manager file (Mag, Quat, dq/dv) and a DOT file. */
  snprintf(g_mtm, sizeof g_mtm, "%s/trial_AAAA.txt", g_dir);
  snprintf(g_dot, sizeof g_dot, "%s/dot_BBBB.csv", g_dir);
  FILE *f = fopen(g_mtm, "w");
  ck_assert_ptr_nonnull(f);
  fputs("// Update Rate: 100.0Hz\n// DeviceId: AAAA\nPacketCounter\tSampleTimeFine\tAcc_X\tAcc_Y\tAcc_Z\tGyr_X\tGyr_Y"
        "\tGyr_Z\tMag_X\tMag_Y\tMag_Z\tQuat_q0\tQuat_q1\tQuat_q2\tQuat_q3\tdq_W\tdq_X\tdq_Y\tdq_Z\tdv[1]\tdv[2]\tdv[3]\n",
        f);
  for (int k = 0; k < 40; ++k) {
    if (k == 20) continue; /* a gap, filled */
    fprintf(f, "%d\t%d\t0.1\t0.2\t9.8\t0.01\t0.02\t0.03\t0.3\t0.1\t0.4\t1\t0\t0\t0\t1\t0\t0\t0\t0.001\t0.002\t0.098\n",
            65530 + k > 65535 ? k - 6 : 65530 + k, 100 * k);
  }
  fclose(f);
  f = fopen(g_dot, "w");
  ck_assert_ptr_nonnull(f);
  fputs("sep=,\nDeviceTag:,BBBB,,\nOutputRate:,100Hz,,\n\nPacketCounter,SampleTimeFine,Quat_W,Quat_X,Quat_Y,Quat_Z,"
        "Acc_X,Acc_Y,Acc_Z,Gyr_X,Gyr_Y,Gyr_Z,Mag_X,Mag_Y,Mag_Z,dq_W,dq_X,dq_Y,dq_Z,dv[1],dv[2],dv[3]\n",
        f);
  for (int k = 0; k < 40; ++k)
    fprintf(f, "%d,%d,1,0,0,0,0.1,0.2,9.8,1,2,3,0.3,0.1,0.4,1,0,0,0,0.001,0.002,0.098\n", 65533 + k > 65535 ? k - 3 : 65533 + k,
            10000 * k);
  fclose(f);
  snprintf(g_map_tsv, sizeof g_map_tsv, "%s/map.tsv", g_dir);
  ck_assert_int_eq(tu_write_file(g_map_tsv, "device_id\tsensor\nAAAA\tpelvis_imu\nBBBB=femur_r\nCCCC\tnone\n"), 0);
  snprintf(g_map_xml, sizeof g_map_xml, "%s/map.xml", g_dir);
  ck_assert_int_eq(tu_write_file(g_map_xml,
                                 "<?xml version=\"1.0\"?>\n<OpenSimDocument><!-- c -->\n"
                                 "<ExperimentalSensor name=\"_AAAA\"><name_in_model>pelvis_imu</name_in_model>"
                                 "</ExperimentalSensor>\n<XsensNameMapping><name>BBBB</name><name_in_model>femur_r"
                                 "</name_in_model></XsensNameMapping>\n</OpenSimDocument>\n"),
                   0);
  snprintf(g_two_body, sizeof g_two_body, "%s/two.json", g_dir);
  ck_assert_int_eq(tu_write_file(g_two_body, tu_two_body_json), 0);

  snprintf(g_manifest, sizeof g_manifest, "%s/manifest.tsv", g_dir);
  char text[9000];
  snprintf(text, sizeof text, "recording\tbody\trate\n%s\t%s\t10\n", g_rec, g_body);
  ck_assert_int_eq(tu_write_file(g_manifest, text), 0);
}

/* Every test starts with inputs in a scratch folder (written with the C
 * library's allocator) and then the counting allocator (each test runs in a
 * process of its own, under Check's fork mode). */
static void setup(void) {
  write_inputs();
  ck_assert_int_eq(mocap_set_allocator(t_malloc, t_calloc, t_realloc, t_free), MOCAP_OK);
}

static void teardown(void) {
  char cmd[4200];
  snprintf(cmd, sizeof cmd, "rm -rf '%s'", g_dir);
  ck_assert_int_eq(system(cmd), 0);
  free(g_dir);
}

START_TEST(oom_body) { sweep("body", sc_body); }
END_TEST
START_TEST(oom_recording) { sweep("recording", sc_recording); }
END_TEST
START_TEST(oom_d2) { sweep("D2", sc_d2); }
END_TEST
START_TEST(oom_import) { sweep("import", sc_import); }
END_TEST
START_TEST(oom_d1) { sweep("D1", sc_d1); }
END_TEST
START_TEST(oom_gn) { sweep_from("gn", sc_gn, 1); }
END_TEST
START_TEST(oom_ceres) { sweep_from("ceres", sc_ceres, 1); }
END_TEST

START_TEST(oom_marginals) { sweep_from("marginals", sc_marginals, 1); }
END_TEST
START_TEST(oom_batch) { sweep("batch", sc_batch); }
END_TEST
START_TEST(oom_detect) {
  /* The walk must give the feet stance phases, else the stance detector's
   * allocations are not among those failed. */
  prepare();
  mocap_error e = {0, ""};
  mocap_detect_options o = mocap_detect_options_default();
  mocap_detection *det = NULL;
  ck_assert_msg(mocap_detect_run(g_prep.lower_rec, g_prep.lower, &o, &det, &e) == MOCAP_OK, "%s", e.msg);
  size_t stance = 0;
  for (size_t s = 0; s < det->n_sensors; ++s) stance += det->stance[s].n;
  mocap_detect_destroy(&det);
  release();
  ck_assert_msg(stance > 0, "the lower body's walk has no stance phase");
  sweep_from("detect", sc_detect, 1);
}
END_TEST

/* The allocator itself: all four or none, and the library's calls go
 * through it. */
START_TEST(allocator_contract) {
  ck_assert_int_eq(mocap_set_allocator(t_malloc, NULL, t_realloc, t_free), MOCAP_E_INVALID);
  ck_assert_int_eq(mocap_set_allocator(t_malloc, t_calloc, t_realloc, t_free), MOCAP_OK);
  long before = g_count;
  void *p = mocap_malloc(10);
  ck_assert_ptr_nonnull(p);
  p = mocap_realloc(p, 100);
  ck_assert_ptr_nonnull(p);
  mocap_free(p);
  ck_assert_ptr_null(mocap_calloc(SIZE_MAX / 2, 4)); /* overflow: NULL without asking */
  ck_assert_int_eq(g_count - before, 2);
  ck_assert_int_eq(mocap_set_allocator(NULL, NULL, NULL, NULL), MOCAP_OK);
  p = mocap_malloc(1);
  mocap_free(p);
  ck_assert_int_eq(g_count - before, 2);
}
END_TEST

int main(int argc, char **argv) {
  /* The children are forked from a process that has run CHOLMOD, whose
   * OpenMP (GNU libgomp) thread team does not survive a fork: with one
   * thread there is no team. libgomp reads the variable when it loads, so
   * start again with it set. */
  (void)argc;
  if (!getenv("OMP_NUM_THREADS")) {
    setenv("OMP_NUM_THREADS", "1", 1);
    setenv("OPENBLAS_NUM_THREADS", "1", 1);
    execv("/proc/self/exe", argv);
  }
  if (getenv("OOM_LSAN_STRIDE") && atol(getenv("OOM_LSAN_STRIDE")) > 0) g_lsan_stride = atol(getenv("OOM_LSAN_STRIDE"));
  int totals[2];
  if (pipe(totals) == 0) g_totals_fd = totals[1];
  Suite *s = suite_create("oom");
  /* One case per scenario, so that one can be run alone (CK_RUN_CASE=gn). */
  const struct {
    const char *name;
    const TTest *test;
  } cases[] = {{"allocator", allocator_contract}, {"body", oom_body}, {"recording", oom_recording},
               {"d2", oom_d2},                    {"import", oom_import}, {"d1", oom_d1},
               {"gn", oom_gn},                    {"ceres", oom_ceres}, {"batch", oom_batch},
               {"detect", oom_detect},            {"marginals", oom_marginals}};
  for (size_t i = 0; i < sizeof cases / sizeof cases[0]; ++i) {
    TCase *tc = tcase_create(cases[i].name);
    tcase_add_checked_fixture(tc, setup, teardown);
    tcase_set_timeout(tc, 600);
    tcase_add_test(tc, cases[i].test);
    suite_add_tcase(s, tc);
  }
  int rc = tu_run_suite(s);
  /* The totals of the scenarios that ran (each wrote one line, well within
   * a pipe's buffer). */
  if (g_totals_fd >= 0) {
    close(g_totals_fd);
    char buf[4096];
    ssize_t got = read(totals[0], buf, sizeof buf - 1);
    buf[got > 0 ? got : 0] = '\0';
    long tried = 0, bad = 0, scenarios = 0, a, b;
    for (char *p = buf; sscanf(p, "%ld %ld", &a, &b) == 2; p = strchr(p, '\n') + 1, ++scenarios) {
      tried += a;
      bad += b;
    }
    printf("oom: total      %5ld k tried in %ld scenarios, %ld broke the contract\n", tried, scenarios, bad);
  }
  return rc;
}
