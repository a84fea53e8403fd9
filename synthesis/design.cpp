#include "synthesis/design.h"

#include <fmt/format.h>

#include <Eigen/LU>
#include <algorithm>
#include <cmath>
#include <cstring>
#include <exception>
#include <limits>
#include <optional>

#include "lqr/dare.h"
#include "lqr/lqg.h"
#include "lqr/lqr.h"
#include "plant_models/errors.h"
#include "plant_models/frequency_response.h"
#include "specs/measures.h"
#include "synthesis/detail/parallel.h"
#include "synthesis/sample_generation.h"
#include "synthesis/structured.h"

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

namespace {

// ||G - sum l_j G_j|| by quadrature of each system's own response G(x) (x a frequency in rad/s,
// or an angle on the unit circle), the difference formed pointwise: a Gramian of the stacked
// difference system would cancel catastrophically (floor ~ sqrt(eps) relative). Gauss-Legendre
// on log-spaced panels over [x_lo, x_hi], plus the flat low tail and, when `upper_tail`, the
// ~1/x^2 high tail; a quadrature error of a few percent in the *size* of a difference that is
// ~1e-12 of the reference does not affect the verdict. `full` includes the D terms in the
// integrand (discrete: D is the first sample of the pulse response).
// point(x) maps the quadrature variable to the complex point of the response (j x, or e^{jx}).
// Each system's response is evaluated by a FrequencyResponse (its matrices converted once).
template <class Point>
double mix_error(const StateSpace& H, const std::vector<std::pair<double, const StateSpace*>>& mix,
                 const Eigen::MatrixXd& D_mix, Point&& point, double x_lo, double x_hi,
                 bool upper_tail, bool full) {
  const double lo = std::log10(x_lo), hi = std::log10(x_hi);
  const int panels = std::max(1, static_cast<int>(std::ceil((hi - lo) * 20.0)));
  static constexpr double xg[5] = {-0.9061798459386640, -0.5384693101056831, 0.0,
                                   0.5384693101056831, 0.9061798459386640};
  static constexpr double wg[5] = {0.2369268850561891, 0.4786286704993665, 0.5688888888888889,
                                   0.4786286704993665, 0.2369268850561891};
  const Eigen::MatrixXcd dm = D_mix.cast<std::complex<double>>();
  const Eigen::MatrixXcd dd = (H.D - D_mix).cast<std::complex<double>>();
  const FrequencyResponse h_response(H);
  std::vector<FrequencyResponse> mix_responses;
  mix_responses.reserve(mix.size());
  for (const auto& term : mix) mix_responses.emplace_back(*term.second);
  auto integrand = [&](double x, double& diff2, double& ref2) {
    const std::complex<double> s = point(x);
    Eigen::MatrixXcd g_mix = Eigen::MatrixXcd::Zero(H.n_outputs(), H.n_inputs());
    for (std::size_t k = 0; k < mix.size(); ++k) g_mix += mix[k].first * mix_responses[k].at(s);
    const Eigen::MatrixXcd g = h_response.at(s);
    diff2 = (full ? (g - g_mix).eval() : (g - g_mix - dd).eval()).squaredNorm();
    ref2 = (full ? g_mix : (g_mix - dm).eval()).squaredNorm();
  };
  double diff_int = 0.0, ref_int = 0.0;
  const double h = (hi - lo) / panels;
  for (int k = 0; k < panels; ++k) {
    const double a = lo + k * h;
    for (int q = 0; q < 5; ++q) {
      const double x = std::pow(10.0, a + 0.5 * h * (xg[q] + 1.0));
      double d2, r2;
      integrand(x, d2, r2);
      const double jac = 0.5 * h * wg[q] * x * std::log(10.0);  // dx = x ln10 du
      diff_int += d2 * jac;
      ref_int += r2 * jac;
    }
  }
  double d2, r2;
  integrand(x_lo, d2, r2);
  diff_int += d2 * x_lo;
  ref_int += r2 * x_lo;
  if (upper_tail) {
    integrand(x_hi, d2, r2);
    diff_int += d2 * x_hi;
    ref_int += r2 * x_hi;
  }
  return ref_int > 0.0 ? std::sqrt(diff_int / ref_int) : std::sqrt(diff_int);
}

Eigen::MatrixXd mixed_feedthrough(const StateSpace& H,
                                  const std::vector<std::pair<double, const StateSpace*>>& mix) {
  Eigen::MatrixXd D_mix = Eigen::MatrixXd::Zero(H.n_outputs(), H.n_inputs());
  for (const auto& [l, sys] : mix) D_mix += l * sys->D;
  return D_mix;
}

double relative_d_error(const StateSpace& H, const Eigen::MatrixXd& D_mix) {
  const double d_ref = D_mix.size() ? D_mix.cwiseAbs().maxCoeff() : 0.0;
  const double d_diff = D_mix.size() ? (H.D - D_mix).cwiseAbs().maxCoeff() : 0.0;
  return d_ref > 0.0 ? d_diff / d_ref : d_diff;
}

// One system at weight 1 in H's own realization: H - sum l_j H_j is identically zero.
bool is_own_vertex(const StateSpace& H,
                   const std::vector<std::pair<double, const StateSpace*>>& mix) {
  if (mix.size() != 1 || mix[0].first != 1.0) return false;
  const StateSpace& S = *mix[0].second;
  const auto same = [](const Eigen::MatrixXd& a, const Eigen::MatrixXd& b) {
    return a.rows() == b.rows() && a.cols() == b.cols() && a == b;
  };
  return same(H.A, S.A) && same(H.B, S.B) && same(H.C, S.C) && same(H.D, S.D);
}

}  // namespace

CombinationError combination_error(const StateSpace& H,
                                   const std::vector<std::pair<double, const StateSpace*>>& mix) {
  // ||G||_2^2 = (1/pi) int_0^inf ||G(jw)||_F^2 dw, panels spanning the poles by three decades.
  CombinationError out;
  if (is_own_vertex(H, mix)) return out;
  const Eigen::MatrixXd D_mix = mixed_feedthrough(H, mix);
  out.d_relative = relative_d_error(H, D_mix);
  double w_min = std::numeric_limits<double>::infinity(), w_max = 0.0;
  auto span = [&](const StateSpace& sys) {
    if (sys.is_static()) return;
    const Eigen::VectorXcd p = poles(sys);
    for (Eigen::Index i = 0; i < p.size(); ++i) {
      const double a = std::abs(p(i));
      if (a > 0.0) w_min = std::min(w_min, a), w_max = std::max(w_max, a);
    }
  };
  span(H);
  for (const auto& [l, sys] : mix) span(*sys);
  if (!(w_max > 0.0)) return out;  // all static: only the D terms matter
  out.h2_relative = mix_error(
      H, mix, D_mix, [](double w) { return std::complex<double>(0.0, w); }, w_min * 1e-3,
      w_max * 1e3, true, false);
  return out;
}

CombinationError combination_error_discrete(
    const StateSpace& H, const std::vector<std::pair<double, const StateSpace*>>& mix) {
  // ||G||_2^2 = (1/pi) int_0^pi ||G(e^{j theta})||_F^2 d theta, D included (h[0] = D). Panels
  // log-spaced from three decades below the slowest pole's angle |log z| up to pi.
  CombinationError out;
  if (is_own_vertex(H, mix)) return out;
  const Eigen::MatrixXd D_mix = mixed_feedthrough(H, mix);
  out.d_relative = relative_d_error(H, D_mix);
  constexpr double kPi = 3.14159265358979323846;
  double t_min = kPi;
  auto span = [&](const StateSpace& sys) {
    if (sys.is_static()) return;
    const Eigen::VectorXcd p = poles(sys);
    for (Eigen::Index i = 0; i < p.size(); ++i) {
      const double a = std::abs(std::log(p(i)));
      if (a > 0.0 && std::isfinite(a)) t_min = std::min(t_min, a);
    }
  };
  span(H);
  for (const auto& [l, sys] : mix) span(*sys);
  out.h2_relative = mix_error(
      H, mix, D_mix, [](double theta) { return std::polar(1.0, theta); },
      std::min(t_min, 1.0) * 1e-3, kPi, false, true);
  return out;
}

