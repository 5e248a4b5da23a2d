/* plugin_nosym.c: a shared object without mocap_term_plugin_register, which
 * `mocap check-jacobians --plugin` must refuse with a message
 * (test_estimator_blocks.c). */
int not_the_registration(void);
int not_the_registration(void) { return 0; }
