/* batch.h: the pieces of `mocap batch` (cmd_batch.c): the list of
 * recordings from a manifest or a directory (batch_input.c), output folder
 * names, and the FNV-1a hash of the fingerprints. Private to the apps. */
#ifndef MOCAP_APP_BATCH_H
#define MOCAP_APP_BATCH_H

#include <stddef.h>
#include <stdint.h>

/* One recording to process, with its per-row overrides. */
typedef struct batch_item {
  char *recording;  /* the path of its _motion.tsv (manifest-relative paths resolved) */
  char *body;       /* a body file path (model names resolved) */
  char *solver;     /* NULL: the command line's */
  double rate_hz;   /* 0: the command line's */
  char *noise;      /* NULL: the command line's; "mtw" or a path */
  int line;         /* its manifest line, 0 for a directory */
  char *name;       /* its output folder under --out (batch_assign_names) */
} batch_item;

typedef struct batch_list {
  batch_item *items;
  size_t n, cap;
} batch_list;

void batch_list_free(batch_list *l);

/* Reads a manifest (docs/batch.md): a TSV with a header naming the columns
 * recording, body, solver, rate, noise (recording required; body required
 * unless default_body is given). Relative paths are relative to the
 * manifest's folder. Returns 0, or -1 with "<file>:<line>:<column>: ..." in msg. */
int batch_manifest_read(const char *path, const char *default_body, batch_list *out, char *msg, size_t cap);

/* Every IMU recording under dir, sorted by path: *_tracksys-imu_motion.tsv,
 * or any *_motion.tsv whose channels.tsv has ACCEL or GYRO channels. */
int batch_dir_scan(const char *dir, const char *body, batch_list *out, char *msg, size_t cap);

/* Output folder names: the recording's stem (its file name without
 * _motion.tsv); stems that occur more than once get "-" and 8 hex digits of
 * the hash of the row (path and settings), and a name that still equals
 * another gets "-r<row>" too, so that every name is unique. Fails (-1, msg)
 * when two rows are the same recording with the same settings. */
int batch_assign_names(batch_list *l, const char *manifest, char *msg, size_t cap);

/* FNV-1a, 64 bits. */
#define BATCH_FNV_OFFSET 0xcbf29ce484222325ULL
#define BATCH_FNV_PRIME 0x100000001b3ULL
static inline uint64_t batch_fnv(uint64_t h, const void *data, size_t n) {
  const unsigned char *p = data;
  for (size_t i = 0; i < n; ++i) h = (h ^ p[i]) * BATCH_FNV_PRIME;
  return h;
}

/* rm -rf; 0 if the path is gone afterwards. */
int batch_remove_tree(const char *path);

/* The header of batch_summary.tsv (cmd_batch.c writes it, cmd_batch_merge.c
 * checks and copies it) and its number of columns. */
#define BATCH_SUMMARY_HEADER \
  "recording\tstatus\tsolver\trate_hz\tbody\titerations\tfinal_cost\tmax_constraint_violation\twall_time_s\toutput\tmessage\n"
#define BATCH_SUMMARY_COLUMNS 11

#endif
