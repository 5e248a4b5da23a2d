/* plan.c: the timeline of the simulator's motions (docs/simulator.md,
 * "Motion model"): which activity happens when, the walking paths, the
 * footsteps, and what each activity prescribes at a time (mocap__plan_state).
 * The numbers marked (choice) are ours; they give natural joint ranges
 * (docs/simulator.md, "Joint ranges") and keep every leg within reach. */
#include "sim/plan.h"

#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "sim/gait.h"

#define PI 3.14159265358979323846
#define DEG (PI / 180.0)

#define UNLOCK_S MOCAP__PLAN_UNLOCK_S
/* After the last step the body settles this long before the knees lock. */
#define SETTLE_S 0.6
/* Knee flexion while unlocked (standing between repetitions, swing legs). */
#define KNEE_MIN (5.0 * DEG)

/* Walking (choice; stride and speed as the former kinematic walk). */
#define STRIDE_S 1.1
#define WALK_SPEED 1.3
#define WALK_RAMP_S 1.5     /* speed ramp up and down */
#define PH_FF 0.10          /* foot flat, fraction of a stride after heel strike */
#define PH_SWING 0.40       /* swing fraction */
#define PH_FOREFOOT 0.25    /* heel off to toe off */
#define PH_OVER 0.235       /* the pelvis passes over the flat foot's ankle */
#define FIRST_HS_S 0.72     /* first heel strike after the speed ramp starts */
#define BETA_P (60.0 * DEG) /* toe-off pitch (toes down) */
#define BETA_N (20.0 * DEG) /* heel-strike pitch (toes up) */
#define BEND 0.12           /* swing leg shortening, m */
#define STEP_R_MIN 0.25     /* short steps still bend this fraction of BEND */
#define SWAY 0.02
#define PELVIS_ROT (5.0 * DEG)
#define PELVIS_TILT (2.0 * DEG)
#define PELVIS_OBLIQ (4.0 * DEG)
/* The walk motion's heading h = h0 + A/2 (1 - cos(2 pi tau / P)). */
#define OSC_PERIOD_S 40.0
#define OSC_ANGLE PI
/* Path knots at most this far apart (and at every break of smoothness). */
#define KNOT_DT 0.05

/* Turning on the spot (choice). */
#define TURN_MAX_STEP (30.0 * DEG)
#define TURN_START_S 0.4   /* before the first heel rises */
#define TURN_STEP_S 0.55
#define TURN_SWING_S 0.40
#define TURN_FOREFOOT_S 0.10
#define TURN_FF_S 0.08
#define TURN_BETA_P (8.0 * DEG)
#define TURN_BETA_N (4.0 * DEG)
#define TURN_BEND 0.05
#define TURN_TWIST_S 0.12   /* thorax leads the pelvis by this much yaw rate */

/* Sit-to-stand repetitions (choice): rapid, about 2.55 s each. */
#define STS_SIT_S 1.0
#define STS_SEAT_S 0.35
#define STS_RISE_S 0.8
#define STS_STAND_S 0.4
#define STS_SEAT_OFF 0.3   /* seat off, fraction of the rise */
#define STS_KNEE (95.0 * DEG)
#define STS_BACK 0.43       /* hip behind the ankles when seated, m */
#define STS_TILT (22.0 * DEG)
#define STS_LEAN (15.0 * DEG)
#define STS_ARM (35.0 * DEG)
#define STS_ELBOW (25.0 * DEG)
#define STS_REPS 12
#define STS_REST_S 15.0

/* Squats (choice; as the former kinematic squat). */
#define SQ_PERIOD_S 3.0
#define SQ_KNEE (100.0 * DEG)
#define SQ_BACK 0.20
#define SQ_TILT (15.0 * DEG)
#define SQ_LEAN (15.0 * DEG)
#define SQ_ARM (70.0 * DEG)
#define SQ_ELBOW (10.0 * DEG)

/* Smoothing width of the pelvis height (pose.c) relates to the unlock
 * envelope; the no-still-start offset goes this far into the first motion. */
#define NO_STILL_INTO_S 1.3
/* The forefoot rocker turns about the toe tip, this far ahead of the ball of
 * the foot (choice). */
#define TOE_LENGTH 0.06
/* The heel point lies on the sole this far behind the ankle (choice). */
#define HEEL_BACK 0.06

