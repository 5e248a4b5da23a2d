/* evaluate.h: scoring estimated joint angles against a reference (an optical
 * system or the simulator's truth), aligned as is done in the field
 * (docs/evaluate.md has the method with its equations).
 *
 * A series is the motion of a body's joints on its own time base: for each
 * joint with parent P and child C, the relative rotation R^{PC}(t) (q^{PC},
 * Hamilton [w,x,y,z]) and its angles (angles.h: Cardan Y-X-Z, degrees).
 * Series come from a segment-orientation table (segments.tsv, or only the
 * `<seg>.qw .qx .qy .qz` columns), a joint-angle table, a BVH file (segments
 * by a name map) or a Motion-BIDS recording with ORNT channels.
 *
 * Alignment (options.align):
 *  - MOCAP_EVAL_ALIGN_JOINT: per joint, constant rotations A (parent side)
 *    and B (child side) minimising sum_t |R_ref(t) - A R_est(t) B|_F^2,
 *    by alternating orthogonal Procrustes steps solved with Horn's
 *    quaternion eigenvector; then the angles of A R_est B are compared.
 *    When both series are joint-angle tables, the offset alignment is used.
 *  - MOCAP_EVAL_ALIGN_OFFSET: per joint and angle, the mean difference is
 *    subtracted.
 *  - MOCAP_EVAL_ALIGN_NONE: the angles are compared as they are.
 * Lag: the reference at time t is compared with the estimate at t + lag
 * (positive: the estimate is late), one lag for all joints, searched on the
 * grid k dt_ref, |k dt_ref| <= max_lag_s; the lag of least total squared
 * error wins. The estimate is interpolated (slerp for rotations, linear for
 * angles, the shorter way round) at the reference times. Only reference
 * rows where the estimate exists for every lag on the grid are used, so all
 * lags are scored on the same rows.
 *
 * Errors are estimate - reference after alignment, wrapped to [-180, 180).
 *
 * Ownership: series and results are allocated by their constructors and
 * freed by the _destroy functions (NULL is a no-op, the pointer is NULLed);
 * nothing keeps a pointer to the caller's tables, BVH or body. */
#ifndef MOCAP_EVALUATE_H
#define MOCAP_EVALUATE_H

#include <stddef.h>

#include "mocap/body.h"
#include "mocap/bvh.h"
#include "mocap/export.h"
#include "mocap/recording.h"
#include "mocap/status.h"
#include "mocap/table.h"

MOCAP_BEGIN_DECLS

typedef enum mocap_eval_align {
  MOCAP_EVAL_ALIGN_JOINT = 0,
  MOCAP_EVAL_ALIGN_NONE = 1,
  MOCAP_EVAL_ALIGN_OFFSET = 2
} mocap_eval_align;

/* Default lag search half-width, s. */
#define MOCAP_EVAL_DEFAULT_MAX_LAG_S 0.05
/* Default limit of alternating Procrustes iterations per joint and lag. */
#define MOCAP_EVAL_DEFAULT_ALIGN_ITERATIONS 500
/* The alternation stops when neither A nor B moves by more than this, rad. */
#define MOCAP_EVAL_DEFAULT_ALIGN_TOL 1e-13
/* Fewest common rows an evaluation needs. */
#define MOCAP_EVAL_MIN_ROWS 3
/* Two times closer than this (s) are the same instant. */
#define MOCAP_EVAL_TIME_TOL 1e-9

typedef struct mocap_eval_options {
  mocap_eval_align align;
  double max_lag_s;     /* >= 0; 0 disables the lag search */
  double t_from, t_to;  /* reference time window, s (-INFINITY / INFINITY: all) */
  int align_iterations; /* >= 1 */
  double align_tol;     /* > 0, rad */
} mocap_eval_options;

MOCAP_API mocap_eval_options mocap_eval_options_default(void);
/* Says in err what is wrong (naming the field); MOCAP_OK or MOCAP_E_INVALID. */
MOCAP_API int mocap_eval_options_validate(const mocap_eval_options *o, mocap_error *err);

typedef struct mocap_eval_series {
  size_t n_rows, n_joints; /* n_joints = the body's, in body order */
  double *time;            /* [n_rows] s, increasing */
  double *rot;             /* [row][joint][4] q^{PC} (NaN where unknown) */
  double *angles;          /* [row][joint][3] deg */
  int from_angles;         /* 1 if built from a joint-angle table */
  unsigned char *present;  /* [joint] 1 if the source has the joint */
  char **missing;          /* [joint] for an absent joint: what is missing */
  char *source;            /* the file name, for messages */
} mocap_eval_series;

/* From a segment table: `time` and `<seg>.qw .qx .qy .qz` (positions, if
 * any, are ignored). A joint is present when both its segments are. */
MOCAP_API int mocap_eval_series_from_segments(const mocap_body *body, const mocap_table *t, const char *name,
                                              mocap_eval_series **out, mocap_error *err);
