/* fuzz_mapping.c: the device-ID mapping of `mocap import`, both formats
 * (text and OpenSense IMUMappings.xml, told apart by content). Every entry
 * has a non-empty ID and name, and no ID appears twice (checked here the
 * slow way against the parser's hash index). */
#include <string.h>
#include <strings.h>

#include <mocap/mocap.h>

#include "fuzz_util.h"

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size) {
  const char *in = fz_path(0, "map.txt");
  fz_write(in, data, size);
  mocap_import_mapping *m = NULL;
  mocap_error err;
  mocap_error_clear(&err);
  if (mocap_import_mapping_load(in, &m, &err) == MOCAP_OK) {
    if (m->n == 0) fz_fail("an empty mapping loaded");
    for (size_t i = 0; i < m->n; ++i) {
      if (!m->device_id[i][0] || !m->sensor[i][0]) fz_fail("entry %zu: empty field", i);
      for (size_t j = 0; j < i && m->n <= 2000; ++j)
        if (!strcasecmp(m->device_id[i], m->device_id[j])) fz_fail("entries %zu and %zu: the same ID", j, i);
    }
  } else if (!err.msg[0] || strchr(err.msg, '\n')) {
    fz_fail("an error without a one-line message");
  }
  mocap_import_mapping_destroy(&m);
  return 0;
}
