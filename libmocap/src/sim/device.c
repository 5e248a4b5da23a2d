/* device.c: device-style output (docs/simulator.md, "Device-style output"):
 * the strapdown integration an Xsens MTw runs on board between output
 * samples, and the parsing and effect of simulated faults. */
#include "sim/device.h"

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "mocap/quat.h"
#include "mocap/vec3.h"

void mocap__sdi_reset(mocap__sdi *s) {
  mocap_quat_identity(s->q);
  s->v[0] = s->v[1] = s->v[2] = 0.0;
}

void mocap__sdi_step(mocap__sdi *s, const double w0[3], const double f0[3], const double w1[3],
                     const double f1[3], double h) {
  /* For rates and forces linear over the step: the rotation vector
   * (w0 + w1) h / 2 + h^2/12 w0 x w1 (coning), and the velocity change in the
   * frame at the step's start, int (I + [theta(t)]x) f(t) dt (sculling). */
  double dw[3], df[3], c[3], phi[3], dv[3];
  mocap_vec3_sub(w1, w0, dw);
  mocap_vec3_sub(f1, f0, df);
  mocap_vec3_cross(w0, w1, c);
  for (int k = 0; k < 3; ++k) phi[k] = 0.5 * (w0[k] + w1[k]) * h + h * h / 12.0 * c[k];
  double a[3], b[3], e[3], g[3];
  mocap_vec3_cross(w0, f0, a);
  mocap_vec3_cross(w0, df, b);
  mocap_vec3_cross(dw, f0, e);
  mocap_vec3_cross(dw, df, g);
  for (int k = 0; k < 3; ++k)
    dv[k] = 0.5 * (f0[k] + f1[k]) * h + h * h * (a[k] / 2.0 + b[k] / 3.0 + e[k] / 6.0 + g[k] / 8.0);
  double r[3], dq[4], q[4];
  mocap_quat_rotate(s->q, dv, r);
  mocap_vec3_add(s->v, r, s->v);
  mocap_quat_exp(phi, dq);
  mocap_quat_mul(s->q, dq, q);
  memcpy(s->q, q, sizeof q);
}

void mocap__fault_rails(double v[3], double range) {
  for (int k = 0; k < 3; ++k) v[k] = v[k] < 0.0 ? -range : range;
}

static const char *const kind_names[] = {"constant", "saturate"};

const char *mocap_sim_fault_kind_name(mocap_sim_fault_kind k) {
  return (int)k >= 0 && (int)k < 2 ? kind_names[k] : "unknown";
}

int mocap_sim_fault_parse(const char *text, mocap_sim_fault *out, mocap_error *err) {
  if (!text || !out) return mocap_error_set(err, MOCAP_E_INVALID, NULL, 0, "fault: NULL argument");
  memset(out, 0, sizeof *out);
  /* SENSOR:T0:T1:KIND, split at the last three colons. */
  const char *c3 = strrchr(text, ':');
  const char *c2 = NULL, *c1 = NULL;
  if (c3) {
    for (const char *p = c3 - 1; p >= text && !c2; --p)
      if (*p == ':') c2 = p;
  }
  if (c2) {
    for (const char *p = c2 - 1; p >= text && !c1; --p)
      if (*p == ':') c1 = p;
  }
  if (!c1 || c1 == text)
    return mocap_error_set(err, MOCAP_E_INVALID, NULL, 0,
                           "fault '%s': expected SENSOR:T0:T1:constant|saturate", text);
  size_t ln = (size_t)(c1 - text);
  if (ln >= MOCAP_SIM_NAME_MAX)
    return mocap_error_set(err, MOCAP_E_INVALID, NULL, 0, "fault '%s': sensor name too long", text);
  memcpy(out->sensor, text, ln);
  out->sensor[ln] = '\0';
  char buf[64];
  double t[2];
  const char *from[2] = {c1 + 1, c2 + 1}, *to[2] = {c2, c3};
  for (int i = 0; i < 2; ++i) {
    size_t n = (size_t)(to[i] - from[i]);
    char *end = NULL;
    if (n == 0 || n >= sizeof buf)
      return mocap_error_set(err, MOCAP_E_INVALID, NULL, 0, "fault '%s': %s: expected seconds",
                             text, i ? "T1" : "T0");
    memcpy(buf, from[i], n);
    buf[n] = '\0';
    t[i] = strtod(buf, &end);
    if (!end || *end || !isfinite(t[i]))
      return mocap_error_set(err, MOCAP_E_INVALID, NULL, 0,
                             "fault '%s': %s: expected seconds, got '%s'", text, i ? "T1" : "T0", buf);
  }
  out->t0 = t[0];
  out->t1 = t[1];
  if (!strcmp(c3 + 1, "constant")) out->kind = MOCAP_SIM_FAULT_CONSTANT;
  else if (!strcmp(c3 + 1, "saturate")) out->kind = MOCAP_SIM_FAULT_SATURATE;
  else
    return mocap_error_set(err, MOCAP_E_INVALID, NULL, 0,
                           "fault '%s': unknown kind '%s' (constant, saturate)", text, c3 + 1);
  if (!(out->t1 > out->t0) || out->t0 < 0.0)
    return mocap_error_set(err, MOCAP_E_INVALID, NULL, 0,
                           "fault '%s': needs 0 <= T0 < T1 (got %g, %g)", text, out->t0, out->t1);
  return MOCAP_OK;
}
