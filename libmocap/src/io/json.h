/* json.h (internal): cJSON parsing through the library's allocator, telling
 * a syntax error from an allocation that failed. */
#ifndef MOCAP__JSON_H
#define MOCAP__JSON_H

#include <cjson/cJSON.h>

/* cJSON_ParseWithOpts on the library's allocator. On failure returns NULL
 * and sets *oom to 1 when an allocation failed during the parse (so the
 * error is "out of memory", not the syntax at *end), else to 0. */
cJSON *mocap__json_parse(const char *text, const char **end, int require_null_terminated, int *oom);

#endif
