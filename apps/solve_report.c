/* solve_report.c: what a solve found in its recording and which priors and
 * blocks it used because of it (mocap_estimator_detection,
 * mocap_estimator_usage_get, mocap_estimator_calibration_change), written to
 * summary.json ("detection", "model") and told on the terminal: a line of
 * notes by default, each phase with -v, and a warning for every fault and for
 * a calibration the data contradict. Shared by `mocap solve` and `mocap
 * batch` through solve_job.c. */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "solve_report.h"

static double t_of(const mocap_detection *d, size_t k) { return (double)k / d->rate_hz; }

void app_solve_report_before(const mocap_estimator *e, const mocap_recording *rec, int print_info) {
  const mocap_detection *d = mocap_estimator_detection(e);
  mocap_estimator_usage u;
  mocap_estimator_usage_get(e, &u);
  if (!d) return;
  if (!print_info) return;
  const char *path = rec->path ? rec->path : "recording";
  size_t still_sensors = 0, stance_sensors = 0;
  for (size_t s = 0; s < d->n_sensors; ++s) {
    still_sensors += d->still[s].n > 0;
    stance_sensors += d->stance[s].n > 0;
    for (size_t i = 0; i < d->n_faults[s]; ++i) {
      const mocap_fault *f = &d->faults[s][i];
      /* Warnings go to stderr whatever the verbosity: the estimate near them
       * rests on the model alone. */
      if (app_verbosity > 0)
        fprintf(stderr, "mocap: warning: %s: sensor '%s': %s %s from %.3f to %.3f s (value %.6g); the increments there are "
                        "trusted as an unknown motion\n",
                path, rec->sensor_names[s], mocap_fault_channel_name(f->channel), mocap_fault_kind_name(f->kind),
                t_of(d, f->range.begin), t_of(d, f->range.end), f->value);
    }
  }
  if (d->body_still.n == 0 && still_sensors == 0)
    app_info("note: no still phase in the recording: no zero-velocity or zero-rate priors, no first inclination; "
             "the inclination rests on the dynamics%s\n",
             stance_sensors ? " and the feet's stance phases" : " and the mean-acceleration model");
  else if (u.start_still_sensors < d->n_sensors)
    app_info("note: %zu of %zu sensors do not start still: their first orientation gets no inclination prior%s\n",
             d->n_sensors - u.start_still_sensors, d->n_sensors,
             u.root_moving_start ? ", and the root's first velocity only a wide gauge prior" : "");
  app_info("detected: still phases on %zu/%zu sensors (%zu of the whole body), stance on %zu foot sensor%s; "
           "priors: %zu zero-velocity, %zu zero-rate, %zu stance; self-calibration %s%s\n",
           still_sensors, d->n_sensors, d->body_still.n, stance_sensors, stance_sensors == 1 ? "" : "s",
           u.still_velocity_terms, u.still_rate_terms, u.stance_terms, mocap_selfcal_name(u.self_calibration),
           u.mag_terms ? ", magnetometer on" : "");
  if (app_verbosity < 2) return;
  for (size_t i = 0; i < d->body_still.n; ++i)
    fprintf(stdout, "  body still %.3f-%.3f s\n", t_of(d, d->body_still.v[i].begin), t_of(d, d->body_still.v[i].end));
  for (size_t s = 0; s < d->n_sensors; ++s) {
    fprintf(stdout, "  %s: %zu still phase%s", rec->sensor_names[s], d->still[s].n, d->still[s].n == 1 ? "" : "s");
    for (size_t i = 0; i < d->still[s].n && i < 8; ++i)
      fprintf(stdout, "%s %.2f-%.2f s", i ? "," : ":", t_of(d, d->still[s].v[i].begin), t_of(d, d->still[s].v[i].end));
    if (d->still[s].n > 8) fprintf(stdout, ", ...");
    if (d->ground_contact[s])
      fprintf(stdout, "; stance %zu phases, %.1f s", d->stance[s].n,
              (double)mocap_detect_covered(&d->stance[s]) / d->rate_hz);
    fputc('\n', stdout);
  }
  fflush(stdout);
}