/* ---- smoothstep helpers -------------------------------------------------- */

double mocap__plan_S(double x) { return mocap__gait_smoothstep(x); }

double mocap__plan_dS(double x) {
  if (x <= 0.0 || x >= 1.0) return 0.0;
  double y = x * (1.0 - x);
  return 140.0 * y * y * y;
}

/* Integral of S from 0 to x (linear with slope 1 beyond 1). */
static double S_int(double x) { return mocap__gait_smoothstep_integral(x); }

double mocap__plan_bump(double x, double x0, double x1, double x2) {
  if (x <= x0 || x >= x2) return 0.0;
  return x < x1 ? mocap__plan_S((x - x0) / (x1 - x0)) : mocap__plan_S((x2 - x) / (x2 - x1));
}

void mocap__plan_gl5(void (*v)(const void *ctx, double t, double out[2]), const void *ctx, double a,
                     double b, double out[2]) {
  static const double x[5] = {0.0, -0.5384693101056831, 0.5384693101056831, -0.9061798459386640,
                              0.9061798459386640};
  static const double wt[5] = {0.5688888888888889, 0.4786286704993665, 0.4786286704993665,
                               0.2369268850561891, 0.2369268850561891};
  double m = 0.5 * (a + b), h = 0.5 * (b - a);
  out[0] = out[1] = 0.0;
  for (int i = 0; i < 5; ++i) {
    double vi[2];
    v(ctx, m + h * x[i], vi);
    out[0] += wt[i] * h * vi[0];
    out[1] += wt[i] * h * vi[1];
  }
}

/* Unlock envelope of an activity. */
static double envelope(const mocap__act *a, double t) {
  if (t <= a->t0 || t >= a->t1) return 0.0;
  if (t < a->t0 + UNLOCK_S) return mocap__plan_S((t - a->t0) / UNLOCK_S);
  if (t > a->t1 - UNLOCK_S) return mocap__plan_S((a->t1 - t) / UNLOCK_S);
  return 1.0;
}

/* ---- growing arrays ------------------------------------------------------ */

#define GROW(arr, n, cap)                                               \
  do {                                                                  \
    if ((n) == (cap)) {                                                 \
      size_t nc_ = (cap) ? 2 * (cap) : 16;                              \
      void *np_ = realloc((arr), nc_ * sizeof *(arr));                  \
      if (!np_) return MOCAP_E_NOMEM;                                   \
      (arr) = np_;                                                      \
      (cap) = nc_;                                                      \
    }                                                                   \
  } while (0)

void mocap__plan_free(mocap__plan *p) {
  free(p->act);
  free(p->turns);
  free(p->knots);
  free(p->st[0]);
  free(p->st[1]);
  free(p->zk);
  memset(p, 0, sizeof *p);
}

/* ---- walking paths ------------------------------------------------------- */

static double walk_speed_env(const mocap__act *w, double t) {
  if (t <= w->tb0 || t >= w->tb1) return 0.0;
  double up = mocap__plan_S((t - w->tb0) / WALK_RAMP_S);
  double dn = isfinite(w->tb1) ? mocap__plan_S((w->tb1 - t) / WALK_RAMP_S) : 1.0;
  return up < dn ? up : dn;
}

static double walk_heading(const mocap__plan *p, const mocap__act *w, double t) {
  if (w->osc_heading) {
    double tau = WALK_RAMP_S * S_int((t - w->tb0) / WALK_RAMP_S);
    return w->h0 + 0.5 * OSC_ANGLE * (1.0 - cos(2.0 * PI * tau / OSC_PERIOD_S));
  }
  double h = w->h0;
  for (size_t i = 0; i < w->n_turn; ++i) {
    const mocap__turn *tr = &p->turns[w->turn0 + i];
    h += tr->angle * mocap__plan_S((t - tr->t) / tr->dur);
  }
  return h;
}

static void walk_velocity(const mocap__plan *p, const mocap__act *w, double t, double v[2]) {
  double s = w->speed * walk_speed_env(w, t), h = walk_heading(p, w, t);
  v[0] = s * cos(h);
  v[1] = s * sin(h);
}

static void walk_velocity_cb(const void *ctx, double t, double v[2]) {
  const mocap__act *const *pw = ctx;
  const mocap__plan *p = (const mocap__plan *)pw[1];
  walk_velocity(p, pw[0], t, v);
}

