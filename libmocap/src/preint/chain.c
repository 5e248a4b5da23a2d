/* chain.c: dead reckoning from pre-integrated increments (preint.h):
 *   p_{t+T} = p_t + T v_t + R^{LS}_t dp + T^2/2 g^L
 *   v_{t+T} = v_t + R^{LS}_t dv + T g^L
 *   q_{t+T} = q_t (x) dq */
#include <string.h>

#include "mocap/preint.h"
#include "mocap/quat.h"

void mocap_preint_chain(const mocap_preint *pi, const double p0[3], const double v0[3], const double q0[4],
                        double *pos, double *vel, double *quat) {
  const double g[3] = {0.0, 0.0, -MOCAP_PREINT_GRAVITY};
  double p[3], v[3], q[4];
  memcpy(p, p0, sizeof p);
  memcpy(v, v0, sizeof v);
  memcpy(q, q0, sizeof q);
  for (size_t i = 0;; ++i) {
    if (pos) memcpy(&pos[3 * i], p, sizeof p);
    if (vel) memcpy(&vel[3 * i], v, sizeof v);
    if (quat) memcpy(&quat[4 * i], q, sizeof q);
    if (i == pi->n_intervals) break;
    const mocap_preint_interval *iv = &pi->iv[i];
    double T = iv->dt, Rdp[3], Rdv[3];
    mocap_quat_rotate(q, iv->dp, Rdp);
    mocap_quat_rotate(q, iv->dv, Rdv);
    for (int a = 0; a < 3; ++a) {
      p[a] += T * v[a] + Rdp[a] + 0.5 * T * T * g[a];
      v[a] += Rdv[a] + T * g[a];
    }
    mocap_quat_mul(q, iv->dq, q);
    mocap_quat_normalize(q);
  }
}
