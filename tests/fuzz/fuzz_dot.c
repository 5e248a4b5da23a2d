/* fuzz_dot.c: Xsens / Movella DOT CSV exports (fuzz_import_common.h). */
#include "fuzz_import_common.h"

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size) {
  fz_import(data, size, MOCAP_IMPORT_DOT, "csv");
  return 0;
}
