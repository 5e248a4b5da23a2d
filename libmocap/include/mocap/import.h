/* import.h: vendor IMU exports into a Motion-BIDS recording.
 *
 * Reads Xsens MT Manager text exports (one file per sensor, `//` header lines)
 * and Xsens DOT / Movella DOT CSV exports, maps each file's device ID to a
 * sensor of a body file (a TSV / `ID=name` mapping or OpenSense's
 * IMUMappings.xml), aligns the sensors by packet counter and builds a
 * mocap_recording that mocap_recording_write stores. docs/import.md has the
 * formats, the mapping files and the alignment rules.
 *
 * Units after reading: accelerometer (specific force in the sensor frame S)
 * m/s^2, gyroscope (angular rate of S in S) rad/s (DOT's deg/s converted),
 * magnetometer a unit direction in S, device orientation q^{WS} (sensor to the
 * device's own world frame), Hamilton [w,x,y,z].
 *
 * Alignment: packet counters are unwrapped (16-bit, 65535 -> 0), a repeated
 * packet is dropped, a run of at most max_gap missing packets is filled by
 * linear interpolation, a longer one is an error; the sensors are then cut to
 * the span of counters they all cover. Everything dropped, filled or cut is
 * counted in the result so the caller can report it.
 *
 * Ownership: the caller owns every input; results are freed with their
 * _destroy functions (which accept NULL and a NULL pointer). The library never
 * prints. */
#ifndef MOCAP_IMPORT_H
#define MOCAP_IMPORT_H

#include <stddef.h>
#include "mocap/export.h"
#include "mocap/status.h"
#include "mocap/body.h"
#include "mocap/recording.h"

MOCAP_BEGIN_DECLS

typedef enum mocap_import_format {
  MOCAP_IMPORT_AUTO = 0,      /* decided per file from its header lines, then its extension */
  MOCAP_IMPORT_MTMANAGER = 1, /* MT Manager text export, gyroscope in rad/s */
  MOCAP_IMPORT_DOT = 2        /* Xsens DOT / Movella DOT CSV export, gyroscope in deg/s */
} mocap_import_format;

/* Longest run of missing packets that is filled by interpolation (samples). */
#define MOCAP_IMPORT_DEFAULT_MAX_GAP 10
/* Packet counters are 16-bit: they wrap from 65535 to 0. */
#define MOCAP_IMPORT_COUNTER_MODULUS 65536
/* Two files' sampling rates agree when they differ by less than this fraction
 * (and a --rate given by the caller must agree with the files' too). */
#define MOCAP_IMPORT_RATE_RTOL 1e-3
/* The highest plausible sampling rate, Hz (a rate option or header above it
 * is an error); and packet counters must be below 2^62. */
#define MOCAP_IMPORT_MAX_RATE_HZ 100000.0
/* Most entries a mapping file may have (and it is at most 16 MiB). */
#define MOCAP_IMPORT_MAX_MAPPING 1000000

typedef struct mocap_import_options {
  mocap_import_format format; /* default MOCAP_IMPORT_AUTO */
  size_t max_gap;             /* default MOCAP_IMPORT_DEFAULT_MAX_GAP; 0 makes any gap an error */
  double rate_hz;             /* 0 (default): from the files' headers or SampleTimeFine; else
                                 it must agree with the rate every file states */
  int allow_missing;          /* a mapped body sensor without a file is left out (default 0: error) */
} mocap_import_options;

MOCAP_API mocap_import_options mocap_import_options_default(void);
/* MOCAP_OK, or MOCAP_E_INVALID with the offending field named in err. */
MOCAP_API int mocap_import_options_validate(const mocap_import_options *opt, mocap_error *err);

/* "auto", "mtmanager", "dot" -> the format, or -1. */
MOCAP_API int mocap_import_format_parse(const char *s);
MOCAP_API const char *mocap_import_format_name(mocap_import_format f);

/* ------------------------------------------------------------ one file */

/* One vendor file after reading: a dense series of n_samples consecutive
 * packets (duplicates dropped, short gaps filled), arrays [sample][3] or
 * [sample][4]. */
typedef struct mocap_import_file {
  char *path;
  char *device_id;            /* `// DeviceId:` / `DeviceTag:` header, else the file name's `_<ID>` suffix */
  mocap_import_format format; /* the format it was read as (never AUTO) */
  double rate_hz;             /* from the header or SampleTimeFine; 0 when the file does not say */
  size_t n_rows;              /* data rows in the file */
  size_t n_samples;           /* samples after dropping duplicates and filling gaps */
  long long first_counter;    /* packet counter of sample 0 (the file's first row, as written) */
  int counter_16bit;          /* 1: every counter < 65536, unwrapped modulo 65536 */
  size_t n_duplicates;        /* rows dropped: a packet counter already seen */
  size_t n_gaps, n_filled;    /* runs of missing packets filled, and packets filled */
  size_t longest_gap;         /* packets in the longest filled run */
  double *acc, *gyr;          /* [n][3] m/s^2, rad/s; NULL when derived later from dv, dq */
  double *mag;                /* [n][3] unit direction, or NULL (no Mag_* columns) */
  double *quat;               /* [n][4] q^{WS}, or NULL (no Quat_* columns) */
  double *dq, *dv;            /* [n][4] unit, [n][3] m/s: strapdown increments, or NULL */
} mocap_import_file;