GeneralizedPlant discretized_plant(const GeneralizedPlant& P, double T) {
  const auto nx = P.n_x(), nw = P.n_w(), nu = P.n_u();
  Eigen::MatrixXd B(nx, nw + nu);
  B << P.B_w, P.B_u;
  const StateSpace d =
      discretize_zoh(StateSpace{P.A, B, P.C_z, Eigen::MatrixXd::Zero(P.n_z(), nw + nu)}, T);
  GeneralizedPlant g = P;
  g.kind = P.kind + " (ZOH)";
  g.A = d.A;
  g.B_w = d.B.leftCols(nw);
  g.B_u = d.B.rightCols(nu);
  return g;
}

StateSpace r_parameterization(const GeneralizedPlant& plant, const StateSpace& K) {
  return closed_loop(injection_plant(plant, +1.0), K).H;  // Eq. (48)
}

StateSpace controller_from_r(const GeneralizedPlant& plant, const StateSpace& R) {
  return closed_loop(injection_plant(plant, -1.0), R).H;  // Eq. (53)
}

namespace {

// combined_controller for D_yu = 0 (P_yu strictly proper).
StateSpace combined_controller_strict(const GeneralizedPlant& P,
                                      const std::vector<StateSpace>& samples,
                                      const Eigen::VectorXd& lambda) {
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

}  // namespace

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
    case ControllerKind::kLqg: {
      // Output feedback (lqr/lqg.h): LQR on a Kalman filter's estimate, already in the paper's
      // u = K y convention.
      LqgSolution sol;
      try {
        sol = lqg(P.A, P.B_w, P.B_u, P.C_y, P.D_yu, c.q, c.r, c.w_noise, c.v_noise);
      } catch (const InputError& e) {
        throw InputError(fmt::format("{}: {}", spec.where(c.key_path + ".lqg"), e.what()));
      } catch (const NumericalError& e) {
        throw NumericalError(fmt::format("{}: {}", spec.where(c.key_path + ".lqg"), e.what()));
      }
      if (care_residual)
        *care_residual = std::max(sol.control.relative_residual, sol.filter.relative_residual);
      return sol.K;
    }
  }
  throw InputError("unknown controller kind");
}

StateSpace sample_controller_discrete(const SpecFile& spec, const GeneralizedPlant& P,
                                      const ControllerSpec& c, const StateSpace& K,
                                      double* dare_residual) {
  const double T = 1.0 / spec.servo_rate_hz;
  // A static gain stays static; a dynamic sample (given, or an LQG controller: its filter is
  // a continuous design) is held by ZOH like every dynamic sample.
  if (spec.domain == DesignDomain::kContinuous || c.kind != ControllerKind::kLqr)
    return discretize_zoh(K, T);
  // The sampled-cost LQR (lqrd): the spec's continuous cost, integrated exactly over each held
  // period, so the gain is optimal for the loop that runs, not the ZOH of a continuous optimum.
  DareSolution sol;
  try {
    sol = lqr_sampled(P.A, P.B_u, c.q, c.r, Eigen::MatrixXd(), T);
  } catch (const InputError& e) {
    throw InputError(fmt::format("{}: {}", spec.where(c.key_path + ".lqr"), e.what()));
  } catch (const NumericalError& e) {
    throw NumericalError(fmt::format("{}: sampled-cost LQR at {} Hz: {}",
                                     spec.where(c.key_path + ".lqr"), spec.servo_rate_hz,
                                     e.what()));
  }
  if (dare_residual) *dare_residual = sol.relative_residual;
  return StateSpace::gain(-sol.K * Eigen::FullPivLU<Eigen::MatrixXd>(P.C_y).inverse());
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

using synthesis_detail::for_each_index_parallel;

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

// Bit-for-bit equality of two realizations (or sampled loops): a measure is a deterministic
// function of these matrices, so equal ones give equal values.
bool same_bits(const Eigen::MatrixXd& a, const Eigen::MatrixXd& b) {
  return a.rows() == b.rows() && a.cols() == b.cols() &&
         (a.size() == 0 || std::memcmp(a.data(), b.data(),
                                       sizeof(double) * static_cast<std::size_t>(a.size())) == 0);
}

bool same_system(const StateSpace& a, const StateSpace& b) {
  return same_bits(a.A, b.A) && same_bits(a.B, b.B) && same_bits(a.C, b.C) && same_bits(a.D, b.D);
}

bool same_sampled_loop(const SampledLoop& a, const SampledLoop& b) {
  return a.T == b.T && same_system(a.H, b.H) && same_system(a.hold, b.hold) &&
         same_bits(a.A, b.A) && same_bits(a.B, b.B) && same_bits(a.C_z, b.C_z) &&
         same_bits(a.D_z, b.D_z);
}

// The controller seen through the measurement y' = y - sign D u (sign = +1: from y to the
// strictly proper y'; -1: back): u = K y becomes u = K' y' with K' = (I - sign K D)^-1 K.
// Empty if I - sign D_K D is singular (an ill-posed loop).
std::optional<StateSpace> measurement_shifted(const StateSpace& K, const Eigen::MatrixXd& D,
                                              double sign) {
  const Eigen::Index nu = K.n_outputs();
  const Eigen::FullPivLU<Eigen::MatrixXd> lu(Eigen::MatrixXd::Identity(nu, nu) - sign * K.D * D);
  if (!lu.isInvertible()) return std::nullopt;
  const Eigen::MatrixXd E = lu.inverse();  // u = E (C x + D_K y')
  StateSpace out;
  out.A = K.A + sign * K.B * D * E * K.C;
  out.B = K.B * (Eigen::MatrixXd::Identity(D.rows(), D.rows()) + sign * D * E * K.D);
  out.C = E * K.C;
  out.D = E * K.D;
  return out;
}

}  // namespace

StateSpace combined_controller(const GeneralizedPlant& P, const std::vector<StateSpace>& samples,
                               const Eigen::VectorXd& lambda) {
  if (P.D_yu.isZero(0.0)) return combined_controller_strict(P, samples, lambda);
  if (lambda.size() != static_cast<Eigen::Index>(samples.size()))
    throw InputError("combined_controller: one weight per sample is needed");
  // Through the strictly proper measurement y' = y - D_yu u: R_j = K_j (I - P_yu K_j)^-1 is the
  // same for (P, K_j) and (P', K'_j = (I - K_j D_yu)^-1 K_j), so R* and K* are too, and
  // K* = (I + K'* D_yu)^-1 K'*. The literal loop around R* (Eq. 53, controller_from_r) keeps
  // the plant's own modes as hidden modes of K*, which an open-loop unstable or integrating
  // plant makes unstable ones that the staircase does not remove (a review: exit 3 on legal
  // designs). The literal loop is no way out where the last shift is ill-posed: it is ill-posed
  // then too (det(I + D_yu D_R*) = det(I + D_R* D_yu)).
  GeneralizedPlant strict = P;
  strict.D_yu.setZero();
  std::vector<StateSpace> shifted = samples;
  for (std::size_t j = 0; j < samples.size(); ++j) {
    if (!(lambda(static_cast<Eigen::Index>(j)) > 0.0)) continue;
    std::optional<StateSpace> s = measurement_shifted(samples[j], P.D_yu, +1.0);
    if (!s)
      throw InputError(fmt::format(
          "combined_controller: sample {} closes an ill-posed loop (I - D_K D_yu is singular)",
          j + 1));
    shifted[j] = std::move(*s);
  }
  std::optional<StateSpace> K =
      measurement_shifted(combined_controller_strict(strict, shifted, lambda), P.D_yu, -1.0);
  if (!K)
    throw NumericalError(
        "K* recovery: K* = (I + R* P_yu)^-1 R* is improper at these weights: I + D_R* D_yu is "
        "singular to working precision (D_R* = sum_j lambda_j D_Kj (I - D_yu D_Kj)^-1, R*'s "
        "feedthrough), so K*'s feedthrough would exceed ~1/eps and no controller in double "
        "precision realizes the combination; a sample with a smaller feedthrough gain D_K, or "
        "one sample fewer, moves the weights off it");
  return *K;
}

