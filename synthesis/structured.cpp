// The structured gain: COBYLA on the epigraph of the worst normalized spec value; see
// structured.h.
#include "synthesis/structured.h"

#include <fmt/format.h>
#include <nlopt.h>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cmath>
#include <exception>
#include <limits>
#include <memory>
#include <stdexcept>
#include <thread>

#include "plant_models/errors.h"
#include "synthesis/design.h"
#include "synthesis/detail/parallel.h"
#include "synthesis/sample_generation.h"

namespace ccs {

namespace {

constexpr double kInf = std::numeric_limits<double>::infinity();
constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();
// The gap of the search's values, whose H-infinity parts are estimates (HinfMode::kEstimate,
// specs/hinf_norm.h): the gain the search keeps is certified below at the reported accuracy.
constexpr double kSearchRelTol = 1e-6;
constexpr double kPenalty = 1e6;  // normalized value of an unusable candidate

struct Entry {
  Eigen::Index row, col;
};

std::vector<Entry> structure(bool diagonal_pd, Eigen::Index n_u, Eigen::Index n_y) {
  std::vector<Entry> e;
  if (diagonal_pd) {
    for (Eigen::Index i = 0; i < n_u; ++i) e.push_back({i, i});
    for (Eigen::Index i = 0; i < n_u; ++i) e.push_back({i, n_u + i});
  } else {
    for (Eigen::Index i = 0; i < n_u; ++i)
      for (Eigen::Index j = 0; j < n_y; ++j) e.push_back({i, j});
  }
  return e;
}

struct Search {
  nlopt_opt opt = nullptr;
  std::exception_ptr error;  // an exception of a callback, rethrown after nlopt_optimize
  const SpecFile* spec = nullptr;
  const GeneralizedPlant* P = nullptr;
  std::vector<Entry> entries;
  Eigen::MatrixXd K0, S;
  int evaluations = 0;
  const ProgressFn* progress = nullptr;
  // The starts' searches run side by side: all of them count here, and only the search on
  // the calling thread reports (progress.h: progress is told from the calling thread).
  std::atomic<int>* evaluations_all = nullptr;
  std::thread::id reporter;
  double* reported = nullptr;  // the last fraction told, written by the reporter only
  int evaluations_total = 1;
  std::string what;
  HinfMode hinf = HinfMode::kEstimate;  // of the candidates' H-infinity values
  double best = kInf;
  Eigen::MatrixXd best_K;
  // The last point's normalized values (COBYLA asks for the constraints once per point).
  Eigen::VectorXd last_theta;
  std::vector<double> last_values;

  Eigen::MatrixXd gain(const double* theta) const {
    Eigen::MatrixXd K = Eigen::MatrixXd::Zero(K0.rows(), K0.cols());
    for (std::size_t i = 0; i < entries.size(); ++i) {
      const Entry& e = entries[i];
      K(e.row, e.col) = K0(e.row, e.col) + S(e.row, e.col) * theta[i];
    }
    return K;
  }

