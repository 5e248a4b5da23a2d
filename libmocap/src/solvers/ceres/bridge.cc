// bridge.cc: the one C++ file of libmocap. It turns a mocap_problem into a
// ceres::Problem (quaternion manifold, robust losses, constant blocks, the
// constraints as weighted residuals), runs ceres::Solve and reports back in C
// (ceres_bridge.h). The penalty and augmented-Lagrangian loops that drive it
// are in constrained.c. No exception and no Ceres CHECK failure may leave
// this file: everything Ceres would CHECK is validated here first, and every
// entry point catches all exceptions.
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <memory>
#include <mutex>
#include <new>
#include <string>
#include <vector>

#include <ceres/ceres.h>
#include <ceres/version.h>
#include <glog/logging.h>

#include "mocap/ceres_bridge.h"
#include "mocap/quat.h"

// The internal interface used by constrained.c (declared there as well; this
// file owns the definitions). A context holds one ceres::Problem built once
// and re-solved with new constraint weights and shifts (warm starts).
extern "C" {
typedef struct mocap__ceres_ctx mocap__ceres_ctx;
int mocap__ceres_create(mocap_problem *p, const mocap_ceres_options *opt, mocap__ceres_ctx **out,
                        mocap_error *err);
void mocap__ceres_destroy(mocap__ceres_ctx **ctx);
double *mocap__ceres_shift(mocap__ceres_ctx *ctx);
void mocap__ceres_set_weight(mocap__ceres_ctx *ctx, double weight);
int mocap__ceres_run(mocap__ceres_ctx *ctx, int outer, mocap_ceres_summary *acc, int *user_stopped,
                     mocap_error *err);
}

namespace {

// q [+] delta = q (x) Exp(delta), the right (local) perturbation of quat.h:
// the same tangent as the hand-written solver, so a callback's ambient
// Jacobian means the same to both (its tangent part J * PlusJacobian).
class QuatManifold final : public ceres::Manifold {
 public:
  int AmbientSize() const override { return 4; }
  int TangentSize() const override { return 3; }
  bool Plus(const double *x, const double *delta, double *x_plus_delta) const override {
    mocap_quat_plus(x, delta, x_plus_delta);
    return std::isfinite(x_plus_delta[0]);
  }
  bool PlusJacobian(const double *x, double *jacobian) const override {
    mocap_quat_plus_jacobian(x, jacobian);
    return true;
  }
  // y [-] x = Log(x^* (x) y), the inverse of Plus.
  bool Minus(const double *y, const double *x, double *y_minus_x) const override {
    double xc[4], d[4];
    mocap_quat_conj(x, xc);
    mocap_quat_mul(xc, y, d);
    mocap_quat_log(d, y_minus_x);
    return true;
  }
  // 4 PlusJacobian^T: for a unit x the columns of PlusJacobian are orthogonal
  // with squared norm 1/4, so MinusJacobian * PlusJacobian = I as Ceres requires.
  bool MinusJacobian(const double *x, double *jacobian) const override {
    double P[12];
    mocap_quat_plus_jacobian(x, P);
    for (int i = 0; i < 3; ++i)
      for (int j = 0; j < 4; ++j) jacobian[4 * i + j] = 4.0 * P[3 * j + i];
    return true;
  }
};

const QuatManifold kQuatManifold;

// One residual or constraint term: the C callback, with, for constraints,
// r = sqrt(w) (c + shift) (sqrt_w and shift belong to the context and are
// changed only between solves, so concurrent evaluations only read them).
class TermCost final : public ceres::CostFunction {
 public:
  TermCost(mocap_cost_fn fn, void *user, int n_res, const std::vector<int> &sizes, const double *sqrt_w,
           const double *shift)
      : fn_(fn), user_(user), sqrt_w_(sqrt_w), shift_(shift) {
    set_num_residuals(n_res);
    *mutable_parameter_block_sizes() = sizes;
  }
  bool Evaluate(double const *const *parameters, double *residuals, double **jacobians) const override {
    // The callbacks take double ** (Ceres's C API shape) but only read it.
    if (!fn_(user_, const_cast<double **>(parameters), residuals, jacobians)) return false;
    if (!sqrt_w_) return true;
    const int m = num_residuals();
    const double s = *sqrt_w_;
    for (int i = 0; i < m; ++i) residuals[i] = s * (residuals[i] + (shift_ ? shift_[i] : 0.0));
    if (jacobians) {
      const std::vector<int32_t> &sizes = parameter_block_sizes();
      for (size_t b = 0; b < sizes.size(); ++b)
        if (jacobians[b])
          for (int k = 0; k < m * sizes[b]; ++k) jacobians[b][k] *= s;
    }
    return true;
  }