/* The path displacement over [a, b]: exact to round-off on a knot interval,
 * where the velocity is analytic. */
static void gl5(const mocap__plan *p, const mocap__act *w, double a, double b, double out[2]) {
  const void *ctx[2] = {w, p};
  mocap__plan_gl5(walk_velocity_cb, ctx, a, b, out);
}

static void walk_path(const mocap__plan *p, const mocap__act *w, double t, double out[2]) {
  const mocap__knot *k = p->knots + w->knot0;
  size_t n = w->n_knot;
  if (t <= k[0].t) {
    out[0] = k[0].x;
    out[1] = k[0].y;
    return;
  }
  if (t >= k[n - 1].t) {
    out[0] = k[n - 1].x;
    out[1] = k[n - 1].y;
    return;
  }
  size_t lo = 0, hi = n - 1;
  while (hi - lo > 1) {
    size_t mid = (lo + hi) / 2;
    if (k[mid].t <= t) lo = mid;
    else hi = mid;
  }
  double d[2];
  gl5(p, w, k[lo].t, t, d);
  out[0] = k[lo].x + d[0];
  out[1] = k[lo].y + d[1];
}

static int cmp_double(const void *a, const void *b) {
  double x = *(const double *)a, y = *(const double *)b;
  return x < y ? -1 : x > y;
}

/* Knots from tb0 to t_last, at most KNOT_DT apart and on every point where
 * the velocity is only C^3 (ramp ends, turn ends). */
static int walk_knots(mocap__plan *p, mocap__act *w, double t_last) {
  size_t nb = 0;
  GROW(p->knots, p->n_knots, p->cap_knots);
  double *br = malloc((6 + 2 * w->n_turn) * sizeof *br);
  if (!br) return MOCAP_E_NOMEM;
  br[nb++] = w->tb0 + WALK_RAMP_S;
  if (isfinite(w->tb1)) {
    br[nb++] = w->tb1 - WALK_RAMP_S;
    br[nb++] = w->tb1;
  }
  for (size_t i = 0; i < w->n_turn; ++i) {
    br[nb++] = p->turns[w->turn0 + i].t;
    br[nb++] = p->turns[w->turn0 + i].t + p->turns[w->turn0 + i].dur;
  }
  qsort(br, nb, sizeof *br, cmp_double);
  w->knot0 = p->n_knots;
  mocap__knot k0 = {w->tb0, w->x0[0], w->x0[1]};
  p->knots[p->n_knots++] = k0;
  double t = w->tb0;
  size_t ib = 0;
  while (t < t_last) {
    while (ib < nb && br[ib] <= t) ++ib;
    double next = t + KNOT_DT;
    if (ib < nb && br[ib] < next) next = br[ib];
    if (next > t_last) next = t_last;
    if (p->n_knots == p->cap_knots) {
      size_t nc = 2 * p->cap_knots;
      mocap__knot *nk = realloc(p->knots, nc * sizeof *nk);
      if (!nk) {
        free(br);
        return MOCAP_E_NOMEM;
      }
      p->knots = nk;
      p->cap_knots = nc;
    }
    const mocap__knot *prev = &p->knots[p->n_knots - 1];
    double d[2];
    gl5(p, w, t, next, d);
    mocap__knot kn = {next, prev->x + d[0], prev->y + d[1]};
    p->knots[p->n_knots++] = kn;
    t = next;
  }
  free(br);
  w->n_knot = p->n_knots - w->knot0;
  return 0;
}

/* ---- the builder ---------------------------------------------------------- */

/* Where the body stands after the last activity. */
typedef struct cursor {
  double t, x[2], h;
} cursor;

/* An activity of a kind starting (and, unless it moves on, ending) where the
 * body stands. */
static mocap__act act_here(const cursor *c, int kind) {
  mocap__act a;
  memset(&a, 0, sizeof a);
  a.kind = kind;
  a.t0 = c->t;
  a.x0[0] = a.x1[0] = c->x[0];
  a.x0[1] = a.x1[1] = c->x[1];
  a.h0 = a.h1 = c->h;
  return a;
}

static int add_act(mocap__plan *p, const mocap__act *a) {
  GROW(p->act, p->n_act, p->cap_act);
  p->act[p->n_act++] = *a;
  return 0;
}

