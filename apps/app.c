/* app.c: shared helpers of the mocap subcommands, and the all-or-nothing
 * output folders (app_output_*). */
#define _GNU_SOURCE /* renameat2 */
#include "app.h"

#include <dirent.h>
#include <errno.h>
#include <fcntl.h>
#include <ftw.h>
#include <libgen.h>
#include <math.h>
#include <signal.h>
#include <stdarg.h>
#include <stdio.h>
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
#ifndef MOCAP_RELATIVE_MODELS_DIR
#define MOCAP_RELATIVE_MODELS_DIR "../share/mocap/models"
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

/* The installed models relative to the running executable
 * (<bin>/MOCAP_RELATIVE_MODELS_DIR, i.e. <prefix>/share/mocap/models), so
 * that an install copied or relocated with `cmake --install --prefix` finds
 * its own models; "" when /proc/self/exe cannot be read. */
static const char *exe_models_dir(char *buf, size_t n) {
  char exe[4096];
  ssize_t len = readlink("/proc/self/exe", exe, sizeof exe - 1);
  if (len <= 0) return "";
  exe[len] = '\0';
  char *slash = strrchr(exe, '/');
  if (!slash) return "";
  *slash = '\0';
  int len2 = snprintf(buf, n, "%s/%s", exe, MOCAP_RELATIVE_MODELS_DIR);
  return len2 > 0 && (size_t)len2 < n ? buf : "";
}

