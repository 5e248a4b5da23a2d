/* tsv.h (internal): the numeric TSV parser of table.c, shared with
 * recording.c for Motion-BIDS _motion.tsv (which has no header row). */
#ifndef MOCAP__TSV_H
#define MOCAP__TSV_H

#include <stddef.h>

#include "io/reader.h"
#include "mocap/table.h"

typedef struct mocap__tsv_spec {
  /* With has_header the first line gives the column names and their count;
   * otherwise n_cols and names (used in messages and copied into the table)
   * are given. */
  int has_header;
  size_t n_cols;
  const char *const *names;
  /* n_cols flags (may be NULL): columns where NaN, infinity and "n/a" are
   * errors; elsewhere "n/a" reads as NaN. */
  const unsigned char *finite_only;
  /* Completes the ragged-row message "(<count_what> <n>)". */
  const char *count_what;
  /* When set (no header): a first line of another width that ends in a
   * newline is reported as "<width_owner>: <n_cols> channels but <path> has
   * <k> columns", the file that said n_cols being the one in doubt. */
  const char *width_owner;
} mocap__tsv_spec;

/* Reads the rest of r (opened by the caller, so the file is opened once)
 * into a new table. */
int mocap__tsv_read(mocap__reader *r, const mocap__tsv_spec *spec, mocap_table **out, mocap_error *err);

#endif