static void foot_target(const mocap__plan *p, int f, const double x[2], double h, double out[3]) {
  double c = cos(h), s = sin(h);
  out[0] = x[0] + c * p->hip[f][0] - s * p->hip[f][1];
  out[1] = x[1] + s * p->hip[f][0] + c * p->hip[f][1];
  out[2] = -p->heel[2];
}

/* A walk of path time dur (INF: to the end of the plan) at speed with the
 * given turns (times relative to the start of the speed ramp). */
static int plan_walk(mocap__plan *p, cursor *c, double dur, double speed, const mocap__turn *turns,
                     size_t n_turn, int osc) {
  mocap__act w = act_here(c, MOCAP__ACT_WALK);
  w.tb0 = c->t + UNLOCK_S;
  w.tb1 = isfinite(dur) ? w.tb0 + dur : INFINITY;
  w.speed = speed;
  w.osc_heading = osc;
  w.turn0 = p->n_turns;
  for (size_t i = 0; i < n_turn; ++i) {
    GROW(p->turns, p->n_turns, p->cap_turns);
    mocap__turn tr = turns[i];
    tr.t += w.tb0;
    p->turns[p->n_turns++] = tr;
  }
  w.n_turn = n_turn;
  double t_last = isfinite(w.tb1) ? w.tb1 : p->t_end + STRIDE_S;
  int st = walk_knots(p, &w, t_last);
  if (st) return st;
  /* Footsteps at a constant cadence, right foot first. The flat foot's ankle
   * goes where the path will be PH_OVER strides after its heel strike; a
   * footprint is final once that time is past the end of the path. */
  double T = STRIDE_S, stride_len = speed * T;
  w.t_gs = w.tb0 + FIRST_HS_S;
  int n_final = 0, f = 0;
  for (double ths = w.t_gs;; ths += 0.5 * T, f = 1 - f) {
    double tp = ths + PH_OVER * T;
    int final = tp >= w.tb1;
    if (!isfinite(w.tb1) && ths > p->t_end + T) break;
    double x[2], h, pos[3];
    walk_path(p, &w, final ? w.tb1 : tp, x);
    h = walk_heading(p, &w, final ? w.tb1 : tp);
    foot_target(p, f, x, h, pos);
    const mocap__stance *prev = mocap__plan_last_stance(p, f);
    double r = hypot(pos[0] - prev->pos[0], pos[1] - prev->pos[1]) / stride_len;
    if (r > 1.0) r = 1.0;
    mocap__stance sw;
    memset(&sw, 0, sizeof sw);
    sw.beta_p = BETA_P * r;
    sw.beta_n = BETA_N * r;
    sw.bend = BEND * (r > STEP_R_MIN ? r : STEP_R_MIN);
    double tto = ths - PH_SWING * T;
    st = mocap__plan_step(p, f, tto - PH_FOREFOOT * T, tto, ths, ths + PH_FF * T, pos, h, &sw);
    if (st) return st;
    if (final && ++n_final == 2) break;
  }
  double t_ff = fmax(mocap__plan_last_stance(p, 0)->t_ff, mocap__plan_last_stance(p, 1)->t_ff);
  if (isfinite(w.tb1)) {
    walk_path(p, &w, w.tb1, w.x1);
    w.h1 = walk_heading(p, &w, w.tb1);
    w.t1 = fmax(t_ff, w.tb1) + SETTLE_S + UNLOCK_S;
  } else {
    w.t1 = INFINITY;
    w.x1[0] = w.x0[0];
    w.x1[1] = w.x0[1];
    w.h1 = w.h0;
  }
  if ((st = add_act(p, &w))) return st;
  c->t = w.t1;
  c->x[0] = w.x1[0];
  c->x[1] = w.x1[1];
  c->h = w.h1;
  return 0;
}

/* Turning on the spot by angle: the leading foot steps out, the other joins,
 * at most TURN_MAX_STEP per pair. */
