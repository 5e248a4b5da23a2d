/* fuzz_mtmanager.c: Xsens MT Manager text exports (fuzz_import_common.h). */
#include "fuzz_import_common.h"

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size) {
  fz_import(data, size, MOCAP_IMPORT_MTMANAGER, "txt");
  return 0;
}
