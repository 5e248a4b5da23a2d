/* plugin_bad.c: two plugins `mocap check-jacobians --plugin` must refuse
 * with a message (test_estimator_blocks.c): without PLUGIN_FAILS, a shared
 * object without mocap_term_plugin_register; with it, one whose
 * registration fails. */
#include <mocap/mocap.h>

#ifdef PLUGIN_FAILS
int mocap_term_plugin_register(mocap_estimator *e, mocap_error *err);
int mocap_term_plugin_register(mocap_estimator *e, mocap_error *err) {
  (void)e;
  return mocap_error_set(err, MOCAP_E_INVALID, NULL, 0, "planted failure");
}
#else
int not_the_registration(void);
int not_the_registration(void) { return 0; }
#endif
