/* cmd_import.c: `mocap import`, vendor IMU exports (Xsens MT Manager, Xsens /
 * Movella DOT) into a Motion-BIDS recording that `mocap solve` reads, with the
 * libmocap import module doing the work; this file parses the command line,
 * expands folders and prints the report. */
#define _GNU_SOURCE
#include <dirent.h>
#include <getopt.h>
#include <stdlib.h>
#include <string.h>
#include <strings.h>
#include <sys/stat.h>

#include "app.h"

#define DEFAULT_STEM "sub-01_task-trial_tracksys-imu"

static void help(void) {
  printf(
      "usage: mocap import --body FILE --mapping FILE --out DIR [options] FILES|DIRS...\n"
      "       mocap import --format sto --out TABLE.tsv [--axes z-up|y-up] X_orientations.sto\n\n"
      "Reads vendor IMU exports, aligns the sensors by packet counter and writes a\n"
      "Motion-BIDS recording. A folder argument stands for its *.txt and *.csv files;\n"
      "files found that way whose ID is not in the mapping are skipped (a file named\n"
      "on the command line must be in the mapping).\n\n"
      "  --body FILE        body file, or a bundled model name (lower_body, full_body)\n"
      "  --mapping FILE     device ID -> body sensor: 'ID<TAB>sensor' / 'ID=sensor'\n"
      "                     lines, or OpenSense's IMUMappings.xml\n"
      "  --format F         mtmanager | dot | auto (default auto: per file, from its header),\n"
      "                     or sto: an OpenSense orientations file into a pose table\n"
      "                     (time, <segment>.qw .qx .qy .qz) for `mocap evaluate --reference`\n"
      "  --axes A           sto: the file's world frame, z-up (default) or y-up (docs/opensim.md)\n"
      "  --out DIR          output folder (created)\n"
      "  --stem NAME        BIDS stem (default " DEFAULT_STEM ")\n"
      "  --device-orientation FILE\n"
      "                     also write the devices' own orientations q^{WS} as a table\n"
      "                     (time, <segment>.qw .qx .qy .qz)\n"
      "  --max-gap N        longest run of missing packets filled by interpolation\n"
      "                     (default %d; a longer gap is an error)\n"
      "  --rate HZ          sampling rate, when the files do not state it\n"
      "  --allow-missing    leave out body sensors without a file (default: error)\n"
      "  -q, -v             quiet, verbose\n\n"
      "Writes DIR/<stem>_motion.tsv, _channels.tsv and _motion.json. See docs/import.md.\n",
      MOCAP_IMPORT_DEFAULT_MAX_GAP);
}

typedef struct file_list {
  char **path;
  unsigned char *skip;
  size_t n, cap;
} file_list;

static int list_add(file_list *l, const char *p, int skip) {
  if (l->n == l->cap) {
    size_t nc = l->cap ? 2 * l->cap : 32;
    char **a = realloc(l->path, nc * sizeof *a);
    if (!a) return -1;
    l->path = a;
    unsigned char *s = realloc(l->skip, nc);
    if (!s) return -1;
    l->skip = s;
    l->cap = nc;
  }
  if (!(l->path[l->n] = strdup(p))) return -1;
  l->skip[l->n++] = (unsigned char)skip;
  return 0;
}

static void list_free(file_list *l) {
  for (size_t i = 0; i < l->n; ++i) free(l->path[i]);
  free(l->path);
  free(l->skip);
}

static int is_vendor_name(const char *name) {
  size_t n = strlen(name);
  if (name[0] == '.') return 0;
  return n > 4 && (!strcasecmp(name + n - 4, ".txt") || !strcasecmp(name + n - 4, ".csv"));
}

static int cmp_str(const void *a, const void *b) {
  return strcmp(*(char *const *)a, *(char *const *)b);
}

