/* atomic.c: temporary file + fsync + rename. */
#define _POSIX_C_SOURCE 200809L
#include "io/atomic.h"

#include <errno.h>
#include <string.h>
#include <unistd.h>

int mocap__atomic_open(mocap__atomic_file *f, const char *path, mocap_error *err) {
  memset(f, 0, sizeof *f);
  if (!path || strlen(path) + 32 >= sizeof f->path)
    return mocap_error_set(err, MOCAP_E_INVALID, path, 0, "path too long");
  strcpy(f->path, path);
  snprintf(f->tmp, sizeof f->tmp, "%s.tmp.%ld", path, (long)getpid());
  f->fp = fopen(f->tmp, "w");
  if (!f->fp) return mocap_error_set(err, MOCAP_E_IO, path, 0, "cannot write: %s", strerror(errno));
  return MOCAP_OK;
}

int mocap__atomic_commit(mocap__atomic_file *f, mocap_error *err) {
  if (!f->fp) return mocap_error_set(err, MOCAP_E_IO, f->path, 0, "not open");
  int bad = fflush(f->fp) != 0 || ferror(f->fp);
  if (!bad) bad = fsync(fileno(f->fp)) != 0 && errno != EINVAL;
  int e = errno;
  if (fclose(f->fp) != 0) bad = 1;
  f->fp = NULL;
  if (!bad && rename(f->tmp, f->path) != 0) {
    e = errno;
    bad = 1;
  }
  if (bad) {
    remove(f->tmp);
    return mocap_error_set(err, MOCAP_E_IO, f->path, 0, "write failed: %s", strerror(e));
  }
  return MOCAP_OK;
}

void mocap__atomic_abort(mocap__atomic_file *f) {
  if (f->fp) {
    fclose(f->fp);
    f->fp = NULL;
    remove(f->tmp);
  }
}
