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

std::string describe_poles(const Eigen::VectorXcd& p) {
  std::string s;
  for (Eigen::Index i = 0; i < p.size(); ++i)
    if (p(i).real() >= 0.0 && p(i).imag() >= 0.0)
      s += fmt::format("{}{:.6g}{:+.6g}j", s.empty() ? "" : ", ", p(i).real(), p(i).imag());
  return s;
}

}  // namespace

StateSpace r_parameterization(const GeneralizedPlant& plant, const StateSpace& K) {
  return closed_loop(injection_plant(plant, +1.0), K).H;  // Eq. (48)
}

StateSpace controller_from_r(const GeneralizedPlant& plant, const StateSpace& R) {
  return closed_loop(injection_plant(plant, -1.0), R).H;  // Eq. (53)
}

StateSpace sample_controller(const SpecFile& spec, const ControllerSpec& c, double* care_residual) {
  const GeneralizedPlant& P = spec.plant;
  switch (c.kind) {
    case ControllerKind::kGain: return StateSpace::gain(c.gain);
    case ControllerKind::kStateSpace: return c.dynamic;
    case ControllerKind::kLqr: {
      // LQR (u = -K_lqr x) on (A, B_u); with y = C_y x the paper-convention gain u = K y is
      // K = -K_lqr C_y^-1 (see plant_models/generalized_plant.h).
      CareSolution sol;
      try {
        sol = lqr(P.A, P.B_u, c.q, c.r);
      } catch (const InputError& e) {
        throw InputError(fmt::format("{}: {}.lqr: {}", spec.path, c.key_path, e.what()));
      } catch (const NumericalError& e) {
        throw NumericalError(fmt::format("{}: {}.lqr: {}", spec.path, c.key_path, e.what()));
      }
      if (care_residual) *care_residual = sol.relative_residual;
      const Eigen::MatrixXd K = -sol.K * Eigen::FullPivLU<Eigen::MatrixXd>(P.C_y).inverse();
      return StateSpace::gain(K);
    }
  }
  throw InputError("unknown controller kind");
}

