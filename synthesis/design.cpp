#include "synthesis/design.h"

#include <fmt/format.h>

#include <Eigen/LU>
#include <algorithm>
#include <cmath>
#include <limits>

#include "lqr/lqr.h"
#include "plant_models/errors.h"
#include "specs/measures.h"

namespace ccs {

static_assert(kSpecTolerance == kLpFeasibilityTolerance, "one rule for bound and exact verdicts");

namespace {

// The plant whose "closed loop" with a controller C is the map v -> u of the loop
//   u = C e,  e = s_y (C_y x + D_yu u) + v,  x_dot = A x + B_u u.
// With s_y = +1 and C = K this is R = K (I - P_yu K)^-1 (Eq. 48); with s_y = -1 and C = R it
// is K = R (I + P_yu R)^-1 = (I + R P_yu)^-1 R (Eq. 53, push-through identity).
GeneralizedPlant injection_plant(const GeneralizedPlant& P, double s_y) {
  GeneralizedPlant g;
  g.kind = "injection";
  const auto nx = P.n_x(), nu = P.n_u(), ny = P.n_y();
  g.A = P.A;
  g.B_w = Eigen::MatrixXd::Zero(nx, ny);
  g.B_u = P.B_u;
  g.C_z = Eigen::MatrixXd::Zero(nu, nx);
  g.D_zw = Eigen::MatrixXd::Zero(nu, ny);
  g.D_zu = Eigen::MatrixXd::Identity(nu, nu);
  g.C_y = s_y * P.C_y;
  g.D_yw = Eigen::MatrixXd::Identity(ny, ny);
  g.D_yu = s_y * P.D_yu;
  g.w_names = P.y_names;
  g.u_names = P.u_names;
  g.z_names = P.u_names;
  g.y_names = P.y_names;
  return g;
}

}  // namespace

CombinationError combination_error(const StateSpace& H,
                                   const std::vector<std::pair<double, const StateSpace*>>& mix) {
  // ||G||_2^2 = (1/pi) int_0^inf ||G(jw)||_F^2 dw. Each system's frequency response is
  // evaluated on its own realization and the difference formed pointwise: a Gramian of the
  // stacked difference system would cancel catastrophically (floor ~ sqrt(eps) relative).
  // Gauss-Legendre on log-spaced panels spanning the poles by three decades either side, plus
  // the tails (flat below, ~1/w^2 above); a quadrature error of a few percent in the *size*
  // of a difference that is ~1e-12 of the reference does not affect the verdict.
  CombinationError out;
  Eigen::MatrixXd D_mix = Eigen::MatrixXd::Zero(H.n_outputs(), H.n_inputs());
  double w_min = std::numeric_limits<double>::infinity(), w_max = 0.0;
  auto span = [&](const StateSpace& s) {
    if (s.is_static()) return;
    const Eigen::VectorXcd p = poles(s);
    for (Eigen::Index i = 0; i < p.size(); ++i) {
      const double a = std::abs(p(i));
      if (a > 0.0) w_min = std::min(w_min, a), w_max = std::max(w_max, a);
    }
  };
  span(H);
  for (const auto& [l, s] : mix) {
    D_mix += l * s->D;
    span(*s);
  }
  const double d_ref = D_mix.cwiseAbs().maxCoeff();
  const double d_diff = (H.D - D_mix).cwiseAbs().maxCoeff();
  out.d_relative = d_ref > 0.0 ? d_diff / d_ref : d_diff;
  if (!(w_max > 0.0)) return out;  // all static: only the D terms matter
  const double lo = std::log10(w_min) - 3.0, hi = std::log10(w_max) + 3.0;
  const int panels = static_cast<int>(std::ceil((hi - lo) * 20.0));
  static constexpr double xg[5] = {-0.9061798459386640, -0.5384693101056831, 0.0,
                                   0.5384693101056831, 0.9061798459386640};
  static constexpr double wg[5] = {0.2369268850561891, 0.4786286704993665, 0.5688888888888889,
                                   0.4786286704993665, 0.2369268850561891};
  auto integrand = [&](double w, double& diff2, double& ref2) {
    Eigen::MatrixXcd g_mix = Eigen::MatrixXcd::Zero(H.n_outputs(), H.n_inputs());
    for (const auto& [l, s] : mix) g_mix += l * freq_response(*s, w);
    const Eigen::MatrixXcd g = freq_response(H, w);
    const Eigen::MatrixXcd dm = D_mix.cast<std::complex<double>>();
    diff2 = (g - g_mix - (H.D - D_mix).cast<std::complex<double>>()).squaredNorm();
    ref2 = (g_mix - dm).squaredNorm();
  };
  double diff_int = 0.0, ref_int = 0.0;
  const double h = (hi - lo) / panels;
  for (int k = 0; k < panels; ++k) {
    const double a = lo + k * h;
    for (int q = 0; q < 5; ++q) {
      const double u = a + 0.5 * h * (xg[q] + 1.0);
      const double w = std::pow(10.0, u);
      double d2, r2;
      integrand(w, d2, r2);
      const double jac = 0.5 * h * wg[q] * w * std::log(10.0);  // dw = w ln10 du
      diff_int += d2 * jac;
      ref_int += r2 * jac;
    }
  }
  double d2, r2;
  const double w_lo = std::pow(10.0, lo), w_hi = std::pow(10.0, hi);
  integrand(w_lo, d2, r2);
  diff_int += d2 * w_lo;
  ref_int += r2 * w_lo;
  integrand(w_hi, d2, r2);
  diff_int += d2 * w_hi;
  ref_int += r2 * w_hi;
  out.h2_relative = ref_int > 0.0 ? std::sqrt(diff_int / ref_int) : std::sqrt(diff_int);
  return out;
}

StateSpace r_parameterization(const GeneralizedPlant& plant, const StateSpace& K) {
  return closed_loop(injection_plant(plant, +1.0), K).H;  // Eq. (48)
}

StateSpace controller_from_r(const GeneralizedPlant& plant, const StateSpace& R) {
  return closed_loop(injection_plant(plant, -1.0), R).H;  // Eq. (53)
}

StateSpace combined_controller(const GeneralizedPlant& P, const std::vector<StateSpace>& samples,
                               const Eigen::VectorXd& lambda) {
  if (!P.D_yu.isZero(0.0))
    throw InputError("combined_controller: the structured K* realization needs D_yu = 0");
  if (lambda.size() != static_cast<Eigen::Index>(samples.size()))
    throw InputError("combined_controller: one weight per sample is needed");
  const auto nx = P.n_x(), nu = P.n_u(), ny = P.n_y();
  std::vector<std::size_t> used;
  for (std::size_t j = 0; j < samples.size(); ++j)
    if (lambda(static_cast<Eigen::Index>(j)) > 0.0) used.push_back(j);
  if (used.empty()) throw InputError("combined_controller: all weights are zero");
  // Full structured state s = [xi_1; xk_1; ...; xi_m; xk_m] (per used sample).
  Eigen::Index n_full = 0;
  std::vector<Eigen::Index> offset;
  for (auto j : used) {
    offset.push_back(n_full);
    n_full += nx + samples[j].n_states();
  }
  // u = sum_j lambda_j u_j, u_j = U_j s_j + D_kj y with U_j = [D_kj C_y, C_kj].
  Eigen::MatrixXd Cu = Eigen::MatrixXd::Zero(nu, n_full);
  Eigen::MatrixXd Du = Eigen::MatrixXd::Zero(nu, ny);
  for (std::size_t i = 0; i < used.size(); ++i) {
    const StateSpace& K = samples[used[i]];
    const double l = lambda(static_cast<Eigen::Index>(used[i]));
    Cu.block(0, offset[i], nu, nx) += l * K.D * P.C_y;
    Cu.block(0, offset[i] + nx, nu, K.n_states()) += l * K.C;
    Du += l * K.D;
  }
  Eigen::MatrixXd Af = Eigen::MatrixXd::Zero(n_full, n_full);
  Eigen::MatrixXd Bf = Eigen::MatrixXd::Zero(n_full, ny);
  for (std::size_t i = 0; i < used.size(); ++i) {
    const StateSpace& K = samples[used[i]];
    const Eigen::Index o = offset[i], nk = K.n_states();
    // xi_j' = A xi_j + B_u (u_j - u);  xk_j' = A_kj xk_j + B_kj (C_y xi_j + y)
    Af.block(o, o, nx, nx) += P.A + P.B_u * K.D * P.C_y;
    Af.block(o, o + nx, nx, nk) += P.B_u * K.C;
    Af.block(o, 0, nx, n_full) -= P.B_u * Cu;
    Bf.block(o, 0, nx, ny) += P.B_u * (K.D - Du);
    Af.block(o + nx, o, nk, nx) += K.B * P.C_y;
    Af.block(o + nx, o + nx, nk, nk) += K.A;
    Bf.block(o + nx, 0, nk, ny) += K.B;
  }
  // Restrict to the invariant subspace sum_j lambda_j xi_j = 0 (the common mode evolves as
  // d/dt sum lambda xi = A sum lambda xi whatever y is, and starts at 0): eliminate xi_last.
  const Eigen::Index o_last = offset.back();
  const double l_last = lambda(static_cast<Eigen::Index>(used.back()));
  const Eigen::Index n_red = n_full - nx;
  Eigen::MatrixXd T = Eigen::MatrixXd::Zero(n_full, n_red);  // full = T reduced
  Eigen::MatrixXd S = Eigen::MatrixXd::Zero(n_red, n_full);  // reduced = S full
  for (Eigen::Index r = 0, f = 0; f < n_full; ++f) {
    if (f >= o_last && f < o_last + nx) continue;
    T(f, r) = 1.0;
    S(r, f) = 1.0;
    ++r;
  }
  for (std::size_t i = 0; i + 1 < used.size(); ++i) {
    const double ratio = lambda(static_cast<Eigen::Index>(used[i])) / l_last;
    // xi_last = - sum_{j < last} (lambda_j / lambda_last) xi_j
    const Eigen::Index o = offset[i];
    const Eigen::Index r_o = o < o_last ? o : o - nx;
    T.block(o_last, r_o, nx, nx) = -ratio * Eigen::MatrixXd::Identity(nx, nx);
  }
  return StateSpace{S * Af * T, S * Bf, Cu * T, Du};
}

StateSpace sample_controller(const SpecFile& spec, const GeneralizedPlant& P,
                             const ControllerSpec& c, double* care_residual) {
  switch (c.kind) {
    case ControllerKind::kGain:
      return StateSpace::gain(c.gain);
    case ControllerKind::kStateSpace:
      return c.dynamic;
    case ControllerKind::kLqr: {
      // LQR (u = -K_lqr x) on (A, B_u); with y = C_y x the paper-convention gain u = K y is
      // K = -K_lqr C_y^-1 (see plant_models/generalized_plant.h).
      CareSolution sol;
      try {
        sol = lqr(P.A, P.B_u, c.q, c.r);
      } catch (const InputError& e) {
        throw InputError(fmt::format("{}: {}", spec.where(c.key_path + ".lqr"), e.what()));
      } catch (const NumericalError& e) {
        throw NumericalError(fmt::format("{}: {}", spec.where(c.key_path + ".lqr"), e.what()));
      }
      if (care_residual) *care_residual = sol.relative_residual;
      const Eigen::MatrixXd K = -sol.K * Eigen::FullPivLU<Eigen::MatrixXd>(P.C_y).inverse();
      return StateSpace::gain(K);
    }
  }
  throw InputError("unknown controller kind");
}

Stability sampled_loop_stability(const GeneralizedPlant& P, const StateSpace& Kd, double T) {
  const StateSpace Pd = discretize_zoh(P.p_yu(), T);
  // The discrete loop has the same algebra as the continuous one: reuse closed_loop() on a plant
  // whose "A" is the discrete transition matrix and judge its eigenvalues on the unit circle.
  GeneralizedPlant g = P;
  g.A = Pd.A;
  g.B_u = Pd.B;
  const StateSpace H = closed_loop(g, Kd).H;
  return discrete_stability(H.A);
}

double sampled_spectral_radius(const GeneralizedPlant& P, const StateSpace& Kd, double T) {
  return sampled_loop_stability(P, Kd, T).abscissa;
}

namespace {

void prune_negligible_weights(const LambdaProblem& lp, DesignResult& result) {
  // A weight of 1e-8 on a sample is LP rounding, not a design decision, but it makes K* carry
  // that sample's states (a static K* becomes a dynamic one whose near-cancelling modes cost
  // certificate accuracy). See kLambdaPrune (design.h).
  const Eigen::VectorXd& lam = result.lp.lambda;
  std::vector<std::string> pruned;
  LambdaProblem again = lp;
  for (Eigen::Index j = 0; j < lam.size(); ++j)
    if (lam(j) > 0.0 && lam(j) < kLambdaPrune) {
      again.usable[static_cast<std::size_t>(j)] = false;
      pruned.push_back(
          fmt::format("{} ({:.3g})", result.samples[static_cast<std::size_t>(j)].name, lam(j)));
    }
  if (pruned.empty()) return;
  LambdaResult r2;
  try {
    r2 = solve_lambda_lp(again);
  } catch (const NumericalError&) {
    return;  // keep the original answer
  }
  const double w1 = result.lp.worst_normalized, w2 = r2.worst_normalized;
  const bool as_good = (!result.lp.is_feasible() || r2.is_feasible()) &&
                       w2 <= w1 + kLambdaPrune * std::max(1.0, std::abs(w1));
  std::string list;
  for (const auto& p : pruned) list += (list.empty() ? "" : ", ") + p;
  if (!as_good) {
    result.notes.push_back(fmt::format(
        "negligible weights on {} were kept: without them the LP's worst normalized bound "
        "would rise from {:.9g} to {:.9g}",
        list, w1, w2));
    return;
  }
  result.notes.push_back(fmt::format(
      "negligible weights (below {:.0e}) on {} were pruned and the LP re-solved without them: "
      "worst normalized bound {:.9g} -> {:.9g}",
      kLambdaPrune, list, w1, w2));
  result.lp = std::move(r2);
}

}  // namespace

DesignResult run_design(const SpecFile& spec) {
  validate_design_inputs(spec);
  const auto n_specs = spec.specs.size();
  const auto n_samples = spec.controllers.size();
  DesignResult result;
  result.plant = spec.plant;
  if (spec.plant.kind == "pkm_linearized") {
    // Linearization check (issue: the design plant comes from the nonlinear machine model).
    LinearizationReport lin;
    LinearizationOptions o;
    o.mass_scale = spec.linearize_mass_scale;
    o.spindle_rpm = spec.verification->spindle_rpm;
    o.gyro_compensation = spec.verification->gyro_compensation;
    lin.mass_scale = o.mass_scale;
    lin.points = linearize_error_dynamics(spec.machine, spec.verification->make_path(),
                                          spec.linearize_at_s, o);
    for (const auto& p : lin.points) {
      lin.max_input_perturbation = std::max(lin.max_input_perturbation, p.input_perturbation);
      lin.max_deviation = std::max(lin.max_deviation, p.deviation);
    }
    for (const auto& m : spec.specs)
      if (m.measure == MeasureKind::kRobust) {
        lin.delta_D = m.delta_D;
        break;
      }
    result.plant = linearized_error_plant(spec.frenet, lin.points.front());
    if (lin.delta_D >= 0.0 && lin.max_input_perturbation > lin.delta_D)
      result.notes.push_back(
          fmt::format("the linearized machine's input-matrix perturbation {:.3g} exceeds the "
                      "delta_D = {:.3g} the robust "
                      "spec assumes: the robust margin does not cover this model mismatch",
                      lin.max_input_perturbation, lin.delta_D));
    result.linearization = std::move(lin);
  }
  const GeneralizedPlant& P = result.plant;

  // Samples: closed loops (Eq. 47) and their spec values (the matrix phi of Eq. 50). A sample
  // whose loop is unstable or marginal, or one of whose measures cannot be certified, is left
  // out of the combination with the reason; the design goes on with the rest.
  for (const ControllerSpec& c : spec.controllers) {
    SampleResult s;
    s.name = c.name;
    s.kind = c.kind;
    s.K = sample_controller(spec, P, c, &s.care_residual);
    s.loop = closed_loop(P, s.K);
    s.usable = s.loop.internally_stable;
    s.values.assign(n_specs, std::numeric_limits<double>::infinity());
    s.lower.assign(n_specs, std::numeric_limits<double>::quiet_NaN());
    s.meets.assign(n_specs, false);
    if (!s.usable) {
      s.message = fmt::format("{}: {}; it is left out of the combination", c.name, s.loop.message);
      result.notes.push_back(s.message);
    } else {
      for (std::size_t k = 0; k < n_specs; ++k) {
        const MeasureSpec& m = spec.specs[k];
        try {
          const SpecValue v = evaluate_spec(m, s.loop.H);
          s.values[k] = v.value;
          s.lower[k] = v.lower;
          s.meets[k] = s.values[k] <= m.max * (1.0 + kSpecTolerance);
        } catch (const NumericalError& e) {
          s.usable = false;
          s.values[k] = std::numeric_limits<double>::quiet_NaN();
          s.message += fmt::format("{}spec '{}' cannot be evaluated on {}: {}",
                                   s.message.empty() ? "" : "; ", m.name, c.name, e.what());
        } catch (const InputError& e) {
          throw InputError(fmt::format("{}: on sample '{}': {}",
                                       spec.where(m.key_path + ".measure"), c.name, e.what()));
        }
      }
      if (!s.usable) {
        s.message += "; it is left out of the combination";
        result.notes.push_back(s.message);
      }
    }
    result.samples.push_back(std::move(s));
  }
  if (std::none_of(result.samples.begin(), result.samples.end(),
                   [](auto& s) { return s.usable; })) {
    result.verdict =
        "No sample controller gives a usable closed loop (each is unstable, marginal or has a "
        "spec that cannot be certified; see the notes); there is nothing to combine.";
    return result;
  }

  // The LP for lambda (Eqs. 49-51), on the usable samples.
  LambdaProblem lp;
  lp.phi.resize(static_cast<Eigen::Index>(n_specs), static_cast<Eigen::Index>(n_samples));
  lp.alpha.resize(static_cast<Eigen::Index>(n_specs));
  for (std::size_t k = 0; k < n_specs; ++k) {
    lp.alpha(static_cast<Eigen::Index>(k)) = spec.specs[k].max;
    lp.spec_names.push_back(spec.specs[k].name);
    for (std::size_t j = 0; j < n_samples; ++j) {
      const double v = result.samples[j].values[k];
      lp.phi(static_cast<Eigen::Index>(k), static_cast<Eigen::Index>(j)) =
          std::isfinite(v) ? v : 0.0;
    }
  }
  for (const auto& s : result.samples) lp.usable.push_back(s.usable);
  lp.objective = spec.objective == LpObjectiveName::kFeasibility ? LpObjective::kFeasibility
                                                                 : LpObjective::kMaxMargin;
  lp.tie_break = spec.tie_break == LpTieBreakName::kNone ? LpTieBreak::kNone : LpTieBreak::kLeximin;
  result.lp = solve_lambda_lp(lp);
  prune_negligible_weights(lp, result);

  // K* through the R parameterization (Eqs. 48, 52, 53).
  CombinedResult& cmb = result.combined;
  cmb.lambda = result.lp.lambda;
  std::vector<StateSpace> sample_K;
  for (const auto& smp : result.samples) sample_K.push_back(smp.K);
  // Eq. (53). With D_yu = 0 the structured realization drops K*'s internal plant model and the
  // common mode exactly; otherwise the literal loop around R* = sum lambda_j R_j (Eqs. 48, 52) is
  // realized and reduced numerically.
  auto literal_route = [&] {
    StateSpace R_star;
    bool first = true;
    for (std::size_t j = 0; j < n_samples; ++j) {
      const double l = cmb.lambda(static_cast<Eigen::Index>(j));
      if (l <= 0.0) continue;
      const StateSpace R_j = r_parameterization(P, sample_K[j]);  // Eq. (48)
      R_star =
          first ? StateSpace{R_j.A, R_j.B, l * R_j.C, l * R_j.D} : parallel(R_star, R_j, 1.0, l);
      first = false;
    }
    return controller_from_r(P, R_star);
  };
  const StateSpace K_full =
      P.D_yu.isZero(0.0) ? combined_controller(P, sample_K, cmb.lambda) : literal_route();
  cmb.order_before_reduction = K_full.n_states();
  cmb.K_star = minimal_realization(K_full);
  cmb.loop = closed_loop(P, cmb.K_star);
  if (!cmb.loop.internally_stable) {
    ClosedLoop unreduced = closed_loop(P, K_full);
    if (unreduced.internally_stable) {
      // The staircase reduction cut a state it should have kept (badly scaled problem): keep
      // the unreduced realization, which the checks below still verify.
      cmb.K_star = K_full;
      cmb.loop = std::move(unreduced);
      result.notes.push_back("minimal_realization changed the closed loop; K* is kept unreduced");
    }
  }
  cmb.is_static = cmb.K_star.is_static();
  cmb.poles = poles(cmb.K_star);
  try {
    cmb.dc_gain = dc_gain(cmb.K_star);
  } catch (const NumericalError&) {
    cmb.dc_gain.reset();
    result.notes.push_back("K* has a pole at s = 0 (integral action); its DC gain is infinite.");
  }

  // The exact check: (P, K*) is internally stable and its closed loop is the convex mix.
  if (!cmb.loop.internally_stable)
    throw NumericalError(fmt::format(
        "K* recovery: {}, although every combined sample is stable; the R-parameterization "
        "round trip lost accuracy",
        cmb.loop.message));
  {
    std::vector<std::pair<double, const StateSpace*>> mix;
    for (std::size_t j = 0; j < n_samples; ++j)
      if (cmb.lambda(static_cast<Eigen::Index>(j)) > 0.0)
        mix.emplace_back(cmb.lambda(static_cast<Eigen::Index>(j)), &result.samples[j].loop.H);
    const CombinationError e = combination_error(cmb.loop.H, mix);
    cmb.combination_error = e.h2_relative;
    cmb.feedthrough_error = e.d_relative;
    if (!(cmb.combination_error <= kCombinationTol) || !(cmb.feedthrough_error <= kCombinationTol))
      throw NumericalError(
          fmt::format("K* recovery: H(P, K*) differs from sum lambda_j H_j by {:.3g} (relative H2; "
                      "D terms {:.3g}), "
                      "above the tolerance {:.0e}",
                      cmb.combination_error, cmb.feedthrough_error, kCombinationTol));
  }

  // Every spec evaluated exactly on H* next to the LP bound.
  cmb.bound.resize(n_specs);
  cmb.exact.resize(n_specs);
  cmb.meets.resize(n_specs);
  cmb.meets_all = true;
  cmb.exact_lower.assign(n_specs, std::numeric_limits<double>::quiet_NaN());
  for (std::size_t k = 0; k < n_specs; ++k) {
    cmb.bound[k] = result.lp.bound(static_cast<Eigen::Index>(k));
    try {
      const SpecValue v = evaluate_spec(spec.specs[k], cmb.loop.H);
      cmb.exact[k] = v.value;
      cmb.exact_lower[k] = v.lower;
      cmb.meets[k] = cmb.exact[k] <= spec.specs[k].max * (1.0 + kSpecTolerance);
    } catch (const NumericalError& e) {
      // Not certified is not met: the verdict never rests on an unproven value.
      cmb.exact[k] = std::numeric_limits<double>::quiet_NaN();
      cmb.meets[k] = false;
      result.notes.push_back(fmt::format(
          "spec '{}' cannot be certified on the closed loop with K*: {}; it counts as not met",
          spec.specs[k].name, e.what()));
    }
    cmb.meets_all = cmb.meets_all && cmb.meets[k];
  }
  cmb.sample_time = 1.0 / spec.servo_rate_hz;
  cmb.K_star_discrete = discretize_zoh(cmb.K_star, cmb.sample_time);
  // The project's stability rule (plant_models/stability.h), in its discrete form: a loop
  // within the damping margin of the unit circle is marginal, not stable.
  const SampledLoop sampled_loop = sampled_closed_loop(P, cmb.K_star_discrete, cmb.sample_time);
  cmb.sampled_spectral_radius = sampled_loop.spectral_radius;
  const bool sampled_ok = sampled_loop.stable;
  // The specs on the loop that runs, next to the continuous values (same units).
  cmb.sampled.assign(n_specs, std::numeric_limits<double>::quiet_NaN());
  cmb.sampled_lower.assign(n_specs, std::numeric_limits<double>::quiet_NaN());
  cmb.sampled_meets.assign(n_specs, false);
  cmb.sampled_meets_all = sampled_ok;
  for (std::size_t k = 0; k < n_specs && sampled_ok; ++k) {
    try {
      const SpecValue v = evaluate_spec_sampled(spec.specs[k], sampled_loop);
      cmb.sampled[k] = v.value;
      cmb.sampled_lower[k] = v.lower;
      cmb.sampled_meets[k] = v.value <= spec.specs[k].max * (1.0 + kSpecTolerance);
    } catch (const NumericalError& e) {
      result.notes.push_back(fmt::format(
          "spec '{}' cannot be certified on the sampled loop at {} Hz: {}; it counts as not met "
          "there",
          spec.specs[k].name, spec.servo_rate_hz, e.what()));
    }
    cmb.sampled_meets_all = cmb.sampled_meets_all && cmb.sampled_meets[k];
  }
  if (!sampled_ok)
    result.notes.push_back(fmt::format(
        "K* is too fast for the servo rate: the sampled loop (plant by zero-order hold at {} Hz, "
        "K* "
        "discretized the same way) has spectral radius {:.4g} >= 1, so the exported gains would be "
        "unstable on the servo. Raise [design].servo_rate_hz (a PD axis needs K_d T < 2) or use "
        "slower samples.",
        spec.servo_rate_hz, cmb.sampled_spectral_radius));
  result.meets_all = cmb.meets_all && sampled_ok;

  // The servo sweep and the stability boundary in the servo rate.
  for (const double f : kServoSweepFactors) {
    ServoSweepPoint pt;
    pt.rate_hz = f * spec.servo_rate_hz;
    if (f == 1.0) {  // the servo rate itself: evaluated above
      pt.spectral_radius = cmb.sampled_spectral_radius;
      pt.stable = sampled_ok;
      pt.sampled = cmb.sampled;
      pt.meets = cmb.sampled_meets;
      cmb.servo_sweep.push_back(std::move(pt));
      continue;
    }
    const double Ts = 1.0 / pt.rate_hz;
    const SampledLoop sl = sampled_closed_loop(P, discretize_zoh(cmb.K_star, Ts), Ts);
    pt.spectral_radius = sl.spectral_radius;
    pt.stable = sl.stable;
    pt.sampled.assign(n_specs, std::numeric_limits<double>::quiet_NaN());
    pt.meets.assign(n_specs, false);
    for (std::size_t k = 0; k < n_specs && sl.stable; ++k) {
      try {
        pt.sampled[k] = evaluate_spec_sampled(spec.specs[k], sl).value;
        pt.meets[k] = pt.sampled[k] <= spec.specs[k].max * (1.0 + kSpecTolerance);
      } catch (const NumericalError&) {
        // not certified at this rate: NaN, not met
      }
    }
    cmb.servo_sweep.push_back(std::move(pt));
  }
  {
    const auto stable_at = [&](double rate) {
      const double Ts = 1.0 / rate;
      return sampled_closed_loop(P, discretize_zoh(cmb.K_star, Ts), Ts).stable;
    };
    double lo = 1e-3 * spec.servo_rate_hz, hi = 4.0 * spec.servo_rate_hz;
    if (stable_at(lo)) {
      cmb.min_stable_rate_hz = std::numeric_limits<double>::quiet_NaN();
    } else if (!stable_at(hi)) {
      cmb.min_stable_rate_hz = std::numeric_limits<double>::infinity();
    } else {
      // Bisection in log(rate) between an unstable and a stable rate: the result is stable and
      // a rate 0.1 % below it is not (stability can in principle change more than once in the
      // range; the sweep table shows the rates actually evaluated).
      while (hi / lo > 1.001) {
        const double mid = std::sqrt(lo * hi);
        (stable_at(mid) ? hi : lo) = mid;
      }
      cmb.min_stable_rate_hz = hi;
    }
  }

  // What the continuous verdict does not show: the sampled values that miss their threshold.
  std::string sampled_failed;
  for (std::size_t k = 0; k < n_specs && sampled_ok; ++k)
    if (!cmb.sampled_meets[k])
      sampled_failed += fmt::format("{}{} ({:.4g} > {:.4g})", sampled_failed.empty() ? "" : ", ",
                                    spec.specs[k].name, cmb.sampled[k], spec.specs[k].max);
  if (cmb.meets_all && !sampled_ok) {
    result.verdict = fmt::format(
        "K* meets every spec in continuous time, but not at the servo rate: the sampled loop is "
        "unstable "
        "(spectral radius {:.4g}); no implementable design at {} Hz.",
        cmb.sampled_spectral_radius, spec.servo_rate_hz);
  } else if (cmb.meets_all && result.lp.is_feasible()) {
    result.verdict = "K* meets every spec, both by the LP bound and by exact evaluation.";
  } else if (cmb.meets_all) {
    result.verdict = fmt::format(
        "K* meets every spec by exact evaluation, although the LP bound alone does not prove it "
        "(worst normalized bound {:.6g} > 1): the convex bound is conservative here.",
        result.lp.worst_normalized);
  } else {
    std::string failed;
    for (std::size_t k = 0; k < n_specs; ++k)
      if (!cmb.meets[k]) failed += (failed.empty() ? "" : ", ") + spec.specs[k].name;
    result.verdict = fmt::format(
        "No design meets every spec: K* (the best convex combination) fails {}.", failed);
  }
  if (sampled_ok && !sampled_failed.empty()) {
    result.verdict += fmt::format(
        " On the sampled loop that runs ({} Hz, the plant with w and u held, K* as exported) it "
        "does not meet {}: the continuous values describe a loop that never runs.",
        spec.servo_rate_hz, sampled_failed);
    result.notes.push_back(fmt::format(
        "The sampled loop at {} Hz misses {}. The hold delays u by about T/2 (phase omega T / 2), "
        "which a loop with gains near 1/T feels; raise [design].servo_rate_hz or use slower "
        "samples.",
        spec.servo_rate_hz, sampled_failed));
  }
  return result;
}

}  // namespace ccs