// Everything but the structured gain: samples (given and generated), LP, K*, its checks.
static DesignResult run_design_combination(const SpecFile& spec, const ProgressFn& progress) {
  validate_design_inputs(spec);
  const auto n_specs = spec.specs.size();
  // The given samples, then (with [samples] generate) the generated ones.
  std::vector<ControllerSpec> controllers = spec.controllers;
  auto n_samples = controllers.size();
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
  const double T = 1.0 / spec.servo_rate_hz;
  const bool sampled_domain = spec.domain == DesignDomain::kSampled;
  const char* domain_name = to_string(spec.domain);
  constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();
  const auto meets_max = [&](std::size_t k, double upper, double attained) {
    return spec_met(upper, attained, spec.specs[k].max);
  };

  // Samples: closed loops (Eq. 47) and their spec values (the matrix phi of Eq. 50), in both
  // domains. A sample whose loop in the design's domain is unstable or marginal, or one of whose
  // measures cannot be certified there, is left out of the combination with the reason; the
  // design goes on with the rest. In the other domain such a value is NaN (shown, not used).
  // The samples are independent: evaluated on all cores, results and notes in sample order.
  std::vector<SampledLoop> sample_sampled_loops(n_samples);
  result.samples.resize(n_samples);
  std::vector<std::string> sample_notes(n_samples);
  // First each sample's controller and loops, then every (sample, domain, spec) evaluation as
  // its own task: the step peaks dominate and differ in cost from sample to sample, and fine
  // tasks keep every core busy. Results are kept by index, so the outcome is the serial one.
  const auto build_sample = [&](std::size_t idx) {
    const ControllerSpec& c = controllers[idx];
    SampleResult& s = result.samples[idx];
    s.name = c.name;
    s.kind = c.kind;
    if (c.kind == ControllerKind::kLqr || c.kind == ControllerKind::kLqg) s.q = c.q, s.r = c.r;
    if (c.kind == ControllerKind::kLqg) s.w_noise = c.w_noise, s.v_noise = c.v_noise;
    try {
      s.K = sample_controller(spec, P, c, &s.care_residual);
      s.K_discrete = sample_controller_discrete(spec, P, c, s.K, &s.dare_residual);
    } catch (const NumericalError& e) {
      // A legal sample whose design fails its solver's own check (an LQR weight pair whose
      // Riccati equation is too ill-conditioned to solve to the residual tolerance, say) costs
      // the design that sample, not the run: it is left out with the solver's reason, like a
      // sample whose loop is unstable. Nothing of it is used: its gains are left empty.
      s.designed = false;
      s.K = StateSpace{};  // if the continuous design succeeded and the sampled one failed
      s.sampled_spectral_radius = kNaN;
      s.message = fmt::format(
          "{}: its controller could not be designed ({}); it is left out of the combination",
          s.name, e.what());
      return;
    }
    s.loop = closed_loop(P, s.K);
    SampledLoop sl;
    try {
      sl = sampled_closed_loop(P, s.K_discrete, T);
    } catch (const NumericalError& e) {
      sl.stable = false;
      sl.spectral_radius = kNaN;
      sl.message = e.what();
    }
    s.sampled_spectral_radius = sl.spectral_radius;
    s.sampled_stable = sl.stable;
    sample_sampled_loops[idx] = std::move(sl);
  };
  struct SpecEvaluation {
    double value = kNaN, lower = kNaN;
    std::string fail;  // why the spec cannot be certified there
  };
  // Every sample's evaluations, kept for K* at a vertex of the simplex (see vertex_value).
  std::vector<SpecEvaluation> sample_evaluations;
  // Samples first .. first + count - 1. Task t: sample first + t / (2 n_specs), domain
  // (t / n_specs) % 2 (0 continuous, 1 sampled), spec t % n_specs: the order of the serial
  // loops, so the first error by index is theirs.
  const auto evaluate_samples = [&](std::size_t first, std::size_t count) {
    // The error reported is the serial loops' first: sample by sample, a sample's build before
    // its evaluations, whichever thread met one first.
    std::vector<std::exception_ptr> build_errors(count), task_errors(count * 2 * n_specs);
    for_each_index_parallel(count, [&](std::size_t i) {
      try {
        build_sample(first + i);
      } catch (...) {
        build_errors[i] = std::current_exception();
      }
    });
    std::vector<SpecEvaluation> evaluations(count * 2 * n_specs);
    for_each_index_parallel(evaluations.size(), [&](std::size_t t) {
      if (build_errors[t / (2 * n_specs)]) return;
      try {
        const std::size_t k = t % n_specs, idx = first + t / (2 * n_specs);
        const bool in_sampled = (t / n_specs) % 2 == 1;
        const SampleResult& s = result.samples[idx];
        const SampledLoop& sl = sample_sampled_loops[idx];
        if (in_sampled ? !sl.stable : !s.loop.internally_stable) return;
        const MeasureSpec& m = spec.specs[k];
        try {
          const SpecValue v =
              in_sampled ? evaluate_spec_sampled(m, sl) : evaluate_spec(m, s.loop.H);
          evaluations[t].value = v.value;
          evaluations[t].lower = v.lower;
        } catch (const NumericalError& e) {
          evaluations[t].fail =
              fmt::format("spec '{}' cannot be evaluated on {} ({}): {}", m.name, s.name,
                          in_sampled ? "sampled" : "continuous", e.what());
        } catch (const InputError& e) {
          // In the design's domain a spec that does not apply is an input error; in the other
          // (e.g. a continuous H2 norm that a feedthrough makes infinite) it is only not shown.
          if (in_sampled == sampled_domain)
            throw InputError(fmt::format("{}: on sample '{}': {}",
                                         spec.where(m.key_path + ".measure"), s.name, e.what()));
        }
      } catch (...) {
        task_errors[t] = std::current_exception();
      }
    });
    for (std::size_t i = 0; i < count; ++i) {
      if (build_errors[i]) std::rethrow_exception(build_errors[i]);
      for (std::size_t t = 2 * n_specs * i; t < 2 * n_specs * (i + 1); ++t)
        if (task_errors[t]) std::rethrow_exception(task_errors[t]);
    }
    sample_evaluations.resize((first + count) * 2 * n_specs);
    std::copy(evaluations.begin(), evaluations.end(),
              sample_evaluations.begin() + static_cast<std::ptrdiff_t>(first * 2 * n_specs));
    for (std::size_t idx = first; idx < first + count; ++idx) {
      SampleResult& s = result.samples[idx];
      const SampledLoop& sl = sample_sampled_loops[idx];
      s.continuous.assign(n_specs, kNaN);
      s.sampled.assign(n_specs, kNaN);
      std::vector<double> c_lower(n_specs, kNaN), s_lower(n_specs, kNaN);
      std::string c_fail, s_fail;  // specs that cannot be certified, per domain
      for (std::size_t k = 0; k < n_specs; ++k) {
        const SpecEvaluation& ec = evaluations[(2 * (idx - first)) * n_specs + k];
        const SpecEvaluation& es = evaluations[(2 * (idx - first) + 1) * n_specs + k];
        s.continuous[k] = ec.value, c_lower[k] = ec.lower;
        s.sampled[k] = es.value, s_lower[k] = es.lower;
        if (!ec.fail.empty()) c_fail += (c_fail.empty() ? "" : "; ") + ec.fail;
        if (!es.fail.empty()) s_fail += (s_fail.empty() ? "" : "; ") + es.fail;
      }
      const bool stable = s.designed && (sampled_domain ? sl.stable : s.loop.internally_stable);
      const std::string& fail = sampled_domain ? s_fail : c_fail;
      s.usable = stable && fail.empty();
      s.values.assign(n_specs, std::numeric_limits<double>::infinity());
      s.lower.assign(n_specs, kNaN);
      s.meets.assign(n_specs, false);
      const std::vector<double>& other = sampled_domain ? s.continuous : s.sampled;
      const std::vector<double>& other_lower = sampled_domain ? c_lower : s_lower;
      s.meets_other.assign(n_specs, false);
      for (std::size_t k = 0; k < n_specs; ++k)
        s.meets_other[k] = meets_max(k, other[k], other_lower[k]);
      if (stable) {
        s.values = sampled_domain ? s.sampled : s.continuous;
        s.lower = sampled_domain ? s_lower : c_lower;
        for (std::size_t k = 0; k < n_specs; ++k)
          s.meets[k] = meets_max(k, s.values[k], s.lower[k]);
      }
      if (!s.designed) {
        sample_notes[idx] = s.message;  // set where the design failed
      } else if (!stable) {
        s.message =
            sampled_domain
                ? fmt::format(
                      "{}: the sampled loop at {} Hz is not stable ({}); it is left "
                      "out of the combination",
                      s.name, spec.servo_rate_hz, sl.message)
                : fmt::format("{}: {}; it is left out of the combination", s.name, s.loop.message);
        sample_notes[idx] = s.message;
      } else if (!fail.empty()) {
        s.message = fail + "; it is left out of the combination";
        sample_notes[idx] = s.message;
      }
    }
  };
  evaluate_samples(0, n_samples);
  // The LP for lambda (Eqs. 49-51) on the first n samples' values in the design's domain.
  const auto make_lp = [&](std::size_t n) {
    LambdaProblem p;
    p.phi.resize(static_cast<Eigen::Index>(n_specs), static_cast<Eigen::Index>(n));
    p.alpha.resize(static_cast<Eigen::Index>(n_specs));
    for (std::size_t k = 0; k < n_specs; ++k) {
      p.alpha(static_cast<Eigen::Index>(k)) = spec.specs[k].max;
      p.spec_names.push_back(spec.specs[k].name);
      for (std::size_t j = 0; j < n; ++j) {
        const double v = result.samples[j].values[k];
        p.phi(static_cast<Eigen::Index>(k), static_cast<Eigen::Index>(j)) =
            std::isfinite(v) ? v : 0.0;
      }
    }
    for (std::size_t j = 0; j < n; ++j) p.usable.push_back(result.samples[j].usable);
    p.objective = spec.objective == LpObjectiveName::kFeasibility ? LpObjective::kFeasibility
                                                                  : LpObjective::kMaxMargin;
    p.tie_break =
        spec.tie_break == LpTieBreakName::kNone ? LpTieBreak::kNone : LpTieBreak::kLeximin;
    return p;
  };
  // The exact-lambda optimum over the first n samples' mixes, from lambda0.
  const auto exact_on = [&](std::size_t n, const Eigen::VectorXd& lambda0) {
    std::vector<const StateSpace*> loops(n, nullptr);
    std::vector<const SampledLoop*> sampled_loops(n, nullptr);
    for (std::size_t j = 0; j < n; ++j)
      if (result.samples[j].usable) {
        loops[j] = &result.samples[j].loop.H;
        sampled_loops[j] = &sample_sampled_loops[j];
      }
    return sampled_domain ? optimize_exact_lambda_sampled(spec, sampled_loops, lambda0)
                          : optimize_exact_lambda(spec, loops, lambda0);
  };
  if (spec.generation.enabled) {
    // The given samples' own answer, before any is generated: the first of the answers the
    // report sets side by side (on the paper's samples: LP bound 1 with its dual certificate,
    // and the exact optimum's lower bound 1, so no mix beats K1).
    GivenSamplesAnswer given;
    given.n_samples = n_samples;
    given.worst_normalized = std::numeric_limits<double>::infinity();
    if (std::any_of(result.samples.begin(), result.samples.end(),
                    [](const SampleResult& s) { return s.usable; })) {
      given.lp = solve_lambda_lp(make_lp(n_samples));
      given.lambda = given.lp.lambda;
      given.worst_normalized = given.lp.worst_normalized;
      if (spec.exact_lambda && given.lp.lambda.size() == static_cast<Eigen::Index>(n_samples)) {
        try {
          given.exact_lambda = exact_on(n_samples, given.lp.lambda);
        } catch (const std::runtime_error& e) {
          result.notes.push_back(
              fmt::format("exact-lambda optimization on the given samples not done: {}", e.what()));
        }
        if (given.exact_lambda) {
          given.exact = true;
          given.worst_normalized = given.exact_lambda->best;
          if (given.exact_lambda->best < given.exact_lambda->start * (1.0 - 1e-9))
            given.lambda = given.exact_lambda->lambda;
        }
      }
    }
    result.given = std::move(given);
  }
  if (spec.generation.enabled) {
    // Generated samples (synthesis/sample_generation.h), from the given ones' values; then
    // evaluated like every sample, at the reported accuracy.
    Eigen::MatrixXd phi(static_cast<Eigen::Index>(n_specs), static_cast<Eigen::Index>(n_samples));
    std::vector<bool> usable(n_samples);
    for (std::size_t j = 0; j < n_samples; ++j) {
      usable[j] = result.samples[j].usable;
      for (std::size_t k = 0; k < n_specs; ++k) {
        const double v = result.samples[j].values[k];
        phi(static_cast<Eigen::Index>(k), static_cast<Eigen::Index>(j)) =
            std::isfinite(v) ? v : 0.0;
      }
    }
    SampleGenerationResult gen = generate_samples(spec, P, phi, usable, progress);
    const std::size_t n_given = n_samples;
    for (const auto& g : gen.samples) controllers.push_back(g.controller);
    n_samples = controllers.size();
    sample_sampled_loops.resize(n_samples);
    result.samples.resize(n_samples);
    sample_notes.resize(n_samples);
    evaluate_samples(n_given, n_samples - n_given);
    for (std::size_t i = 0; i < gen.samples.size(); ++i)
      result.samples[n_given + i].generated = true;
    result.generation = std::move(gen);
  }
  for (auto& note : sample_notes)
    if (!note.empty()) result.notes.push_back(std::move(note));
  if (std::none_of(result.samples.begin(), result.samples.end(),
                   [](auto& s) { return s.usable; })) {
    result.verdict = fmt::format(
        "No sample controller gives a usable closed loop in the {} domain (each is unstable, "
        "marginal or has a spec that cannot be certified; see the notes); there is nothing to "
        "combine.",
        domain_name);
    return result;
  }

  // The LP for lambda (Eqs. 49-51), on the usable samples' values in the design's domain.
  const LambdaProblem lp = make_lp(n_samples);
  result.lp = solve_lambda_lp(lp);
  prune_negligible_weights(lp, result);

  // K* through the R parameterization (Eqs. 48, 52, 53), in the design's domain: the loop
  // algebra is the same in discrete time, on the ZOH plant (discretized_plant).
  CombinedResult& cmb = result.combined;
  cmb.domain = spec.domain;
  cmb.lambda = result.lp.lambda;
  if (spec.exact_lambda) {
    try {
      result.exact_lambda = exact_on(n_samples, result.lp.lambda);
    } catch (const std::runtime_error& e) {
      result.notes.push_back(
          fmt::format("exact-lambda optimization not done: {}; K* uses the LP's lambda", e.what()));
    }
    if (result.exact_lambda) {
      const ExactLambdaResult& ex = *result.exact_lambda;
      const bool better = ex.best < ex.start * (1.0 - 1e-9);
      if (better) cmb.lambda = ex.lambda;
      // No wall time here: design.json is byte-identical run to run (the report gives it).
      result.notes.push_back(fmt::format(
          "exact-lambda optimization: worst normalized exact value {:.9g} (at the LP's lambda "
          "{:.9g}), certified lower bound {:.9g}, {} evaluations; K* uses the {} lambda",
          ex.best, ex.start, ex.lower_bound, ex.iterations, better ? "exact-optimal" : "LP's"));
    }
  }
  cmb.sample_time = T;
  const auto weights_on = [&](auto&& select) {
    std::vector<std::pair<double, const StateSpace*>> mix;
    for (std::size_t j = 0; j < n_samples; ++j)
      if (cmb.lambda(static_cast<Eigen::Index>(j)) > 0.0)
        mix.emplace_back(cmb.lambda(static_cast<Eigen::Index>(j)), select(j));
    return mix;
  };
  // Eq. (53). The structured realization (combined_controller) drops K*'s internal plant model
  // and the common mode exactly; with D_yu != 0 it is formed for the strictly proper
  // measurement y - D_yu u and shifted back.
  // At a vertex of the simplex (one weight 1, the others 0) R* = R_j, so K* = K_j exactly: the
  // sample itself, in its own realization, without the round trip through Eq. (48) and the
  // reduction, whose realization can be too badly conditioned to certify (random trial 142:
  // H2 Gramians 0.7 % apart on K*'s loop where the sample's own loop certifies).
  const auto vertex_sample = [&]() -> std::optional<std::size_t> {
    Eigen::Index vertex = -1, positive = 0;
    for (Eigen::Index j = 0; j < cmb.lambda.size(); ++j)
      if (cmb.lambda(j) > 0.0) ++positive, vertex = j;
    if (positive == 1 && std::abs(cmb.lambda(vertex) - 1.0) <= 1e-12)
      return static_cast<std::size_t>(vertex);
    return std::nullopt;
  };
  const auto recover = [&](const GeneralizedPlant& plant, const std::vector<StateSpace>& Ks) {
    if (const auto j = vertex_sample()) return Ks[*j];
    return combined_controller(plant, Ks, cmb.lambda);  // Eqs. (52)-(53), any D_yu
  };
  const auto discrete_dc_gain = [](const StateSpace& K) {  // D + C (I - A)^-1 B
    StateSpace shifted = K;
    shifted.A -= Eigen::MatrixXd::Identity(K.n_states(), K.n_states());
    return dc_gain(shifted);
  };

  // The exact check of Eq. (53)'s K*: H(P, K*) = sum lambda_j H_j on the continuous loop. The
  // message of a failed check, empty if it holds.
  const auto check_combination = [&]() -> std::string {
    const CombinationError e = combination_error(
        cmb.loop.H, weights_on([&](std::size_t j) { return &result.samples[j].loop.H; }));
    // In the sampled domain these fields hold the designed K*'s unit-circle check (set before).
    if (!sampled_domain) {
      cmb.combination_error = e.h2_relative;
      cmb.feedthrough_error = e.d_relative;
    }
    if (e.h2_relative <= kCombinationTol && e.d_relative <= kCombinationTol) return {};
    return fmt::format(
        "K* recovery: H(P, K*) differs from sum lambda_j H_j by {:.3g} (relative H2; D terms "
        "{:.3g}), above the tolerance {:.0e}",
        e.h2_relative, e.d_relative, kCombinationTol);
  };
  // K*'s realization: the recovered one reduced by the staircase (minimal_realization), whose
  // coordinates suit the measures best (an axis loop's H-infinity values certify at the first
  // try). The exact check below runs on that realization, the one exported. Its orthogonal
  // transformations round, though: on badly scaled random designs they moved K*'s closed loop
  // by up to 5.5e-9 relative (H2) where they removed no state, beyond kCombinationTol, while the
  // recovered realization met the check to 1.5e-11. Where the check fails on the reduced
  // realization, the recovered one is taken instead, balanced exactly (powers of two, so the
  // transfer function is the recovered one to the last bit), and checked again; it may keep
  // uncontrollable or unobservable states, which the internal stability test still covers.
  // The realization the fallback takes: the recovered one, balanced exactly.
  StateSpace K_recovered;
  bool kstar_recovered = false;  // K* is already that realization (no fallback left)
  // Forms the continuous K* and its loop: from the recovered realization reduced, or with
  // recovered = true from the one the last call recovered, balanced. False where the loop is
  // not internally stable.
  const auto form_continuous_kstar = [&](bool recovered) -> bool {
    if (!recovered) {
      std::vector<StateSpace> Ks;
      for (const auto& smp : result.samples) Ks.push_back(smp.K);
      K_recovered = recover(P, Ks);
      if (!sampled_domain) cmb.order_before_reduction = K_recovered.n_states();
    }
    kstar_recovered = recovered || vertex_sample();
    cmb.K_star = vertex_sample() ? K_recovered
                 : recovered     ? balanced(K_recovered)
                                 : minimal_realization(K_recovered);
    cmb.loop = closed_loop(P, cmb.K_star);
    if (!cmb.loop.internally_stable && !kstar_recovered) {
      ClosedLoop unreduced = closed_loop(P, balanced(K_recovered));
      if (unreduced.internally_stable) {
        // The staircase reduction cut a state it should have kept (badly scaled problem): keep
        // the unreduced realization, which the checks below still verify.
        cmb.K_star = balanced(K_recovered);
        cmb.loop = std::move(unreduced);
        kstar_recovered = true;
        if (!sampled_domain) cmb.recovered_realization = true;
        result.notes.push_back("minimal_realization changed the closed loop; K* is kept unreduced");
      }
    }
    return cmb.loop.internally_stable;
  };
  const auto recovered_note = [](const StateSpace& K, const std::string& why,
                                 bool counterpart = false) {
    return fmt::format(
        "{} is kept in its recovered realization ({} states, balanced exactly), not the "
        "staircase's reduced one, on which {}",
        counterpart ? "K*'s continuous counterpart" : "K*", K.n_states(), why);
  };
  // The continuous K*: the design in the continuous domain; in the sampled domain the
  // counterpart for the continuous column (the same lambda on the samples' continuous forms).
  // check = false leaves the exact check, and its fallback, to the caller (the continuous
  // domain runs it beside the spec evaluations).
  const auto continuous_kstar = [&](bool check) -> bool {
    if (!form_continuous_kstar(false)) return false;
    if (!check) return true;
    std::string msg = check_combination();
    if (!msg.empty() && !kstar_recovered) {
      const std::string failed = msg;
      // An unstable recovered loop leaves the first failure standing (and its note below).
      msg = form_continuous_kstar(true) ? check_combination() : failed;
      if (msg.empty())
        result.notes.push_back(recovered_note(
            cmb.K_star, fmt::format("the exact check failed ({})", failed), sampled_domain));
    }
    if (!msg.empty()) {
      if (sampled_domain) {
        result.notes.push_back("the continuous counterpart of K* is not shown: " + msg);
        return false;
      }
      throw NumericalError(msg);
    }
    return true;
  };

  std::optional<SampledLoop> designed_loop;  // sampled domain: the loop K* was designed for
  if (sampled_domain) {
    const GeneralizedPlant Pd = discretized_plant(P, T);
    std::vector<StateSpace> Kds;
    for (const auto& smp : result.samples) Kds.push_back(smp.K_discrete);
    const StateSpace K_full = recover(Pd, Kds);
    cmb.order_before_reduction = K_full.n_states();
    // As for the continuous K* (form_continuous_kstar): reduced by the staircase, or, where
    // that loop is unstable or fails the exact check, the recovered realization balanced.
    const auto form = [&](bool recovered) {
      cmb.K_star_discrete = vertex_sample() ? K_full
                            : recovered     ? balanced(K_full)
                                            : minimal_realization(K_full);
      return sampled_closed_loop(P, cmb.K_star_discrete, T);
    };
    bool recovered = vertex_sample().has_value();
    SampledLoop sl = form(recovered);
    if (!sl.stable && !recovered) {
      SampledLoop unreduced = form(true);
      if (unreduced.stable) {
        recovered = true;
        cmb.recovered_realization = true;
        sl = std::move(unreduced);
        result.notes.push_back(
            "minimal_realization changed the sampled loop; K* is kept unreduced");
      }
    }
    if (!sl.stable) {
      cmb.recovered_exactly = false;
      cmb.recovery_message = fmt::format(
          "K*'s sampled loop is not stable although every combined sample's is ({}): the "
          "R-parameterization round trip lost accuracy on this mix",
          sl.message);
    }
    // The exact check in discrete time: both the sampled closed loop w -> z and the held vector
    // p = [x; w; u] that the inter-sample measures start from are the convex mix. The message
    // of a failed check, empty if it holds.
    const auto check_sampled = [&](const SampledLoop& loop) -> std::string {
      const CombinationError eh = combination_error_discrete(
          loop.H, weights_on([&](std::size_t j) { return &sample_sampled_loops[j].H; }));
      const CombinationError ep = combination_error_discrete(
          loop.hold, weights_on([&](std::size_t j) { return &sample_sampled_loops[j].hold; }));
      cmb.sampled_combination_error = std::max(eh.h2_relative, ep.h2_relative);
      const double d = std::max(eh.d_relative, ep.d_relative);
      cmb.feedthrough_error = d;
      if (cmb.sampled_combination_error <= kCombinationTol && d <= kCombinationTol) return {};
      return fmt::format(
          "K* recovery (sampled domain): H_d(P, K*) differs from sum lambda_j H_dj by {:.3g} "
          "(relative, on the unit circle; D terms {:.3g}), above the tolerance {:.0e}",
          cmb.sampled_combination_error, d, kCombinationTol);
    };
    std::string failed = sl.stable ? check_sampled(sl) : std::string();
    if (!failed.empty() && !recovered) {
      const StateSpace reduced = cmb.K_star_discrete;
      const double reduced_error = std::max(cmb.sampled_combination_error, cmb.feedthrough_error);
      SampledLoop unreduced = form(true);
      const std::string unreduced_failed =
          unreduced.stable ? check_sampled(unreduced) : std::string("unstable");
      if (unreduced_failed.empty()) {
        result.notes.push_back(recovered_note(cmb.K_star_discrete,
                                              fmt::format("the exact check failed ({})", failed)));
        cmb.recovered_realization = true;
        sl = std::move(unreduced);
        failed.clear();
      } else if (unreduced.stable &&
                 std::max(cmb.sampled_combination_error, cmb.feedthrough_error) < reduced_error) {
        // Neither meets the check: K* is the realization closer to the mix.
        cmb.recovered_realization = true;
        sl = std::move(unreduced);
        failed = unreduced_failed;
      } else {
        cmb.K_star_discrete = reduced;
        failed = check_sampled(sl);  // the fields back to the reduced realization's
      }
    }
    if (!failed.empty()) {
      cmb.recovered_exactly = false;
      cmb.recovery_message = failed;
    }
    cmb.combination_error = cmb.sampled_combination_error;
    designed_loop = std::move(sl);
    cmb.is_static = cmb.K_star_discrete.is_static();
    cmb.poles = poles(cmb.K_star_discrete);  // z-plane
    try {
      cmb.dc_gain = discrete_dc_gain(cmb.K_star_discrete);
    } catch (const NumericalError&) {
      cmb.dc_gain.reset();
      result.notes.push_back("K* has a pole at z = 1 (integral action); its DC gain is infinite.");
    }
    // The counterpart is for the report only: a failure of its realization never stops the
    // sampled design. It needs the continuous loops of the samples K* mixes.
    bool counterpart_possible = true;
    for (std::size_t j = 0; j < n_samples; ++j)
      if (cmb.lambda(static_cast<Eigen::Index>(j)) > 0.0 &&
          !result.samples[j].loop.internally_stable)
        counterpart_possible = false;
    try {
      cmb.has_continuous = counterpart_possible && continuous_kstar(true);
    } catch (const std::runtime_error& e) {
      cmb.has_continuous = false;
      result.notes.push_back(
          fmt::format("the continuous counterpart of K* is not shown: {}", e.what()));
    }
    if (!cmb.has_continuous) {
      cmb.K_star = StateSpace{};
      cmb.loop = ClosedLoop{};
    }
  } else {
    if (!continuous_kstar(false)) {  // checked below, beside the spec evaluations
      // Every combined sample's loop is stable, so the mix's is (Eq. 52); K*'s is not only
      // where the round trip through Eqs. (48)-(53) lost accuracy. K* is then reported with the
      // reason and no values on its continuous loop; nothing is claimed for it.
      cmb.recovered_exactly = false;
      cmb.recovery_message = fmt::format(
          "K*'s closed loop is not internally stable although every combined sample's is ({}): "
          "the R-parameterization round trip lost accuracy on this mix",
          cmb.loop.message);
    }
    cmb.is_static = cmb.K_star.is_static();
    cmb.poles = poles(cmb.K_star);
    try {
      cmb.dc_gain = dc_gain(cmb.K_star);
    } catch (const NumericalError&) {
      cmb.dc_gain.reset();
      if (cmb.recovered_exactly)
        result.notes.push_back(
            "K* has a pole at s = 0 (integral action); its DC gain is infinite.");
    }
  }

  // Every spec evaluated exactly on the continuous H* next to the LP bound.
  cmb.bound.resize(n_specs);
  cmb.exact.assign(n_specs, kNaN);
  cmb.meets.assign(n_specs, false);
  cmb.exact_lower.assign(n_specs, kNaN);
  // The LP bound sum_j lambda_j phi_kj (Eq. 44) at the lambda K* uses.
  for (std::size_t k = 0; k < n_specs; ++k) {
    cmb.bound[k] = 0.0;
    for (std::size_t j = 0; j < n_samples; ++j) {
      const double l = cmb.lambda(static_cast<Eigen::Index>(j));
      if (l > 0.0) cmb.bound[k] += l * result.samples[j].values[k];
    }
  }
  double bound_worst = 0.0;
  for (std::size_t k = 0; k < n_specs; ++k)
    bound_worst = std::max(bound_worst, cmb.bound[k] / spec.specs[k].max);
  const bool bound_ok = bound_worst <= 1.0 + kSpecTolerance;

  // The loop that runs: K* discretized by ZOH (continuous domain) or as designed (sampled).
  const auto discretized_kstar_loop = [&] {
    cmb.K_star_discrete = discretize_zoh(cmb.K_star, T);
    return sampled_closed_loop(P, cmb.K_star_discrete, T);
  };
  SampledLoop sampled_loop = designed_loop ? std::move(*designed_loop) : discretized_kstar_loop();
  // The project's stability rule (plant_models/stability.h), in its discrete form: a loop
  // within the damping margin of the unit circle is marginal, not stable. Its values are
  // cleared for the spec tasks below to fill.
  bool sampled_ok = false;
  const auto adopt_sampled_loop = [&] {
    cmb.sampled_spectral_radius = sampled_loop.spectral_radius;
    sampled_ok = sampled_loop.stable;
    cmb.sampled_stable = sampled_ok;
    cmb.sampled.assign(n_specs, kNaN);
    cmb.sampled_lower.assign(n_specs, kNaN);
  };
  adopt_sampled_loop();
  cmb.sampled_meets.assign(n_specs, false);

  // One pool on all cores for everything that needs only K*: task 0 the exact check of the
  // continuous K* (continuous domain), tasks 1 .. 2 n_specs every spec on both loops (1 + k
  // spec k on the continuous loop, 1 + n_specs + k on the sampled one), then the servo sweep's
  // rates and the stability boundary in the servo rate. Results are kept by task, and errors
  // rethrown by task, so the outcome is the serial one: a failed check before anything else.
  constexpr std::size_t n_rates = std::size(kServoSweepFactors);
  const bool sweep = cmb.has_continuous;
  const std::size_t first_rate = 1 + 2 * n_specs, boundary_task = first_rate + n_rates;
  const std::size_t n_tasks = sweep ? boundary_task + 1 : first_rate;
  std::vector<std::string> spec_notes(2 * n_specs);
  // Per-task flags as char: std::vector<bool> packs bits, and tasks write different k at once.
  std::vector<char> meets_c(n_specs, 0), sampled_meets_c(n_specs, 0);
  if (sweep) cmb.servo_sweep.resize(n_rates);
  // The servo sweep and the stability boundary are of the continuous K* (in the sampled domain
  // its counterpart: the designed K* exists for its own period only).
  // Empty where the loop cannot be formed at that rate: a plant growing by more than 1e308
  // over one period (an open-loop pole a > 0 with a T > 709, met by the boundary's search down
  // to 1e-3 x the servo rate) has no finite ZOH model, and no fixed K* keeps such a loop
  // stable; it counts as not stable (a legal plant, not a solver failure).
  const auto sampled_at = [&](double rate) -> std::optional<SampledLoop> {
    const double Ts = 1.0 / rate;
    try {
      return sampled_closed_loop(P, discretize_zoh(cmb.K_star, Ts), Ts);
    } catch (const NumericalError&) {
      return std::nullopt;
    }
  };
  const auto stable_at = [&](double rate) {
    const std::optional<SampledLoop> sl = sampled_at(rate);
    return sl && sl->stable;
  };
  const auto sweep_rate = [&](std::size_t r) {
    const double f = kServoSweepFactors[r];
    ServoSweepPoint& pt = cmb.servo_sweep[r];
    pt.rate_hz = f * spec.servo_rate_hz;
    if (f == 1.0 && !sampled_domain) return;  // the servo rate itself: the spec tasks' values
    pt.sampled.assign(n_specs, kNaN);
    pt.meets.assign(n_specs, false);
    const std::optional<SampledLoop> formed = sampled_at(pt.rate_hz);
    if (!formed) {
      pt.spectral_radius = std::numeric_limits<double>::infinity();
      pt.stable = false;
      return;
    }
    const SampledLoop& sl = *formed;
    pt.spectral_radius = sl.spectral_radius;
    pt.stable = sl.stable;
    for (std::size_t k = 0; k < n_specs && sl.stable; ++k) {
      try {
        const SpecValue v = evaluate_spec_sampled(spec.specs[k], sl);
        pt.sampled[k] = v.value;
        pt.meets[k] = meets_max(k, v.value, v.lower);
      } catch (const NumericalError&) {
        // not certified at this rate: NaN, not met
      }
    }
  };
  const auto stability_boundary = [&] {
    double lo = 1e-3 * spec.servo_rate_hz, hi = 4.0 * spec.servo_rate_hz;
    if (stable_at(lo)) {
      cmb.min_stable_rate_hz = kNaN;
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
  };
  // K* at a vertex of the simplex is that sample. Where its loop is the sample's bit for bit
  // (the same closed_loop of the same matrices; the sampled one from the same hold), a spec's
  // value is the one the sample's evaluation certified: the measures are deterministic
  // functions of the matrices. Only certified values are taken, anything else is evaluated
  // again. (The paper's case: 12 of this stage's evaluations, 15 M of its 21 M instructions.)
  const auto vertex_value = [&](bool in_sampled, std::size_t k) -> std::optional<SpecValue> {
    const std::optional<std::size_t> j = vertex_sample();
    if (!j || sample_evaluations.size() < (*j + 1) * 2 * n_specs) return std::nullopt;
    const SpecEvaluation& e = sample_evaluations[(2 * *j + (in_sampled ? 1 : 0)) * n_specs + k];
    if (std::isnan(e.value) || !e.fail.empty()) return std::nullopt;
    const bool same = in_sampled ? same_sampled_loop(sampled_loop, sample_sampled_loops[*j])
                                 : same_system(cmb.loop.H, result.samples[*j].loop.H);
    if (!same) return std::nullopt;
    SpecValue v;
    v.value = e.value;
    v.lower = e.lower;
    return v;
  };
  const auto spec_task = [&](std::size_t task) {
    const std::size_t k = task % n_specs;
    if (task < n_specs) {
      if (!cmb.has_continuous || !cmb.loop.internally_stable) return;
      try {
        const std::optional<SpecValue> kept = vertex_value(false, k);
        const SpecValue v = kept ? *kept : evaluate_spec(spec.specs[k], cmb.loop.H);
        cmb.exact[k] = v.value;
        cmb.exact_lower[k] = v.lower;
        meets_c[k] = meets_max(k, cmb.exact[k], cmb.exact_lower[k]);
      } catch (const std::runtime_error& e) {
        // Not certified is not met: the verdict never rests on an unproven value.
        if (!sampled_domain && dynamic_cast<const InputError*>(&e)) throw;
        spec_notes[task] = fmt::format(
            "spec '{}' cannot be certified on the {}closed loop with K*: {}; it counts as not "
            "met there",
            spec.specs[k].name, sampled_domain ? "continuous counterpart's " : "", e.what());
      }
      return;
    }
    if (!sampled_ok) return;
    try {
      const std::optional<SpecValue> kept = vertex_value(true, k);
      const SpecValue v = kept ? *kept : evaluate_spec_sampled(spec.specs[k], sampled_loop);
      cmb.sampled[k] = v.value;
      cmb.sampled_lower[k] = v.lower;
      sampled_meets_c[k] = meets_max(k, v.value, v.lower);
    } catch (const NumericalError& e) {
      spec_notes[task] = fmt::format(
          "spec '{}' cannot be certified on the sampled loop at {} Hz: {}; it counts as not met "
          "there",
          spec.specs[k].name, spec.servo_rate_hz, e.what());
    }
  };
  // The cores take the tasks longest first: a servo-sweep rate evaluates every spec on its own
  // loop (on the default spec the one at twice the servo rate was half the work of this stage,
  // and as the last task taken it kept one core alone for 0.2 s), then the sampled values, then
  // the rest. Errors are kept by task and rethrown in the task order above.
  std::vector<std::size_t> run_order;
  for (std::size_t t = first_rate; t < boundary_task && sweep; ++t) run_order.push_back(t);
  for (std::size_t t = 1 + n_specs; t < first_rate; ++t) run_order.push_back(t);
  for (std::size_t t = 0; t <= n_specs; ++t) run_order.push_back(t);
  if (sweep) run_order.push_back(boundary_task);
  std::vector<std::exception_ptr> task_errors(n_tasks);
  const auto run_tasks = [&] {
    for_each_index_parallel(n_tasks, [&](std::size_t slot) {
      const std::size_t task = run_order[slot];
      try {
        if (task == 0) {
          // Thrown, not returned, so that the check's failure comes before any spec's, sweep's
          // or boundary's.
          if (!sampled_domain && cmb.loop.internally_stable)
            if (const std::string msg = check_combination(); !msg.empty())
              throw NumericalError(msg);
        } else if (task < first_rate) {
          spec_task(task - 1);
        } else if (task < boundary_task) {
          sweep_rate(task - first_rate);
        } else {
          stability_boundary();
        }
      } catch (...) {
        task_errors[task] = std::current_exception();
      }
    });
  };
  run_tasks();
  // Specs whose value on the continuous K*'s loops could not be certified (NaN without an
  // error); in the sampled domain only the counterpart's continuous values are its.
  // With sensitive_only, only the measures whose certification depends on the realization (an
  // H-infinity certificate, the two Gramians of H2); a step peak or an L1 march that reaches
  // its sample cap does so in every realization (a review: a slow mode's sampled step peak
  // made every design run twice, 2.1 s -> 4.1 s, for nothing).
  const auto n_uncertified = [&](bool sensitive_only) {
    int n = 0;
    for (std::size_t k = 0; k < n_specs; ++k) {
      const MeasureKind m = spec.specs[k].measure;
      if (sensitive_only && m != MeasureKind::kHinf && m != MeasureKind::kRobust &&
          m != MeasureKind::kH2)
        continue;
      n += (cmb.has_continuous && std::isnan(cmb.exact[k])) +
           (!sampled_domain && sampled_ok && std::isnan(cmb.sampled[k]));
    }
    return n;
  };
  // Where the exact check failed on the staircase's realization of the continuous K*, or a
  // spec could not be certified on K*'s loops, the recovered realization of the continuous K*
  // (form_continuous_kstar), with everything evaluated on it. It is kept if its exact check
  // holds and it certifies more specs (a random design, trial 141 of test_search_random: two
  // H-infinity norms that no certificate reached on the staircase's realization, poles
  // -5.9e6 .. -0.98, certify on the recovered one); otherwise the first results stand. In the
  // sampled domain this is the continuous counterpart (the designed K* took its own fallback
  // above), whose exact check runs here, serially.
  const bool check_failed = task_errors[0] != nullptr;
  const int first_uncertified = check_failed ? 0 : n_uncertified(false);
  if (cmb.has_continuous && !kstar_recovered && (check_failed || n_uncertified(true) > 0)) {
    std::string why;
    if (check_failed) {
      try {
        std::rethrow_exception(task_errors[0]);
      } catch (const std::exception& e) {
        why = fmt::format("the exact check failed ({})", e.what());
      }
    } else {
      why = fmt::format("{} spec value{} could not be certified", first_uncertified,
                        first_uncertified == 1 ? "" : "s");
    }
    const CombinedResult first_cmb = cmb;
    const SampledLoop first_loop = sampled_loop;
    const bool first_ok = sampled_ok;
    const std::vector<std::string> first_notes = spec_notes;
    const std::vector<char> first_meets = meets_c, first_sampled_meets = sampled_meets_c;
    const std::vector<std::exception_ptr> first_errors = task_errors;
    // The recovered realization is taken only if everything on it runs (an exception there,
    // e.g. a hidden unstable mode of the recovered realization, keeps the first results and,
    // after a failed check, its error), its check holds, its sampled loop is as stable, and it
    // certifies more specs. K*'s DC gain is the first realization's: the transfer function is
    // the same, and a hidden mode at s = 0 of the recovered one would make it look infinite.
    bool better = false;
    try {
      if (form_continuous_kstar(true) && (!sampled_domain || check_combination().empty())) {
        if (!sampled_domain) {
          cmb.is_static = cmb.K_star.is_static();
          cmb.poles = poles(cmb.K_star);
          sampled_loop = discretized_kstar_loop();
          adopt_sampled_loop();
          sampled_meets_c.assign(n_specs, 0);
        }
        cmb.exact.assign(n_specs, kNaN);
        cmb.exact_lower.assign(n_specs, kNaN);
        meets_c.assign(n_specs, 0);
        spec_notes.assign(2 * n_specs, std::string{});
        task_errors.assign(n_tasks, nullptr);
        run_tasks();
        const bool ran = std::none_of(task_errors.begin(), task_errors.end(),
                                      [](const std::exception_ptr& e) { return bool(e); });
        better = ran && (check_failed ||
                         (sampled_ok >= first_ok && n_uncertified(false) < first_uncertified));
      }
    } catch (const std::exception&) {
      better = false;
    }
    if (better) {
      result.notes.push_back(recovered_note(cmb.K_star, why, sampled_domain));
      if (!sampled_domain) cmb.recovered_realization = true;
    } else {
      cmb = first_cmb;
      sampled_loop = first_loop;
      sampled_ok = first_ok;
      spec_notes = first_notes;
      meets_c = first_meets;
      sampled_meets_c = first_sampled_meets;
      task_errors = first_errors;
    }
  }
  // A failed exact check (after the fallback above) is a result: K* is reported as not
  // recovered exactly, with its own values, and the design claims nothing for it.
  if (task_errors[0]) {
    try {
      std::rethrow_exception(task_errors[0]);
    } catch (const NumericalError& e) {
      cmb.recovered_exactly = false;
      cmb.recovery_message = e.what();
      task_errors[0] = nullptr;
    }
  }
  for (const auto& e : task_errors)
    if (e) std::rethrow_exception(e);
  for (auto& note : spec_notes)
    if (!note.empty()) result.notes.push_back(std::move(note));
  cmb.meets_all = cmb.has_continuous;
  cmb.sampled_meets_all = sampled_ok;
  for (std::size_t k = 0; k < n_specs; ++k) {
    cmb.meets[k] = meets_c[k] != 0;
    cmb.sampled_meets[k] = sampled_meets_c[k] != 0;
    cmb.meets_all = cmb.meets_all && cmb.meets[k];
    cmb.sampled_meets_all = cmb.sampled_meets_all && cmb.sampled_meets[k];
  }
  if (sweep && !sampled_domain) {
    for (std::size_t r = 0; r < n_rates; ++r) {
      if (kServoSweepFactors[r] != 1.0) continue;
      ServoSweepPoint& pt = cmb.servo_sweep[r];  // the servo rate itself: evaluated above
      pt.spectral_radius = cmb.sampled_spectral_radius;
      pt.stable = sampled_ok;
      pt.sampled = cmb.sampled;
      pt.meets = cmb.sampled_meets;
    }
  }
  if (!sweep) cmb.min_stable_rate_hz = kNaN;
  if (!sampled_ok && cmb.recovered_exactly)
    result.notes.push_back(fmt::format(
        "K* is too fast for the servo rate: the sampled loop (plant by zero-order hold at {} Hz, "
        "K* discretized the same way) has spectral radius {:.4g} >= 1, so the exported gains "
        "would be unstable on the servo. Raise [design].servo_rate_hz (a PD axis needs K_d T < 2) "
        "or use slower samples.",
        spec.servo_rate_hz, cmb.sampled_spectral_radius));
  result.meets_all = sampled_domain ? cmb.sampled_meets_all : cmb.meets_all && sampled_ok;
  if (!cmb.recovered_exactly) {
    // K* is not the LP's combination to kCombinationTol, so neither the LP bound nor the
    // pipeline's claim carries over to it. Its own values stay in the report (exactly
    // evaluated, as for any controller), for the designer to judge; the exit code is 1.
    const bool own_meets = sampled_domain ? cmb.sampled_meets_all : cmb.meets_all && sampled_ok;
    result.meets_all = false;
    result.verdict = fmt::format(
        "No design is claimed: K* could not be recovered exactly ({}). The values shown for K* "
        "are its own closed loop's, exactly evaluated; {}.",
        cmb.recovery_message,
        own_meets ? "on them it meets every spec, but it is not the convex combination the LP "
                    "chose"
                  : "it is not the convex combination the LP chose");
    result.notes.push_back(
        "K* recovery: the identity H(P, K*) = sum lambda_j H_j (Eq. 52) is checked to 1e-9 "
        "relative on every design; here it failed. Samples of very different scales (weights "
        "or gains many decades apart) make the round trip through Eqs. (48)-(53) lose accuracy: "
        "leaving one out or rescaling the plant's channels may let K* be recovered.");
    return result;
  }

  // The specs not met, each with its value; a value that could not be certified (NaN: it
  // counts as not met, and the notes say why) is named as such, not as "nan > max". With
  // missed_only, only those whose value exceeds the threshold.
  const auto list_failed = [&](const std::vector<bool>& meets, const std::vector<double>& vals,
                               bool missed_only = false) {
    std::string out;
    for (std::size_t k = 0; k < n_specs; ++k) {
      if (meets[k] || (missed_only && std::isnan(vals[k]))) continue;
      out += out.empty() ? "" : ", ";
      out += std::isnan(vals[k]) ? fmt::format("{} (not certified)", spec.specs[k].name)
                                 : fmt::format("{} ({:.4g} > {:.4g})", spec.specs[k].name, vals[k],
                                               spec.specs[k].max);
    }
    return out;
  };
  if (sampled_domain) {
    // The verdict is the sampled loop's: K* as designed and exported, at the servo rate.
    if (cmb.sampled_meets_all && bound_ok) {
      result.verdict = fmt::format(
          "K* meets every spec on the sampled loop that runs ({} Hz, designed in the sampled "
          "domain), both by the LP bound and by exact evaluation.",
          spec.servo_rate_hz);
    } else if (cmb.sampled_meets_all) {
      result.verdict = fmt::format(
          "K* meets every spec on the sampled loop that runs ({} Hz) by exact evaluation, "
          "although the LP bound alone does not prove it (worst normalized bound {:.6g} > 1): "
          "the convex bound is conservative here.",
          spec.servo_rate_hz, bound_worst);
    } else {
      result.verdict = fmt::format(
          "No design meets every spec on the sampled loop at {} Hz: K* (the best convex "
          "combination, designed in the sampled domain) fails {}.",
          spec.servo_rate_hz, list_failed(cmb.sampled_meets, cmb.sampled));
    }
    if (cmb.has_continuous && cmb.meets_all != cmb.sampled_meets_all)
      result.notes.push_back(fmt::format(
          "The continuous counterpart (the same lambda on the samples' continuous forms) {}: the "
          "continuous values would give another verdict than the loop that runs.",
          cmb.meets_all ? "meets every spec" : "fails " + list_failed(cmb.meets, cmb.exact)));
    return result;
  }

  // What the continuous verdict does not show: the sampled values that miss their threshold.
  const std::string sampled_failed =
      sampled_ok ? list_failed(cmb.sampled_meets, cmb.sampled) : std::string();
  if (cmb.meets_all && !sampled_ok) {
    result.verdict = fmt::format(
        "K* meets every spec in continuous time, but not at the servo rate: the sampled loop is "
        "unstable (spectral radius {:.4g}); no implementable design at {} Hz.",
        cmb.sampled_spectral_radius, spec.servo_rate_hz);
  } else if (cmb.meets_all && bound_ok) {
    result.verdict = "K* meets every spec, both by the LP bound and by exact evaluation.";
  } else if (cmb.meets_all) {
    result.verdict = fmt::format(
        "K* meets every spec by exact evaluation, although the LP bound alone does not prove it "
        "(worst normalized bound {:.6g} > 1): the convex bound is conservative here.",
        bound_worst);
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
    // The hold's delay explains a value above its threshold, not one the measure could not
    // certify (its note says why).
    const std::string sampled_missed = list_failed(cmb.sampled_meets, cmb.sampled, true);
    if (!sampled_missed.empty())
      result.notes.push_back(fmt::format(
          "The sampled loop at {} Hz misses {}. The hold delays u by about T/2 (phase omega T / "
          "2), which a loop with gains near 1/T feels; raise [design].servo_rate_hz, use slower "
          "samples, or design on the loop that runs with [design] domain = \"sampled\".",
          spec.servo_rate_hz, sampled_missed));
  }
  return result;
}

DesignResult run_design(const SpecFile& spec, const ProgressFn& progress) {
  DesignResult result = run_design_combination(spec, progress);
  if (!spec.structured.enabled) return result;
  // The structured gain ([structured], synthesis/structured.h), from K*'s DC gain and the best
  // usable sample's static (or DC) gain.
  std::vector<std::pair<std::string, Eigen::MatrixXd>> starts;
  if (result.combined.dc_gain) starts.emplace_back("K*'s DC gain", *result.combined.dc_gain);
  double best = std::numeric_limits<double>::infinity();
  const SampleResult* best_sample = nullptr;
  for (const auto& s : result.samples) {
    if (!s.usable) continue;
    double w = 0.0;
    for (std::size_t k = 0; k < spec.specs.size(); ++k)
      w = std::max(w, s.values[k] / spec.specs[k].max);
    if (w < best) best = w, best_sample = &s;
  }
  if (best_sample) {
    Eigen::MatrixXd G = best_sample->K.D;  // with a pole at s = 0, its feedthrough
    try {
      G = dc_gain(best_sample->K);
    } catch (const NumericalError&) {
    }
    starts.emplace_back(fmt::format("sample {}", best_sample->name), G);
  }
  result.structured = structured_gain(spec, result.plant, starts, progress);
  return result;
}

}  // namespace ccs