void app_solve_report_after(const mocap_estimator *e, const mocap_recording *rec, int print_info) {
  mocap_estimator_usage u;
  mocap_estimator_usage_get(e, &u);
  if (!print_info) return;
  const char *path = rec->path ? rec->path : "recording";
  for (size_t s = 0; s < rec->n_sensors; ++s) {
    mocap_calib_change c;
    if (mocap_estimator_calibration_change(e, s, &c)) continue;
    if ((c.ori_sigmas > MOCAP_ESTIMATOR_CALIB_CONTRADICTS || c.offset_sigmas > MOCAP_ESTIMATOR_CALIB_CONTRADICTS) &&
        app_verbosity > 0)
      fprintf(stderr,
              "mocap: warning: %s: sensor '%s': the data %s its calibration by %.1f deg and %.3f m (%.1f and %.1f "
              "standard deviations of the calibration): the calibration given contradicts the data\n",
              path, rec->sensor_names[s], u.self_calibration == MOCAP_SELFCAL_FIXED ? "pull" : "moved",
              c.ori_rad / MOCAP_DEG2RAD, c.offset_m, c.ori_sigmas, c.offset_sigmas);
    else if (app_verbosity > 1)
      fprintf(stdout, "  %s: calibration %s %.2f deg, %.4f m\n", rec->sensor_names[s],
              u.self_calibration == MOCAP_SELFCAL_FIXED ? "pulled by" : "moved", c.ori_rad / MOCAP_DEG2RAD, c.offset_m);
  }
  fflush(stdout);
}

static void json_range(FILE *f, const mocap_detection *d, const mocap_interval *iv) {
  fprintf(f, "[%.6f, %.6f]", t_of(d, iv->begin), t_of(d, iv->end));
}

static const char *DOF_NAME[3] = {"flexion", "abduction", "rotation"};

void app_solve_report_anatomy(const mocap_body *body, const mocap_table *angles, int print_info) {
  mocap_anatomy_angle *a = NULL;
  size_t n_out = 0;
  if (!print_info || app_verbosity < 1 || !angles ||
      mocap_anatomy_check(body, angles, &a, &n_out, NULL) != MOCAP_OK)
    return;
  for (size_t i = 0; i < 3 * body->n_joints; ++i)
    if (a[i].outside)
      fprintf(stderr,
              "mocap: warning: %s.%s leaves its anatomical range [%.0f, %.0f] deg in %zu of %zu steps (%.3f-%.3f s; "
              "%.1f..%.1f deg)\n",
              body->joints[a[i].joint].name, DOF_NAME[a[i].dof], a[i].lo, a[i].hi, a[i].outside, angles->n_rows,
              a[i].first_s, a[i].last_s, a[i].min, a[i].max);
  free(a);
}

static void json_anatomy(FILE *f, const mocap_body *body, const mocap_table *angles) {
  mocap_anatomy_angle *a = NULL;
  size_t n_out = 0;
  if (mocap_anatomy_check(body, angles, &a, &n_out, NULL) != MOCAP_OK) return;
  char name[1024];
  fprintf(f, ",\n  \"anatomy\": {\"angles_outside\": %zu, \"angles\": [", n_out);
  for (size_t i = 0; i < 3 * body->n_joints; ++i) {
    const mocap_anatomy_angle *x = &a[i];
    fprintf(f, "%s\n    {\"joint\": \"%s\", \"angle\": \"%s\", \"p01_deg\": %.3f, \"p99_deg\": %.3f, \"min_deg\": %.3f, "
               "\"max_deg\": %.3f",
            i ? "," : "", app_json_escape(body->joints[x->joint].name, name, sizeof name), DOF_NAME[x->dof], x->p01,
            x->p99, x->min, x->max);
    if (x->known) fprintf(f, ", \"range_deg\": [%.0f, %.0f], \"steps_outside\": %zu", x->lo, x->hi, x->outside);
    fputc('}', f);
  }
  fputs("\n  ]}", f);
  free(a);
}

