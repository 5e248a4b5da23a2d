/* app.c: shared helpers of the mocap subcommands. */
#define _POSIX_C_SOURCE 200809L
#include "app.h"

#include <errno.h>
#include <math.h>
#include <stdarg.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <time.h>
#include <unistd.h>

#ifndef MOCAP_SOURCE_MODELS_DIR
#define MOCAP_SOURCE_MODELS_DIR ""
#endif
#ifndef MOCAP_INSTALL_MODELS_DIR
#define MOCAP_INSTALL_MODELS_DIR ""
#endif

int app_verbosity = 1;

int app_fail(const mocap_error *err) {
  fprintf(stderr, "mocap: %s\n", err && err->msg[0] ? err->msg : "unknown error");
  return APP_EXIT_INPUT;
}

int app_failf(const char *fmt, ...) {
  va_list ap;
  va_start(ap, fmt);
  fputs("mocap: ", stderr);
  vfprintf(stderr, fmt, ap);
  fputc('\n', stderr);
  va_end(ap);
  return APP_EXIT_INPUT;
}

int app_usage(const char *cmd, const char *fmt, ...) {
  va_list ap;
  va_start(ap, fmt);
  fprintf(stderr, "mocap %s: ", cmd);
  vfprintf(stderr, fmt, ap);
  fprintf(stderr, " (try 'mocap %s --help')\n", cmd);
  va_end(ap);
  return APP_EXIT_USAGE;
}

void app_info(const char *fmt, ...) {
  if (app_verbosity < 1) return;
  va_list ap;
  va_start(ap, fmt);
  vfprintf(stdout, fmt, ap);
  va_end(ap);
  fflush(stdout);
}

int app_parse_double(const char *s, double *out) {
  if (!s || !*s) return -1;
  char *end;
  errno = 0;
  double v = strtod(s, &end);
  if (*end || errno || !isfinite(v)) return -1;
  *out = v;
  return 0;
}

int app_parse_positive(const char *cmd, const char *opt, const char *what, const char *arg, double *out) {
  double v;
  if (app_parse_double(arg, &v) || !(v > 0)) return app_usage(cmd, "%s: expected %s > 0, got '%s'", opt, what, arg);
  *out = v;
  return APP_EXIT_OK;
}

int app_parse_u64(const char *s, unsigned long long *out) {
  if (!s || !*s || *s == '-') return -1;
  char *end;
  errno = 0;
  unsigned long long v = strtoull(s, &end, 10);
  if (*end || errno) return -1;
  *out = v;
  return 0;
}

int app_mkdir_p(const char *path, mocap_error *err) {
  char buf[4096];
  if (!path || !*path || strlen(path) >= sizeof buf)
    return mocap_error_set(err, MOCAP_E_INVALID, path, 0, "bad directory name");
  strcpy(buf, path);
  for (char *p = buf + 1; *p; ++p) {
    if (*p != '/') continue;
    *p = '\0';
    if (mkdir(buf, 0777) != 0 && errno != EEXIST)
      return mocap_error_set(err, MOCAP_E_IO, buf, 0, "cannot create directory: %s", strerror(errno));
    *p = '/';
  }
  if (mkdir(buf, 0777) != 0 && errno != EEXIST)
    return mocap_error_set(err, MOCAP_E_IO, buf, 0, "cannot create directory: %s", strerror(errno));
  struct stat st;
  if (stat(buf, &st) != 0 || !S_ISDIR(st.st_mode))
    return mocap_error_set(err, MOCAP_E_IO, buf, 0, "not a directory");
  return MOCAP_OK;
}

static int file_exists(const char *p) {
  struct stat st;
  return stat(p, &st) == 0 && S_ISREG(st.st_mode);
}