static int plan_turn(mocap__plan *p, cursor *c, double angle) {
  mocap__act a = act_here(c, MOCAP__ACT_TURN);
  a.angle = angle;
  a.h1 = c->h + angle;
  int n = (int)ceil(fabs(angle) / TURN_MAX_STEP - 1e-9);
  if (n < 1) n = 1;
  int lead = angle > 0 ? 1 : 0; /* turning left: the left foot leads */
  double ths = a.t0 + UNLOCK_S + TURN_START_S + TURN_FOREFOOT_S + TURN_SWING_S;
  a.ts0 = ths - TURN_SWING_S - TURN_FOREFOOT_S;
  for (int i = 0; i < 2 * n; ++i, ths += TURN_STEP_S) {
    int f = i % 2 ? 1 - lead : lead;
    double h = c->h + angle * (double)(i / 2 + 1) / n, pos[3];
    foot_target(p, f, c->x, h, pos);
    mocap__stance sw;
    memset(&sw, 0, sizeof sw);
    sw.beta_p = TURN_BETA_P;
    sw.beta_n = TURN_BETA_N;
    sw.bend = TURN_BEND;
    double tto = ths - TURN_SWING_S;
    int st = mocap__plan_step(p, f, tto - TURN_FOREFOOT_S, tto, ths, ths + TURN_FF_S, pos, h, &sw);
    if (st) return st;
  }
  a.ts1 = ths - TURN_STEP_S + TURN_FF_S;
  a.t1 = a.ts1 + SETTLE_S + UNLOCK_S;
  int st = add_act(p, &a);
  if (st) return st;
  c->t = a.t1;
  c->h = a.h1;
  return 0;
}

/* Sit-to-stand repetitions or squats: n_rep cycles after the unlock. */
static int plan_reps(mocap__plan *p, cursor *c, int kind, size_t n_rep) {
  mocap__act a = act_here(c, kind);
  a.tr0 = a.t0 + UNLOCK_S;
  a.n_rep = n_rep;
  double period = kind == MOCAP__ACT_STS ? STS_SIT_S + STS_SEAT_S + STS_RISE_S + STS_STAND_S
                                         : SQ_PERIOD_S;
  a.t1 = a.tr0 + (double)n_rep * period + UNLOCK_S;
  int st = add_act(p, &a);
  if (st) return st;
  c->t = a.t1;
  return 0;
}

/* One round of the mixed motion; r varies the still phases, the turns and
 * the walks so that rounds are not identical (choice). */
static int plan_mixed_round(mocap__plan *p, cursor *c, size_t r) {
  static const double still_a[6] = {4.0, 30.0, 8.0, 15.0, 3.0, 22.0};
  static const double still_b[6] = {2.0, 6.0, 3.0, 10.0, 2.5, 5.0};
  static const double still_c[6] = {12.0, 3.0, 25.0, 5.0, 18.0, 6.0};
  static const double turn_a[6] = {90.0, -135.0, 180.0, -90.0, 45.0, 120.0};
  static const double curve[6] = {45.0, -60.0, 30.0, -45.0, 75.0, -30.0};
  static const double speed[6] = {1.3, 1.2, 1.4, 1.1, 1.3, 1.25};
  size_t i = r % 6;
  int st;
  /* Walk out with a gentle curve, a U-turn (a tight turn while walking) and
   * back. */
  mocap__turn t1[3] = {{4.0, 3.0, curve[i] * DEG},
                       {9.0, 5.0, (i % 2 ? -180.0 : 180.0) * DEG},
                       {15.0, 3.0, -curve[i] * DEG}};
  if ((st = plan_walk(p, c, 20.0, speed[i], t1, 3, 0))) return st;
  c->t += still_a[i];
  if ((st = plan_turn(p, c, turn_a[i] * DEG))) return st;
  if ((st = plan_reps(p, c, MOCAP__ACT_STS, STS_REPS))) return st;
  c->t += still_b[i];
  if ((st = plan_reps(p, c, MOCAP__ACT_SQUAT, 5))) return st;
  c->t += 1.5;
  if ((st = plan_turn(p, c, (i % 2 ? 180.0 : -180.0) * DEG))) return st;
  /* A loop: two wide curves of opposite sense. */
  mocap__turn t2[2] = {{3.0, 6.0, 120.0 * DEG}, {11.0, 6.0, -120.0 * DEG}};
  if ((st = plan_walk(p, c, 22.0, speed[(i + 3) % 6], t2, 2, 0))) return st;
  c->t += still_c[i];
  return 0;
}

