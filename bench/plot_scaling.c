/* plot_scaling.c: the figure of docs/scale.md, wall time per Gauss-Newton
 * iteration against the recording's duration, one line per body and
 * thread count, log-log (docs/benchmarks.md).
 *
 *   plot_scaling DATA.tsv OUT.png
 *
 * DATA.tsv: a header line, then rows "body<TAB>threads<TAB>duration_s<TAB>
 * seconds_per_iteration" (bench/scaling.tsv holds the measured ones), in any
 * order; the lines join a body's points of one thread count by duration. */
#include <math.h>
#include <plplot/plplot.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#define MAX_POINTS 64
#define MAX_LINES 8

typedef struct {
  char body[32];
  int threads, n;
  double d[MAX_POINTS], s[MAX_POINTS];
} line;

static int cmp_point(const void *a, const void *b) {
  const double *x = a, *y = b;
  return (x[0] > y[0]) - (x[0] < y[0]);
}

int main(int argc, char **argv) {
  if (argc != 3) {
    fprintf(stderr, "usage: plot_scaling DATA.tsv OUT.png\n");
    return 2;
  }
  FILE *f = fopen(argv[1], "r");
  if (!f) {
    fprintf(stderr, "plot_scaling: %s: cannot read\n", argv[1]);
    return 1;
  }
  line lines[MAX_LINES];
  int nl = 0, lineno = 0;
  char buf[256];
  double dmin = INFINITY, dmax = 0.0, smin = INFINITY, smax = 0.0;
  while (fgets(buf, sizeof buf, f)) {
    if (++lineno == 1 || buf[0] == '\n') continue;
    char body[32];
    int th;
    double d, s;
    if (sscanf(buf, "%31s %d %lf %lf", body, &th, &d, &s) != 4 || !(d > 0) || !(s > 0)) {
      fprintf(stderr, "plot_scaling: %s:%d: expected body, threads, duration_s, seconds_per_iteration\n", argv[1], lineno);
      fclose(f);
      return 1;
    }
    int i = 0;
    while (i < nl && (strcmp(lines[i].body, body) || lines[i].threads != th)) ++i;
    if (i == nl) {
      if (nl == MAX_LINES) continue;
      memset(&lines[nl], 0, sizeof lines[nl]);
      snprintf(lines[nl].body, sizeof lines[nl].body, "%s", body);
      lines[nl++].threads = th;
    }
    line *l = &lines[i];
    if (l->n == MAX_POINTS) continue;
    l->d[l->n] = d, l->s[l->n++] = s;
    dmin = fmin(dmin, d), dmax = fmax(dmax, d), smin = fmin(smin, s), smax = fmax(smax, s);
  }
  fclose(f);
  if (nl == 0) {
    fprintf(stderr, "plot_scaling: %s: no data\n", argv[1]);
    return 1;
  }
  plsdev("pngcairo");
  plsfnam(argv[2]);
  plspage(0.0, 0.0, 900, 600, 0, 0);
  plscolbg(255, 255, 255);
  plinit();
  plscol0(15, 0, 0, 0); /* axes and text in black on the white page */
  plcol0(15);
  plschr(0.0, 0.9);
  plenv(log10(dmin) - 0.1, log10(dmax) + 0.1, log10(smin) - 0.2, log10(smax) + 0.2, 0, 30);
  pllab("recording duration (s)", "wall time per Gauss-Newton iteration (s)",
        "time per iteration against duration (60 Hz full body, 30 Hz lower body)");
  const PLINT colours[MAX_LINES] = {9, 3, 13, 8, 4, 10, 12, 1};
  const char *legend[MAX_LINES];
  char text[MAX_LINES][96];
  PLINT opt[MAX_LINES], lc[MAX_LINES], ls[MAX_LINES], sym_c[MAX_LINES], sym_n[MAX_LINES];
  PLFLT lw[MAX_LINES], sym_s[MAX_LINES];
  const char *syms[MAX_LINES];
  for (int i = 0; i < nl; ++i) {
    line *l = &lines[i];
    double pts[MAX_POINTS][2];
    for (int j = 0; j < l->n; ++j) pts[j][0] = l->d[j], pts[j][1] = l->s[j];
    qsort(pts, (size_t)l->n, sizeof pts[0], cmp_point);
    PLFLT x[MAX_POINTS], y[MAX_POINTS];
    for (int j = 0; j < l->n; ++j) x[j] = log10(pts[j][0]), y[j] = log10(pts[j][1]);
    plcol0(colours[i]);
    pllsty(l->threads > 1 ? 1 : 2);
    plline(l->n, x, y);
    plpoin(l->n, x, y, 17);
    snprintf(text[i], sizeof text[i], "%.31s, %d thread%s", l->body, l->threads, l->threads > 1 ? "s" : "");
    legend[i] = text[i];
    opt[i] = PL_LEGEND_LINE | PL_LEGEND_SYMBOL, lc[i] = colours[i], ls[i] = l->threads > 1 ? 1 : 2, lw[i] = 1.0;
    sym_c[i] = colours[i], sym_n[i] = 1, sym_s[i] = 1.0, syms[i] = "#(728)";
  }
  pllsty(1);
  plcol0(15);
  PLFLT lw_out, lh_out;
  pllegend(&lw_out, &lh_out, PL_LEGEND_BACKGROUND | PL_LEGEND_BOUNDING_BOX,
           PL_POSITION_TOP | PL_POSITION_LEFT | PL_POSITION_INSIDE, 0.02, 0.02, 0.1, 0, 1, 1, 0, 0, nl, opt, 1.0, 0.9,
           2.0, 0.0, colours, (const char *const *)legend, NULL, NULL, NULL, NULL, lc, ls, lw, sym_c, sym_s, sym_n,
           (const char *const *)syms);
  plend();
  return 0;
}
