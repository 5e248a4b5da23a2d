/* fuzz_recording_body.c: the Motion-BIDS reader with a body (sensors in body
 * order, missing and ignored tracked points). The input is channels.tsv,
 * NUL, motion.json, NUL, motion.tsv, NUL, body JSON; without a fourth part,
 * or when it does not parse, the bundled lower body is used. Round trip as
 * in fuzz_recording.c, reloaded with the same body. */
#include <stdlib.h>
#include <string.h>

#include <mocap/mocap.h>

#include "fuzz_recording_common.h"

static mocap_body *g_lower;

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size) {
  mocap_error err;
  if (!g_lower && mocap_body_load(MOCAP_SOURCE_DIR "/models/lower_body.json", &g_lower, &err) != MOCAP_OK)
    fz_fail("the bundled lower body does not load: %s", err.msg);
  char *parts[4];
  size_t n = fz_split(data, size, parts, 4);
  mocap_body *own = NULL;
  if (n == 4) mocap_body_parse(parts[3], "fuzz-body.json", &own, &err);
  if (n >= 3) fz_recording_round_trip(parts[0], parts[1], parts[2], own ? own : g_lower);
  mocap_body_destroy(&own);
  fz_free_parts(parts, n);
  return 0;
}
