/* fuzz_noise.c: the noise parameter file (mocap_noise_load). Parameters that
 * load are valid and survive save -> load bit for bit.
 *
 * A leading marker byte (a control byte no noise file starts with: the JSON
 * parser refuses it) chooses what the path given to the loader is, so that
 * the regression input of D9 (a "file" whose size ftell cannot tell) is a
 * byte string:
 *   FZ_NOISE_PIPE   the rest of the input through a pipe (/dev/fd/N, written
 *                   by a thread): the read path of unknown size. It must give
 *                   what the same bytes in a regular file give (status and
 *                   parameters): the loader that trusted ftell read nothing
 *                   from a pipe and called valid parameters a syntax error.
 *   FZ_NOISE_FOLDER the path is a folder (holding the rest of the input as a
 *                   file), made on the disk's file system (/tmp), not in
 *                   /dev/shm: on ext4 ftell on a folder gives 2^63 - 1, and
 *                   that loader asked for 2^63 bytes (ASan aborted, else
 *                   "out of memory"). It must be refused as an I/O error
 *                   that does not say "out of memory".
 * Any other first byte: the input is the file. */
#define _GNU_SOURCE
#include <errno.h>
#include <pthread.h>
#include <signal.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <unistd.h>

#include <mocap/mocap.h>

#include "fuzz_util.h"

#define FZ_NOISE_PIPE 0x01
#define FZ_NOISE_FOLDER 0x02

/* Loads path; a refusal must say what in one line. Returns the status. */
static int load(const char *path, mocap_noise *out, mocap_error *err) {
  mocap_error_clear(err);
  int st = mocap_noise_load(path, out, err);
  if (st != MOCAP_OK && (!err->msg[0] || strchr(err->msg, '\n'))) fz_fail("an error without a one-line message");
  return st;
}

typedef struct pipe_feed {
  int fd;
  const uint8_t *data;
  size_t n;
} pipe_feed;

/* Writes the bytes into the pipe and closes it; stops early when the reader
 * has gone (EPIPE: a loader that refuses a file past its limit stops
 * reading). */
static void *feed(void *arg) {
  pipe_feed *f = arg;
  size_t off = 0;
  while (off < f->n) {
    ssize_t w = write(f->fd, f->data + off, f->n - off);
    if (w < 0 && errno == EINTR) continue;
    if (w <= 0) break;
    off += (size_t)w;
  }
  close(f->fd);
  return NULL;
}

/* The bytes through a pipe: the loader opens /dev/fd/N, a new description
 * of the pipe's read end, and reads it to its end. */
static int load_through_pipe(const uint8_t *data, size_t n, mocap_noise *out, mocap_error *err) {
  static int sigpipe_ignored;
  if (!sigpipe_ignored) {
    signal(SIGPIPE, SIG_IGN);
    sigpipe_ignored = 1;
  }
  int fd[2];
  if (pipe(fd) != 0) abort();
  pipe_feed f = {fd[1], data, n};
  pthread_t th;
  if (pthread_create(&th, NULL, feed, &f) != 0) abort();
  char path[64];
  snprintf(path, sizeof path, "/dev/fd/%d", fd[0]);
  int st = load(path, out, err);
  close(fd[0]); /* the writer, if still writing, gets EPIPE */
  pthread_join(th, NULL);
  return st;
}

static void pipe_case(const uint8_t *data, size_t n) {
  const char *in = fz_path(0, "noise.json");
  fz_write(in, data, n);
  mocap_noise a, b;
  mocap_error ea, eb;
  memset(&a, 0, sizeof a);
  memset(&b, 0, sizeof b);
  int sa = load(in, &a, &ea);
  int sb = load_through_pipe(data, n, &b, &eb);
  if (sa != sb) fz_fail("a pipe gives status %d (%s), a regular file %d (%s)", sb, eb.msg, sa, ea.msg);
  if (sa == MOCAP_OK && memcmp(&a, &b, sizeof a)) fz_fail("a pipe gives other parameters than a regular file");
}

static void folder_case(const uint8_t *data, size_t n) {
  char dir[128], file[160];
  snprintf(dir, sizeof dir, "/tmp/mocap-fuzz-noise-dir-%ld", (long)getpid());
  if (mkdir(dir, 0700) != 0 && errno != EEXIST) abort();
  snprintf(file, sizeof file, "%s/noise.json", dir);
  fz_write(file, data, n);
  mocap_noise a;
  mocap_error e;
  int st = load(dir, &a, &e);
  unlink(file);
  rmdir(dir);
  if (st != MOCAP_E_IO || strstr(e.msg, "out of memory"))
    fz_fail("a folder as the noise file: status %d, '%s' (expected an I/O error, not out of memory)", st, e.msg);
}

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size) {
  if (size && data[0] == FZ_NOISE_PIPE) {
    pipe_case(data + 1, size - 1);
    return 0;
  }
  if (size && data[0] == FZ_NOISE_FOLDER) {
    folder_case(data + 1, size - 1);
    return 0;
  }
  const char *in = fz_path(0, "noise.json"), *out = fz_path(1, "noise_out.json");
  fz_write(in, data, size);
  mocap_noise a, b;
  mocap_error err;
  if (load(in, &a, &err) == MOCAP_OK) {
    if (mocap_noise_validate(&a, &err) != MOCAP_OK) fz_fail("loaded but invalid: %s", err.msg);
    if (mocap_noise_save(&a, out, &err) != MOCAP_OK) fz_fail("save: %s", err.msg);
    if (load(out, &b, &err) != MOCAP_OK) fz_fail("reload: %s", err.msg);
    if (memcmp(&a, &b, sizeof a)) fz_fail("parameters differ");
  }
  return 0;
}
