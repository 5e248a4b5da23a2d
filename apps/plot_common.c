/* plot_common.c: the PLplot page, palette and atomic output file shared by
 * the figures of `mocap plot` and `mocap allan --plot` (plot.h). */
#define _GNU_SOURCE
#include <math.h>
#include <plplot/plplot.h>
#include <stdlib.h>
#include <string.h>
#include <strings.h>
#include <unistd.h>

#include "plot.h"

const char *plot_device(const char *path) {
  const char *dot = path ? strrchr(path, '.') : NULL;
  const char *slash = path ? strrchr(path, '/') : NULL;
  if (!dot || (slash && dot < slash)) return NULL;
  if (!strcasecmp(dot, ".png")) return "pngcairo";
  if (!strcasecmp(dot, ".svg")) return "svgcairo";
  if (!strcasecmp(dot, ".pdf")) return "pdfcairo";
  return NULL;
}

/* White page; colour-blind-safe Okabe-Ito hues for the data. */
static void set_palette(void) {
  static const PLINT r[PLOT_N_COLOURS] = {255, 0, 0, 230, 0, 213, 204, 150};
  static const PLINT g[PLOT_N_COLOURS] = {255, 0, 114, 159, 158, 94, 121, 150};
  static const PLINT b[PLOT_N_COLOURS] = {255, 0, 178, 0, 115, 0, 167, 150};
  plscmap0(r, g, b, PLOT_N_COLOURS);
}

int plot_begin(plot_out *o, const char *path, int width, int height, int nx, int ny, mocap_error *err) {
  memset(o, 0, sizeof *o);
  const char *dev = plot_device(path);
  if (!dev) return mocap_error_set(err, MOCAP_E_INVALID, path, 0, "unknown figure type (use .png, .svg or .pdf)");
  if (strlen(path) >= sizeof o->path) return mocap_error_set(err, MOCAP_E_INVALID, path, 0, "path too long");
  strcpy(o->path, path);
  /* The temporary name keeps the extension's directory; PLplot itself does
   * not look at the extension. */
  snprintf(o->tmp, sizeof o->tmp, "%s.tmp.%ld", path, (long)getpid());
  FILE *probe = fopen(o->tmp, "w");
  if (!probe) return mocap_error_set(err, MOCAP_E_IO, path, 0, "cannot write");
  fclose(probe);
  plsdev(dev);
  plsfnam(o->tmp);
  plspage(0.0, 0.0, width, height, 0, 0);
  set_palette();
  plssub(nx, ny);
  plinit();
  o->open = 1;
  plfontld(1);
  plcol0(PLOT_FG);
  return MOCAP_OK;
}

int plot_end(plot_out *o, mocap_error *err) {
  if (!o->open) return mocap_error_set(err, MOCAP_E_INTERNAL, o->path, 0, "no figure open");
  plend();
  o->open = 0;
  FILE *f = fopen(o->tmp, "rb");
  long len = -1;
  if (f) {
    fseek(f, 0, SEEK_END);
    len = ftell(f);
    fclose(f);
  }
  if (len <= 0 || rename(o->tmp, o->path) != 0) {
    remove(o->tmp);
    return mocap_error_set(err, MOCAP_E_IO, o->path, 0, "writing the figure failed");
  }
  return MOCAP_OK;
}

void plot_abort(plot_out *o) {
  if (o->open) plend();
  o->open = 0;
  if (o->tmp[0]) remove(o->tmp);
}

int plot_split_list(const char *s, char ***out) {
  *out = NULL;
  int n = 1;
  for (const char *c = s; *c; ++c) n += *c == ',';
  char **v = calloc((size_t)n, sizeof *v);
  if (!v) return -1;
  const char *p = s;
  for (int i = 0; i < n; ++i) {
    const char *e = strchr(p, ',');
    size_t len = e ? (size_t)(e - p) : strlen(p);
    if (len == 0 || !(v[i] = strndup(p, len))) {
      plot_free_list(v, n);
      return -1;
    }
    p = e ? e + 1 : p + len;
  }
  *out = v;
  return n;
}

void plot_free_list(char **v, int n) {
  if (!v) return;
  for (int i = 0; i < n; ++i) free(v[i]);
  free(v);
}

size_t plot_range(const double *v, size_t n, size_t stride, int positive_only, double *lo, double *hi) {
  size_t count = 0;
  for (size_t k = 0; k < n; ++k) {
    double x = v[k * stride];
    if (!isfinite(x) || (positive_only && !(x > 0.0))) continue;
    if (!count || x < *lo) *lo = x;
    if (!count || x > *hi) *hi = x;
    ++count;
  }
  return count;
}

void plot_line(const double *x, size_t x_stride, const double *y, size_t y_stride, size_t n, int log_x,
               int log_y) {
  PLFLT *bx = malloc((n + 1) * sizeof(PLFLT)), *by = malloc((n + 1) * sizeof(PLFLT));
  if (!bx || !by) {
    free(bx);
    free(by);
    return;
  }
  PLINT m = 0;
  for (size_t k = 0; k <= n; ++k) {
    int ok = 0;
    double xv = 0.0, yv = 0.0;
    if (k < n) {
      xv = x[k * x_stride];
      yv = y[k * y_stride];
      ok = isfinite(xv) && isfinite(yv) && (!log_x || xv > 0.0) && (!log_y || yv > 0.0);
    }
    if (ok) {
      bx[m] = log_x ? log10(xv) : xv;
      by[m] = log_y ? log10(yv) : yv;
      ++m;
    } else {
      if (m > 1) plline(m, bx, by);
      m = 0;
    }
  }
  free(bx);
  free(by);
}

/* Under LeakSanitizer (the MOCAP_SANITIZE build), fontconfig's font cache and
 * the driver loader libltdl, both loaded by PLplot's cairo drivers, keep
 * allocations to the end of the process by design; they are not leaks of
 * ours. LSan calls this hook for its default suppressions; outside a
 * sanitizer build nothing calls it. */
const char *__lsan_default_suppressions(void);
const char *__lsan_default_suppressions(void) { return "leak:libfontconfig.so\nleak:libltdl.so\n"; }
const char *__lsan_default_options(void);
const char *__lsan_default_options(void) { return "print_suppressions=0"; }
