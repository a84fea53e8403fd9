// Generated LQR samples by column generation on the lambda LP; see sample_generation.h.
#include "synthesis/sample_generation.h"

#include <fmt/format.h>
#include <nlopt.h>

#include <Eigen/LU>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <exception>
#include <limits>
#include <memory>
#include <set>

#include "lp/lambda_lp.h"
#include "plant_models/errors.h"
#include "synthesis/design.h"
#include "synthesis/detail/parallel.h"

namespace ccs {

namespace {

constexpr double kInf = std::numeric_limits<double>::infinity();
// The gap of the values inside a search. Their H-infinity parts are estimates (HinfMode::
// kEstimate: AB13DD's peak times 1 + the gap, the number the certificate proves whenever its
// first try holds): a search visits ~150 candidates for each one it keeps, and the one it
// keeps is certified before the pool takes it.
constexpr double kSearchRelTol = 1e-3;
constexpr double kDecades = 2.0;  // search box: start +- this many decades per weight
// The measurement-noise weights of LQG samples move the filter's bandwidth only as their
// fourth root on a double integrator (omega_f ~ (W/V)^(1/4)), so their box is wider.
constexpr double kNoiseDecades = 4.0;

// The family the generation searches: LQR state feedback where the plant measures the whole
// state (C_y square and invertible, D_yu = 0), else LQG output feedback (lqr/lqg.h) with the
// measurement-noise intensity V searched beside Q.
struct Family {
  bool output_feedback = false;
  Eigen::MatrixXd r;     // R, fixed
  Eigen::MatrixXd w;     // LQG: W, fixed (the first LQG sample's, else I)
  Eigen::VectorXd v0;    // LQG: diag V of the default start
  Eigen::Index n_q = 0;  // theta = [log10 diag Q; log10 diag V (LQG)]
  Eigen::Index n_theta() const { return n_q + (output_feedback ? v0.size() : 0); }
};

bool measures_full_state(const GeneralizedPlant& P) {
  Eigen::FullPivLU<Eigen::MatrixXd> cy(P.C_y);
  return P.C_y.rows() == P.C_y.cols() && cy.isInvertible() && P.D_yu.isZero(0.0);
}

std::vector<double> scored_values(const SpecFile& spec, const GeneralizedPlant& P,
                                  const ControllerSpec& c, double rel_tol,
                                  const Eigen::VectorXd* prices, double abandon_above,
                                  double* partial = nullptr, HinfMode hinf = HinfMode::kCertified);

double priced_score(const std::vector<double>& v, const SpecFile& spec, const Eigen::VectorXd& y) {
  if (v.empty()) return kInf;
  double f = 0.0;
  for (std::size_t k = 0; k < v.size(); ++k) {
    if (!std::isfinite(v[k])) return kInf;
    f += y(static_cast<Eigen::Index>(k)) * v[k] / spec.specs[k].max;
  }
  return f;
}

struct SearchData {
  nlopt_opt opt = nullptr;
  std::exception_ptr error;  // an exception of a callback, rethrown after nlopt_optimize
  const SpecFile* spec = nullptr;
  const GeneralizedPlant* P = nullptr;
  const Eigen::VectorXd* prices = nullptr;
  const Family* family = nullptr;
  int evaluations = 0;
  const ProgressFn* progress = nullptr;
  int evaluations_before = 0;           // of the earlier searches
  int evaluations_total = 1;            // the whole budget
  std::string what;                     // "generating sample gen<i>"
  HinfMode hinf = HinfMode::kEstimate;  // of the candidates' H-infinity values
  double best = kInf;
  Eigen::VectorXd best_theta;
  std::vector<double> best_values;
};

ControllerSpec family_spec(const Eigen::VectorXd& theta, const Family& f, const std::string& name) {
  ControllerSpec c;
  c.name = name;
  c.key_path = "samples.generate";
  c.kind = f.output_feedback ? ControllerKind::kLqg : ControllerKind::kLqr;
  const auto pow10 = [](double t) { return std::pow(10.0, t); };
  c.q = theta.head(f.n_q).unaryExpr(pow10).asDiagonal();
  c.r = f.r;
  if (f.output_feedback) {
    c.w_noise = f.w;
    c.v_noise = theta.tail(theta.size() - f.n_q).unaryExpr(pow10).asDiagonal();
  }
  return c;
}

double search_objective_impl(unsigned n, const double* x, SearchData* d) {
  ++d->evaluations;
  if (d->progress && *d->progress)
    (*d->progress)(static_cast<double>(d->evaluations_before + d->evaluations) /
                       static_cast<double>(d->evaluations_total),
                   d->what);
  const Eigen::VectorXd theta = Eigen::Map<const Eigen::VectorXd>(x, n);
  std::vector<double> v;
  try {
    double partial = 0.0;
    v = scored_values(*d->spec, *d->P, family_spec(theta, *d->family, "candidate"), kSearchRelTol,
                      d->prices, 1.5 * d->best, &partial, d->hinf);
    if (!v.empty() && std::isfinite(d->best) && partial > 1.5 * d->best)
      return std::min(partial, 1e30);
  } catch (const InputError&) {
    v.clear();  // e.g. a weight so small that (A, B, Q) loses detectability: not a sample
  } catch (const NumericalError&) {
    v.clear();
  }
  const double f = priced_score(v, *d->spec, *d->prices);
  if (f < d->best) {
    d->best = f;
    d->best_theta = theta;
    d->best_values = v;
  }
  // Subplex needs finite values: an unusable candidate scores far above any usable one.
  return std::isfinite(f) ? f : 1e30;
}

// NLopt is C: no exception may unwind through it. One is kept and rethrown after the search.
double search_objective(unsigned n, const double* x, double* /*grad*/, void* data) {
  auto* d = static_cast<SearchData*>(data);
  try {
    return search_objective_impl(n, x, d);
  } catch (...) {
    d->error = std::current_exception();
    nlopt_force_stop(d->opt);
    return 1e30;
  }
}

// log10 of the positive entries of d, each floored at 1e-8 of the largest (log10 of 0 is not
// a start); zeros where d has no positive entry (weights of 1).
Eigen::VectorXd log_weights(const Eigen::VectorXd& d) {
  const double top = d.size() > 0 ? d.cwiseAbs().maxCoeff() : 0.0;
  if (!(top > 0.0) || !std::isfinite(top)) return Eigen::VectorXd::Zero(d.size());
  Eigen::VectorXd theta(d.size());
  for (Eigen::Index i = 0; i < d.size(); ++i) theta(i) = std::log10(std::max(d(i), 1e-8 * top));
  return theta;
}

// Start weights for a given sample: its own Q (LQR, LQG), else diag(C_y' K' R K C_y) of its DC
// gain; for the LQG family its own V, else the family's default.
Eigen::VectorXd start_theta(const GeneralizedPlant& P, const ControllerSpec& c, const Family& f) {
  const Eigen::MatrixXd& r = f.r;
  Eigen::VectorXd q;
  if (c.kind == ControllerKind::kLqr || c.kind == ControllerKind::kLqg) {
    q = c.q.diagonal();
  } else {
    const StateSpace k = c.kind == ControllerKind::kGain ? StateSpace::gain(c.gain) : c.dynamic;
    Eigen::MatrixXd K = k.D;  // with a pole at s = 0, its feedthrough
    try {
      K = dc_gain(k);
    } catch (const NumericalError&) {
    }
    const Eigen::MatrixXd KC = K * P.C_y;
    q = (KC.transpose() * r * KC).diagonal();
  }
  if (!f.output_feedback) return log_weights(q);
  Eigen::VectorXd theta(f.n_theta());
  theta.head(f.n_q) = log_weights(q);
  theta.tail(f.v0.size()) =
      log_weights(c.kind == ControllerKind::kLqg ? Eigen::VectorXd(c.v_noise.diagonal()) : f.v0);
  return theta;
}

LambdaResult solve_pool(const SpecFile& spec, const Eigen::MatrixXd& phi,
                        const std::vector<bool>& usable) {
  LambdaProblem lp;
  lp.phi = phi;
  lp.alpha.resize(static_cast<Eigen::Index>(spec.specs.size()));
  for (std::size_t k = 0; k < spec.specs.size(); ++k) {
    lp.alpha(static_cast<Eigen::Index>(k)) = spec.specs[k].max;
    lp.spec_names.push_back(spec.specs[k].name);
  }
  lp.usable = usable;
  lp.objective = LpObjective::kMaxMargin;
  lp.tie_break = LpTieBreak::kNone;  // only t and the prices are used
  return solve_lambda_lp(lp);
}

// The values of sample_spec_values, the frequency-domain specs first. With prices given, the
// evaluation is abandoned once the priced partial sum (every term >= 0) exceeds abandon_above:
// such a candidate is worse than the best one so far whatever its remaining values, and the
// remaining ones are the expensive ones on the slow loops a search also visits (a step peak of
// a loop with a 0.2 rad/s mode took seconds). Abandoned values are +inf, and the partial sum is
// returned in *partial.
std::vector<double> scored_values(const SpecFile& spec, const GeneralizedPlant& P,
                                  const ControllerSpec& c, double rel_tol,
                                  const Eigen::VectorXd* prices, double abandon_above,
                                  double* partial, HinfMode hinf) {
  const StateSpace K = sample_controller(spec, P, c);
  const StateSpace Kd = sample_controller_discrete(spec, P, c, K);
  return search_values(spec, P, K, Kd, rel_tol, prices, abandon_above, partial, hinf);
}

}  // namespace

std::vector<double> search_values(const SpecFile& spec, const GeneralizedPlant& P,
                                  const StateSpace& K, const StateSpace& Kd, double rel_tol,
                                  const Eigen::VectorXd* prices, double abandon_above,
                                  double* partial, HinfMode hinf) {
  // The sampled loop first: it is the cheaper test and the one a fast gain fails.
  const SampledLoop sl = sampled_closed_loop(P, Kd, 1.0 / spec.servo_rate_hz);
  if (!sl.stable) return {};
  const ClosedLoop cl = closed_loop(P, K);
  if (!cl.internally_stable) return {};
  const std::size_t n = spec.specs.size();
  std::vector<double> v(n, kInf);
  const bool sampled_domain = spec.domain == DesignDomain::kSampled;
  auto frequency_domain = [&](std::size_t k) {
    const MeasureKind m = spec.specs[k].measure;
    return m == MeasureKind::kHinf || m == MeasureKind::kRobust || m == MeasureKind::kH2;
  };
  std::vector<std::size_t> order;
  for (std::size_t k = 0; k < n; ++k)
    if (frequency_domain(k)) order.push_back(k);
  for (std::size_t k = 0; k < n; ++k)
    if (!frequency_domain(k)) order.push_back(k);
  // The frequency-domain values, which every candidate needs before it can be abandoned, on
  // all cores: one task per value (the sampled one first, it costs more), so the walk below
  // sees the serial evaluation's values and abandons at the same spec. A value past that spec
  // is computed in vain and dropped, with its exception: the result is the serial one.
  struct Task {
    std::size_t k;
    bool sampled;
  };
  std::vector<Task> tasks;
  std::vector<std::size_t> first_task(n);  // the spec's sampled task; its continuous one next
  for (const std::size_t k : order)
    if (frequency_domain(k)) {
      first_task[k] = tasks.size();
      tasks.push_back({k, true});
      if (!sampled_domain) tasks.push_back({k, false});
    }
  std::vector<double> task_value(tasks.size(), kInf);
  std::vector<std::exception_ptr> task_error(tasks.size());
  synthesis_detail::for_each_index_parallel(
      tasks.size(),
      [&](std::size_t i) {
        const MeasureSpec& m = spec.specs[tasks[i].k];
        try {
          task_value[i] = tasks[i].sampled ? evaluate_spec_sampled(m, sl, rel_tol, hinf).value
                                           : evaluate_spec(m, cl.H, rel_tol,
                                                           /*need_lower=*/false, hinf)
                                                 .value;
        } catch (...) {
          task_error[i] = std::current_exception();
        }
      },
      synthesis_detail::WhenPoolBusy::kThisThread);
  double sum = 0.0;
  for (const std::size_t k : order) {
    const MeasureSpec& m = spec.specs[k];
    if (frequency_domain(k)) {
      const std::size_t i = first_task[k];  // the sampled value's exception first (header)
      for (std::size_t j = i; j < i + (sampled_domain ? 1 : 2); ++j)
        if (task_error[j]) std::rethrow_exception(task_error[j]);
      v[k] = sampled_domain ? task_value[i] : std::max(task_value[i + 1], task_value[i]);
    } else if (sampled_domain) {
      v[k] = evaluate_spec_sampled(m, sl, rel_tol, hinf).value;
    } else {
      v[k] = evaluate_spec(m, cl.H, rel_tol, /*need_lower=*/false, hinf).value;
    }
    if (prices) {
      sum += (*prices)(static_cast<Eigen::Index>(k)) * v[k] / m.max;
      if (sum > abandon_above) break;
    }
  }
  if (partial) *partial = sum;
  return v;
}

std::vector<double> sample_spec_values(const SpecFile& spec, const GeneralizedPlant& P,
                                       const ControllerSpec& c, double rel_tol) {
  return scored_values(spec, P, c, rel_tol, nullptr, kInf);
}

SampleGenerationResult generate_samples(const SpecFile& spec, const GeneralizedPlant& P,
                                        const Eigen::MatrixXd& phi_given,
                                        const std::vector<bool>& usable_given,
                                        const ProgressFn& progress, HinfMode search_hinf) {
  const auto t0 = std::chrono::steady_clock::now();
  const auto& opt = spec.generation;
  const auto n_specs = static_cast<Eigen::Index>(spec.specs.size());
  const Eigen::Index n_x = P.n_x();
  SampleGenerationResult out;

  Family family;
  family.output_feedback = !measures_full_state(P);
  family.n_q = n_x;
  family.r = Eigen::MatrixXd::Identity(P.n_u(), P.n_u());
  for (const auto& c : spec.controllers)
    if (c.kind == ControllerKind::kLqr || c.kind == ControllerKind::kLqg) {
      family.r = c.r;
      break;
    }
  if (family.output_feedback) {
    family.w = Eigen::MatrixXd::Identity(P.n_w(), P.n_w());
    for (const auto& c : spec.controllers)
      if (c.kind == ControllerKind::kLqg) {
        family.w = c.w_noise;
        break;
      }
    // The default V: the measurement noise the plant itself models through D_yw (the intensity
    // W of its w channels reaching y directly), floored at 1e-8 of its largest entry; I where
    // the plant models none.
    const Eigen::VectorXd dv = (P.D_yw * family.w * P.D_yw.transpose()).diagonal();
    const double top = dv.size() > 0 ? dv.maxCoeff() : 0.0;
    family.v0 =
        top > 0.0 ? Eigen::VectorXd(dv.cwiseMax(1e-8 * top)) : Eigen::VectorXd::Ones(P.n_y());
  }
  const Eigen::Index n_theta = family.n_theta();
  std::set<std::string> names;
  for (const auto& c : spec.controllers) names.insert(c.name);
  auto fresh_name = [&](int i) {
    std::string nm = fmt::format("gen{}", i);
    while (names.count(nm)) nm += "'";
    names.insert(nm);
    return nm;
  };

  Eigen::MatrixXd phi = phi_given;
  std::vector<bool> usable = usable_given;
  std::vector<Eigen::VectorXd> starts;  // one per pool column
  for (const auto& c : spec.controllers) starts.push_back(start_theta(P, c, family));

  const bool any_usable = std::any_of(usable.begin(), usable.end(), [](bool b) { return b; });
  Eigen::VectorXd prices = Eigen::VectorXd::Constant(n_specs, 1.0 / static_cast<double>(n_specs));
  double t = kInf;
  if (any_usable) {
    const LambdaResult lr = solve_pool(spec, phi, usable);
    t = lr.worst_normalized;
    if (lr.spec_weights.size() == n_specs) prices = lr.spec_weights;
  }
  out.lp_start = t;
  const double goal = 1.0 - opt.target_margin;

  for (int g = 1; g <= opt.budget; ++g) {
    if (t <= goal) {
      out.stop_reason = fmt::format(
          "the LP bound {:.6g} is within the target margin ({:.3g} % below every threshold)", t,
          100.0 * opt.target_margin);
      break;
    }
    // The start: the pool member (given or generated) that scores best under the prices; with
    // no usable member, unit weights.
    Eigen::VectorXd theta0 = Eigen::VectorXd::Zero(n_theta);  // Q = I (and V = the default)
    if (family.output_feedback) theta0.tail(family.v0.size()) = log_weights(family.v0);
    double s0 = kInf;
    for (std::size_t j = 0; j < starts.size(); ++j) {
      if (!usable[j]) continue;
      std::vector<double> v(static_cast<std::size_t>(n_specs));
      for (Eigen::Index k = 0; k < n_specs; ++k)
        v[static_cast<std::size_t>(k)] = phi(k, static_cast<Eigen::Index>(j));
      const double s = priced_score(v, spec, prices);
      if (s < s0) s0 = s, theta0 = starts[j];
    }
    // The search prices: the LP's, with 10 % spread evenly. The LP's duals are often degenerate
    // (zero on specs that are not binding), and a search under them alone wanders where those
    // specs are violated by orders of magnitude (measured on the default spec: a contour
    // stiffness of 1e4 N/m/kg, 1000 times its threshold, at a price of 0) -- a sample no mix
    // can use, and slow loops whose step peaks cost seconds. Acceptance below uses the LP's own.
    const Eigen::VectorXd search_prices =
        0.9 * prices + Eigen::VectorXd::Constant(n_specs, 0.1 / static_cast<double>(n_specs));
    // One Subplex search from theta0, its candidates' H-infinity values in the mode given.
    const auto search = [&](HinfMode hinf) {
      SearchData d;
      d.hinf = hinf;
      d.spec = &spec;
      d.P = &P;
      d.prices = &search_prices;
      d.family = &family;
      d.progress = &progress;
      d.evaluations_before = out.evaluations;
      d.evaluations_total = std::max(1, opt.budget * opt.evaluations);
      d.what = fmt::format("generating sample {} of at most {}", g, opt.budget);
      const std::unique_ptr<nlopt_opt_s, decltype(&nlopt_destroy)> owner(
          nlopt_create(NLOPT_LN_SBPLX, static_cast<unsigned>(n_theta)), &nlopt_destroy);
      nlopt_opt o = owner.get();
      if (!o)
        throw NumericalError("samples.generate: NLopt could not create its Subplex optimizer");
      d.opt = o;
      Eigen::VectorXd box = Eigen::VectorXd::Constant(n_theta, kDecades);
      box.tail(n_theta - n_x).setConstant(kNoiseDecades);
      Eigen::VectorXd lo = theta0 - box, hi = theta0 + box;
      Eigen::VectorXd step = Eigen::VectorXd::Constant(n_theta, 0.5);  // half a decade
      nlopt_set_lower_bounds(o, lo.data());
      nlopt_set_upper_bounds(o, hi.data());
      nlopt_set_initial_step(o, step.data());
      nlopt_set_min_objective(o, search_objective, &d);
      nlopt_set_maxeval(o, opt.evaluations);
      nlopt_set_xtol_abs1(o, 1e-3);  // 0.2 % in a weight
      nlopt_set_ftol_rel(o, 1e-7);
      Eigen::VectorXd x = theta0;
      double fmin = 0.0;
      const nlopt_result rc = nlopt_optimize(o, x.data(), &fmin);
      if (d.error) std::rethrow_exception(d.error);
      if (rc < 0 && rc != NLOPT_ROUNDOFF_LIMITED && !std::isfinite(d.best))
        throw NumericalError(
            fmt::format("samples.generate: NLopt Subplex failed (code {})", static_cast<int>(rc)));
      d.opt = nullptr;  // owner ends here
      return d;
    };
    // With estimates (search_hinf, kSearchRelTol) the candidate the search keeps is certified
    // before the acceptance below and the pool use its values; where the certificate moves a
    // value (an estimate that missed a peak), the certified one counts. Where that candidate
    // cannot be certified at all, the search runs again on certified values, in which such a
    // candidate scores +inf (as every search did before estimates).
    SearchData d = search(search_hinf);
    if (search_hinf == HinfMode::kEstimate && std::isfinite(d.best)) {
      try {
        d.best_values = scored_values(spec, P, family_spec(d.best_theta, family, "candidate"),
                                      kSearchRelTol, nullptr, kInf);
      } catch (const std::runtime_error&) {  // NumericalError, InputError
        const int spent = d.evaluations;
        d = search(HinfMode::kCertified);
        d.evaluations += spent;
      }
    }
    out.evaluations += d.evaluations;
    // Improves the LP only if it scores below t under the LP's prices; 1e-6 relative keeps
    // rounding out.
    const double priced = priced_score(d.best_values, spec, prices);
    if (!(priced < t * (1.0 - 1e-6))) {
      out.stop_reason = fmt::format(
          "the search found no {} sample that scores below the LP bound {:.6g} under its dual "
          "prices (best {:.6g} after {} evaluations), so none that lowers it (a local search: "
          "not a proof that none exists)",
          family.output_feedback ? "LQG" : "LQR", t, priced, d.evaluations);
      break;
    }
    GeneratedSample gs;
    gs.controller = family_spec(d.best_theta, family, fresh_name(g));
    gs.controller.key_path = fmt::format("samples.generate[{}]", g - 1);
    gs.prices = prices;
    prices.maxCoeff(&gs.target_spec);
    gs.priced = priced;
    gs.lp_before = t;
    gs.evaluations = d.evaluations;
    // The new column, at the search's accuracy; run_design re-evaluates it at 1e-10.
    phi.conservativeResize(Eigen::NoChange, phi.cols() + 1);
    for (Eigen::Index k = 0; k < n_specs; ++k)
      phi(k, phi.cols() - 1) = d.best_values[static_cast<std::size_t>(k)];
    usable.push_back(true);
    starts.push_back(d.best_theta);
    const LambdaResult lr = solve_pool(spec, phi, usable);
    t = lr.worst_normalized;
    if (lr.spec_weights.size() == n_specs) prices = lr.spec_weights;
    gs.lp_after = t;
    out.samples.push_back(std::move(gs));
    if (g == opt.budget)
      out.stop_reason = fmt::format("the budget of {} generated samples is spent (LP bound {:.6g})",
                                    opt.budget, t);
  }
  if (t <= goal)
    out.stop_reason = fmt::format(
        "the LP bound {:.6g} is within the target margin ({:.3g} % below every threshold)", t,
        100.0 * opt.target_margin);
  out.lp_end = t;
  out.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  return out;
}

}  // namespace ccs
