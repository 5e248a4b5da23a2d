/* atomic.h (internal): write a file under a temporary name and rename it into
 * place, so a reader never sees a half-written output. */
#ifndef MOCAP__ATOMIC_H
#define MOCAP__ATOMIC_H

#include <stdio.h>
#include "mocap/status.h"

typedef struct mocap__atomic_file {
  FILE *fp;
  char path[4096];
  char tmp[4096];
} mocap__atomic_file;

/* Opens "<path>.tmp.<pid>" for writing. */
int mocap__atomic_open(mocap__atomic_file *f, const char *path, mocap_error *err);
/* Flushes, checks for write errors, fsyncs and renames onto path; on any
 * failure removes the temporary file and returns MOCAP_E_IO. */
int mocap__atomic_commit(mocap__atomic_file *f, mocap_error *err);
/* Closes and removes the temporary file (after an error). Safe to call twice. */
void mocap__atomic_abort(mocap__atomic_file *f);

#endif
