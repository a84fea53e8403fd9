// The measures of Table I on the sampled-data loop (see measures_sampled.h). The time-domain
// bounds use a metric ||e||_P = sqrt(e'Pe) in which e[k+1] = A e[k] provably contracts by
// rho_P < 1 each step (the discrete Lyapunov metric A'PA - r^2 P = -r^2 I with r = sqrt(rho(A)),
// or, when A's eigenvectors are well-conditioned, the metric of its real eigenbasis, whose
// envelope follows the modes), so the envelope of the remaining response is known at every
// sample, and the march can stop with a proof instead of a guess.
#include "specs/measures_sampled.h"
#include "specs/detail/lyapunov_refine.h"
#include "specs/detail/step_peak_sampled_march.h"

#include <fmt/format.h>

#include <Eigen/Dense>
#include <algorithm>
#include <cmath>
#include <limits>
#include <map>
#include <optional>
#include <unsupported/Eigen/MatrixFunctions>
#include <vector>

#include "plant_models/errors.h"
#include "plant_models/lyapunov.h"
#include "plant_models/stability.h"

namespace ccs {

namespace {

using Eigen::Index;
using Eigen::MatrixXd;
using Eigen::VectorXd;

constexpr double kEps = std::numeric_limits<double>::epsilon();
constexpr double kInf = std::numeric_limits<double>::infinity();
constexpr long kMaxPeriods = 5'000'000;
constexpr long kMaxPending = 1'000'000;  // periods kept for refinement
constexpr int kFirstPoints = 8;          // points per period in the march (N)
constexpr int kMaxPoints = 1 << 16;      // refinement limit

void require_stable(const SampledLoop& L, const char* fn) {
  if (!L.stable)
    throw InputError(
        fmt::format("{}: {}; the measure is only defined for a stable loop", fn,
                    L.message.empty() ? std::string("the sampled loop is not stable") : L.message));
}

void check_rel_tol(double rel_tol, const char* fn) {
  if (!(rel_tol >= 1e-14 && rel_tol <= 1e-2))
    throw InputError(fmt::format("{}: rel_tol must be in [1e-14, 1e-2]; found {}", fn, rel_tol));
}

MatrixXd pick_rows(const MatrixXd& M, const std::vector<int>& idx) {
  MatrixXd out(static_cast<Index>(idx.size()), M.cols());
  for (std::size_t i = 0; i < idx.size(); ++i) {
    if (idx[i] < 0 || idx[i] >= M.rows()) throw InputError("sampled measure: output out of range");
    out.row(static_cast<Index>(i)) = M.row(idx[i]);
  }
  return out;
}

MatrixXd pick_cols(const MatrixXd& M, const std::vector<int>& idx) {
  MatrixXd out(M.rows(), static_cast<Index>(idx.size()));
  for (std::size_t j = 0; j < idx.size(); ++j) {
    if (idx[j] < 0 || idx[j] >= M.cols()) throw InputError("sampled measure: input out of range");
    out.col(static_cast<Index>(j)) = M.col(idx[j]);
  }
  return out;
}

double sym_lambda_max(const MatrixXd& S) {
  const Eigen::SelfAdjointEigenSolver<MatrixXd> es(S, Eigen::EigenvaluesOnly);
  if (es.info() != Eigen::Success)
    throw NumericalError("sampled measure: symmetric eigenvalue solver did not converge");
  return es.eigenvalues()(es.eigenvalues().size() - 1);
}

// ||M||_2, rounded up.
double norm2(const MatrixXd& M) {
  if (M.size() == 0) return 0.0;
  return std::sqrt(sym_lambda_max(M.transpose() * M)) * (1.0 + 1e-10);
}

struct DiscreteMetric {
  Eigen::LLT<MatrixXd> llt;
  MatrixXd Lt;                 // P = Lt' Lt
  double rho = 0.0;            // ||A e||_P <= rho ||e||_P
  double one_minus_rho = 1.0;  // 1 - rho, without cancellation
  double sqrt_pmax = 1.0;      // ||e||_P <= sqrt_pmax ||e||_2
  double sqrt_pmin = 1.0;      // ||e||_P >= sqrt_pmin ||e||_2
  // sup ||C e||_2 over e'Pe <= 1, rounded up.
  [[nodiscard]] double kappa(const MatrixXd& C) const {
    if (C.size() == 0) return 0.0;
    const MatrixXd W = llt.matrixL().solve(C.transpose());
    return std::sqrt(sym_lambda_max(W.transpose() * W)) * (1.0 + 1e-10);
  }
};

// The metric of the SPD matrix P, if it proves a contraction: with N = A'PA - r^2 P and its
// largest eigenvalue bounded above by nmax + err (err: the rounding of N's evaluation),
// ||A e||_P^2 = r^2 ||e||_P^2 + e'Ne <= (r^2 - a) ||e||_P^2 with a = -(nmax + err) / pmax.
// P's extreme eigenvalues are widened by their rounding (2 (n + 1) eps pmax). `nmax_out` and
// `err_out`, if given, receive nmax and err (for the message of a failed check).
std::optional<DiscreteMetric> metric_of(const MatrixXd& A, MatrixXd P, double r,
                                        double* nmax_out = nullptr, double* err_out = nullptr) {
  const Index n = A.rows();
  P = (0.5 * (P + P.transpose())).eval();
  MatrixXd N = A.transpose() * P * A - (r * r) * P;
  N = (0.5 * (N + N.transpose())).eval();
  const MatrixXd aPa = A.cwiseAbs().transpose() * P.cwiseAbs() * A.cwiseAbs();
  const double err = 4.0 * kEps * static_cast<double>(2 * n + 4) * (aPa.norm() + P.norm()) +
                     8.0 * kEps * static_cast<double>(n) * N.norm();
  const double nmax = sym_lambda_max(N);
  if (nmax_out) *nmax_out = nmax;
  if (err_out) *err_out = err;
  if (!(nmax + err < 0.0)) return std::nullopt;
  DiscreteMetric mt;
  mt.llt.compute(P);
  if (mt.llt.info() != Eigen::Success) return std::nullopt;
  mt.Lt = mt.llt.matrixU();
  const Eigen::SelfAdjointEigenSolver<MatrixXd> ep(P, Eigen::EigenvaluesOnly);
  if (ep.info() != Eigen::Success) return std::nullopt;
  const double widen = 2.0 * static_cast<double>(n + 1) * kEps * ep.eigenvalues()(n - 1);
  const double pmin = ep.eigenvalues()(0) - widen, pmax = ep.eigenvalues()(n - 1) + widen;
  if (!(ep.eigenvalues()(0) > 0.0)) return std::nullopt;
  const double a = std::min(r * r, -(nmax + err) / pmax);
  mt.rho = std::sqrt(r * r - a);
  mt.one_minus_rho = ((1.0 - r) * (1.0 + r) + a) / (1.0 + mt.rho);
  mt.sqrt_pmax = std::sqrt(pmax);
  mt.sqrt_pmin = pmin > 0.0 ? std::sqrt(pmin) : 0.0;  // 0: no lower bound of ||e||_P usable
  return mt;
}

// The metric of A's real eigenbasis, P = W'W with W = V^-1 (V: the real and imaginary parts of
// the eigenvectors, a complex pair a +- ib as the block [a b; -b a]): in it A acts blockwise
// with norms |lambda_i|, so ||e||_P follows the modes themselves and kappa ||e||_P is close to
// the response it bounds, where the Lyapunov metric of A / sqrt(rho) can overstate it by
// orders of magnitude on a loop far from normal (the paper's PD axes). Measured: on the paper's
// case the sampled step peaks march 21,507 periods instead of 29,168. None when the
// eigenvectors are too ill-conditioned (near-defective A), anything fails, or the proof of the
// contraction fails; the proof (metric_of) never rests on the eigensolver.
std::optional<DiscreteMetric> eigenbasis_metric(const MatrixXd& A, double spectral) noexcept {
  try {
    const Index n = A.rows();
    if (n == 0 || !(spectral > 0.0)) return std::nullopt;
    const Eigen::EigenSolver<MatrixXd> es(A);
    if (es.info() != Eigen::Success) return std::nullopt;
    const auto& lam = es.eigenvalues();
    const auto& Vc = es.eigenvectors();
    MatrixXd V(n, n);
    for (Index j = 0; j < n;) {
      if (lam(j).imag() == 0.0 || j + 1 == n) {
        V.col(j) = Vc.col(j).real();
        ++j;
      } else {  // a pair: Eigen stores the conjugates next to each other
        V.col(j) = Vc.col(j).real();
        V.col(j + 1) = Vc.col(j).imag();
        j += 2;
      }
    }
    const Eigen::FullPivLU<MatrixXd> lu(V);
    if (!lu.isInvertible() || !(lu.rcond() > 1e-8)) return std::nullopt;
    const MatrixXd Wv = lu.inverse();
    const MatrixXd P = Wv.transpose() * Wv;
    // r a little above the spectral radius, so that N is definite by a margin rounding cannot
    // eat.
    for (const double f : {0.1, 0.3})
      if (auto mt = metric_of(A, P, spectral + f * (1.0 - spectral))) return mt;
  } catch (...) {
    // an optional metric: none
  }
  return std::nullopt;
}

// The metrics a march may use, the Lyapunov metric first (it always exists for a stable A, or
// this throws), then the eigenbasis one if it exists. The caller picks by its own cost.
std::vector<DiscreteMetric> make_metrics(const MatrixXd& A, const char* fn) {
  const Index n = A.rows();
  // The metric of A / r with r = sqrt(rho) between the spectral radius and 1:
  // A'PA - r^2 P = -r^2 I, so ||A e||_P <= ~r ||e||_P. With P from A'PA - P = -I (r = 1) the
  // contraction would be sqrt(1 - 1/lambda_max(P)), which for a lightly damped loop is so close
  // to 1 that a bound on the remaining response needs millions of samples.
  const double spectral = A.size() ? A.eigenvalues().cwiseAbs().maxCoeff() : 0.0;
  const double r = std::max(std::sqrt(spectral), 1e-2);
  if (!(spectral < 1.0))
    throw NumericalError(
        fmt::format("{}: the sampled loop is not stable (spectral radius {:.12g})", fn, spectral));
  const MatrixXd As = A / r;
  const MatrixXd P = solve_discrete_lyapunov(As.transpose(), MatrixXd::Identity(n, n)).X;
  std::vector<DiscreteMetric> out;
  double nmax = 0.0, err = 0.0;
  if (auto mt = metric_of(A, P, r, &nmax, &err)) {
    out.push_back(std::move(*mt));
  } else {
    throw NumericalError(fmt::format(
        "{}: the discrete Lyapunov metric failed its check (A'PA - r^2 P has eigenvalue {:.3g}, "
        "rounding bound {:.3g}, or P is not positive definite); the sampled loop is too "
        "ill-conditioned to bound its response",
        fn, nmax, err));
  }
  if (auto mt = eigenbasis_metric(A, spectral)) out.push_back(std::move(*mt));
  return out;
}

// Of the metrics, the one whose envelope constant `cost(metric)` is smallest; a metric after
// the first whose cost cannot be computed is dropped. ||e_k||_P decays at the loop's own rate
// rho(A) in every metric, so the march closes first in the one whose envelope starts closest
// to the response it bounds (any of them gives a proof).
template <class Cost>
DiscreteMetric pick_metric(std::vector<DiscreteMetric> metrics, Cost&& cost) {
  std::size_t pick = 0;
  double best = cost(metrics[0]);
  for (std::size_t i = 1; i < metrics.size(); ++i) {
    try {
      const double c = cost(metrics[i]);
      if (c < best) best = c, pick = i;
    } catch (const std::exception&) {
      // an optional metric: not used
    }
  }
  return std::move(metrics[pick]);
}

// The P-norm of the rounding error of one product A e. abs_e and prod: scratch vectors of
// A's size, so that a march step does not allocate.
template <typename Vec>
double step_error(const MatrixXd& absA, const Vec& e, const DiscreteMetric& mt, VectorXd& abs_e,
                  VectorXd& prod) {
  abs_e = e.cwiseAbs();
  prod.noalias() = absA * abs_e;
  return mt.sqrt_pmax * kEps * static_cast<double>(absA.rows() + 2) * prod.norm();
}

}  // namespace

double h2_norm_sampled(const SampledLoop& loop, const std::vector<int>& inputs,
                       const std::vector<int>& outputs) {
  require_stable(loop, "h2_norm_sampled");
  const StateSpace s = balanced(select_channels(loop.H, inputs, outputs));
  const double dd = s.D.squaredNorm();
  if (s.n_states() == 0 || s.n_inputs() == 0 || s.n_outputs() == 0) return std::sqrt(dd / loop.T);
  MatrixXd Wc = solve_discrete_lyapunov(s.A, s.B * s.B.transpose()).X;
  MatrixXd Wo = solve_discrete_lyapunov(s.A.transpose(), s.C.transpose() * s.C).X;
  // Both traces to double precision, as h2_norm (specs/detail/lyapunov_refine.h), plus D's.
  auto [tc, to] = specs_detail::refined_gramian_traces(s.A, s.B, s.C, Wc, Wo, true);
  tc += dd;
  to += dd;
  if (!(std::abs(tc - to) <= 1e-8 * std::max(std::abs(tc), std::abs(to)) + 1e-300))
    throw NumericalError(fmt::format(
        "h2_norm_sampled: controllability and observability Gramians disagree (trace {:.12e} vs "
        "{:.12e}): the discrete Lyapunov equations are ill-conditioned",
        tc, to));
  return std::sqrt(std::max(0.5 * (tc + to), 0.0) / loop.T);
}

HinfNorm hinf_norm_sampled(const SampledLoop& loop, const std::vector<int>& inputs,
                           const std::vector<int>& outputs, double rel_tol, HinfMode mode) {
  require_stable(loop, "hinf_norm_sampled");
  return hinf_norm_discrete(select_channels(loop.H, inputs, outputs), loop.T, rel_tol, mode);
}

RobustMeasure robust_measure_sampled(const SampledLoop& loop, const std::vector<int>& inputs,
                                     const std::vector<int>& effort_outputs,
                                     const std::vector<int>& error_outputs, double delta_D,
                                     double delta_x, double rel_tol, HinfMode mode) {
  if (!(delta_D >= 0.0) || !(delta_x >= 0.0) || std::isinf(delta_D) || std::isinf(delta_x))
    throw InputError(fmt::format(
        "robust_measure_sampled: delta_D and delta_x must be finite and >= 0; found {} and {}",
        delta_D, delta_x));
  RobustMeasure out;
  out.T_uw_norm = hinf_norm_sampled(loop, inputs, effort_outputs, rel_tol, mode);
  out.T_ew_norm = hinf_norm_sampled(loop, inputs, error_outputs, rel_tol, mode);
  out.value = delta_D * out.T_uw_norm.upper + delta_x * out.T_ew_norm.upper;
  out.lower = delta_D * out.T_uw_norm.lower + delta_x * out.T_ew_norm.lower;
  return out;
}

StepPeak step_peak_sampled(const SampledLoop& loop, const std::vector<int>& inputs,
                           const std::vector<int>& outputs, const VectorXd& input_scale,
                           double rel_tol) {
  return specs_detail::step_peak_sampled_march(loop, inputs, outputs, input_scale, rel_tol, true);
}

namespace {

// See specs/detail/step_peak_sampled_march.h: the sampled step peak's march does this product
// once or twice per period, tens of thousands of times.
// N > 0: the column count fixed at compile time; N = 0: n at run time.
template <int N>
void product_fixed(const double* col, Index rows, Index n, const double* e, double* out) {
  const Index cols = N > 0 ? N : n;
  for (Index r = 0; r < rows; ++r) {
    double sum = col[r] * e[0];
    for (Index j = 1; j < cols; ++j) sum += col[j * rows + r] * e[j];
    out[r] = sum;
  }
}

}  // namespace

void specs_detail::product_columns(const double* col, Index rows, Index n, const double* e,
                                   double* out) {
  switch (n) {
    case 1:
      return product_fixed<1>(col, rows, n, e, out);
    case 2:
      return product_fixed<2>(col, rows, n, e, out);
    case 3:
      return product_fixed<3>(col, rows, n, e, out);
    case 4:
      return product_fixed<4>(col, rows, n, e, out);
    case 5:
      return product_fixed<5>(col, rows, n, e, out);
    case 6:
      return product_fixed<6>(col, rows, n, e, out);
    case 7:
      return product_fixed<7>(col, rows, n, e, out);
    case 8:
      return product_fixed<8>(col, rows, n, e, out);
    default:
      return product_fixed<0>(col, rows, n, e, out);
  }
}

StepPeak specs_detail::step_peak_sampled_march(const SampledLoop& loop,
                                               const std::vector<int>& inputs,
                                               const std::vector<int>& outputs,
                                               const VectorXd& input_scale, double rel_tol,
                                               bool settle_from_ends) {
  check_rel_tol(rel_tol, "step_peak_sampled");
  require_stable(loop, "step_peak_sampled");
  const Index m_in = static_cast<Index>(inputs.size());
  const VectorXd u = input_scale.size() == 0 ? VectorXd::Ones(m_in) : input_scale;
  if (u.size() != m_in)
    throw InputError(
        fmt::format("step_peak_sampled: input_scale has {} entries but {} inputs", u.size(), m_in));
  if (!u.allFinite()) throw InputError("step_peak_sampled: input_scale holds NaN or inf");
  const double T = loop.T;
  // The loop from the step to the held vector p = [x; w; u], balanced (an exact similarity).
  const StateSpace hp = balanced(StateSpace{loop.hold.A, pick_cols(loop.hold.B, inputs),
                                            loop.hold.C, pick_cols(loop.hold.D, inputs)});
  const Index n = hp.n_states(), nq = hp.n_outputs(), nx = loop.A.rows();
  // Between samples q = p evolves by q_dot = M q, z = Zq q.
  MatrixXd M = MatrixXd::Zero(nq, nq);
  M.topRows(nx) << loop.A, loop.B;
  MatrixXd Zq(static_cast<Index>(outputs.size()), nq);
  Zq << pick_rows(loop.C_z, outputs), pick_rows(loop.D_z, outputs);
  const MatrixXd CzA = pick_rows(loop.C_z, outputs) * loop.A;
  const double g_curv = norm2(CzA);  // ||z''|| <= g_curv ||e^{A s}|| ||x'||
  // ||e^{A s}|| <= e^{a_grow s}: A's logarithmic norm mu(A) = lambda_max((A + A')/2) (rounded
  // up), at most ||A||. On a lightly damped or stiff plant mu(A) T is near 0 or below it where
  // ||A|| T is 2..10, and e^{||A|| T} would inflate every curvature term by 8..4e4.
  const double a_grow = std::min(
      norm2(loop.A), std::max(0.0, sym_lambda_max(0.5 * (loop.A + loop.A.transpose())) +
                                       4.0 * kEps * static_cast<double>(nx + 2) * loop.A.norm()));
  // The refinement's rounding is measured in q_D = D^-1 q with D = diag(I, d), d_j = 1 /
  // (T ||B_j||): there the held inputs move x by O(1) per period, so x and the held vector are
  // commensurate whatever their units. sup over s in [0, T] of ||e^{M_D s}||, M_D = D^-1 M D:
  // e^{M_D s} = [e^{A s}, int_0^s e^{A r} dr B d; 0, I], at most g_A (1 + T ||B d||) (g_A below)
  // + 1. Unscaled, e^{||M|| T} counted the held input's gain as a growth rate (e^27 on a
  // 954 Hz LQG loop with ||B|| = 2.5e4: a refined period's bound 300 times the peak).
  // d_j is a power of two, so that the exponentials below are taken of M_D and mapped back
  // exactly (e^{M tau} = D e^{M_D tau} D^-1): unscaled, the squarings that ||B T|| = 1e7 asks
  // for add their rounding to every entry (discretize_zoh scales its inputs the same way).
  VectorXd d_q = VectorXd::Ones(nq);
  for (Index j = 0; j < loop.B.cols(); ++j) {
    const double bj = T * loop.B.col(j).norm();
    int ex = 0;
    if (bj > 0.0 && std::isfinite(bj)) std::frexp(bj, &ex);
    d_q(nx + j) = std::ldexp(1.0, -ex);
  }
  const VectorXd d_inv = d_q.cwiseInverse();
  const MatrixXd M_D = d_inv.asDiagonal() * M * d_q.asDiagonal();
  const auto held_exp = [&](double tau) -> MatrixXd {
    return d_q.asDiagonal() * (M_D * tau).exp() * d_inv.asDiagonal();
  };
  // sup over s in [0, T] of ||e^{A s}||, at most e^{a_grow T}; where that is large, on a grid of
  // kGrowthGrid steps instead: ||e^{A s}|| <= ||e^{A s_k}|| e^{a_grow (s - s_k)} between grid
  // points. A plant that is far from normal has mu(A) far above its decay: a stress loop's
  // (modes to 1352 rad/s at T = 9 ms) mu(A) T = 23.3 made every curvature term 1e10 times its
  // size and the step peak's upper end 2.8 times the peak.
  double g_A = std::exp(a_grow * T);
  if (a_grow * T > 0.05 && nx > 0) {
    constexpr int kGrowthGrid = 64;
    double grid_max = 1.0;
    for (int k = 1; k <= kGrowthGrid; ++k)
      grid_max = std::max(grid_max, norm2((loop.A * (T * k / kGrowthGrid)).exp()));
    // The exponentials' own error, a few ulps of their norm (accurate_exp's reasoning), is
    // covered by the rounding-up factor.
    g_A = std::min(g_A, grid_max * std::exp(a_grow * T / kGrowthGrid) * (1.0 + 1e-8));
  }
  const double m_grow = g_A * (1.0 + T * norm2(loop.B * d_q.tail(nq - nx).asDiagonal())) + 1.0;
  const MatrixXd Rq = M.topRows(nx);  // x' = Rq q

  StepPeak out;
  VectorXd zeta_inf = VectorXd::Zero(n);
  if (n > 0) zeta_inf = (MatrixXd::Identity(n, n) - hp.A).partialPivLu().solve(hp.B * u);
  const VectorXd p_inf = hp.C * zeta_inf + hp.D * u;
  out.final_value = (Zq * p_inf).norm();

  // The march's evaluation points tau_i = i T / N, i = 0..N (tau_N: the left limit at (k+1)T).
  const int N0 = kFirstPoints;
  const Index pz = Zq.rows();
  MatrixXd Y((N0 + 1) * pz, n);  // z(tau_i) = c_i + Y_i e, the blocks of rows i pz .. i pz + pz
  VectorXd c((N0 + 1) * pz);
  double kY = 0.0, c_max = 0.0;
  for (int i = 0; i <= N0; ++i) {
    const MatrixXd Zi = Zq * held_exp(T * i / N0);
    Y.middleRows(i * pz, pz) = Zi * hp.C;
    c.segment(i * pz, pz) = Zi * p_inf;
    c_max = std::max(c_max, c.segment(i * pz, pz).norm());
  }
  const MatrixXd Cr = Rq * hp.C;
  const VectorXd cr = Rq * p_inf;
  const double h0 = T / N0;
  const double curv0 = h0 * h0 / 8.0 * g_curv * g_A;
  const double eval_tol = 64.0 * kEps * static_cast<double>(nq + n + 10);

  double L = out.final_value, best_t = kInf;
  auto target = [&] { return L * (1.0 + 0.5 * rel_tol); };
  auto note = [&](double v, double t) {
    if (v > L) L = v, best_t = t;
  };
  if (n == 0) {  // a static loop on a static plant: z is constant
    out.peak = out.upper = out.final_value;
    out.time = kInf;
    return out;
  }
  // sup over the march's points of ||Y_i e||_2 on e'Pe <= 1.
  const auto kappa_points = [&](const DiscreteMetric& m) {
    double k = 0.0;
    for (int i = 0; i <= N0; ++i) k = std::max(k, m.kappa(Y.middleRows(i * pz, pz)));
    return k;
  };
  // The metric whose envelope kY ||e||_P starts smallest.
  const VectorXd e0 = -zeta_inf;
  const DiscreteMetric mt =
      pick_metric(make_metrics(hp.A, "step_peak_sampled"),
                  [&](const DiscreteMetric& m) { return kappa_points(m) * (m.Lt * e0).norm(); });
  kY = kappa_points(mt);
  const double kR = mt.kappa(Cr);
  const MatrixXd absA = hp.A.cwiseAbs();

  struct Pending {
    long k;
    VectorXd e;
    double acc, bound;
  };
  std::vector<Pending> pending;
  double unresolved = 0.0;
  // The products of a period in two: first [Lt; Y_0; Y_N; Cr; A] e (the P-norm of e, the
  // period's two ends, the curvature and the next e), then, only where the ends cannot settle
  // the period, the interior points Y_1 .. Y_{N-1} e. A period settles from its ends when even
  // the bound through them, with the curvature over the whole period (h = T, N^2 times the
  // points' curvature term) and the rounding of the interior points' evaluation counted twice
  // more, stays at or below the best value so far: then no interior point can exceed that value
  // and the period's bound from all its points is at most it, so skipping the interior changes
  // neither the peak found nor the periods left for refinement (the same numbers to the bit).
  // A period costs two small products, or one, and no allocation.
  const Index nr = Cr.rows();
  const Index n_mid = (N0 - 1) * pz;
  MatrixXd W(n + 2 * pz + nr + n, n), W_mid(n_mid, n);
  W << mt.Lt, Y.topRows(pz), Y.bottomRows(pz), Cr, hp.A;
  W_mid = Y.middleRows(pz, n_mid);
  VectorXd e = -zeta_inf, we(W.rows()), y_mid(n_mid), abs_e(n), ae(n);
  double acc = 0.0;
  const double cr_norm = cr.norm();
  const double curv_c = curv0 * cr_norm;
  const double curv_period = static_cast<double>(N0) * static_cast<double>(N0) * curv0;
  // The rounding of A e in the P-norm: step_error's ||P^1/2|| eps (n + 2) || |A| |e| ||_2, or,
  // from ||e||_2 <= ||e||_P / sqrt(pmin), the constant gain below times ||e||_P, which saves a
  // product per period where it is negligible against the contraction's margin (1 - rho).
  const double err_gain =
      mt.sqrt_pmax / mt.sqrt_pmin * kEps * static_cast<double>(n + 2) * norm2(absA) * (1.0 + 1e-10);
  const bool gain_bound = mt.sqrt_pmin > 0.0 && err_gain <= 1e-8 * mt.one_minus_rho;
  // out = M e, written out: the matrices are a few dozen rows by a few columns, where the call
  // and blocking of a library product cost more than its arithmetic.
  const auto product = [&](const MatrixXd& Mat, VectorXd& out_v) {
    product_columns(Mat.data(), Mat.rows(), n, e.data(), out_v.data());
  };
  // sum_i (a_i + b_i)^2 over m entries.
  const auto sum_sq = [](const double* a, const double* b, Index m) {
    double acc2 = 0.0;
    for (Index i = 0; i < m; ++i) {
      const double x = a[i] + b[i];
      acc2 += x * x;
    }
    return acc2;
  };
  const double* y_first = we.data() + n;
  const double* y_last = y_first + pz;
  const double* r_rows = y_last + pz;
  for (long k = 0;; ++k) {
    product(W, we);
    const double eP = we.head(n).norm();
    const double tail =
        c_max + curv_c + (kY + curv0 * kR) * (eP + acc) + eval_tol * (c_max + kY * eP);
    if (tail <= target()) {
      out.periods = k;
      break;
    }
    if (k >= kMaxPeriods)
      throw NumericalError(fmt::format(
          "step_peak_sampled: more than {:.0e} periods needed to bound the response (t = {:.6g} "
          "s, remaining envelope {:.3g} of the best value {:.6g})",
          double(kMaxPeriods), k * T, tail / L, L));
    const double rounding = eval_tol * (c_max + kY * eP);
    const double r_norm = std::sqrt(sum_sq(cr.data(), r_rows, nr));
    const double v2_first = sum_sq(c.data(), y_first, pz);
    const double v2_last = sum_sq(c.data() + N0 * pz, y_last, pz);
    const double ends = std::sqrt(std::max(v2_first, v2_last));
    // r_norm with its own rounding: cr is rounding noise once the loop is at rest, so a
    // relative margin alone would not cover it.
    const double r_bound = r_norm * (1.0 + 1e-6) + eval_tol * (cr_norm + kR * eP);
    const bool settled =
        settle_from_ends &&
        ends + (curv_period + curv0) * r_bound + (kY + curv0 * kR) * acc + 3.0 * rounding <= L;
    if (!settled) {
      // z at the period's points: c + Y e. tau_N is the left limit at (k+1)T: approached, not
      // attained, when u changes there, and still a lower bound of the sup (z is continuous
      // inside the period). The largest point is noted: noting each in turn keeps the largest
      // too (up to the rounding of the norms, which eval_tol covers).
      product(W_mid, y_mid);
      int i_max = 0;
      double v2_max = v2_first;
      for (int i = 1; i <= N0; ++i) {
        const double v2 =
            i == N0 ? v2_last : sum_sq(c.data() + i * pz, y_mid.data() + (i - 1) * pz, pz);
        if (v2 > v2_max) v2_max = v2, i_max = i;
      }
      const double v_max = std::sqrt(v2_max);
      note(v_max, static_cast<double>(k) * T + T * i_max / N0);
      const double bound = v_max + curv0 * r_norm + (kY + curv0 * kR) * acc + rounding;
      if (bound > target()) {
        if (static_cast<long>(pending.size()) < kMaxPending)
          pending.push_back({k, e, acc, bound});
        else
          unresolved = std::max(unresolved, bound);
      }
    }
    acc = mt.rho * acc + (gain_bound ? err_gain * eP : step_error(absA, e, mt, abs_e, ae));
    e = we.tail(n);
  }

  // Periods whose bound is above the best value: re-evaluated from p[k] with N doubled, each
  // sub-interval's curvature bounded from its own start (x' = e^{A s} x'(tau_j)). The response
  // from the march's e differs from the true one by the propagated error of e, at most
  // (kY + curv0 kR) acc over the whole period (the march's own bound for it); the refinement's
  // own rounding (q0, the N products by E, E's expm error taken as (nq + 10) eps ||E||_F) is
  // carried to z by e^{M tau} (m_grow) and enters the values and the curvature terms. A refined
  // bound above the march's is discarded: both hold.
  std::map<int, MatrixXd> E_h;
  const double rq_norm = norm2(Rq * d_q.asDiagonal()), zd_norm = norm2(Zq * d_q.asDiagonal());
  const double gamma = static_cast<double>(2 * nq + 12) * kEps;
  const MatrixXd abs_hc = hp.C.cwiseAbs();
  for (const Pending& pd : pending) {
    if (pd.bound <= target()) continue;
    const VectorXd q0 = p_inf + hp.C * pd.e;
    const double q0_round =
        (d_inv.asDiagonal() * (p_inf.cwiseAbs() + abs_hc * pd.e.cwiseAbs())).norm();
    const double carried = (kY + curv0 * kR) * pd.acc;
    double bound = pd.bound;
    for (int N = 2 * N0; N <= kMaxPoints && bound > target(); N *= 2) {
      const double h = T / N;
      auto it = E_h.find(N);
      if (it == E_h.end()) it = E_h.emplace(N, held_exp(h)).first;
      const MatrixXd& E = it->second;
      const double e_fro = (d_inv.asDiagonal() * E.cwiseAbs() * d_q.asDiagonal()).norm();
      const double local = h * h / 8.0 * g_curv * std::min(std::exp(a_grow * h), g_A);
      VectorXd q = q0;
      double prev = (Zq * q).norm(), worst = 0.0, top = prev;
      double q_sum = 0.0, q_max = q.cwiseProduct(d_inv).norm();
      note(prev, static_cast<double>(pd.k) * T);
      for (int j = 0; j < N; ++j) {
        const double curv = local * (Rq * q).norm();
        q = E * q;
        const double qd = q.cwiseProduct(d_inv).norm();
        q_sum += qd;
        q_max = std::max(q_max, qd);
        const double val = (Zq * q).norm();
        note(val, static_cast<double>(pd.k) * T + h * (j + 1));
        worst = std::max(worst, std::max(prev, val) + curv);
        top = std::max(top, val);
        prev = val;
      }
      // In q_D: the rounding of q0 and of each product, |fl(E q) - E q| <= gamma |E| |q|
      // componentwise (and so gamma |E_D| |q_D| in q_D), carried by e^{M_D tau}.
      const double dq = m_grow * gamma * (q0_round + e_fro * q_sum) * (1.0 + 1e-10);
      const double err = (zd_norm + local * rq_norm) * dq + gamma * zd_norm * q_max + carried;
      bound = std::min(bound, worst + err);
      // Finer points shrink only the curvature term; once the rounding bound dominates it,
      // doubling again cannot close the gap.
      if (worst - top <= err) break;
    }
    if (bound > target()) unresolved = std::max(unresolved, bound);
  }
  out.peak = L;
  out.time = best_t;
  out.upper = std::max({target(), unresolved, out.peak});
  return out;
}

PeakToPeak peak_to_peak_sampled(const SampledLoop& loop, const std::vector<int>& inputs,
                                const std::vector<int>& outputs, double rel_tol) {
  check_rel_tol(rel_tol, "peak_to_peak_sampled");
  require_stable(loop, "peak_to_peak_sampled");
  const StateSpace s = balanced(select_channels(loop.H, inputs, outputs));
  const Index n = s.n_states(), m = s.n_inputs(), p = s.n_outputs();
  PeakToPeak out;
  if (m == 0 || p == 0) return out;
  MatrixXd lo = s.D.cwiseAbs();  // |D_ij| + sum_k |h_ij[k]| so far
  VectorXd err = VectorXd::Zero(p), tail = VectorXd::Zero(p);
  if (n > 0) {
    // The metric whose tail bound kap sum_j ||x_j||_P / (1 - rho) starts smallest.
    const DiscreteMetric mt =
        pick_metric(make_metrics(s.A, "peak_to_peak_sampled"), [&](const DiscreteMetric& mm) {
          double k = 0.0, x0 = 0.0;
          for (Index r = 0; r < p; ++r) k = std::max(k, mm.kappa(s.C.row(r)));
          for (Index j = 0; j < m; ++j) x0 += (mm.Lt * s.B.col(j)).norm();
          return k * x0 / mm.one_minus_rho;
        });
    VectorXd kap(p);
    for (Index i = 0; i < p; ++i) kap(i) = mt.kappa(s.C.row(i));
    const MatrixXd absA = s.A.cwiseAbs();
    MatrixXd X = s.B, Xn(n, m), LX(n, m), CX(p, m);  // h[k] = C A^{k-1} B
    VectorXd acc = VectorXd::Zero(m), colP(m), row_sums(p), buf(n), buf2(n);
    for (long k = 1;; ++k) {
      LX.noalias() = mt.Lt * X;  // the P-norms of the columns
      double state_P = 0.0;
      for (Index j = 0; j < m; ++j) {
        const double c = LX.col(j).norm();
        state_P += c;
        colP(j) = c + acc(j);
      }
      row_sums = lo.rowwise().sum();
      const double best = row_sums.maxCoeff();
      // The march ends once the state's own share of the tail is negligible. The propagation
      // error's share decays only at the metric's guaranteed rate rho, which on a badly
      // conditioned metric is far slower than the response: marching on for it would add its
      // kap acc to err at every period (more than the tail's kap acc / (1 - rho) it replaces)
      // until the period cap.
      const double tail_state = kap.maxCoeff() * (state_P / mt.one_minus_rho);
      if (state_P == 0.0 || (best > 0.0 && tail_state <= 0.25 * rel_tol * best)) {
        tail = kap * (colP.sum() / mt.one_minus_rho);  // the state's and the rounding's share
        break;
      }
      if (k > kMaxPeriods)
        throw NumericalError(fmt::format(
            "peak_to_peak_sampled: more than {:.0e} samples needed to bound the pulse response "
            "(remaining tail bound {:.3g} of the value so far {:.6g})",
            double(kMaxPeriods), tail_state / best, best));
      CX.noalias() = s.C * X;
      lo += CX.cwiseAbs();
      err += kap * acc.sum();
      Xn.noalias() = s.A * X;
      for (Index j = 0; j < m; ++j)
        acc(j) = mt.rho * acc(j) + step_error(absA, X.col(j), mt, buf, buf2);
      X.swap(Xn);
    }
  }
  const VectorXd rows_lo = lo.rowwise().sum();
  out.norm = rows_lo.maxCoeff(&out.output);
  // Rounding of each |C_i x| evaluation (a few ulps of the row) on top of the march's error.
  const VectorXd rows_up =
      rows_lo * (1.0 + 8.0 * kEps * static_cast<double>(n + m + 2)) + err + tail;
  out.upper = std::max(rows_up.maxCoeff(), out.norm);
  return out;
}

}  // namespace ccs
