/* recording.h: IMU recordings in Motion-BIDS.
 *
 * A recording is three files sharing a stem (BIDS naming):
 *   <stem>_motion.tsv    tab separated, no header, one row per sample
 *   <stem>_channels.tsv  header; at least `name component type tracked_point units`,
 *                        one row per column of motion.tsv, in order
 *   <stem>_motion.json   at least "SamplingFrequency" (Hz)
 * It is named on the command line by its _motion.tsv path.
 *
 * Channel types read: ACCEL (units m/s^2 or g), GYRO (rad/s or deg/s), MAGN
 * (any unit; only the direction is used, so it is normalised per sample).
 * Components x, y, z. Channels of other types (LATENCY, ORNT, POS, ...) are
 * kept only by mocap_recording_load_channels. Data are in the sensor frame S.
 *
 * Memory layout: acc, gyr, mag are [sensor][sample][3], i.e. element
 * (s, k, axis) is at ((s * n_samples) + k) * 3 + axis. SI units after loading
 * (m/s^2, rad/s, unit vectors). */
#ifndef MOCAP_RECORDING_H
#define MOCAP_RECORDING_H

#include <stddef.h>
#include "mocap/export.h"
#include "mocap/status.h"
#include "mocap/body.h"

MOCAP_BEGIN_DECLS

/* Standard gravity, for channels in units of g. */
#define MOCAP_G0 9.80665

typedef struct mocap_recording {
  double rate_hz;          /* SamplingFrequency */
  size_t n_samples;
  size_t n_sensors;
  char **sensor_names;     /* tracked_point of each sensor */
  double *acc;             /* specific force, m/s^2 */
  double *gyr;             /* angular rate, rad/s */
  double *mag;             /* unit magnetic-field direction; NULL when absent */
  size_t n_ignored;        /* tracked points in the file but not in the body */
  char **ignored;          /* their names (reported by the caller, then ignored) */
  char *path;              /* the _motion.tsv path it was read from, or NULL */
} mocap_recording;

/* Allocates an empty recording of n_sensors x n_samples (zeros; mag only if
 * with_mag), names copied. */
MOCAP_API int mocap_recording_create(size_t n_sensors, size_t n_samples, double rate_hz,
                                     const char *const *sensor_names, int with_mag,
                                     mocap_recording **out);

/* Reads a recording. If body is non-NULL, sensors are returned in body order,
 * a body sensor missing from the file is an error and extra tracked points go
 * to `ignored`; with a NULL body every tracked point with ACCEL and GYRO
 * channels is returned in file order. Errors: "<file>[:<line>]: <what>". */
MOCAP_API int mocap_recording_load(const char *motion_tsv, const mocap_body *body,
                                   mocap_recording **out, mocap_error *err);

/* Writes <dir>/<stem>_motion.tsv, _channels.tsv and _motion.json, each
 * atomically. Accelerometer in m/s^2, gyroscope in rad/s, magnetometer (if
 * present) as a unit direction ("arbitrary" units). */
MOCAP_API int mocap_recording_write(const mocap_recording *rec, const char *dir,
                                    const char *stem, mocap_error *err);

MOCAP_API void mocap_recording_destroy(mocap_recording **rec);

/* Derives the sidecar paths from a _motion.tsv path: fills channels and json
 * (buffers of size cap). Fails if the name does not end in _motion.tsv. */
MOCAP_API int mocap_recording_sidecars(const char *motion_tsv, char *channels, char *json,
                                       size_t cap, mocap_error *err);

/* Element pointers (s, k) into the [sensor][sample][3] arrays. */
#define MOCAP_REC_ACC(rec, s, k) (&(rec)->acc[(((size_t)(s)) * (rec)->n_samples + (k)) * 3])
#define MOCAP_REC_GYR(rec, s, k) (&(rec)->gyr[(((size_t)(s)) * (rec)->n_samples + (k)) * 3])
#define MOCAP_REC_MAG(rec, s, k) (&(rec)->mag[(((size_t)(s)) * (rec)->n_samples + (k)) * 3])

/* Generic channel access, for reference systems (ORNT, POS, LATENCY). */
typedef struct mocap_channels {
  double rate_hz;
  size_t n_samples, n_channels;
  char **name, **component, **type, **tracked_point, **units;  /* n_channels each */
  double *data;            /* row-major n_samples x n_channels, as in the file */
} mocap_channels;

/* Reads any Motion-BIDS recording, all channels, no unit conversion. */
MOCAP_API int mocap_channels_load(const char *motion_tsv, mocap_channels **out, mocap_error *err);
MOCAP_API void mocap_channels_destroy(mocap_channels **ch);
/* Column index of (tracked_point, type, component), or -1. */
MOCAP_API int mocap_channels_find(const mocap_channels *ch, const char *tracked_point,
                                  const char *type, const char *component);

MOCAP_END_DECLS

#endif
