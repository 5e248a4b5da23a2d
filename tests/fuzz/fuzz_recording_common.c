/* fuzz_recording_common.c: see fuzz_recording_common.h. */
#include "fuzz_recording_common.h"

#include <stdio.h>
#include <string.h>

void fz_same_recordings(const mocap_recording *a, const mocap_recording *b) {
  if (a->n_sensors != b->n_sensors || a->n_samples != b->n_samples) fz_fail("sizes differ");
  if (memcmp(&a->rate_hz, &b->rate_hz, sizeof a->rate_hz)) fz_fail("rate %.17g became %.17g", a->rate_hz, b->rate_hz);
  if (!a->mag != !b->mag || !a->dq != !b->dq || !a->dv != !b->dv) fz_fail("optional channels differ");
  for (size_t s = 0; s < a->n_sensors; ++s)
    if (strcmp(a->sensor_names[s], b->sensor_names[s])) fz_fail("sensor %zu: name differs", s);
  size_t n = a->n_sensors * a->n_samples;
  if (!fz_same_doubles(a->acc, b->acc, 3 * n)) fz_fail("acc differs");
  if (!fz_same_doubles(a->gyr, b->gyr, 3 * n)) fz_fail("gyr differs");
  if (a->mag && !fz_same_doubles(a->mag, b->mag, 3 * n)) fz_fail("mag differs");
  if (a->dq && !fz_same_doubles(a->dq, b->dq, 4 * n)) fz_fail("dq differs");
  if (a->dv && !fz_same_doubles(a->dv, b->dv, 3 * n)) fz_fail("dv differs");
}

void fz_recording_round_trip(const char *channels, const char *json, const char *motion, const mocap_body *body) {
  fz_write(fz_path(0, "in_channels.tsv"), channels, strlen(channels));
  fz_write(fz_path(0, "in_motion.json"), json, strlen(json));
  fz_write(fz_path(0, "in_motion.tsv"), motion, strlen(motion));
  mocap_error err;
  mocap_error_clear(&err);
  mocap_recording *a = NULL, *b = NULL;
  mocap_channels *ch = NULL;
  int st = mocap_recording_load(fz_path(0, "in_motion.tsv"), body, &a, &err);
  if (st == MOCAP_OK) {
    if (mocap_recording_write(a, fz_dir(), "out", &err) != MOCAP_OK) fz_fail("write: %s", err.msg);
    if (mocap_recording_load(fz_path(1, "out_motion.tsv"), body, &b, &err) != MOCAP_OK) fz_fail("reload: %s", err.msg);
    fz_same_recordings(a, b);
  } else if (!err.msg[0] || strchr(err.msg, '\n')) {
    fz_fail("an error without a one-line message");
  }
  mocap_error_clear(&err);
  if (mocap_channels_load(fz_path(0, "in_motion.tsv"), &ch, &err) == MOCAP_OK) {
    if (a && ch->n_samples != a->n_samples) fz_fail("the channel reader sees %zu samples, the IMU reader %zu", ch->n_samples, a->n_samples);
  } else if (a) {
    fz_fail("the IMU reader loads what the channel reader refuses: %s", err.msg);
  }
  mocap_channels_destroy(&ch);
  mocap_recording_destroy(&a);
  mocap_recording_destroy(&b);
}