 private:
  mocap_cost_fn fn_;
  void *user_;
  const double *sqrt_w_;
  const double *shift_;
};

class Progress final : public ceres::IterationCallback {
 public:
  Progress(mocap_ceres_callback fn, void *user, int outer, const mocap_problem *p)
      : fn_(fn), user_(user), outer_(outer), p_(p) {}
  ceres::CallbackReturnType operator()(const ceres::IterationSummary &s) override {
    mocap_ceres_iteration it;
    it.outer_iteration = outer_;
    it.iteration = s.iteration;
    it.cost = s.cost;
    it.cost_change = s.cost_change;
    it.gradient_max_norm = s.gradient_max_norm;
    it.step_norm = s.step_norm;
    it.trust_region_radius = s.trust_region_radius;
    it.step_is_successful = s.step_is_successful ? 1 : 0;
    it.time_s = s.cumulative_time_in_seconds;
    // The problem's own cost and violation at the iterate (the blocks hold
    // it: update_state_every_iteration), so that a history compares with
    // final_cost; NAN when they cannot be evaluated.
    it.objective = it.max_violation = NAN;
    if (mocap_problem_evaluate(p_, &it.objective, &it.max_violation) != MOCAP_OK) it.objective = it.max_violation = NAN;
    if (fn_(user_, &it)) {
      stopped = true;
      // Keeps the current iterate (SOLVER_ABORT would report a failure).
      return ceres::SOLVER_TERMINATE_SUCCESSFULLY;
    }
    return ceres::SOLVER_CONTINUE;
  }
  bool stopped = false;