void app_solve_report_json(FILE *f, const mocap_estimator *e, const mocap_recording *rec, const mocap_body *body,
                           const mocap_table *angles) {
  const mocap_detection *d = mocap_estimator_detection(e);
  mocap_estimator_usage u;
  mocap_estimator_usage_get(e, &u);
  char name[1024];
  fputs(",\n  \"detection\": {", f);
  if (d) {
    fprintf(f, "\n    \"gravity\": %.6f,\n    \"body_still_s\": [", d->gravity);
    for (size_t i = 0; i < d->body_still.n; ++i) {
      if (i) fputs(", ", f);
      json_range(f, d, &d->body_still.v[i]);
    }
    fputs("],\n    \"sensors\": [", f);
    for (size_t s = 0; s < d->n_sensors; ++s) {
      fprintf(f, "%s\n      {\"name\": \"%s\", \"starts_still\": %s, \"still_s\": [", s ? "," : "",
              app_json_escape(rec->sensor_names[s], name, sizeof name), mocap_detect_in(&d->still[s], 0) ? "true" : "false");
      for (size_t i = 0; i < d->still[s].n; ++i) {
        if (i) fputs(", ", f);
        json_range(f, d, &d->still[s].v[i]);
      }
      fprintf(f, "], \"ground_contact\": %s, \"stance_phases\": %zu, \"stance_total_s\": %.3f, \"faults\": [",
              d->ground_contact[s] ? "true" : "false", d->stance[s].n,
              (double)mocap_detect_covered(&d->stance[s]) / d->rate_hz);
      for (size_t i = 0; i < d->n_faults[s]; ++i) {
        const mocap_fault *x = &d->faults[s][i];
        fprintf(f, "%s{\"channel\": \"%s\", \"kind\": \"%s\", \"t_s\": ", i ? ", " : "",
                mocap_fault_channel_name(x->channel), mocap_fault_kind_name(x->kind));
        json_range(f, d, &x->range);
        fprintf(f, ", \"value\": %.9g}", x->value);
      }
      fputs("]}", f);
    }
    fputs("\n    ]\n  ", f);
  }
  fputs("},\n  \"model\": {", f);
  fprintf(f,
          "\n    \"start_still_sensors\": %zu,\n    \"root_moving_start\": %s,\n    \"still_velocity_priors\": %zu,\n"
          "    \"still_rate_priors\": %zu,\n    \"stance_velocity_priors\": %zu,\n    \"fault_intervals\": %zu,\n"
          "    \"magnetometer_terms\": %zu,\n    \"self_calibration\": \"%s\",\n    \"calibration\": [",
          u.start_still_sensors, u.root_moving_start ? "true" : "false", u.still_velocity_terms, u.still_rate_terms,
          u.stance_terms, u.fault_intervals, u.mag_terms, mocap_selfcal_name(u.self_calibration));
  for (size_t s = 0; s < rec->n_sensors; ++s) {
    mocap_calib_change c;
    if (mocap_estimator_calibration_change(e, s, &c)) continue;
    fprintf(f,
            "%s\n      {\"name\": \"%s\", \"orientation_change_deg\": %.6f, \"orientation_sigmas\": %.4f, "
            "\"offset_change_m\": %.6f, \"offset_sigmas\": %.4f, \"contradicts\": %s}",
            s ? "," : "", app_json_escape(rec->sensor_names[s], name, sizeof name), c.ori_rad / MOCAP_DEG2RAD,
            c.ori_sigmas, c.offset_m, c.offset_sigmas,
            c.ori_sigmas > MOCAP_ESTIMATOR_CALIB_CONTRADICTS || c.offset_sigmas > MOCAP_ESTIMATOR_CALIB_CONTRADICTS
                ? "true"
                : "false");
  }
  fputs("]\n  }", f);
  if (angles) json_anatomy(f, body, angles);
}