  const std::vector<double>& normalized(const double* theta) {
    const auto p = static_cast<Eigen::Index>(entries.size());
    const Eigen::Map<const Eigen::VectorXd> th(theta, p);
    if (last_theta.size() == p && last_theta == th) return last_values;
    ++evaluations;
    const int all = ++*evaluations_all;
    if (progress && *progress && std::this_thread::get_id() == reporter) {
      *reported = std::min(1.0, static_cast<double>(all) / static_cast<double>(evaluations_total));
      (*progress)(*reported, what);
    }
    const Eigen::MatrixXd K = gain(theta);
    std::vector<double> v;
    try {
      const StateSpace Ks = StateSpace::gain(K);
      v = search_values(*spec, *P, Ks, Ks, kSearchRelTol, nullptr, 1e300, nullptr, hinf);
    } catch (const NumericalError&) {
      v.clear();
    } catch (const InputError&) {
      v.clear();
    }
    const std::size_t n = spec->specs.size();
    last_values.assign(n, kPenalty);
    double worst = v.empty() ? kInf : 0.0;
    if (!v.empty())
      for (std::size_t k = 0; k < n; ++k) {
        last_values[k] = std::isfinite(v[k]) ? v[k] / spec->specs[k].max : kPenalty;
        worst = std::max(worst, last_values[k]);
      }
    if (worst < best) best = worst, best_K = K;
    last_theta = th;
    return last_values;
  }
};

double epigraph_objective(unsigned n, const double* x, double* grad, void* /*data*/) {
  if (grad) std::fill(grad, grad + n, 0.0);
  return x[n - 1];  // t
}

// NLopt is C: no exception may unwind through it. One is kept and rethrown after the search.
void epigraph_constraints(unsigned m, double* result, unsigned n, const double* x, double* grad,
                          void* data) {
  auto* s = static_cast<Search*>(data);
  if (grad) std::fill(grad, grad + m * n, 0.0);
  try {
    const std::vector<double>& v = s->normalized(x);
    for (unsigned k = 0; k < m; ++k) result[k] = v[k] - x[n - 1];
  } catch (...) {
    s->error = std::current_exception();
    nlopt_force_stop(s->opt);
    for (unsigned k = 0; k < m; ++k) result[k] = kPenalty;
  }
}

Eigen::MatrixXd scale_of(const Eigen::MatrixXd& K0) {
  Eigen::MatrixXd S = K0.cwiseAbs();
  for (Eigen::Index i = 0; i < S.rows(); ++i) {
    const double row = S.row(i).maxCoeff();
    for (Eigen::Index j = 0; j < S.cols(); ++j)
      if (S(i, j) == 0.0) S(i, j) = row > 0.0 ? 1e-3 * row : 1.0;
  }
  return S;
}

// The search from every start and the certification of its answer (structured_gain); hinf:
// of the candidates' H-infinity values. uncertified: whether a value of the answer could not
// be certified (NumericalError), which an estimate can hide from the search.
StructuredResult structured_search(
    const SpecFile& spec, const GeneralizedPlant& P,
    const std::vector<std::pair<std::string, Eigen::MatrixXd>>& starts, const ProgressFn& progress,
    HinfMode hinf, bool& uncertified) {
  uncertified = false;
  const auto t0 = std::chrono::steady_clock::now();
  StructuredResult out;
  const bool pd = spec.structured.diagonal_pd;
  out.form = pd ? "diagonal_pd" : "static";
  const std::size_t n_specs = spec.specs.size();
  const std::vector<Entry> entries = structure(pd, P.n_u(), P.n_y());
  const auto p = static_cast<unsigned>(entries.size());
  const int per_start =
      std::max(10, spec.structured.evaluations / std::max<int>(1, static_cast<int>(starts.size())));

  // The starts' searches are independent: one per core, each serial inside (its spec
  // evaluations find the pool busy), combined below in the order of the starts, so the result
  // is the serial one.
  struct StartRun {
    std::string name;
    Eigen::MatrixXd K_start;
    Search s;
    double f0 = kInf;
    nlopt_result rc = NLOPT_SUCCESS;
  };
  std::vector<StartRun> runs;
  for (const auto& [name, K_start] : starts)
    if (K_start.rows() == P.n_u() && K_start.cols() == P.n_y() && K_start.allFinite())
      runs.push_back({name, K_start, {}, kInf, NLOPT_SUCCESS});
  std::atomic<int> evaluations_all{0};
  const int evaluations_total = std::max(1, per_start * static_cast<int>(starts.size()));
  const std::thread::id caller = std::this_thread::get_id();
  double reported = 0.0;
  synthesis_detail::for_each_index_parallel(runs.size(), [&](std::size_t r) {
    StartRun& run = runs[r];
    Search& s = run.s;
    s.spec = &spec;
    s.P = &P;
    s.entries = entries;
    s.progress = &progress;
    s.evaluations_all = &evaluations_all;
    s.reporter = caller;
    s.reported = &reported;
    s.evaluations_total = evaluations_total;
    s.what = fmt::format("structured gain from {}", run.name);
    s.K0 = Eigen::MatrixXd::Zero(P.n_u(), P.n_y());
    for (const Entry& e : entries) s.K0(e.row, e.col) = run.K_start(e.row, e.col);  // projected
    s.S = scale_of(s.K0);
    std::vector<double> x(p + 1, 0.0);
    // The start's value certified (it is reported, and seeds the epigraph's t); COBYLA's first
    // evaluation, at the same point, reads it from the Search's last point.
    s.hinf = HinfMode::kCertified;
    const std::vector<double>& v0 = s.normalized(x.data());
    s.hinf = hinf;
    const double f0 = *std::max_element(v0.begin(), v0.end());
    run.f0 = f0;
    x[p] = f0;
    std::vector<double> lo(p + 1, -10.0), hi(p + 1, 10.0), step(p + 1, 0.05);
    lo[p] = 0.0;
    hi[p] = std::max(2.0 * kPenalty, 2.0 * f0);  // the start must lie inside the box
    step[p] = std::max(0.1 * f0, 1e-3);
    // NLopt is reentrant for separate nlopt_opt objects (COBYLA draws no random numbers).
    const std::unique_ptr<nlopt_opt_s, decltype(&nlopt_destroy)> owner(
        nlopt_create(NLOPT_LN_COBYLA, p + 1), &nlopt_destroy);
    nlopt_opt o = owner.get();
    if (!o) throw NumericalError("structured: NLopt could not create its COBYLA optimizer");
    s.opt = o;
    const std::vector<double> tol(n_specs, 1e-9);
    if (nlopt_set_lower_bounds(o, lo.data()) < 0 || nlopt_set_upper_bounds(o, hi.data()) < 0 ||
        nlopt_set_initial_step(o, step.data()) < 0 ||
        nlopt_set_min_objective(o, epigraph_objective, nullptr) < 0 ||
        nlopt_add_inequality_mconstraint(o, static_cast<unsigned>(n_specs), epigraph_constraints,
                                         &s, tol.data()) < 0 ||
        nlopt_set_maxeval(o, per_start) < 0 || nlopt_set_xtol_rel(o, 1e-7) < 0)
      throw NumericalError("structured: NLopt refused the COBYLA problem's settings");
    double fmin = 0.0;
    run.rc = nlopt_optimize(o, x.data(), &fmin);
    if (s.error) std::rethrow_exception(s.error);
  });
  // The calling thread's search may end first: the share spent, once all have ended.
  const double spent = std::min(
      1.0, static_cast<double>(evaluations_all.load()) / static_cast<double>(evaluations_total));
  if (progress && spent > reported) progress(spent, "structured gain");
  double best = kInf;
  for (const StartRun& run : runs) {
    out.evaluations += run.s.evaluations;
    if (run.rc < 0 && run.rc != NLOPT_ROUNDOFF_LIMITED)
      out.message += fmt::format("COBYLA from {} ended with NLopt code {}; ", run.name,
                                 static_cast<int>(run.rc));
    // The best point evaluated, whatever COBYLA's own iterate (it may end slightly infeasible).
    if (run.s.best < best) {
      best = run.s.best;
      out.K = run.s.best_K;
      out.start = run.name;
      out.start_value = run.f0;
      out.search_value = run.s.best;
    }
  }
  out.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  if (!std::isfinite(best)) {
    out.message += "no start gave a gain whose loops are stable: no structured gain";
    return out;
  }

  // Certified like K*: both loops, every spec, at the reported accuracy.
  const StateSpace Ks = StateSpace::gain(out.K);
  out.continuous.assign(n_specs, kNaN);
  out.sampled.assign(n_specs, kNaN);
  out.meets.assign(n_specs, false);
  out.sampled_meets.assign(n_specs, false);
  const ClosedLoop cl = closed_loop(P, Ks);
  out.stable = cl.internally_stable;
  SampledLoop sl;
  try {
    sl = sampled_closed_loop(P, Ks, 1.0 / spec.servo_rate_hz);
  } catch (const NumericalError& e) {
    sl.stable = false;
    sl.spectral_radius = kNaN;
    out.message += e.what();
  }
  out.sampled_stable = sl.stable;
  out.sampled_spectral_radius = sl.spectral_radius;
  // A value that cannot be certified (NumericalError) or does not apply (InputError, e.g. a
  // continuous H2 norm that a feedthrough makes infinite) is NaN with the reason: a result,
  // and the spec is then not met.
  for (std::size_t k = 0; k < n_specs; ++k) {
    try {
      if (out.stable) {
        const SpecValue v = evaluate_spec(spec.specs[k], cl.H);
        out.continuous[k] = v.value;
        out.meets[k] = spec_met(v.value, v.lower, spec.specs[k].max);
      }
    } catch (const std::runtime_error& e) {
      uncertified = uncertified || dynamic_cast<const NumericalError*>(&e) != nullptr;
      out.message += fmt::format("{} (continuous): {}; ", spec.specs[k].name, e.what());
    }
    try {
      if (out.sampled_stable) {
        const SpecValue v = evaluate_spec_sampled(spec.specs[k], sl);
        out.sampled[k] = v.value;
        out.sampled_meets[k] = spec_met(v.value, v.lower, spec.specs[k].max);
      }
    } catch (const std::runtime_error& e) {
      uncertified = uncertified || dynamic_cast<const NumericalError*>(&e) != nullptr;
      out.message += fmt::format("{} (sampled): {}; ", spec.specs[k].name, e.what());
    }
  }
  const bool sampled_domain = spec.domain == DesignDomain::kSampled;
  const std::vector<double>& dv = sampled_domain ? out.sampled : out.continuous;
  const std::vector<bool>& dm = sampled_domain ? out.sampled_meets : out.meets;
  // As for K*: in the continuous domain the gain must also hold the sampled loop stable.
  out.meets_all = out.sampled_stable && (sampled_domain || out.stable) &&
                  std::all_of(dm.begin(), dm.end(), [](bool b) { return b; });
  out.sampled_meets_all =
      out.sampled_stable &&
      std::all_of(out.sampled_meets.begin(), out.sampled_meets.end(), [](bool b) { return b; });
  out.worst_normalized = 0.0;
  for (std::size_t k = 0; k < n_specs; ++k)
    out.worst_normalized =
        std::max(out.worst_normalized, std::isfinite(dv[k]) ? dv[k] / spec.specs[k].max : kInf);
  return out;
}

}  // namespace

StructuredResult structured_gain(const SpecFile& spec, const GeneralizedPlant& P,
                                 const std::vector<std::pair<std::string, Eigen::MatrixXd>>& starts,
                                 const ProgressFn& progress, HinfMode search_hinf) {
  bool uncertified = false;
  StructuredResult out = structured_search(spec, P, starts, progress, search_hinf, uncertified);
  if (search_hinf == HinfMode::kEstimate && uncertified) {
    // The estimates led the search to a gain with a value that cannot be certified: search
    // again on certified values, in which such a gain scores as unusable (as every search did
    // before estimates).
    const int spent = out.evaluations;
    const double seconds = out.seconds;
    out = structured_search(spec, P, starts, progress, HinfMode::kCertified, uncertified);
    out.evaluations += spent;
    out.seconds += seconds;
  }
  return out;
}

}  // namespace ccs