 private:
  mocap_ceres_callback fn_;
  void *user_;
  int outer_;
  const mocap_problem *p_;
};

std::once_flag glog_once;

// glog writes to stderr only (never log files), and only what the verbosity
// asks for. An application that initialised glog itself keeps its setup.
void setup_logging(int verbosity) {
  std::call_once(glog_once, [] {
    FLAGS_logtostderr = true;
    FLAGS_minloglevel = google::GLOG_FATAL;
    if (!google::IsGoogleLoggingInitialized()) google::InitGoogleLogging("mocap");
  });
  // The flags are process-wide: write them only when they change, so that
  // concurrent solves with the same verbosity (mocap batch) never race.
  const int level = verbosity <= 0 ? google::GLOG_FATAL : verbosity == 1 ? google::GLOG_WARNING : google::GLOG_INFO;
  const int v = verbosity >= 3 ? 3 : verbosity == 2 ? 1 : 0;
  if (!FLAGS_logtostderr) FLAGS_logtostderr = true;
  if (FLAGS_minloglevel != level) FLAGS_minloglevel = level;
  if (FLAGS_stderrthreshold != level) FLAGS_stderrthreshold = level;
  if (FLAGS_v != v) FLAGS_v = v;
}

ceres::LinearSolverType to_ceres(mocap_ceres_linear_solver s) {
  switch (s) {
    case MOCAP_CERES_DENSE_QR: return ceres::DENSE_QR;
    case MOCAP_CERES_DENSE_NORMAL_CHOLESKY: return ceres::DENSE_NORMAL_CHOLESKY;
    case MOCAP_CERES_SPARSE_SCHUR: return ceres::SPARSE_SCHUR;
    case MOCAP_CERES_ITERATIVE_SCHUR: return ceres::ITERATIVE_SCHUR;
    case MOCAP_CERES_CGNR: return ceres::CGNR;
    case MOCAP_CERES_SPARSE_NORMAL_CHOLESKY:
    default: return ceres::SPARSE_NORMAL_CHOLESKY;
  }
}

ceres::SparseLinearAlgebraLibraryType to_ceres(mocap_ceres_sparse_library s) {
  switch (s) {
    case MOCAP_CERES_CX_SPARSE: return ceres::CX_SPARSE;
    case MOCAP_CERES_ACCELERATE_SPARSE: return ceres::ACCELERATE_SPARSE;
    case MOCAP_CERES_EIGEN_SPARSE: return ceres::EIGEN_SPARSE;
    case MOCAP_CERES_SUITE_SPARSE:
    default: return ceres::SUITE_SPARSE;
  }
}

const char *sparse_name(mocap_ceres_sparse_library s) {
  switch (s) {
    case MOCAP_CERES_SUITE_SPARSE: return "suite-sparse";
    case MOCAP_CERES_CX_SPARSE: return "cx-sparse";
    case MOCAP_CERES_ACCELERATE_SPARSE: return "accelerate-sparse";
    case MOCAP_CERES_EIGEN_SPARSE: return "eigen-sparse";
  }
  return "?";
}

ceres::Solver::Options solver_options(const mocap_ceres_options &o) {
  ceres::Solver::Options so;
  so.linear_solver_type = to_ceres(o.linear_solver);
  so.sparse_linear_algebra_library_type = to_ceres(o.sparse_library);
  so.trust_region_strategy_type = o.trust_region == MOCAP_CERES_DOGLEG ? ceres::DOGLEG : ceres::LEVENBERG_MARQUARDT;
  so.num_threads = o.threads;
  so.max_num_iterations = o.max_iterations;
  so.max_solver_time_in_seconds = o.time_limit_s;
  so.function_tolerance = o.function_tol;
  so.gradient_tolerance = o.gradient_tol;
  so.parameter_tolerance = o.parameter_tol;
  so.logging_type = o.verbosity >= 2 ? ceres::PER_MINIMIZER_ITERATION : ceres::SILENT;
  so.minimizer_progress_to_stdout = false;  // the library never prints to stdout
  return so;
}

bool uses_sparse_library(mocap_ceres_linear_solver s) {
  return s == MOCAP_CERES_SPARSE_NORMAL_CHOLESKY || s == MOCAP_CERES_SPARSE_SCHUR;
}

int validate(const mocap_ceres_options *o, mocap_error *err) {
  const char *what = "ceres options";
  if (!o) return mocap_error_set(err, MOCAP_E_INVALID, NULL, 0, "%s: NULL", what);
  if ((int)o->linear_solver < 0 || (int)o->linear_solver > (int)MOCAP_CERES_CGNR)
    return mocap_error_set(err, MOCAP_E_INVALID, NULL, 0, "%s: linear_solver %d is not a known linear solver", what,
                           (int)o->linear_solver);
  if ((int)o->sparse_library < 0 || (int)o->sparse_library > (int)MOCAP_CERES_EIGEN_SPARSE)
    return mocap_error_set(err, MOCAP_E_INVALID, NULL, 0, "%s: sparse_library %d is not a known library", what,
                           (int)o->sparse_library);
  if (o->trust_region != MOCAP_CERES_LEVENBERG_MARQUARDT && o->trust_region != MOCAP_CERES_DOGLEG)
    return mocap_error_set(err, MOCAP_E_INVALID, NULL, 0, "%s: trust_region %d is not LM or dogleg", what,
                           (int)o->trust_region);
  if (o->threads < 1)
    return mocap_error_set(err, MOCAP_E_INVALID, NULL, 0, "%s: threads must be >= 1 (got %d)", what, o->threads);
  if (o->max_iterations < 1)
    return mocap_error_set(err, MOCAP_E_INVALID, NULL, 0, "%s: max_iterations must be >= 1 (got %d)", what,
                           o->max_iterations);
  if (!(o->time_limit_s > 0))
    return mocap_error_set(err, MOCAP_E_INVALID, NULL, 0, "%s: time_limit_s must be > 0 (got %g)", what,
                           o->time_limit_s);
  const struct {
    const char *name;
    double v;
  } tols[3] = {{"function_tol", o->function_tol}, {"gradient_tol", o->gradient_tol}, {"parameter_tol", o->parameter_tol}};
  for (const auto &t : tols)
    if (!(t.v >= 0) || !std::isfinite(t.v))
      return mocap_error_set(err, MOCAP_E_INVALID, NULL, 0, "%s: %s must be a finite number >= 0 (got %g)", what,
                             t.name, t.v);
  if (o->verbosity < 0 || o->verbosity > 3)
    return mocap_error_set(err, MOCAP_E_INVALID, NULL, 0, "%s: verbosity must be 0..3 (got %d)", what, o->verbosity);
  if (o->constraints != MOCAP_CERES_AL && o->constraints != MOCAP_CERES_PENALTY)
    return mocap_error_set(err, MOCAP_E_INVALID, NULL, 0, "%s: constraints %d is not AL or PENALTY", what,
                           (int)o->constraints);
  if (!(o->penalty_weight > 0) || !std::isfinite(o->penalty_weight))
    return mocap_error_set(err, MOCAP_E_INVALID, NULL, 0, "%s: penalty_weight must be > 0 (got %g)", what,
                           o->penalty_weight);
  if (!(o->constraint_tol > 0) || !std::isfinite(o->constraint_tol))
    return mocap_error_set(err, MOCAP_E_INVALID, NULL, 0, "%s: constraint_tol must be > 0 (got %g)", what,
                           o->constraint_tol);
  if (!(o->al_initial_penalty > 0) || !std::isfinite(o->al_initial_penalty))
    return mocap_error_set(err, MOCAP_E_INVALID, NULL, 0, "%s: al_initial_penalty must be > 0 (got %g)", what,
                           o->al_initial_penalty);
  if (!(o->al_penalty_growth > 1) || !std::isfinite(o->al_penalty_growth))
    return mocap_error_set(err, MOCAP_E_INVALID, NULL, 0, "%s: al_penalty_growth must be > 1 (got %g)", what,
                           o->al_penalty_growth);
  if (!(o->al_violation_decrease >= 1) || !std::isfinite(o->al_violation_decrease))
    return mocap_error_set(err, MOCAP_E_INVALID, NULL, 0, "%s: al_violation_decrease must be >= 1 (got %g)", what,
                           o->al_violation_decrease);
  if (!(o->al_max_penalty >= o->al_initial_penalty) || !std::isfinite(o->al_max_penalty))
    return mocap_error_set(err, MOCAP_E_INVALID, NULL, 0,
                           "%s: al_max_penalty must be finite and >= al_initial_penalty (got %g < %g)", what,
                           o->al_max_penalty, o->al_initial_penalty);
  if (o->al_max_outer < 1)
    return mocap_error_set(err, MOCAP_E_INVALID, NULL, 0, "%s: al_max_outer must be >= 1 (got %d)", what,
                           o->al_max_outer);
  if (uses_sparse_library(o->linear_solver) && !ceres::IsSparseLinearAlgebraLibraryTypeAvailable(to_ceres(o->sparse_library)))
    return mocap_error_set(err, MOCAP_E_INVALID, NULL, 0,
                           "%s: linear_solver %s needs the sparse library %s, which Ceres %s was built without", what,
                           mocap_ceres_linear_solver_name(o->linear_solver), sparse_name(o->sparse_library),
                           CERES_VERSION_STRING);
  std::string msg;
  if (!solver_options(*o).IsValid(&msg))
    return mocap_error_set(err, MOCAP_E_INVALID, NULL, 0, "%s: Ceres rejects them: %s", what, msg.c_str());
  return MOCAP_OK;
}

// Ceres CHECK-fails on memory shared by two parameter blocks; refuse it here.
int check_blocks(const mocap_problem *p, mocap_error *err) {
  const int n = mocap_problem_num_blocks(p);
  std::vector<std::pair<const double *, int>> spans;
  spans.reserve((size_t)n);
  for (int b = 0; b < n; ++b) {
    mocap_block_info bi;
    if (mocap_problem_block_info(p, b, &bi) != MOCAP_OK)
      return mocap_error_set(err, MOCAP_E_INVALID, NULL, 0, "ceres: block %d: cannot read it", b);
    if (!bi.values)
      return mocap_error_set(err, MOCAP_E_INVALID, NULL, 0, "ceres: block %d: values is NULL", b);
    if (bi.size < 1 || bi.size > MOCAP_PROBLEM_MAX_BLOCK_SIZE ||
        (bi.type == MOCAP_BLOCK_QUATERNION && bi.size != 4))
      return mocap_error_set(err, MOCAP_E_INVALID, NULL, 0, "ceres: block %d: bad size %d", b, bi.size);
    for (int k = 0; k < bi.size; ++k)
      if (!std::isfinite(bi.values[k]))
        return mocap_error_set(err, MOCAP_NAN, NULL, 0, "ceres: block %d: value %d is not finite", b, k);
    if (bi.type == MOCAP_BLOCK_QUATERNION) {
      const double *q = bi.values;
      const double nn = std::sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3]);
      if (std::fabs(nn - 1.0) > 1e-6)
        return mocap_error_set(err, MOCAP_E_INVALID, NULL, 0, "ceres: block %d: quaternion norm %.9g is not 1", b,
                               nn);
    }
    spans.emplace_back(bi.values, bi.size);
  }
  std::sort(spans.begin(), spans.end());
  for (size_t i = 1; i < spans.size(); ++i)
    if (spans[i - 1].first + spans[i - 1].second > spans[i].first)
      return mocap_error_set(err, MOCAP_E_INVALID, NULL, 0, "ceres: two parameter blocks share memory");
  return MOCAP_OK;
}

}  // namespace

