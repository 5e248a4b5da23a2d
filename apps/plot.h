/* plot.h: what the PLplot figures of `mocap plot` and `mocap allan --plot`
 * share: the output device from the file name, a white page with a fixed
 * palette, and an atomic output file (PLplot writes a temporary file that is
 * renamed into place only when the figure is complete).
 *
 * PLplot keeps global state, so a process draws one figure at a time:
 * plot_begin ... plot_end (or plot_abort). Every input is read and checked
 * before plot_begin, so a bad input leaves no output file. */
#ifndef MOCAP_APP_PLOT_H
#define MOCAP_APP_PLOT_H

#include <stddef.h>

#include "app.h"

/* Palette (colour map 0) indices. */
enum {
  PLOT_BG = 0,
  PLOT_FG = 1,     /* black: axes, labels, the reference */
  PLOT_BLUE = 2,
  PLOT_ORANGE = 3,
  PLOT_GREEN = 4,
  PLOT_RED = 5,
  PLOT_PURPLE = 6,
  PLOT_GREY = 7,
  PLOT_N_COLOURS = 8
};

/* Line styles (pllsty). */
enum { PLOT_SOLID = 1, PLOT_DASHED = 2 };

/* The PLplot cairo device for a file name: "pngcairo" for .png, "svgcairo"
 * for .svg, "pdfcairo" for .pdf (case-insensitive), else NULL. */
const char *plot_device(const char *path);

typedef struct plot_out {
  char path[4096];
  char tmp[4200];
  int open;
} plot_out;

/* Starts a figure of width x height (pixels for PNG, points for SVG and PDF)
 * with nx x ny panels, written to a temporary file next to path. The device
 * must be known (plot_device). Returns 0 or fills err. */
int plot_begin(plot_out *o, const char *path, int width, int height, int nx, int ny, mocap_error *err);
/* Finishes the figure and renames it into place; on failure removes it. */
int plot_end(plot_out *o, mocap_error *err);
/* Finishes PLplot and removes the temporary file. */
void plot_abort(plot_out *o);

/* Splits a comma-separated list into a malloc'd array of malloc'd strings
 * (empty items are an error). Returns the count, or -1. */
int plot_split_list(const char *s, char ***out);
void plot_free_list(char **v, int n);

/* The finite range of n values (skipping NaN, and non-positive values when
 * positive_only); returns the number of values counted. */
size_t plot_range(const double *v, size_t n, size_t stride, int positive_only, double *lo, double *hi);

/* Draws the polyline (x[k], y[k]) for k < n, with stride between the
 * consecutive y values; non-finite points break the line. log10 of y when
 * log_y (non-positive values break the line too). */
void plot_line(const double *x, size_t x_stride, const double *y, size_t y_stride, size_t n, int log_x,
               int log_y);

/* The kinds of `mocap plot`: argv[0] is the kind's name. */
int plot_angles_main(int argc, char **argv);
int plot_stick_main(int argc, char **argv);
int plot_convergence_main(int argc, char **argv);

#endif