/* Reads the device ID only (header lines and file name), without parsing
 * the data; free *id with mocap_free (mocap/alloc.h). */
MOCAP_API int mocap_import_file_id(const char *path, mocap_import_format format, char **id,
                                   mocap_error *err);

/* Reads one file. Errors name the file and line: a missing column
 * ("f.txt:6: column 'Gyr_Z' is missing"), a bad number, a header without data,
 * a gap longer than opt->max_gap, a counter that goes back. */
MOCAP_API int mocap_import_file_read(const char *path, const mocap_import_options *opt,
                                     mocap_import_file **out, mocap_error *err);
MOCAP_API void mocap_import_file_destroy(mocap_import_file **f);

/* ------------------------------------------------------------ mapping */

/* Device ID -> sensor name, as written in the mapping file. */
typedef struct mocap_import_mapping {
  char *path;
  size_t n;
  char **device_id;  /* IDs compare case-insensitively; a leading '_' (OpenSense) is dropped */
  char **sensor;     /* a body sensor name or an OpenSim name (see mocap_import_body_sensor) */
  long *line;        /* line of each entry in the file, for messages */
} mocap_import_mapping;

/* Reads a mapping: IMUMappings.xml (content starts with '<') or a text file
 * of `ID<TAB>sensor` / `ID sensor` / `ID=sensor` lines, '#' comments, an
 * optional header line `device_id sensor`. A repeated ID is an error. */
MOCAP_API int mocap_import_mapping_load(const char *path, mocap_import_mapping **out,
                                        mocap_error *err);
MOCAP_API void mocap_import_mapping_destroy(mocap_import_mapping **m);

/* The bundled lower-body sensor an OpenSim name stands for (pelvis, femur_r,
 * tibia_r, calcn_r, femur_l, tibia_l, calcn_l, each with or without `_imu`),
 * or NULL. */
MOCAP_API const char *mocap_import_opensim_sensor(const char *opensim_name);
/* The body sensor index a mapping name means: the body sensor of that exact
 * name, else the body sensor of its OpenSim translation; -1 if neither. */
MOCAP_API int mocap_import_body_sensor(const mocap_body *body, const char *name);

/* ------------------------------------------------------------ import */

/* What happened to one imported sensor. */
typedef struct mocap_import_report {
  char *path, *device_id, *sensor;  /* file, device ID, body sensor name */
  size_t n_rows, n_duplicates, n_gaps, n_filled, longest_gap;
  size_t cut_start, cut_end;        /* samples cut to reach the common span */
  int has_quat, has_mag, has_deltas;
} mocap_import_report;

typedef struct mocap_import_result {
  mocap_recording *rec;           /* imported sensors in body order */
  double *device_quat;            /* [sensor][sample][4] q^{WS} like rec, or NULL unless every file has Quat_* */
  size_t n_reports;               /* == rec->n_sensors, same order */
  mocap_import_report *reports;
  long long first_counter;        /* packet counter of sample 0 (of the first sensor, as written) */
  size_t n_skipped;               /* files skipped: ID not in the mapping, or mapped to no body sensor */
  char **skipped;                 /* "<path> (<why>)" */
  size_t n_missing;               /* body sensors left out with allow_missing */
  char **missing;
  int has_deltas;                 /* every sensor had dq/dv: rec->dq, rec->dv set (DELTAQ/DELTAV) */
  int gyr_from_dq;                /* acc/gyr were derived from dv/dq (files without Acc_/Gyr_) */
} mocap_import_result;

/* Imports n_paths files. A file whose ID is not in the mapping is an error,
 * unless skip_unmapped (may be NULL) is non-zero for it (files found by
 * scanning a folder), when it is skipped and listed. Every body sensor must
 * come from exactly one file (two files for one sensor is an error; a body
 * sensor without a file is an error unless opt->allow_missing). */
MOCAP_API int mocap_import_run(const char *const *paths, const unsigned char *skip_unmapped,
                               size_t n_paths, const mocap_import_mapping *map,
                               const mocap_body *body, const mocap_import_options *opt,
                               mocap_import_result **out, mocap_error *err);

/* Writes the device orientations as a table (atomically): `time` (s from
 * sample 0) then `<segment>.qw .qx .qy .qz` per imported sensor, the segment
 * being the body segment the sensor is on; the values are q^{WS} as the device
 * reports it (no sensor-to-segment rotation applied). Errors if a file had no
 * Quat_* columns. */
MOCAP_API int mocap_import_write_device_orientation(const mocap_import_result *res,
                                                    const mocap_body *body, const char *path,
                                                    mocap_error *err);

MOCAP_API void mocap_import_result_destroy(mocap_import_result **res);

MOCAP_END_DECLS

#endif