struct mocap__ceres_ctx {
  mocap_problem *p = nullptr;
  mocap_ceres_options opt{};
  std::unique_ptr<ceres::Problem> problem;
  double sqrt_w = 1.0;
  std::vector<double> shift;  // one per constraint row, in constraint-term order
};

extern "C" {

MOCAP_API mocap_ceres_options mocap_ceres_options_default(void) {
  mocap_ceres_options o;
  std::memset(&o, 0, sizeof o);
  o.linear_solver = MOCAP_CERES_SPARSE_NORMAL_CHOLESKY;
  o.sparse_library = MOCAP_CERES_SUITE_SPARSE;
  o.trust_region = MOCAP_CERES_LEVENBERG_MARQUARDT;
  o.threads = MOCAP_CERES_DEFAULT_THREADS;
  o.max_iterations = MOCAP_CERES_DEFAULT_MAX_ITERATIONS;
  o.time_limit_s = MOCAP_CERES_DEFAULT_TIME_LIMIT_S;
  o.function_tol = MOCAP_CERES_DEFAULT_FUNCTION_TOL;
  o.gradient_tol = MOCAP_CERES_DEFAULT_GRADIENT_TOL;
  o.parameter_tol = MOCAP_CERES_DEFAULT_PARAMETER_TOL;
  o.verbosity = 0;
  o.constraints = MOCAP_CERES_AL;
  o.penalty_weight = MOCAP_CERES_DEFAULT_PENALTY_WEIGHT;
  o.constraint_tol = 1e-9;  // MOCAP_GN_DEFAULT_CONSTRAINT_TOL (gn.h), not included to keep the solvers apart
  o.al_initial_penalty = MOCAP_CERES_DEFAULT_AL_INITIAL_PENALTY;
  o.al_penalty_growth = MOCAP_CERES_DEFAULT_AL_PENALTY_GROWTH;
  o.al_violation_decrease = MOCAP_CERES_DEFAULT_AL_VIOLATION_DECREASE;
  o.al_max_penalty = MOCAP_CERES_DEFAULT_AL_MAX_PENALTY;
  o.al_max_outer = MOCAP_CERES_DEFAULT_AL_MAX_OUTER;
  return o;
}

MOCAP_API int mocap_ceres_options_validate(const mocap_ceres_options *opt, mocap_error *err) {
  try {
    return validate(opt, err);
  } catch (...) {
    return mocap_error_set(err, MOCAP_E_INTERNAL, NULL, 0, "ceres options: unexpected C++ exception");
  }
}

MOCAP_API const char *mocap_ceres_linear_solver_name(mocap_ceres_linear_solver s) {
  switch (s) {
    case MOCAP_CERES_SPARSE_NORMAL_CHOLESKY: return "sparse-normal-cholesky";
    case MOCAP_CERES_DENSE_QR: return "dense-qr";
    case MOCAP_CERES_DENSE_NORMAL_CHOLESKY: return "dense-normal-cholesky";
    case MOCAP_CERES_SPARSE_SCHUR: return "sparse-schur";
    case MOCAP_CERES_ITERATIVE_SCHUR: return "iterative-schur";
    case MOCAP_CERES_CGNR: return "cgnr";
  }
  return "unknown";
}

MOCAP_API const char *mocap_ceres_version(void) { return CERES_VERSION_STRING; }

MOCAP_API int mocap_ceres_manifold_plus(const double x[4], const double delta[3], double out[4]) {
  return kQuatManifold.Plus(x, delta, out) ? 1 : 0;
}
MOCAP_API int mocap_ceres_manifold_plus_jacobian(const double x[4], double J[12]) {
  return kQuatManifold.PlusJacobian(x, J) ? 1 : 0;
}
MOCAP_API int mocap_ceres_manifold_minus(const double y[4], const double x[4], double delta[3]) {
  return kQuatManifold.Minus(y, x, delta) ? 1 : 0;
}
MOCAP_API int mocap_ceres_manifold_minus_jacobian(const double x[4], double J[12]) {
  return kQuatManifold.MinusJacobian(x, J) ? 1 : 0;
}

void mocap__ceres_destroy(mocap__ceres_ctx **ctx) {
  if (!ctx || !*ctx) return;
  try {
    delete *ctx;
  } catch (...) {
  }
  *ctx = nullptr;
}

int mocap__ceres_create(mocap_problem *p, const mocap_ceres_options *opt, mocap__ceres_ctx **out, mocap_error *err) {
  *out = nullptr;
  mocap__ceres_ctx *ctx = nullptr;
  int st = MOCAP_OK;
  try {
    st = validate(opt, err);
    if (st != MOCAP_OK) return st;
    if ((st = check_blocks(p, err)) != MOCAP_OK) return st;
    ctx = new mocap__ceres_ctx;
    ctx->p = p;
    ctx->opt = *opt;
    ctx->shift.assign(mocap_problem_num_constraints(p), 0.0);
    ceres::Problem::Options po;
    po.manifold_ownership = ceres::DO_NOT_TAKE_OWNERSHIP;  // one shared, static manifold
    ctx->problem.reset(new ceres::Problem(po));
    const int nb = mocap_problem_num_blocks(p);
    std::vector<mocap_block_info> blocks((size_t)nb);
    for (int b = 0; b < nb; ++b) mocap_problem_block_info(p, b, &blocks[(size_t)b]);
    const int nr = mocap_problem_num_residual_blocks(p), nc = mocap_problem_num_constraint_blocks(p);
    size_t con_row = 0;
    for (int k = 0; k < nr + nc; ++k) {
      const bool is_con = k >= nr;
      mocap_term_info ti;
      if ((is_con ? mocap_problem_constraint_info(p, k - nr, &ti) : mocap_problem_residual_info(p, k, &ti)) !=
          MOCAP_OK) {
        st = mocap_error_set(err, MOCAP_E_INVALID, NULL, 0, "ceres: %s %d: cannot read it",
                             is_con ? "constraint" : "term", is_con ? k - nr : k);
        break;
      }
      // Problem.c has checked these already; Ceres would CHECK-fail on them.
      if (!ti.fn || ti.n_residuals < 1 || ti.n_residuals > MOCAP_PROBLEM_MAX_RESIDUALS || ti.n_blocks < 1 ||
          ti.n_blocks > MOCAP_PROBLEM_MAX_TERM_BLOCKS) {
        st = mocap_error_set(err, MOCAP_E_INVALID, NULL, 0, "ceres: %s %d: bad callback or sizes",
                             is_con ? "constraint" : "term", is_con ? k - nr : k);
        break;
      }
      std::vector<int> sizes((size_t)ti.n_blocks);
      std::vector<double *> params((size_t)ti.n_blocks);
      for (int i = 0; i < ti.n_blocks; ++i) {
        const int b = ti.blocks[i];
        if (b < 0 || b >= nb) {
          st = mocap_error_set(err, MOCAP_E_INVALID, NULL, 0, "ceres: term %d: block index %d out of range", k, b);
          break;
        }
        for (int j = 0; j < i; ++j)
          if (ti.blocks[j] == b) {
            st = mocap_error_set(err, MOCAP_E_INVALID, NULL, 0, "ceres: term %d: block %d appears twice", k, b);
            break;
          }
        sizes[(size_t)i] = blocks[(size_t)b].size;
        params[(size_t)i] = blocks[(size_t)b].values;
      }
      if (st != MOCAP_OK) break;
      ceres::LossFunction *loss = nullptr;
      if (!is_con && ti.loss.type != MOCAP_LOSS_NONE) {
        // Ceres's losses take a = scale and use b = a^2, as problem.h defines them.
        const double a = ti.loss.scale;
        if (!(a > 0)) {
          st = mocap_error_set(err, MOCAP_E_INVALID, NULL, 0, "ceres: term %d: loss scale must be > 0 (got %g)", k, a);
          break;
        }
        switch (ti.loss.type) {
          case MOCAP_LOSS_HUBER: loss = new ceres::HuberLoss(a); break;
          case MOCAP_LOSS_CAUCHY: loss = new ceres::CauchyLoss(a); break;
          case MOCAP_LOSS_SOFT_L1: loss = new ceres::SoftLOneLoss(a); break;
          default:
            st = mocap_error_set(err, MOCAP_E_INVALID, NULL, 0, "ceres: term %d: unknown loss %d", k, (int)ti.loss.type);
        }
        if (st != MOCAP_OK) break;
      }
      ceres::CostFunction *cf =
          new TermCost(ti.fn, ti.user, ti.n_residuals, sizes, is_con ? &ctx->sqrt_w : nullptr,
                       is_con ? ctx->shift.data() + con_row : nullptr);
      if (is_con) con_row += (size_t)ti.n_residuals;
      ctx->problem->AddResidualBlock(cf, loss, params);
    }
    if (st == MOCAP_OK) {
      for (int b = 0; b < nb; ++b) {
        const mocap_block_info &bi = blocks[(size_t)b];
        if (!ctx->problem->HasParameterBlock(bi.values)) continue;  // in no term: nothing to solve for
        if (bi.type == MOCAP_BLOCK_QUATERNION)
          ctx->problem->SetManifold(bi.values, const_cast<QuatManifold *>(&kQuatManifold));
        if (bi.constant) ctx->problem->SetParameterBlockConstant(bi.values);
      }
      *out = ctx;
      return MOCAP_OK;
    }
    delete ctx;
    return st;
  } catch (const std::bad_alloc &) {
    delete ctx;
    return mocap_error_set(err, MOCAP_E_NOMEM, NULL, 0, "ceres: out of memory building the problem");
  } catch (const std::exception &e) {
    delete ctx;
    return mocap_error_set(err, MOCAP_E_INTERNAL, NULL, 0, "ceres: building the problem: %s", e.what());
  } catch (...) {
    delete ctx;
    return mocap_error_set(err, MOCAP_E_INTERNAL, NULL, 0, "ceres: building the problem: unknown exception");
  }
}

double *mocap__ceres_shift(mocap__ceres_ctx *ctx) { return ctx->shift.data(); }

void mocap__ceres_set_weight(mocap__ceres_ctx *ctx, double weight) { ctx->sqrt_w = std::sqrt(weight); }

int mocap__ceres_run(mocap__ceres_ctx *ctx, int outer, mocap_ceres_summary *acc, int *user_stopped, mocap_error *err) {
  *user_stopped = 0;
  try {
    if (ctx->problem->NumResidualBlocks() == 0) {
      std::snprintf(acc->message, sizeof acc->message, "no residuals: nothing to solve");
      return MOCAP_OK;
    }
    setup_logging(ctx->opt.verbosity);
    ceres::Solver::Options so = solver_options(ctx->opt);
    std::unique_ptr<Progress> progress;
    if (ctx->opt.callback) {
      progress.reset(new Progress(ctx->opt.callback, ctx->opt.callback_user, outer, ctx->p));
      so.callbacks.push_back(progress.get());
      so.update_state_every_iteration = true;
    }
    std::string why;
    if (!so.IsValid(&why))
      return mocap_error_set(err, MOCAP_E_INVALID, NULL, 0, "ceres options: Ceres rejects them: %s", why.c_str());
    ceres::Solver::Summary s;
    ceres::Solve(so, ctx->problem.get(), &s);
    acc->iterations += s.num_successful_steps + s.num_unsuccessful_steps;
    acc->time_linear_s += s.linear_solver_time_in_seconds;
    acc->time_residual_s += s.residual_evaluation_time_in_seconds;
    acc->time_jacobian_s += s.jacobian_evaluation_time_in_seconds;
    acc->time_preprocess_s += s.preprocessor_time_in_seconds;
    std::snprintf(acc->message, sizeof acc->message, "%s: %s", ceres::TerminationTypeToString(s.termination_type),
                  s.message.c_str());
    if (progress && progress->stopped) *user_stopped = 1;
    switch (s.termination_type) {
      case ceres::CONVERGENCE:
      case ceres::USER_SUCCESS: return *user_stopped ? MOCAP_NOT_CONVERGED : MOCAP_OK;
      case ceres::NO_CONVERGENCE: return MOCAP_NOT_CONVERGED;
      case ceres::USER_FAILURE:
      case ceres::FAILURE:
      default:
        return mocap_error_set(err, MOCAP_E_INVALID, NULL, 0, "ceres: solve failed: %s", s.message.c_str());
    }
  } catch (const std::bad_alloc &) {
    return mocap_error_set(err, MOCAP_E_NOMEM, NULL, 0, "ceres: out of memory in the solve");
  } catch (const std::exception &e) {
    return mocap_error_set(err, MOCAP_E_INTERNAL, NULL, 0, "ceres: solve: %s", e.what());
  } catch (...) {
    return mocap_error_set(err, MOCAP_E_INTERNAL, NULL, 0, "ceres: solve: unknown exception");
  }
}

}  // extern "C"
