/* fuzz_bvh.c: the BVH reader (mocap_bvh_parse). A file that parses has
 * joints that look up to themselves, and every frame's pose can be computed. */
#include <stdlib.h>
#include <string.h>

#include <mocap/mocap.h>

#include "fuzz_util.h"

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size) {
  char *text = fz_string(data, size);
  mocap_bvh *b = NULL;
  mocap_error err;
  mocap_error_clear(&err);
  if (mocap_bvh_parse(text, "fuzz.bvh", &b, &err) == MOCAP_OK) {
    for (size_t j = 0; j < b->n_joints; ++j)
      if (mocap_bvh_find_joint(b, b->joints[j].name) != (int)j) fz_fail("joint %zu: find gives another joint", j);
    double *q = malloc((4 * b->n_joints + 1) * sizeof *q), *p = malloc((3 * b->n_joints + 1) * sizeof *p);
    if (!q || !p) abort();
    for (size_t k = 0; k < b->n_frames && k < 64; ++k)
      if (mocap_bvh_frame_pose(b, k, q, p) != MOCAP_OK) fz_fail("frame %zu: no pose", k);
    free(q);
    free(p);
  } else if (!err.msg[0] || strchr(err.msg, '\n')) {
    fz_fail("an error without a one-line message");
  }
  mocap_bvh_destroy(&b);
  free(text);
  return 0;
}
