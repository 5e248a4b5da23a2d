/* json.c: cJSON parsing that knows when it ran out of memory (io/json.h). */
#include "io/json.h"

#include "core/util.h"

cJSON *mocap__json_parse(const char *text, const char **end, int require_null_terminated, int *oom) {
  mocap__json_hooks();
  unsigned long before = mocap__alloc_failures();
  const char *e = NULL;
  cJSON *root = cJSON_ParseWithOpts(text, &e, require_null_terminated);
  *oom = !root && mocap__alloc_failures() != before;
  if (end) *end = e;
  return root;
}
