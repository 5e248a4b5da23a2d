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
 * Components x, y, z. Optional device strapdown increments (docs/formats.md,
 * "Strapdown increments"): DELTAQ (components w, x, y, z; units n/a; a unit
 * quaternion q^{S_{k-1} S_k}) and DELTAV (x, y, z; m/s; the specific-force
 * velocity increment in S_{k-1}), both over the sample period ending at sample
 * k (row k; row 0 is the period before the recording and is not used by the
 * pre-integration). Channels of other types (LATENCY, ORNT, POS, ...) are
 * kept only by mocap_recording_load_channels. Data are in the sensor frame S.
 *
 * Memory layout: acc, gyr, mag are [sensor][sample][3], i.e. element
 * (s, k, axis) is at ((s * n_samples) + k) * 3 + axis. SI units after loading
 * (m/s^2, rad/s, unit vectors). dq is [sensor][sample][4], dv
 * [sensor][sample][3], both NULL unless every returned sensor has a complete
 * DELTAQ and DELTAV set. */
#ifndef MOCAP_RECORDING_H
#define MOCAP_RECORDING_H

#include <stddef.h>
#include "mocap/export.h"
#include "mocap/status.h"
#include "mocap/body.h"

MOCAP_BEGIN_DECLS

/* Standard gravity, for channels in units of g. */
#define MOCAP_G0 9.80665
/* How far from 1 the norm of a DELTAQ sample may be (as the importer's). */
#define MOCAP_RECORDING_DQ_UNIT_TOL 1e-3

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
  double *dq;              /* device orientation increments [w,x,y,z] over the period
                              ending at each sample; NULL when absent */
  double *dv;              /* device velocity increments, m/s, in S at the period's start; NULL when absent */
} mocap_recording;

/* Allocates an empty recording of n_sensors x n_samples (zeros; mag only if
 * with_mag), names copied. */
MOCAP_API int mocap_recording_create(size_t n_sensors, size_t n_samples, double rate_hz,
                                     const char *const *sensor_names, int with_mag,
                                     mocap_recording **out);

/* Allocates rec->dq (identity quaternions) and rec->dv (zeros) if they are
 * NULL. MOCAP_OK or MOCAP_E_NOMEM / MOCAP_E_INVALID (NULL rec). */
MOCAP_API int mocap_recording_add_deltas(mocap_recording *rec);

/* Reads a recording. If body is non-NULL, sensors are returned in body order,
 * a body sensor missing from the file is an error and extra tracked points go
 * to `ignored`; with a NULL body every tracked point with ACCEL and GYRO
 * channels is returned in file order. Errors: "<file>[:<line>]: <what>".
 * Increments: a DELTAQ set without DELTAV (or the reverse), an incomplete
 * set, or a DELTAQ sample whose norm is off 1 by more than
 * MOCAP_RECORDING_DQ_UNIT_TOL are errors; dq is renormalised. */
MOCAP_API int mocap_recording_load(const char *motion_tsv, const mocap_body *body,
                                   mocap_recording **out, mocap_error *err);

/* Writes <dir>/<stem>_motion.tsv, _channels.tsv and _motion.json, each
 * atomically. Accelerometer in m/s^2, gyroscope in rad/s, magnetometer (if
 * present) as a unit direction ("arbitrary" units), then DELTAQ and DELTAV
 * per sensor when rec->dq and rec->dv are both set. */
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
#define MOCAP_REC_DQ(rec, s, k) (&(rec)->dq[(((size_t)(s)) * (rec)->n_samples + (k)) * 4])
#define MOCAP_REC_DV(rec, s, k) (&(rec)->dv[(((size_t)(s)) * (rec)->n_samples + (k)) * 3])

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

/* mocap_recording_load and mocap_channels_load in one reading of the files
 * (each is opened and read once, so motion.tsv may be a FIFO or /dev/stdin).
 * *channels (when channels is non-NULL) is filled whenever the files read,
 * even when the IMU recording then fails (a body sensor missing, say): the
 * status and err are the recording's. */
MOCAP_API int mocap_recording_load_with_channels(const char *motion_tsv, const mocap_body *body,
                                                 mocap_recording **out, mocap_channels **channels,
                                                 mocap_error *err);

MOCAP_END_DECLS

#endif
