/* consumer.c: uses the installed public API only. Exits 0 when the library
 * links and its maths works. */
#include <math.h>
#include <stdio.h>
#include <mocap/mocap.h>

int main(void) {
  double phi[3] = {0.1, -0.2, 0.3}, q[4], back[3];
  mocap_quat_exp(phi, q);
  mocap_quat_log(q, back);
  double e = fabs(back[0] - phi[0]) + fabs(back[1] - phi[1]) + fabs(back[2] - phi[2]);
  printf("libmocap %s consumer: status string '%s', exp/log error %.1e\n", MOCAP_VERSION_STRING,
         mocap_status_string(MOCAP_OK), e);
  return e < 1e-12 ? 0 : 1;
}
