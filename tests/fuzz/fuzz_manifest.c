/* fuzz_manifest.c: the `mocap batch` manifest (apps/batch_input.c) and the
 * output folder names. A manifest that reads has rows with a recording and a
 * body, and names that are unique. */
#include <stdlib.h>
#include <string.h>

#include "batch.h"
#include "fuzz_util.h"

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size) {
  /* The first byte chooses whether --body is given. */
  const char *body = size && (data[0] & 1) ? "lower_body" : NULL;
  const char *in = fz_path(0, "manifest.tsv");
  fz_write(in, data, size);
  batch_list list;
  char msg[2048];
  if (batch_manifest_read(in, body, &list, msg, sizeof msg) == 0) {
    for (size_t i = 0; i < list.n; ++i)
      if (!list.items[i].recording || !list.items[i].body) fz_fail("row %zu: no recording or body", i);
    if (batch_assign_names(&list, in, msg, sizeof msg) == 0)
      for (size_t i = 0; i < list.n && list.n <= 2000; ++i)
        for (size_t j = 0; j < i; ++j)
          if (!strcmp(list.items[i].name, list.items[j].name)) fz_fail("rows %zu and %zu: the same folder name", j, i);
    batch_list_free(&list);
  } else if (!msg[0] || strchr(msg, '\n')) {
    fz_fail("an error without a one-line message");
  }
  return 0;
}