/* Adds a file, or a folder's *.txt / *.csv files in name order. */
static int add_argument(file_list *l, const char *arg) {
  struct stat sb;
  if (stat(arg, &sb) != 0) return app_failf("%s: no such file or folder", arg);
  if (!S_ISDIR(sb.st_mode)) return list_add(l, arg, 0) ? app_failf("out of memory") : 0;
  DIR *d = opendir(arg);
  if (!d) return app_failf("%s: cannot open the folder", arg);
  char **names = NULL;
  size_t n = 0, cap = 0;
  struct dirent *e;
  int rc = 0;
  while ((e = readdir(d))) {
    if (!is_vendor_name(e->d_name)) continue;
    if (n == cap) {
      cap = cap ? 2 * cap : 32;
      char **a = realloc(names, cap * sizeof *a);
      if (!a) {
        rc = app_failf("out of memory");
        break;
      }
      names = a;
    }
    if (!(names[n] = strdup(e->d_name))) {
      rc = app_failf("out of memory");
      break;
    }
    ++n;
  }
  closedir(d);
  if (!rc) {
    if (n == 0) rc = app_failf("%s: the folder has no *.txt or *.csv files", arg);
    qsort(names, n, sizeof *names, cmp_str);
    for (size_t i = 0; i < n && !rc; ++i) {
      size_t len = strlen(arg) + strlen(names[i]) + 2;
      char *p = malloc(len);
      if (!p) {
        rc = app_failf("out of memory");
        break;
      }
      size_t al = strlen(arg);
      snprintf(p, len, "%s%s%s", arg, al && arg[al - 1] == '/' ? "" : "/", names[i]);
      if (list_add(l, p, 1)) rc = app_failf("out of memory");
      free(p);
    }
  }
  for (size_t i = 0; i < n; ++i) free(names[i]);
  free(names);
  return rc;
}

static const char *base_name(const char *p) {
  const char *s = strrchr(p, '/');
  return s ? s + 1 : p;
}

/* --format sto: an OpenSense orientations file as a pose table. */
static int import_sto(const char *path, const char *out, mocap_opensim_axes axes) {
  mocap_error err;
  mocap_error_clear(&err);
  mocap_table *t = NULL;
  int rc = APP_EXIT_OK;
  if (mocap_opensim_sto_read(path, axes, &t, &err) != MOCAP_OK || mocap_table_write(t, out, 0, &err) != MOCAP_OK)
    rc = app_fail(&err);
  else
    app_info("imported %zu orientations, %zu rows (%.3f-%.3f s): %s\n", (t->n_cols - 1) / 4, t->n_rows, t->data[0],
             t->data[(t->n_rows - 1) * t->n_cols], out);
  mocap_table_destroy(&t);
  return rc;
}

