/* cmd_plot.c: `mocap plot <kind>`, figures of a solve with PLplot (PNG, SVG
 * or PDF from the file extension): joint angles over time with a reference
 * (the paper's Fig. 5), stick-figure snapshots seen from the side (Fig. 4),
 * and the solver's convergence. Each kind is one apps/plot_<kind>.c. */
#include <string.h>

#include "app.h"
#include "plot.h"

static void help(void) {
  printf(
      "usage: mocap plot <kind> [options] --out FILE.png|svg|pdf\n\n"
      "  angles       joint angles over time, one panel per joint, a reference over them\n"
      "               --angles joint_angles.tsv [--reference ref.tsv] [--std std.tsv] [--joints a,b,..]\n"
      "  stick        stick figures of the body seen from the side, spread along the walk\n"
      "               --body FILE --segments segments.tsv [--times t1,t2,..|--every S]\n"
      "  convergence  cost and max constraint violation against iteration (log scale)\n"
      "               --summary summary.json (with a \"history\" array)\n\n"
      "'mocap plot <kind> --help' lists a kind's options; docs/plots.md shows examples.\n");
}

int cmd_plot(int argc, char **argv) {
  if (argc < 2) return app_usage("plot", "a kind is required (angles, stick, convergence)");
  const char *kind = argv[1];
  if (!strcmp(kind, "-h") || !strcmp(kind, "--help")) {
    help();
    return APP_EXIT_OK;
  }
  if (!strcmp(kind, "angles")) return plot_angles_main(argc - 1, argv + 1);
  if (!strcmp(kind, "stick")) return plot_stick_main(argc - 1, argv + 1);
  if (!strcmp(kind, "convergence")) return plot_convergence_main(argc - 1, argv + 1);
  return app_usage("plot", "unknown kind '%s' (angles, stick, convergence)", kind);
}
