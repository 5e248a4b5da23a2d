/* table.h: numeric tab-separated tables with one header row.
 *
 * Used for every time-series output (joint angles, segment and sensor poses,
 * truth). Layout conventions (docs/formats.md):
 *  - the first column is `time`, seconds since the first IMU sample;
 *  - pose tables have per item `<item>.px .py .pz .qw .qx .qy .qz`
 *    (position in L in metres, q^{L item});
 *  - joint-angle tables have `<joint>.flexion .abduction .rotation` in degrees.
 * Numbers are written with 17 significant digits ("%.17g") unless a table
 * asks for fewer, so a table read back is bit-identical. */
#ifndef MOCAP_TABLE_H
#define MOCAP_TABLE_H

#include <stddef.h>
#include "mocap/export.h"
#include "mocap/status.h"

MOCAP_BEGIN_DECLS

/* Most columns a table (or a recording's channels) may have; a longer header
 * is an error naming the limit. Lines are at most 64 MiB long. */
#define MOCAP_TABLE_MAX_COLUMNS 1000000

typedef struct mocap_table {
  size_t n_rows, n_cols;
  char **names;     /* n_cols column names */
  double *data;     /* row-major n_rows x n_cols */
} mocap_table;

/* Allocates a table of zeros with the given column names (copied). */
MOCAP_API int mocap_table_create(size_t n_rows, size_t n_cols, const char *const *names,
                                 mocap_table **out);
MOCAP_API void mocap_table_destroy(mocap_table **t);
/* Column index by name, or -1. */
MOCAP_API int mocap_table_find(const mocap_table *t, const char *name);
/* Pointer to element (row, col). */
MOCAP_API double *mocap_table_at(mocap_table *t, size_t row, size_t col);

/* Writes the table atomically (temporary file, then rename). precision is the
 * number of significant digits, 0 for the default 17. */
MOCAP_API int mocap_table_write(const mocap_table *t, const char *path, int precision,
                                mocap_error *err);

/* Reads a table: header row of names, then rows of numbers. Errors name the
 * file, the line and the column ("x.tsv:12: column 'r_knee.flexion': not a number"). */
MOCAP_API int mocap_table_read(const char *path, mocap_table **out, mocap_error *err);

/* Builds a pose table (`time` then per item px py pz qw qx qy qz) from
 * n_rows rows of times, positions [row][item][3] and quaternions
 * [row][item][4]. */
MOCAP_API int mocap_table_from_poses(size_t n_rows, size_t n_items, const char *const *item_names,
                                     const double *times, const double *pos, const double *quat,
                                     mocap_table **out);

MOCAP_END_DECLS

#endif