const char *app_model_path(const char *name) {
  static char buf[4096];
  if (!name || file_exists(name) || strchr(name, '/')) return name;
  const char *dirs[3] = {getenv("MOCAP_MODELS"), MOCAP_SOURCE_MODELS_DIR, MOCAP_INSTALL_MODELS_DIR};
  const char *ext = strstr(name, ".json") ? "" : ".json";
  for (int i = 0; i < 3; ++i) {
    if (!dirs[i] || !*dirs[i]) continue;
    snprintf(buf, sizeof buf, "%s/%s%s", dirs[i], name, ext);
    if (file_exists(buf)) return buf;
  }
  return name;
}

mocap_body *app_load_body(const char *name_or_path) {
  mocap_body *body = NULL;
  mocap_error err;
  mocap_error_clear(&err);
  if (mocap_body_load(app_model_path(name_or_path), &body, &err) != MOCAP_OK) {
    app_fail(&err);
    return NULL;
  }
  return body;
}

int app_load_body_recording(const char *body_arg, const char *rec_arg, mocap_body **body, mocap_recording **rec) {
  mocap_error err;
  mocap_error_clear(&err);
  *rec = NULL;
  *body = app_load_body(body_arg);
  if (!*body) return APP_EXIT_INPUT;
  if (mocap_recording_load(rec_arg, *body, rec, &err) != MOCAP_OK) {
    mocap_body_destroy(body);
    return app_fail(&err);
  }
  return APP_EXIT_OK;
}

double app_now(void) {
  struct timespec ts;
  clock_gettime(CLOCK_MONOTONIC, &ts);
  return (double)ts.tv_sec + 1e-9 * (double)ts.tv_nsec;
}

int app_estimator_options(mocap_estimator_options *eo, const char *noise_arg, const char *cmd) {
  mocap_error err;
  mocap_error_clear(&err);
  if (noise_arg && strcmp(noise_arg, "mtw") && mocap_noise_load(noise_arg, &eo->noise, &err) != MOCAP_OK)
    return app_fail(&err);
  if (mocap_estimator_options_validate(eo, &err) != MOCAP_OK) return app_usage(cmd, "%s", err.msg);
  return APP_EXIT_OK;
}

const char *app_json_escape(const char *s, char *buf, size_t cap) {
  size_t k = 0;
  if (!cap) return buf;
  for (; s && *s && k + 7 < cap; ++s) {
    unsigned char c = (unsigned char)*s;
    if (c == '"' || c == '\\') {
      buf[k++] = '\\';
      buf[k++] = (char)c;
    } else if (c < 0x20) {
      k += (size_t)snprintf(buf + k, cap - k, "\\u%04x", c);
    } else {
      buf[k++] = (char)c;
    }
  }
  buf[k] = '\0';
  return buf;
}

int app_file_open(app_file *f, const char *path, mocap_error *err) {
  if (strlen(path) >= sizeof f->path) return mocap_error_set(err, MOCAP_E_INVALID, path, 0, "path too long");
  strcpy(f->path, path);
  snprintf(f->tmp, sizeof f->tmp, "%s.tmp.%ld", path, (long)getpid());
  f->fp = fopen(f->tmp, "w");
  return f->fp ? MOCAP_OK : mocap_error_set(err, MOCAP_E_IO, path, 0, "cannot write");
}

int app_file_commit(app_file *f, mocap_error *err) {
  int bad = ferror(f->fp);
  if (fclose(f->fp) != 0 || bad || rename(f->tmp, f->path) != 0) {
    remove(f->tmp);
    return mocap_error_set(err, MOCAP_E_IO, f->path, 0, "write failed");
  }
  return MOCAP_OK;
}

void app_single_threaded_libraries(int argc, char **argv) {
  if (getenv("OMP_NUM_THREADS") || setenv("OMP_NUM_THREADS", "1", 1) != 0) return;
  if (!getenv("OPENBLAS_NUM_THREADS")) setenv("OPENBLAS_NUM_THREADS", "1", 1);
  char **args = calloc((size_t)argc + 2, sizeof *args);
  if (!args) return;
  args[0] = "mocap";
  for (int k = 0; k < argc; ++k) args[k + 1] = argv[k];
  fflush(NULL);
  execv("/proc/self/exe", args);
  free(args); /* exec failed: carry on with the threads as they are */
}