int cmd_import(int argc, char **argv) {
  static const struct option longopts[] = {
      {"body", required_argument, 0, 'b'},    {"mapping", required_argument, 0, 'm'},
      {"format", required_argument, 0, 'f'},  {"out", required_argument, 0, 'o'},
      {"stem", required_argument, 0, 't'},    {"device-orientation", required_argument, 0, 'D'},
      {"max-gap", required_argument, 0, 'g'}, {"rate", required_argument, 0, 'r'},
      {"allow-missing", no_argument, 0, 'a'}, {"axes", required_argument, 0, 'x'},
      APP_COMMON_LONGOPTS,
      {0, 0, 0, 0}};
  const char *body_arg = NULL, *map_arg = NULL, *out = NULL, *stem = DEFAULT_STEM, *ori = NULL;
  mocap_import_options opt = mocap_import_options_default();
  int c, sto = 0, axes = MOCAP_OPENSIM_Z_UP, vendor_opt = 0;
  const char *axes_arg = NULL;
  optind = 1;
  opterr = 0;
  while ((c = getopt_long(argc, argv, ":hqv", longopts, NULL)) != -1) {
    unsigned long long u;
    switch (c) {
      case 'b': body_arg = optarg; break;
      case 'm': vendor_opt = 1, map_arg = optarg; break;
      case 'o': out = optarg; break;
      case 't': vendor_opt = 1, stem = optarg; break;
      case 'D': vendor_opt = 1, ori = optarg; break;
      case 'a': vendor_opt = 1, opt.allow_missing = 1; break;
      case 'x':
        axes_arg = optarg;
        if ((axes = mocap_opensim_axes_parse(optarg)) < 0)
          return app_usage("import", "--axes: expected z-up or y-up, got '%s'", optarg);
        break;
      case 'f': {
        if (!strcmp(optarg, "sto")) {
          sto = 1;
          break;
        }
        int f = mocap_import_format_parse(optarg);
        if (f < 0) return app_usage("import", "--format: unknown format '%s' (mtmanager, dot, auto)", optarg);
        opt.format = (mocap_import_format)f;
        break;
      }
      case 'g':
        vendor_opt = 1;
        if (app_parse_u64(optarg, &u) || u >= MOCAP_IMPORT_COUNTER_MODULUS / 2)
          return app_usage("import", "--max-gap: expected a whole number of samples below %d, got '%s'",
                           MOCAP_IMPORT_COUNTER_MODULUS / 2, optarg);
        opt.max_gap = (size_t)u;
        break;
      case 'r':
        vendor_opt = 1;
        if (app_parse_positive("import", "--rate", "a rate in Hz", optarg, &opt.rate_hz)) return APP_EXIT_USAGE;
        break;
      APP_COMMON_CASES("import", help)
    }
  }
  if (sto) {
    if (vendor_opt || body_arg)
      return app_usage("import", "--format sto takes --out, --axes and one file (no --body, --mapping or vendor options)");
    if (!out) return app_usage("import", "--out is required (the table to write)");
    if (optind != argc - 1) return app_usage("import", "--format sto: expected one .sto file");
    return import_sto(argv[optind], out, (mocap_opensim_axes)axes);
  }
  if (axes_arg) return app_usage("import", "--axes applies to --format sto only");
  if (!body_arg) return app_usage("import", "--body is required");
  if (!map_arg) return app_usage("import", "--mapping is required");
  if (!out) return app_usage("import", "--out is required");
  if (optind >= argc) return app_usage("import", "no input files or folders");

  mocap_error err;
  mocap_error_clear(&err);
  if (mocap_import_options_validate(&opt, &err) != MOCAP_OK) return app_usage("import", "%s", err.msg);

  file_list files;
  memset(&files, 0, sizeof files);
  for (int i = optind; i < argc; ++i) {
    int rc = add_argument(&files, argv[i]);
    if (rc) {
      list_free(&files);
      return rc;
    }
  }
  mocap_body *body = app_load_body(body_arg);
  if (!body) {
    list_free(&files);
    return APP_EXIT_INPUT;
  }
  mocap_import_mapping *map = NULL;
  mocap_import_result *res = NULL;
  int rc = APP_EXIT_OK;
  if (mocap_import_mapping_load(map_arg, &map, &err) != MOCAP_OK ||
      mocap_import_run((const char *const *)files.path, files.skip, files.n, map, body, &opt, &res,
                       &err) != MOCAP_OK ||
      app_mkdir_p(out, &err) != MOCAP_OK ||
      (ori && mocap_import_write_device_orientation(res, body, ori, &err) != MOCAP_OK) ||
      mocap_recording_write(res->rec, out, stem, &err) != MOCAP_OK) {
    rc = app_fail(&err);
  } else {
    const mocap_recording *rec = res->rec;
    app_info("imported %zu sensors, %zu samples at %g Hz (%.2f s), packet counters from %lld\n",
             rec->n_sensors, rec->n_samples, rec->rate_hz, (double)rec->n_samples / rec->rate_hz,
             res->first_counter % MOCAP_IMPORT_COUNTER_MODULUS);
    for (size_t j = 0; j < res->n_reports; ++j) {
      const mocap_import_report *r = &res->reports[j];
      app_info("  %-16s %-10s %zu rows, %zu duplicates dropped, %zu gaps (%zu samples) filled, cut %zu+%zu  %s\n",
               r->sensor, r->device_id, r->n_rows, r->n_duplicates, r->n_gaps, r->n_filled,
               r->cut_start, r->cut_end, base_name(r->path));
    }
    for (size_t j = 0; j < res->n_skipped; ++j) app_info("  skipped %s\n", res->skipped[j]);
    for (size_t j = 0; j < res->n_missing; ++j)
      app_info("  warning: body sensor %s has no file (left out, --allow-missing)\n", res->missing[j]);
    if (!rec->mag) app_info("  no magnetometer: at least one file has no Mag_* columns\n");
    if (res->gyr_from_dq) app_info("  acc/gyr derived from dv/dq (files without Acc_*/Gyr_*)\n");
    else if (res->has_deltas)
      app_info("  dq/dv written as DELTAQ/DELTAV channels (docs/import.md)\n");
    app_info("recording: %s/%s_motion.tsv\n", out, stem);
    if (ori) app_info("device orientation: %s\n", ori);
  }
  mocap_import_result_destroy(&res);
  mocap_import_mapping_destroy(&map);
  mocap_body_destroy(&body);
  list_free(&files);
  return rc;
}
