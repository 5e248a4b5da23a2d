/* sim.h: the ground-truth simulator.
 *
 * A kinematic gait model drives the joints of a body file (lower body or full
 * body; joints are recognised by name, see docs/simulator.md), the pelvis
 * follows a smooth path, and the IMUs on the segments measure what they would:
 *   gyroscope      omega^S = 2 vec(q^{SL} (x) dq^{LS}/dt)          rad/s
 *   accelerometer  f^S = R^{SL} (d^2 p^L/dt^2 - g^L), g^L = [0,0,-9.81]  m/s^2
 *   magnetometer   m^S = R^{SL} m^L, a unit field direction
 * plus, for the MTW noise model, white noise, a constant gyroscope and
 * accelerometer bias per sensor, a per-sensor magnetic direction error and
 * soft-tissue wobble of the sensor on the bone. Every motion starts with a
 * standing still phase of `standing_s` seconds (>= 2).
 *
 * The random stream is libmocap's own (xoshiro256**), so a seed gives the same
 * numbers on every machine. */
#ifndef MOCAP_SIM_H
#define MOCAP_SIM_H

#include <stddef.h>
#include <stdint.h>
#include "mocap/export.h"
#include "mocap/status.h"
#include "mocap/body.h"
#include "mocap/recording.h"

MOCAP_BEGIN_DECLS

typedef enum mocap_sim_motion {
  MOCAP_SIM_WALK = 0,
  MOCAP_SIM_JOG,
  MOCAP_SIM_SQUAT,
  MOCAP_SIM_STATIC
} mocap_sim_motion;

typedef enum mocap_sim_noise { MOCAP_SIM_NOISE_NONE = 0, MOCAP_SIM_NOISE_MTW } mocap_sim_noise;

/* MTw-class noise, the defaults of the MTW model (docs/simulator.md). */
#define MOCAP_SIM_MTW_GYRO_DENSITY (0.01 * 0.017453292519943295) /* rad/s/sqrt(Hz) */
#define MOCAP_SIM_MTW_ACC_DENSITY (200e-6 * 9.81)                /* m/s^2/sqrt(Hz) */
#define MOCAP_SIM_MTW_GYRO_BIAS (0.2 * 0.017453292519943295)     /* rad/s, per axis scale */
#define MOCAP_SIM_MTW_ACC_BIAS 0.02                              /* m/s^2, per axis scale */
#define MOCAP_SIM_MTW_MAG_ERROR (5.0 * 0.017453292519943295)     /* rad */
#define MOCAP_SIM_MTW_MAG_DENSITY 0.005                          /* 1/sqrt(Hz), on the unit field */
#define MOCAP_SIM_MTW_WOBBLE_ANGLE (1.0 * 0.017453292519943295)  /* rad */
#define MOCAP_SIM_MTW_WOBBLE_POS 0.003                           /* m */
#define MOCAP_SIM_DEFAULT_STANDING_S 2.5

typedef struct mocap_sim_options {
  mocap_sim_motion motion;
  double duration_s;        /* total, including the standing phase */
  double imu_rate_hz;
  uint64_t seed;
  mocap_sim_noise noise;
  double standing_s;        /* standing still phase at the start, >= 2 */
  /* Noise parameters; the defaults are the MTW constants above and are used
   * only when noise == MOCAP_SIM_NOISE_MTW. */
  double gyro_density, acc_density, gyro_bias, acc_bias, mag_error, mag_density;
  double wobble_angle, wobble_pos;
} mocap_sim_options;

MOCAP_API mocap_sim_options mocap_sim_options_default(void);
MOCAP_API int mocap_sim_options_validate(const mocap_sim_options *opt, mocap_error *err);
/* "walk" -> MOCAP_SIM_WALK etc.; -1 if unknown. */
MOCAP_API int mocap_sim_motion_parse(const char *name);
MOCAP_API const char *mocap_sim_motion_name(mocap_sim_motion m);

typedef struct mocap_sim_result {
  size_t n_samples;
  size_t n_segments, n_sensors;
  double *time;             /* [n_samples], s since the first sample */
  double *seg_pos;          /* [sample][segment][3], truth, L frame */
  double *seg_quat;         /* [sample][segment][4], q^{LB} */
  double *sensor_pos;       /* [sample][sensor][3], incl. wobble */
  double *sensor_vel;       /* [sample][sensor][3] */
  double *sensor_quat;      /* [sample][sensor][4], q^{LS} */
  double *gyro_bias;        /* [sensor][3], rad/s, truth */
  double *acc_bias;         /* [sensor][3], m/s^2, truth */
  double mag_field[3];      /* unit field direction in L */
  mocap_recording *rec;     /* the simulated measurements, sensors in body order */
} mocap_sim_result;

/* Runs the simulator. The body is not modified. */
MOCAP_API int mocap_sim_run(const mocap_body *body, const mocap_sim_options *opt,
                            mocap_sim_result **out, mocap_error *err);

/* Writes the Motion-BIDS recording <dir>/<stem>_motion.tsv (+ sidecars) and
 * the truth: <dir>/truth_segments.tsv, truth_joint_angles.tsv,
 * truth_sensors.tsv and truth_bias.tsv. */
MOCAP_API int mocap_sim_write(const mocap_sim_result *res, const mocap_body *body,
                              const char *dir, const char *stem, mocap_error *err);

MOCAP_API void mocap_sim_destroy(mocap_sim_result **res);

MOCAP_END_DECLS

#endif
