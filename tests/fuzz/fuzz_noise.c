/* fuzz_noise.c: the noise parameter file (mocap_noise_load). Parameters that
 * load are valid and survive save -> load bit for bit. */
#include <string.h>

#include <mocap/mocap.h>

#include "fuzz_util.h"

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size) {
  const char *in = fz_path(0, "noise.json"), *out = fz_path(1, "noise_out.json");
  fz_write(in, data, size);
  mocap_noise a, b;
  mocap_error err;
  mocap_error_clear(&err);
  if (mocap_noise_load(in, &a, &err) == MOCAP_OK) {
    if (mocap_noise_validate(&a, &err) != MOCAP_OK) fz_fail("loaded but invalid: %s", err.msg);
    if (mocap_noise_save(&a, out, &err) != MOCAP_OK) fz_fail("save: %s", err.msg);
    if (mocap_noise_load(out, &b, &err) != MOCAP_OK) fz_fail("reload: %s", err.msg);
    if (memcmp(&a, &b, sizeof a)) fz_fail("parameters differ");
  } else if (!err.msg[0] || strchr(err.msg, '\n')) {
    fz_fail("an error without a one-line message");
  }
  return 0;
}
