/* fuzz_sto.c: the OpenSense orientations reader (mocap_opensim_sto_read). A
 * file that reads has increasing times and unit quaternions; written back
 * (when its times are evenly spaced and its names give distinct labels) it
 * reads again with the same shape, times bit for bit and quaternions to
 * rounding. */
#include <math.h>
#include <string.h>

#include <mocap/mocap.h>

#include "fuzz_util.h"

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size) {
  const char *in = fz_path(0, "in.sto"), *out = fz_path(1, "out.sto");
  fz_write(in, data, size);
  mocap_table *a = NULL, *b = NULL;
  mocap_error err;
  mocap_error_clear(&err);
  if (mocap_opensim_sto_read(in, MOCAP_OPENSIM_Z_UP, &a, &err) == MOCAP_OK) {
    if (a->n_rows < 1 || a->n_cols < 5 || (a->n_cols - 1) % 4) fz_fail("shape %zu x %zu", a->n_rows, a->n_cols);
    for (size_t r = 0; r < a->n_rows; ++r) {
      const double *row = a->data + r * a->n_cols;
      if (r && !(row[0] > row[-(long)a->n_cols])) fz_fail("row %zu: time not increasing", r);
      for (size_t c = 1; c < a->n_cols; c += 4)
        if (fabs(row[c] * row[c] + row[c + 1] * row[c + 1] + row[c + 2] * row[c + 2] + row[c + 3] * row[c + 3] - 1) > 1e-12)
          fz_fail("row %zu: not a unit quaternion", r);
    }
    if (mocap_opensim_sto_write(a, "a", MOCAP_OPENSIM_Z_UP, out, &err) == MOCAP_OK) {
      if (mocap_opensim_sto_read(out, MOCAP_OPENSIM_Z_UP, &b, &err) != MOCAP_OK) fz_fail("reread: %s", err.msg);
      if (a->n_rows != b->n_rows || a->n_cols != b->n_cols) fz_fail("sizes differ");
      for (size_t i = 0; i < a->n_rows * a->n_cols; ++i) {
        int is_time = i % a->n_cols == 0;
        if (is_time ? a->data[i] != b->data[i] : !(fabs(a->data[i] - b->data[i]) <= 1e-15)) fz_fail("value %zu differs", i);
      }
    } else if (!err.msg[0] || strchr(err.msg, '\n')) {
      fz_fail("a write error without a one-line message");
    }
  } else if (!err.msg[0] || strchr(err.msg, '\n')) {
    fz_fail("an error without a one-line message");
  }
  mocap_table_destroy(&a);
  mocap_table_destroy(&b);
  return 0;
}