int mocap__plan_build(mocap__plan *p, const mocap_sim_options *opt, const double hip[2][3],
                      const double ball[3], mocap_error *err) {
  memset(p, 0, sizeof *p);
  memcpy(p->hip, hip, sizeof p->hip);
  p->ball[0] = ball[0] + TOE_LENGTH;
  p->ball[1] = 0.0;
  p->ball[2] = ball[2];
  /* The heel point lies on the sole below and behind the ankle (choice). */
  p->heel[0] = -HEEL_BACK;
  p->heel[1] = 0.0;
  p->heel[2] = ball[2];
  p->stride_s = STRIDE_S;
  p->h0 = 0.0;
  p->x0[0] = p->x0[1] = 0.0;
  cursor c = {opt->standing_s, {0.0, 0.0}, 0.0};
  /* Recording time 0 is plan time t_offset: the end of the standing phase
   * less the standing, or well into the first motion. */
  if (opt->no_still_start) {
    double into = opt->motion == MOCAP_SIM_SIT_TO_STAND ? UNLOCK_S + STS_SIT_S + STS_SEAT_S + 0.4 * STS_RISE_S
                : opt->motion == MOCAP_SIM_SQUAT ? UNLOCK_S + 0.25 * SQ_PERIOD_S
                : UNLOCK_S + WALK_RAMP_S + FIRST_HS_S + NO_STILL_INTO_S;
    p->t_offset = opt->standing_s + into;
  }
  p->t_end = p->t_offset + opt->duration_s + 1.0;
  int st = mocap__plan_feet_init(p);
  if (st) return mocap_error_set(err, MOCAP_E_NOMEM, NULL, 0, "simulator: out of memory");
  switch (opt->motion) {
    case MOCAP_SIM_WALK: st = plan_walk(p, &c, INFINITY, WALK_SPEED, NULL, 0, 1); break;
    case MOCAP_SIM_SQUAT: {
      size_t n = (size_t)ceil((p->t_end - c.t) / SQ_PERIOD_S) + 1;
      st = plan_reps(p, &c, MOCAP__ACT_SQUAT, n);
      break;
    }
    case MOCAP_SIM_SIT_TO_STAND:
      while (!st && c.t < p->t_end) {
        st = plan_reps(p, &c, MOCAP__ACT_STS, STS_REPS);
        c.t += STS_REST_S;
      }
      break;
    case MOCAP_SIM_MIXED:
      for (size_t r = 0; !st && c.t < p->t_end; ++r) st = plan_mixed_round(p, &c, r);
      break;
    case MOCAP_SIM_STATIC: break;
    default:
      return mocap_error_set(err, MOCAP_E_INVALID, NULL, 0, "simulator: motion %d has no plan",
                             (int)opt->motion);
  }
  if (st) return mocap_error_set(err, MOCAP_E_NOMEM, NULL, 0, "simulator: out of memory");
  return MOCAP_OK;
}

/* ---- the state at a time --------------------------------------------------- */

static void set_standing(mocap__act_state *s, const double x[2], double h) {
  memset(s, 0, sizeof *s);
  s->kind = -1;
  s->pos[0] = x[0];
  s->pos[1] = x[1];
  s->yaw = h;
}

/* Sit-to-stand: u (1 standing, 0 seated), the trunk lean and the arm reach
 * (0..1) at time tc into a repetition: sit down, sit, rise, stand. The trunk
 * leans forward while sitting down, and again from sitting to the end of
 * the rise, most at seat off. */
static void sts_cycle(double tc, double *u, double *lean, double *arm) {
  const double t_seat = STS_SIT_S, t_rise = t_seat + STS_SEAT_S, t_stand = t_rise + STS_RISE_S;
  *lean = *arm = 0.0;
  if (tc < t_seat) {
    double x = tc / STS_SIT_S;
    *u = 1.0 - mocap__plan_S(x);
    *lean = *arm = mocap__plan_bump(x, 0.0, 0.6, 1.0);
    return;
  }
  *u = tc < t_rise ? 0.0 : tc < t_stand ? mocap__plan_S((tc - t_rise) / STS_RISE_S) : 1.0;
  if (tc < t_stand) {
    double peak = STS_SEAT_S + STS_SEAT_OFF * STS_RISE_S;
    *lean = *arm = mocap__plan_bump(tc - t_seat, 0.0, peak, STS_SEAT_S + STS_RISE_S);
  }
}