/* From a joint-angle table: `time`, `<joint>.flexion .abduction .rotation`. */
MOCAP_API int mocap_eval_series_from_angles(const mocap_body *body, const mocap_table *t, const char *name,
                                            mocap_eval_series **out, mocap_error *err);
/* From a BVH: time = frame index x frame time; segment s is the BVH joint
 * map_bvh[i] where map_segment[i] names s (n_map pairs); a segment the map
 * does not name is looked for under its own name, then under the built-in
 * MVN name (mocap_eval_mvn_map). Orientations are taken to libmocap axes
 * with mocap_bvh_to_local. */
MOCAP_API int mocap_eval_series_from_bvh(const mocap_body *body, const mocap_bvh *bvh, const char *const *map_bvh,
                                         const char *const *map_segment, size_t n_map, mocap_eval_series **out,
                                         mocap_error *err);
/* From a Motion-BIDS recording: ORNT channels (components quat_w quat_x
 * quat_y quat_z, or w x y z) with tracked_point = segment name; time from a
 * LATENCY channel named `time` if there is one, else sample / rate. */
MOCAP_API int mocap_eval_series_from_channels(const mocap_body *body, const mocap_channels *ch, const char *name,
                                              mocap_eval_series **out, mocap_error *err);
MOCAP_API void mocap_eval_series_destroy(mocap_eval_series **s);

/* The MVN Studio joint names of the lower_body segments: i = 0..n-1 pairs
 * (bvh name, segment name); returns n. */
MOCAP_API size_t mocap_eval_mvn_map(const char *const **bvh_names, const char *const **segment_names);

/* Fits A, B (quaternions) minimising sum_k |R(q_ref[k]) - R(A) R(q_est[k]) R(B)|_F^2
 * over n rows (rows with a NaN are skipped), starting from the identity.
 * Returns the iterations used (>= 1) or a negative status. */
MOCAP_API int mocap_eval_fit_alignment(size_t n, const double *q_est, const double *q_ref, int max_iterations,
                                       double tol, double A[4], double B[4]);

typedef struct mocap_eval_result {
  mocap_eval_align align; /* the alignment used (JOINT may become OFFSET) */
  size_t n_joints;        /* joints evaluated */
  int *joint;             /* [n_joints] body joint indices */
  char **joint_name;      /* [n_joints] */
  /* Per joint j and angle a (flexion, abduction, rotation) at [3 j + a]: */
  double *rmse_deg, *max_abs_deg, *correlation, *mean_deg; /* mean: after alignment */
  double *offset_deg;                                      /* OFFSET alignment: the subtracted mean; else 0 */
  size_t *n;                                               /* rows compared (finite in both) */
  double *A, *B;                                           /* [n_joints][4] the JOINT alignment; identity otherwise */
  double lag_s;                                            /* the lag chosen */
  size_t n_lags;
  double *lags, *lag_rmse_deg;                     /* [n_lags] the grid and its total RMSE */
  double total_rmse_deg;                           /* over all joints and angles at lag_s */
  size_t n_rows;                                   /* reference rows used */
  mocap_table *estimate_angles, *reference_angles; /* joint-angle layout, reference times */
} mocap_eval_result;

/* Evaluates est against ref over the joints (body joint indices; NULL, 0 for
 * all body joints). Errors name the source: a joint whose segment is absent
 * ("ref.tsv: no orientation of segment 'r_foot' (joint r_ankle)"), time
 * ranges that do not overlap, fewer than MOCAP_EVAL_MIN_ROWS common rows. */
MOCAP_API int mocap_eval_run(const mocap_body *body, const mocap_eval_series *est, const mocap_eval_series *ref,
                             const int *joints, size_t n_joints, const mocap_eval_options *opt, mocap_eval_result **out,
                             mocap_error *err);

/* Writes `joint angle rmse_deg max_abs_deg correlation lag_s n mean_deg
 * offset_deg`, one row per joint and angle, atomically. */
MOCAP_API int mocap_eval_write(const mocap_eval_result *res, const char *path, mocap_error *err);
/* Writes `joint qw qx qy qz (A) qw qx qy qz (B)` per joint, atomically. */
MOCAP_API int mocap_eval_write_alignment(const mocap_eval_result *res, const char *path, mocap_error *err);

MOCAP_API void mocap_eval_result_destroy(mocap_eval_result **res);

/* ---- Inclination of one sensor (docs/evaluate.md, "Inclination") -------------
 * The heading-free orientation error of a single IMU, as the BROAD benchmark
 * defines it (Laidig et al. 2021): at each reference sample, the angle
 * between the reference's and the estimate's "up" direction seen in the
 * sensor frame, u = R^{SL} e_z (the third row of R^{LS}, L z up). Neither the
 * heading of L nor a constant rotation about the vertical changes it, so the
 * estimate's own heading gauge needs no alignment.
 *
 * A track is one sensor's orientation q^{LS} on its own time base, with an
 * optional mask (the reference's movement phase). The estimate is
 * interpolated at the reference times (slerp between its two neighbouring
 * rows); reference rows outside the estimate's time range, without a
 * reference orientation (NaN: "n/a" in Motion-BIDS) or with mask 0 are not
 * scored. */