DesignResult run_design(const SpecFile& spec) {
  const GeneralizedPlant& P = spec.plant;
  const auto n_specs = spec.specs.size();
  const auto n_samples = spec.controllers.size();
  DesignResult result;

  // Samples: closed loops (Eq. 47) and their spec values (the matrix phi of Eq. 50).
  for (const ControllerSpec& c : spec.controllers) {
    SampleResult s;
    s.name = c.name;
    s.kind = c.kind;
    s.K = sample_controller(spec, c, &s.care_residual);
    s.loop = closed_loop(P, s.K);
    s.usable = s.loop.internally_stable;
    s.values.assign(n_specs, std::numeric_limits<double>::infinity());
    s.meets.assign(n_specs, false);
    if (!s.usable) {
      s.message = fmt::format("{}: {}; it is left out of the combination", c.name, s.loop.message);
      result.notes.push_back(s.message);
    } else {
      for (std::size_t k = 0; k < n_specs; ++k) {
        s.values[k] = evaluate_spec(spec.specs[k], s.loop.H);
        s.meets[k] = s.values[k] <= spec.specs[k].max;
      }
    }
    result.samples.push_back(std::move(s));
  }
  if (std::none_of(result.samples.begin(), result.samples.end(), [](auto& s) { return s.usable; })) {
    result.verdict = "No sample controller stabilizes the plant; there is nothing to combine.";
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
      lp.phi(static_cast<Eigen::Index>(k), static_cast<Eigen::Index>(j)) = std::isfinite(v) ? v : 0.0;
    }
  }
  for (const auto& s : result.samples) lp.usable.push_back(s.usable);
  lp.objective = spec.objective == LpObjectiveName::kFeasibility ? LpObjective::kFeasibility
                                                                  : LpObjective::kMaxMargin;
  result.lp = solve_lambda_lp(lp);

  // K* through the R parameterization (Eqs. 48, 52, 53).
  CombinedResult& cmb = result.combined;
  cmb.lambda = result.lp.lambda;
  StateSpace R_star;
  StateSpace H_mix;  // sum_j lambda_j H_j
  bool first = true;
  for (std::size_t j = 0; j < n_samples; ++j) {
    const double l = cmb.lambda(static_cast<Eigen::Index>(j));
    if (l <= 0.0) continue;
    const StateSpace R_j = r_parameterization(P, result.samples[j].K);
    if (first) {
      R_star = StateSpace{R_j.A, R_j.B, l * R_j.C, l * R_j.D};
      H_mix = StateSpace{result.samples[j].loop.H.A, result.samples[j].loop.H.B,
                         l * result.samples[j].loop.H.C, l * result.samples[j].loop.H.D};
      first = false;
    } else {
      R_star = parallel(R_star, R_j, 1.0, l);  // Eq. (52)
      H_mix = parallel(H_mix, result.samples[j].loop.H, 1.0, l);
    }
  }
  const StateSpace K_full = controller_from_r(P, R_star);  // Eq. (53)
  cmb.order_before_reduction = K_full.n_states();
  cmb.K_star = minimal_realization(K_full);
  cmb.is_static = cmb.K_star.is_static();
  cmb.poles = poles(cmb.K_star);
  try {
    cmb.dc_gain = dc_gain(cmb.K_star);
  } catch (const NumericalError&) {
    cmb.dc_gain.reset();
    result.notes.push_back("K* has a pole at s = 0 (integral action); its DC gain is infinite.");
  }

  // The exact check: (P, K*) is internally stable and its closed loop is the convex mix.
  cmb.loop = closed_loop(P, cmb.K_star);
  if (!cmb.loop.internally_stable)
    throw NumericalError(fmt::format(
        "K* recovery: the closed loop (P, K*) is not internally stable (poles {}), although every "
        "combined sample is; the R-parameterization round trip lost accuracy",
        describe_poles(poles(cmb.loop.H))));
  {
    StateSpace diff = parallel(cmb.loop.H, H_mix, 1.0, -1.0);
    const double d_scale = std::max(H_mix.D.cwiseAbs().maxCoeff(), std::numeric_limits<double>::min());
    cmb.feedthrough_error = diff.D.cwiseAbs().maxCoeff() / d_scale;
    if (H_mix.D.cwiseAbs().maxCoeff() == 0.0) cmb.feedthrough_error = diff.D.cwiseAbs().maxCoeff();
    diff.D.setZero();
    StateSpace mix_sp = H_mix;
    mix_sp.D.setZero();
    const double ref = h2_norm(mix_sp);
    cmb.combination_error = ref > 0.0 ? h2_norm(diff) / ref : h2_norm(diff);
    if (!(cmb.combination_error <= kCombinationTol) || !(cmb.feedthrough_error <= kCombinationTol))
      throw NumericalError(fmt::format(
          "K* recovery: H(P, K*) differs from sum lambda_j H_j by {:.3g} (relative H2; D terms {:.3g}), "
          "above the tolerance {:.0e}",
          cmb.combination_error, cmb.feedthrough_error, kCombinationTol));
  }

  // Every spec evaluated exactly on H* next to the LP bound.
  cmb.bound.resize(n_specs);
  cmb.exact.resize(n_specs);
  cmb.meets.resize(n_specs);
  cmb.meets_all = true;
  for (std::size_t k = 0; k < n_specs; ++k) {
    cmb.bound[k] = result.lp.bound(static_cast<Eigen::Index>(k));
    cmb.exact[k] = evaluate_spec(spec.specs[k], cmb.loop.H);
    cmb.meets[k] = cmb.exact[k] <= spec.specs[k].max;
    cmb.meets_all = cmb.meets_all && cmb.meets[k];
  }
  cmb.sample_time = 1.0 / spec.servo_rate_hz;
  cmb.K_star_discrete = discretize_zoh(cmb.K_star, cmb.sample_time);
  result.meets_all = cmb.meets_all;

  if (cmb.meets_all && result.lp.is_feasible()) {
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
    result.verdict = fmt::format("No design meets every spec: K* (the best convex combination) fails {}.", failed);
  }
  return result;
}

}  // namespace ccs