const char *app_model_path(const char *name) {
  static char buf[4096];
  char rel[4096];
  if (!name || file_exists(name) || strchr(name, '/')) return name;
  /* $MOCAP_MODELS first, then the install this executable belongs to, then
   * the paths compiled in (the source tree, the configured prefix). */
  const char *dirs[4] = {getenv("MOCAP_MODELS"), exe_models_dir(rel, sizeof rel), MOCAP_SOURCE_MODELS_DIR,
                         MOCAP_INSTALL_MODELS_DIR};
  const char *ext = strstr(name, ".json") ? "" : ".json";
  for (int i = 0; i < 4; ++i) {
    if (!dirs[i] || !*dirs[i]) continue;
    int n = snprintf(buf, sizeof buf, "%s/%s%s", dirs[i], name, ext);
    if (n > 0 && (size_t)n < sizeof buf && file_exists(buf)) return buf;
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
  return f->fp ? MOCAP_OK : mocap_error_set(err, MOCAP_E_IO, path, 0, "cannot write: %s", strerror(errno));
}

int app_file_commit(app_file *f, mocap_error *err) {
  /* Every write error shows by now: a full disk in fflush, a deferred one
   * (NFS) in fsync or fclose. */
  int bad = fflush(f->fp) != 0 || ferror(f->fp);
  int e = errno;
  if (!bad && fsync(fileno(f->fp)) != 0 && errno != EINVAL) bad = 1, e = errno;
  if (fclose(f->fp) != 0 && !bad) bad = 1, e = errno;
  if (!bad && rename(f->tmp, f->path) != 0) bad = 1, e = errno;
  if (bad) {
    remove(f->tmp);
    return mocap_error_set(err, MOCAP_E_IO, f->path, 0, "write failed: %s", strerror(e));
  }
  return MOCAP_OK;
}

/* ---------------------------------------------------------------- outputs */

static int rm_one(const char *p, const struct stat *st, int flag, struct FTW *ftw) {
  (void)st;
  (void)flag;
  (void)ftw;
  return remove(p) != 0 && errno != ENOENT ? -1 : 0;
}

int app_remove_tree(const char *path) {
  struct stat st;
  if (lstat(path, &st) != 0) return errno == ENOENT ? 0 : -1;
  if (!S_ISDIR(st.st_mode)) return remove(path);
  return nftw(path, rm_one, 16, FTW_DEPTH | FTW_PHYS);
}

/* fsync of a folder, so that the renames in it survive a power loss. */
static void sync_dir(const char *dir) {
  int fd = open(dir, O_RDONLY | O_DIRECTORY);
  if (fd >= 0) {
    fsync(fd);
    close(fd);
  }
}

static void parent_of(const char *path, char *buf, size_t cap) {
  char tmp[4096];
  snprintf(tmp, sizeof tmp, "%s", path);
  snprintf(buf, cap, "%s", dirname(tmp));
}

static void base_of(const char *path, char *buf, size_t cap) {
  char tmp[4096];
  snprintf(tmp, sizeof tmp, "%s", path);
  snprintf(buf, cap, "%s", basename(tmp));
}

int app_dir_exchange(const char *src, const char *dst, mocap_error *err) {
  struct stat st;
  if (lstat(dst, &st) != 0) {
    if (rename(src, dst) != 0)
      return mocap_error_set(err, MOCAP_E_IO, dst, 0, "cannot move the outputs into place: %s", strerror(errno));
    return MOCAP_OK;
  }
  if (renameat2(AT_FDCWD, src, AT_FDCWD, dst, RENAME_EXCHANGE) == 0) return MOCAP_OK;
  if (errno != EINVAL && errno != ENOSYS && errno != ENOTSUP)
    return mocap_error_set(err, MOCAP_E_IO, dst, 0, "cannot move the outputs into place: %s", strerror(errno));
  /* A file system without the exchange: the old folder goes aside to
   * <dst>.old-<pid> for a moment; a run killed just then gets it back at the
   * next start (app_output_begin). */
  char old[4300];
  snprintf(old, sizeof old, "%s.old-%ld", dst, (long)getpid());
  if (rename(dst, old) != 0)
    return mocap_error_set(err, MOCAP_E_IO, dst, 0, "cannot move the old outputs aside: %s", strerror(errno));
  if (rename(src, dst) != 0) {
    int e = errno;
    rename(old, dst);
    return mocap_error_set(err, MOCAP_E_IO, dst, 0, "cannot move the outputs into place: %s", strerror(e));
  }
  if (rename(old, src) != 0) app_remove_tree(old);
  return MOCAP_OK;
}

/* 1 if no process has that id (so its temporary folder is stale). */
static int pid_gone(long pid) { return pid > 0 && kill((pid_t)pid, 0) != 0 && errno == ESRCH; }

/* Removes <base>.tmp-<pid> of processes that are gone from dir, and puts
 * back <base>.old-<pid> when <base> is missing (a fallback exchange that was
 * cut short). */
static void clean_stale(const char *dir, const char *base) {
  DIR *d = opendir(dir);
  if (!d) return;
  size_t n = strlen(base);
  struct dirent *e;
  char p[8400], f[8400];
  while ((e = readdir(d))) {
    if (strncmp(e->d_name, base, n) != 0) continue;
    const char *rest = e->d_name + n;
    int tmp = !strncmp(rest, ".tmp-", 5), old = !strncmp(rest, ".old-", 5);
    if (!tmp && !old) continue;
    char *end;
    long pid = strtol(rest + 5, &end, 10);
    if (*end || !pid_gone(pid)) continue;
    snprintf(p, sizeof p, "%s/%s", dir, e->d_name);
    snprintf(f, sizeof f, "%s/%s", dir, base);
    struct stat st;
    if (old && lstat(f, &st) != 0 && errno == ENOENT)
      rename(p, f);
    else
      app_remove_tree(p);
  }
  closedir(d);
}

static int output_begin(app_output *o, const char *path, int is_dir, mocap_error *err) {
  memset(o, 0, sizeof *o);
  o->is_dir = is_dir;
  if (!path || !*path || strlen(path) + 32 >= sizeof o->final)
    return mocap_error_set(err, MOCAP_E_INVALID, path, 0, "bad output name");
  snprintf(o->final, sizeof o->final, "%s", path);
  size_t n = strlen(o->final);
  while (n > 1 && o->final[n - 1] == '/') o->final[--n] = '\0';
  /* A folder named by a symbolic link: replace the folder it points to. */
  struct stat st;
  if (is_dir && lstat(o->final, &st) == 0 && S_ISLNK(st.st_mode)) {
    char real[PATH_MAX];
    if (realpath(o->final, real) && strlen(real) + 32 < sizeof o->final) snprintf(o->final, sizeof o->final, "%s", real);
  }
  if (is_dir && stat(o->final, &st) == 0 && !S_ISDIR(st.st_mode))
    return mocap_error_set(err, MOCAP_E_IO, o->final, 0, "exists and is not a folder");
  if (is_dir) {
    /* The folder is replaced as a whole: not the one we are in, nor the root. */
    char here[PATH_MAX], there[PATH_MAX];
    if (realpath(o->final, there) && (!strcmp(there, "/") || (getcwd(here, sizeof here) && !strcmp(here, there))))
      return mocap_error_set(err, MOCAP_E_INVALID, path, 0,
                             "the outputs replace this folder as a whole: give a folder of their own, not the "
                             "current one or /");
  }
  if (!is_dir && stat(o->final, &st) == 0 && S_ISDIR(st.st_mode))
    return mocap_error_set(err, MOCAP_E_IO, o->final, 0, "is a folder, not a file");
  char parent[4096], base[4096];
  parent_of(o->final, parent, sizeof parent);
  base_of(o->final, base, sizeof base);
  int st_ = app_mkdir_p(parent, err);
  if (st_) return st_;
  clean_stale(parent, base);
  /* The outputs replace the folder as a whole: a subfolder in it (someone
   * else's data) is not something to throw away. */
  if (is_dir) {
    DIR *d = opendir(o->final);
    struct dirent *e;
    while (d && (e = readdir(d))) {
      if (!strcmp(e->d_name, ".") || !strcmp(e->d_name, "..")) continue;
      char p[8400];
      snprintf(p, sizeof p, "%s/%s", o->final, e->d_name);
      if (lstat(p, &st) == 0 && S_ISDIR(st.st_mode)) {
        /* The message first: the entry belongs to the open folder. */
        int rc = mocap_error_set(err, MOCAP_E_IO, o->final, 0,
                                 "holds a folder '%s': the outputs replace this folder as a whole, give one of "
                                 "their own",
                                 e->d_name);
        closedir(d);
        return rc;
      }
    }
    if (d) closedir(d);
  }
  snprintf(o->tmp, sizeof o->tmp, "%s.tmp-%ld", o->final, (long)getpid());
  app_remove_tree(o->tmp);
  if (mkdir(o->tmp, 0777) != 0)
    return mocap_error_set(err, MOCAP_E_IO, o->tmp, 0, "cannot create the output folder: %s", strerror(errno));
  return MOCAP_OK;
}

int app_output_begin_dir(app_output *o, const char *dir, mocap_error *err) { return output_begin(o, dir, 1, err); }
int app_output_begin_files(app_output *o, const char *file, mocap_error *err) { return output_begin(o, file, 0, err); }

const char *app_output_path(const app_output *o, const char *name, char *buf, size_t cap) {
  char base[4096];
  base_of(name, base, sizeof base);
  snprintf(buf, cap, "%s/%s", o->tmp, base);
  return buf;
}

/* Hard links, in the new folder, to the regular files of the old one that
 * the command did not write and does not own (owned: the n names of every
 * file it may write, some only in some runs), so that they stay. */
static int keep_foreign(const app_output *o, const char *const *owned, size_t n, mocap_error *err) {
  DIR *d = opendir(o->final);
  if (!d) return MOCAP_OK;
  struct dirent *e;
  int st_ = MOCAP_OK;
  char from[8400], to[8400];
  struct stat st;
  while (!st_ && (e = readdir(d))) {
    if (!strcmp(e->d_name, ".") || !strcmp(e->d_name, "..")) continue;
    snprintf(to, sizeof to, "%s/%s", o->tmp, e->d_name);
    if (lstat(to, &st) == 0) continue; /* an output: the new one wins */
    int ours = 0;
    for (size_t i = 0; i < n && !ours; ++i) ours = !strcmp(e->d_name, owned[i]);
    if (ours) continue; /* an older run's output this run did not write */
    snprintf(from, sizeof from, "%s/%s", o->final, e->d_name);
    if (lstat(from, &st) != 0 || S_ISDIR(st.st_mode) || strstr(e->d_name, ".tmp.")) continue;
    if (link(from, to) != 0)
      st_ = mocap_error_set(err, MOCAP_E_IO, from, 0, "cannot keep this file beside the new outputs: %s",
                            strerror(errno));
  }
  closedir(d);
  return st_;
}

int app_output_commit(app_output *o, const char *const *finals, size_t n, mocap_error *err) {
  int st = MOCAP_OK;
  char parent[4096];
  parent_of(o->final, parent, sizeof parent);
  if (o->is_dir) {
    sync_dir(o->tmp);
    st = keep_foreign(o, finals, n, err);
    if (!st) st = app_dir_exchange(o->tmp, o->final, err);
  } else {
    char from[8400];
    for (size_t i = 0; i < n && !st; ++i) {
      app_output_path(o, finals[i], from, sizeof from);
      if (rename(from, finals[i]) != 0)
        st = mocap_error_set(err, MOCAP_E_IO, finals[i], 0, "cannot move into place: %s", strerror(errno));
    }
  }
  if (!st) sync_dir(parent);
  /* After the exchange the temporary folder holds the old outputs. */
  app_remove_tree(o->tmp);
  return st;
}

void app_output_abort(app_output *o) {
  if (o->tmp[0]) app_remove_tree(o->tmp);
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

char *app_read_all(const char *path, size_t *len) {
  FILE *f = fopen(path, "rb");
  if (!f) return NULL;
  size_t cap = 1 << 16, n = 0;
  char *buf = malloc(cap + 1);
  while (buf) {
    size_t k = fread(buf + n, 1, cap - n, f);
    n += k;
    if (n < cap) break;
    char *b = realloc(buf, 2 * cap + 1);
    if (!b) {
      free(buf);
      buf = NULL;
      break;
    }
    buf = b;
    cap *= 2;
  }
  if (buf && ferror(f)) {
    free(buf);
    buf = NULL;
  }
  fclose(f);
  if (buf) buf[n] = '\0';
  if (len) *len = n;
  return buf;
}
