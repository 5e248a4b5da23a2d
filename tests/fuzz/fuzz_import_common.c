/* fuzz_import_common.c: see fuzz_import_common.h. */
#include "fuzz_import_common.h"

#include <stdio.h>
#include <string.h>

#include "fuzz_recording_common.h"
#include "fuzz_util.h"
#include "../two_body.h"

static const char *const TWO_BODY = TU_TWO_BODY_JSON;

static mocap_body *g_body;
static mocap_import_mapping *g_map;

void fz_import(const uint8_t *data, size_t size, mocap_import_format format, const char *ext) {
  mocap_error err;
  mocap_error_clear(&err);
  if (!g_body) {
    const char *map = fz_path(0, "map.tsv");
    fz_write(map, "AAAA\tpelvis_imu\nBBBB\tfemur_r\n", strlen("AAAA\tpelvis_imu\nBBBB\tfemur_r\n"));
    if (mocap_body_parse(TWO_BODY, "two.json", &g_body, &err) != MOCAP_OK ||
        mocap_import_mapping_load(map, &g_map, &err) != MOCAP_OK)
      fz_fail("setup: %s", err.msg);
  }
  char *parts[2];
  size_t n = fz_split(data, size, parts, 2);
  char name[2][64];
  const char *paths[2];
  for (size_t i = 0; i < n; ++i) {
    snprintf(name[i], sizeof name[i], "trial_%s.%s", i ? "BBBB" : "AAAA", ext);
    paths[i] = fz_path((int)i + 2, name[i]);
    fz_write(paths[i], parts[i], strlen(parts[i]));
  }
  mocap_import_options opt = mocap_import_options_default();
  opt.format = format;
  opt.allow_missing = 1;
  mocap_import_file *f = NULL;
  if (mocap_import_file_read(paths[0], &opt, &f, &err) == MOCAP_OK) {
    if (f->n_samples < f->n_rows - f->n_duplicates) fz_fail("fewer samples than kept rows");
  } else if (!err.msg[0] || strchr(err.msg, '\n')) {
    fz_fail("an error without a one-line message");
  }
  mocap_import_file_destroy(&f);
  mocap_import_result *res = NULL;
  mocap_error_clear(&err);
  if (mocap_import_run(paths, NULL, n, g_map, g_body, &opt, &res, &err) == MOCAP_OK) {
    if (mocap_recording_write(res->rec, fz_dir(), "imp", &err) != MOCAP_OK) fz_fail("write: %s", err.msg);
    /* Read back without the body: with --allow-missing a body sensor may be
     * absent. The sensors come back in file order, which is body order. */
    mocap_recording *back = NULL;
    if (mocap_recording_load(fz_path(1, "imp_motion.tsv"), NULL, &back, &err) != MOCAP_OK)
      fz_fail("the imported recording does not read back: %s", err.msg);
    fz_same_recordings(res->rec, back);
    mocap_recording_destroy(&back);
    if (res->device_quat &&
        mocap_import_write_device_orientation(res, g_body, fz_path(1, "ori.tsv"), &err) != MOCAP_OK &&
        !strstr(err.msg, "both on segment"))
      fz_fail("device orientation: %s", err.msg);
  } else if (!err.msg[0] || strchr(err.msg, '\n')) {
    fz_fail("an error without a one-line message");
  }
  mocap_import_result_destroy(&res);
  fz_free_parts(parts, n);
}
