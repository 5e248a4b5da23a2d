/* plugin.c: both example terms as a plugin for
 * `mocap check-jacobians --plugin libexample_terms.so` (docs/custom_terms.md).
 * The one function the plugin defines is MOCAP_TERM_PLUGIN_SYMBOL, of type
 * mocap_term_plugin_fn; its terms' user data live here, as long as the
 * plugin stays loaded (the command unloads it after the estimator). */
#include <math.h>

#include "example_terms.h"

static example_height_term height = {NAN, 0.05};
static example_stance_term stance = {0.05};

int mocap_term_plugin_register(mocap_estimator *e, mocap_error *err);

int mocap_term_plugin_register(mocap_estimator *e, mocap_error *err) {
  height.height = NAN; /* from the initial point of this estimator */
  int st = example_pelvis_height_add(e, "pelvis", &height, err);
  if (st != MOCAP_OK) return st;
  st = example_foot_stance_add(e, &stance, err);
  return st < 0 ? st : MOCAP_OK;
}