/* The default mask channel of a Motion-BIDS reference (BROAD's). */
#define MOCAP_EVAL_INCLINATION_MASK "movement"

typedef struct mocap_eval_track {
  size_t n;             /* rows */
  double *time;         /* [n] s, increasing */
  double *quat;         /* [n][4] q^{LS}, Hamilton [w,x,y,z]; NaN where unknown */
  unsigned char *mask;  /* [n] 1: score this row; NULL: every row */
  char *name;           /* sensor or tracked point, for messages */
  char *source;         /* the file it came from, for messages */
} mocap_eval_track;

/* An empty track of n rows (times 0, quaternions NaN), with a mask of ones if
 * with_mask; name and source are copied (either may be NULL). */
MOCAP_API int mocap_eval_track_create(size_t n, int with_mask, const char *name, const char *source,
                                      mocap_eval_track **out);
/* From a pose table (sensors.tsv, segments.tsv, truth_sensors.tsv): `time`
 * and `<name>.qw .qx .qy .qz`. name NULL: the table must hold exactly one
 * such set, which is taken. */
MOCAP_API int mocap_eval_track_from_table(const mocap_table *t, const char *name, const char *source,
                                          mocap_eval_track **out, mocap_error *err);
/* From a Motion-BIDS recording: the ORNT channels (components quat_w ..
 * quat_z, or w .. z) of tracked point `name` (NULL: the only tracked point
 * with ORNT channels); time from a LATENCY channel named `time`, else sample
 * / rate; the mask from the channel named mask_channel (NULL: no mask; a
 * name the recording lacks is an error), 1 where the value is 1, 0 where it
 * is 0 or n/a. */
MOCAP_API int mocap_eval_track_from_channels(const mocap_channels *ch, const char *name, const char *mask_channel,
                                             const char *source, mocap_eval_track **out, mocap_error *err);
MOCAP_API void mocap_eval_track_destroy(mocap_eval_track **t);

/* The inclination error between two orientations q^{LS}, rad in [0, pi]. */
MOCAP_API double mocap_eval_inclination_angle(const double q_ref[4], const double q_est[4]);

/* The lag search of the inclination (as the joint-angle evaluation's): the
 * reference at time t is compared with the estimate at t + lag, one lag for
 * the whole track, on the grid k dt_ref, |k dt_ref| <= max_lag_s, refined
 * between grid points by a parabola through the three best; the lag of least
 * squared error wins, every lag scored on the same rows. max_lag_s = 0 (the
 * default) is BROAD's definition: no lag. */
typedef struct mocap_eval_inclination_options {
  double max_lag_s; /* >= 0 */
} mocap_eval_inclination_options;

MOCAP_API mocap_eval_inclination_options mocap_eval_inclination_options_default(void);
MOCAP_API int mocap_eval_inclination_options_validate(const mocap_eval_inclination_options *o, mocap_error *err);

typedef struct mocap_eval_inclination {
  size_t n_rows;          /* the reference's rows */
  double *time;           /* [n_rows] reference times, s */
  double *error_deg;      /* [n_rows] inclination error at the lag chosen, deg; NaN where unknown */
  unsigned char *used;    /* [n_rows] 1 where scored */
  size_t n_used;          /* rows scored */
  size_t n_masked;        /* rows left out by the mask */
  size_t n_no_reference;  /* rows in the mask without a reference orientation */
  size_t n_no_estimate;   /* rows in the mask with a reference but no estimate (at some lag) */
  double lag_s;           /* the lag chosen (0 without a search) */
  double rmse_deg, mean_deg, max_deg; /* over the rows scored, at lag_s */
  double rmse_lag0_deg;   /* the RMSE at lag 0 over the same rows */
} mocap_eval_inclination;

/* Scores est against ref (masked by ref->mask); opt NULL: the defaults.
 * Errors: times not finite or not increasing (naming the row), fewer than
 * MOCAP_EVAL_MIN_ROWS rows scored ("no overlap"). */
MOCAP_API int mocap_eval_inclination_run(const mocap_eval_track *est, const mocap_eval_track *ref,
                                         const mocap_eval_inclination_options *opt, mocap_eval_inclination **out,
                                         mocap_error *err);
/* Writes `time used error_deg`, one row per reference row (error n/a where
 * unknown), atomically. */
MOCAP_API int mocap_eval_inclination_write(const mocap_eval_inclination *r, const char *path, mocap_error *err);
MOCAP_API void mocap_eval_inclination_destroy(mocap_eval_inclination **r);

MOCAP_END_DECLS

#endif
