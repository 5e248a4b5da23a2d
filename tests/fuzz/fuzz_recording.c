/* fuzz_recording.c: the Motion-BIDS reader (mocap_recording_load,
 * mocap_channels_load) without a body. The input is channels.tsv, NUL,
 * motion.json, NUL, motion.tsv. A recording that loads must survive write ->
 * load bit for bit (the writer's rate, units, magnetometer and increments),
 * and the generic channel reader must agree on the sample count. */
#include <string.h>

#include <mocap/mocap.h>

#include "fuzz_recording_common.h"

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size) {
  char *parts[3];
  size_t n = fz_split(data, size, parts, 3);
  if (n == 3) fz_recording_round_trip(parts[0], parts[1], parts[2], NULL);
  fz_free_parts(parts, n);
  return 0;
}
