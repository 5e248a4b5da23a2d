/* detect.h: what a recording's raw samples say about its motion, before any
 * model is fitted: still phases (per sensor and for the whole body), stance
 * phases of the sensors on ground-contact segments, and stretches where a
 * sensor's output is stuck or saturated.
 *
 * The estimator uses these to decide which priors the data support
 * (docs/model.md, "Priors and when they are used"): zero velocity and zero
 * angular rate in a sensor's still phases and a foot sensor's stance phases,
 * the first-orientation inclination only when the recording starts still, and
 * less trust in the increments of a faulty stretch. Everything detected is
 * reported (summary.json, `mocap solve -v`).
 *
 * Still (per sensor): sample k is still when some window of still_window_s
 * containing it has, at every sample, a gyroscope norm of at most
 * still_gyro_max, a rate within still_gyro_dev of the window's mean rate
 * and a specific force within still_acc_dev of the window's mean. A still
 * phase is a run of still samples, less still_margin_s at each end that is
 * not an end of the recording (the motion around it starts and stops slowly:
 * too slowly to fail the test, fast enough to contradict a zero-rate prior),
 * of at least still_min_s. The body is still where every sensor is.
 *
 * Stance (sensors on ground-contact segments only): the same test with the
 * short window stance_window_s, the looser stance_gyro_max, and the specific
 * force's norm within stance_acc_dev of gravity (the recording's own |f| in
 * its still phases, or MOCAP_DETECT_GRAVITY without one); phases of at least
 * stance_min_s. A segment is ground-contact when the body has joints and, in
 * the neutral pose (every joint at zero), its origin lies within
 * MOCAP_DETECT_GROUND_BAND of the lowest segment origin and at least
 * MOCAP_DETECT_GROUND_MIN_DROP below the root's: the feet (and toes) of the
 * shipped models; a one-segment body has none.
 *
 * Faults (every sensor, accelerometer and gyroscope): "constant" when the
 * three axes repeat exactly for at least fault_min_s; "saturated" when an
 * axis sits at its extreme value over the recording for two or more
 * consecutive samples and that extreme is beyond MOCAP_DETECT_SAT_ACC (m/s^2)
 * or MOCAP_DETECT_SAT_GYR (rad/s): a clipped signal, which real data never
 * repeat exactly at their peak otherwise.
 *
 * Intervals are half-open sample ranges [begin, end) of the recording.
 * Ownership: mocap_detect_run allocates the result; mocap_detect_destroy frees
 * it and NULLs the pointer (NULL is a no-op). The recording and body are only
 * read during the call. */
#ifndef MOCAP_DETECT_H
#define MOCAP_DETECT_H

#include <stddef.h>
#include "mocap/body.h"
#include "mocap/export.h"
#include "mocap/recording.h"
#include "mocap/status.h"

MOCAP_BEGIN_DECLS

#define MOCAP_DETECT_DEFAULT_STILL_WINDOW_S 0.5
#define MOCAP_DETECT_DEFAULT_STILL_GYRO_MAX 0.1    /* rad/s (5.7 deg/s), bias included */
#define MOCAP_DETECT_DEFAULT_STILL_GYRO_DEV 0.05   /* rad/s from the window's mean: quiet standing sways 1-2 deg/s */
#define MOCAP_DETECT_DEFAULT_STILL_ACC_DEV 0.3     /* m/s^2 from the window's mean specific force */
#define MOCAP_DETECT_DEFAULT_STILL_MIN_S 0.5
#define MOCAP_DETECT_DEFAULT_STILL_MARGIN_S 0.25  /* s taken off each inner end of a still phase */
#define MOCAP_DETECT_DEFAULT_STANCE_WINDOW_S 0.1
#define MOCAP_DETECT_DEFAULT_STANCE_GYRO_MAX 0.6   /* rad/s: a flat foot rolls slowly */
#define MOCAP_DETECT_DEFAULT_STANCE_ACC_DEV 1.0    /* m/s^2 of |f| from gravity */
#define MOCAP_DETECT_DEFAULT_STANCE_MIN_S 0.1
#define MOCAP_DETECT_DEFAULT_FAULT_MIN_S 0.1
#define MOCAP_DETECT_GRAVITY 9.81                  /* m/s^2, when the recording has no still phase */
#define MOCAP_DETECT_GROUND_BAND 0.2               /* m */
#define MOCAP_DETECT_GROUND_MIN_DROP 0.5           /* m */
#define MOCAP_DETECT_SAT_ACC (2.0 * MOCAP_G0)      /* m/s^2: no IMU clips below 2 g */
#define MOCAP_DETECT_SAT_GYR 5.0                   /* rad/s: nor below ~300 deg/s */

typedef struct mocap_detect_options {
  double still_window_s, still_gyro_max, still_gyro_dev, still_acc_dev, still_min_s, still_margin_s;
  double stance_window_s, stance_gyro_max, stance_acc_dev, stance_min_s;
  double fault_min_s;
} mocap_detect_options;

MOCAP_API mocap_detect_options mocap_detect_options_default(void);
MOCAP_API int mocap_detect_options_validate(const mocap_detect_options *o, mocap_error *err);

/* A half-open range of samples. */
typedef struct mocap_interval {
  size_t begin, end;
} mocap_interval;

typedef enum mocap_fault_kind { MOCAP_FAULT_CONSTANT = 0, MOCAP_FAULT_SATURATED = 1 } mocap_fault_kind;
typedef enum mocap_fault_channel { MOCAP_FAULT_ACC = 0, MOCAP_FAULT_GYR = 1 } mocap_fault_channel;

typedef struct mocap_fault {
  mocap_interval range;
  mocap_fault_kind kind;
  mocap_fault_channel channel;
  double value;              /* saturated: the clipped value (SI); constant: the first axis' value */
} mocap_fault;

/* A list of intervals. */
typedef struct mocap_intervals {
  size_t n;
  mocap_interval *v;
} mocap_intervals;

typedef struct mocap_detection {
  size_t n_sensors, n_samples;
  double rate_hz;
  mocap_intervals *still;    /* [n_sensors] */
  mocap_intervals body_still;/* where every sensor is still */
  mocap_intervals *stance;   /* [n_sensors], empty for sensors not on a ground-contact segment */
  char *ground_contact;      /* [n_sensors]: 1 when the sensor's segment is ground-contact */
  double gravity;            /* m/s^2 used by the stance test */
  size_t *n_faults;          /* [n_sensors] */
  mocap_fault **faults;      /* [n_sensors][n_faults[s]] */
} mocap_detection;

/* Runs every detector on a recording whose sensors are in body order (body
 * may be NULL: no ground-contact segments). */
MOCAP_API int mocap_detect_run(const mocap_recording *rec, const mocap_body *body, const mocap_detect_options *opt,
                               mocap_detection **out, mocap_error *err);
MOCAP_API void mocap_detect_destroy(mocap_detection **d);

/* Whether sample k of sensor s lies in one of its still (stance) phases. */
MOCAP_API int mocap_detect_is_still(const mocap_detection *d, size_t s, size_t k);
MOCAP_API int mocap_detect_in(const mocap_intervals *iv, size_t k);
/* Total samples covered by a list. */
MOCAP_API size_t mocap_detect_covered(const mocap_intervals *iv);
MOCAP_API const char *mocap_fault_kind_name(mocap_fault_kind k);
MOCAP_API const char *mocap_fault_channel_name(mocap_fault_channel c);

MOCAP_END_DECLS

#endif
