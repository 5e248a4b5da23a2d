/* fuzz_table.c: the numeric TSV table reader (mocap_table_read). A table
 * that reads must survive write (17 digits) -> read: the same names and the
 * same numbers bit for bit (NaN as NaN). */
#include <string.h>

#include <mocap/mocap.h>

#include "fuzz_util.h"

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size) {
  const char *in = fz_path(0, "in.tsv"), *out = fz_path(1, "out.tsv");
  fz_write(in, data, size);
  mocap_table *a = NULL, *b = NULL;
  mocap_error err;
  mocap_error_clear(&err);
  if (mocap_table_read(in, &a, &err) == MOCAP_OK) {
    if (mocap_table_write(a, out, 0, &err) != MOCAP_OK) fz_fail("write: %s", err.msg);
    if (mocap_table_read(out, &b, &err) != MOCAP_OK) fz_fail("reread: %s", err.msg);
    if (a->n_rows != b->n_rows || a->n_cols != b->n_cols) fz_fail("sizes differ");
    for (size_t c = 0; c < a->n_cols; ++c) {
      if (strcmp(a->names[c], b->names[c])) fz_fail("column %zu: name differs", c);
      if (mocap_table_find(a, a->names[c]) != (int)c) fz_fail("column %zu: find gives another column", c);
    }
    if (!fz_same_doubles(a->data, b->data, a->n_rows * a->n_cols)) fz_fail("numbers differ");
  } else if (!err.msg[0] || strchr(err.msg, '\n')) {
    fz_fail("an error without a one-line message");
  }
  mocap_table_destroy(&a);
  mocap_table_destroy(&b);
  return 0;
}