static void reps_state(const mocap__plan *p, const mocap__act *a, double t, mocap__act_state *s) {
  (void)p;
  double u = 1.0, lean = 0.0, arm = 0.0, back, knee, tilt, lean_max, arm_max, elbow;
  if (a->kind == MOCAP__ACT_STS) {
    double per = STS_SIT_S + STS_SEAT_S + STS_RISE_S + STS_STAND_S, tt = t - a->tr0;
    if (tt > 0.0 && tt < per * (double)a->n_rep) sts_cycle(fmod(tt, per), &u, &lean, &arm);
    back = STS_BACK * (1.0 - u);
    knee = STS_KNEE;
    tilt = STS_TILT * lean;
    lean_max = STS_LEAN;
    arm_max = STS_ARM;
    elbow = STS_ELBOW;
  } else {
    double tt = t - a->tr0, d = 0.0;
    if (tt > 0.0 && tt < SQ_PERIOD_S * (double)a->n_rep) {
      double x = fmod(tt, SQ_PERIOD_S) / SQ_PERIOD_S;
      d = x < 0.5 ? mocap__plan_S(2.0 * x) : mocap__plan_S(2.0 - 2.0 * x);
    }
    u = 1.0 - d;
    lean = arm = d;
    back = SQ_BACK * d;
    knee = SQ_KNEE;
    tilt = SQ_TILT * d;
    lean_max = SQ_LEAN;
    arm_max = SQ_ARM;
    elbow = SQ_ELBOW;
  }
  s->pos[0] -= back * cos(a->h0);
  s->pos[1] -= back * sin(a->h0);
  s->tilt = tilt;
  s->lean = lean_max * lean;
  s->neck = -0.5 * (tilt + s->lean);
  s->arm_fwd = arm_max * arm;
  s->elbow = elbow * arm;
  for (int f = 0; f < 2; ++f) s->knee[f] = s->a * KNEE_MIN + (knee - KNEE_MIN) * (1.0 - u);
}

/* The pelvis faces half way between the feet while stepping, so the hips
 * turn by half the angle between the feet. */
static double feet_yaw(const mocap__plan *p, double t) {
  mocap__foot_state r, l;
  mocap__plan_foot(p, 0, t, &r);
  mocap__plan_foot(p, 1, t, &l);
  return 0.5 * (r.yaw + l.yaw);
}

void mocap__plan_state(const mocap__plan *p, double t, mocap__act_state *s) {
  /* The activity that started last at or before t. */
  size_t lo = 0, hi = p->n_act;
  if (hi == 0 || t < p->act[0].t0) {
    set_standing(s, p->x0, p->h0);
    return;
  }
  while (hi - lo > 1) {
    size_t mid = (lo + hi) / 2;
    if (p->act[mid].t0 <= t) lo = mid;
    else hi = mid;
  }
  const mocap__act *a = &p->act[lo];
  if (t >= a->t1) {
    set_standing(s, a->x1, a->h1);
    return;
  }
  set_standing(s, a->x0, a->h0);
  s->kind = a->kind;
  s->act = a;
  s->a = envelope(a, t);
  switch (a->kind) {
    case MOCAP__ACT_WALK: {
      double b = walk_speed_env(a, t), x[2];
      walk_path(p, a, t, x);
      double h = walk_heading(p, a, t), ph = (t - a->t_gs) / STRIDE_S;
      double c2 = cos(2.0 * PI * ph), s2 = sin(2.0 * PI * ph);
      double lat = -b * SWAY * s2; /* towards the stance leg */
      s->b = b;
      s->phase = ph;
      s->pos[0] = x[0] - sin(h) * lat;
      s->pos[1] = x[1] + cos(h) * lat;
      s->yaw = feet_yaw(p, t);
      s->rot = b * PELVIS_ROT * c2;            /* right side forward at right heel strike */
      s->tilt = b * PELVIS_TILT * cos(4.0 * PI * ph);
      s->obliq = -b * PELVIS_OBLIQ * s2;       /* the swing side drops */
      for (int f = 0; f < 2; ++f) s->knee[f] = s->a * KNEE_MIN;
      break;
    }
    case MOCAP__ACT_TURN: {
      double x = (t - a->ts0) / (a->ts1 - a->ts0);
      s->yaw = feet_yaw(p, t);
      s->twist = TURN_TWIST_S * a->angle * mocap__plan_dS(x) / (a->ts1 - a->ts0);
      for (int f = 0; f < 2; ++f) s->knee[f] = s->a * KNEE_MIN;
      break;
    }
    default: reps_state(p, a, t, s); break;
  }
}
