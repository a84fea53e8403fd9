// The time- and frequency-domain measures of Table I. The H-infinity norm lives in
// hinf_norm.cpp; this file holds H2, the step peak and the peak-to-peak norm, whose
// certified bounds share one piece of machinery: the Lyapunov metric of the stable A and an
// adaptive time march with exact dyadic steps (see measures.h).
#include "specs/measures.h"

#include <fmt/format.h>

#include <Eigen/Dense>
#include <algorithm>
#include <cmath>
#include <cstddef>
#include <limits>
#include <map>
#include <memory>
#include <optional>
#include <queue>
#include <unsupported/Eigen/MatrixFunctions>
#include <vector>

#include "plant_models/errors.h"
#include "plant_models/lyapunov.h"
#include "plant_models/stability.h"
#include "specs/detail/accurate_exp.h"
#include "specs/detail/double_double.h"
#include "specs/detail/lyapunov_refine.h"

namespace ccs {

namespace {

using Eigen::Index;
using Eigen::MatrixXd;
using Eigen::VectorXd;

constexpr double kEps = std::numeric_limits<double>::epsilon();
constexpr double kInf = std::numeric_limits<double>::infinity();
// Slack of the forward march relative to the a-priori size of the response; intervals above
// the best value are then halved down to rel_tol.
constexpr double kCoarse = 1e-3;
constexpr long kMaxSamples = 5'000'000;
constexpr int kMaxHalvings = 24;
constexpr int kMinStep = -60, kMaxStep = 60;  // dyadic range of steps around 1/rho(A)

// A validated, stable, balanced realization.
struct System {
  MatrixXd A, B, C, D;
  Index n = 0, m = 0, p = 0;
  Eigen::VectorXcd poles;
};

System prepare(const StateSpace& H, const char* fn) {
  H.validate(fn);
  const Stability st = continuous_stability(H.A);
  if (!st.stable())
    throw InputError(
        fmt::format("{}: the map is not stable ({}); the measure is only defined for a stable map",
                    fn, st.message));
  const StateSpace b = balanced(H);
  return System{b.A, b.B, b.C, b.D, b.n_states(), b.n_inputs(), b.n_outputs(), st.poles};
}

double sym_lambda_max(const MatrixXd& S) {
  const Eigen::SelfAdjointEigenSolver<MatrixXd> es(S, Eigen::EigenvaluesOnly);
  if (es.info() != Eigen::Success)
    throw NumericalError("measures: symmetric eigenvalue solver did not converge");
  return es.eigenvalues()(es.eigenvalues().size() - 1);
}

// The Lyapunov metric ||z||_P = sqrt(z'Pz), A'P + PA = -Q (make_metric). Along any trajectory of
// z_dot = A z, V = z'Pz is non-increasing (checked: A'P + PA < 0 beyond its rounding), and
// dV/dt <= -decay V.
struct Metric {
  MatrixXd P;
  MatrixXd Lt;  // P = Lt' Lt (Lt upper triangular)
  Eigen::LLT<MatrixXd> llt;
  double decay = 0.0;      // 1/s
  double cond_sqrt = 1.0;  // sqrt(lambda_max(P) / lambda_min(P))
  [[nodiscard]] double norm(const VectorXd& z) const { return (Lt * z).norm(); }
  // sup ||C z||_2 over z'Pz <= 1 = ||L^-1 C'||_2, rounded up.
  [[nodiscard]] double kappa(const MatrixXd& C) const {
    if (C.size() == 0) return 0.0;
    const MatrixXd W = llt.matrixL().solve(C.transpose());
    return std::sqrt(sym_lambda_max(W.transpose() * W)) * (1.0 + 1e-10);
  }
  // sup ||M e||_P / ||e||_P = ||Lt M Lt^-1||_2, rounded up.
  [[nodiscard]] double induced(const MatrixXd& M) const {
    const MatrixXd W =
        llt.matrixU().transpose().solve((Lt * M).transpose()).transpose();  // Lt M Lt^-1
    return std::sqrt(sym_lambda_max(W.transpose() * W)) * (1.0 + 1e-10);
  }
};

// The metric of A'P + PA = -Q for a diagonal Q > 0, checked; nullopt if the check fails.
// The metric of a candidate P, if it passes the check that A'P + PA < 0 beyond its rounding.
std::optional<Metric> metric_checked(const System& s, const MatrixXd& P) {
  const Index n = s.n;
  Metric mt;
  mt.P = (0.5 * (P + P.transpose())).eval();
  MatrixXd N = s.A.transpose() * mt.P;
  N = (N + N.transpose()).eval();
  const MatrixXd aAP = s.A.cwiseAbs().transpose() * mt.P.cwiseAbs();
  const double err = 4.0 * kEps * static_cast<double>(n + 4) * (aAP + aAP.transpose()).norm() +
                     8.0 * kEps * static_cast<double>(n) * N.norm();
  const double nmax = sym_lambda_max(N);
  if (!(nmax + err < 0.0)) return std::nullopt;
  mt.llt.compute(mt.P);
  if (mt.llt.info() != Eigen::Success) return std::nullopt;
  mt.Lt = mt.llt.matrixU();
  const Eigen::SelfAdjointEigenSolver<MatrixXd> ep(mt.P, Eigen::EigenvaluesOnly);
  const double pmin = ep.eigenvalues()(0), pmax = ep.eigenvalues()(n - 1);
  if (!(pmin > 0.0)) return std::nullopt;
  mt.decay = -(nmax + err) / pmax;
  mt.cond_sqrt = std::sqrt(pmax / pmin);
  return mt;
}

std::optional<Metric> metric_for(const System& s, const VectorXd& q) {
  return metric_checked(s, solve_lyapunov(s.A.transpose(), MatrixXd(q.asDiagonal())).X);
}

// P = Re(W^H W), W = V^-1 for A's eigenvectors V (unit columns): ||z||_P is the Euclidean norm
// of z's modal coordinates, so A'P + PA = Re(W^H 2 Re(Lambda) W) < 0 and cond(P) <= cond(V)^2
// whatever the modes' rates. (The decay rate the check proves, -lambda_max(A'P + PA) /
// lambda_max(P), is below the slowest mode's by up to cond(P): conservative.) Empty if V is too
// ill-conditioned (rcond < 1e-8, a nearly defective A) to be worth the check.
std::optional<Metric> modal_metric(const System& s) {
  const Eigen::EigenSolver<MatrixXd> es(s.A);
  if (es.info() != Eigen::Success) return std::nullopt;
  const Eigen::PartialPivLU<Eigen::MatrixXcd> lu(es.eigenvectors());
  if (!(lu.rcond() > 1e-8)) return std::nullopt;
  const Eigen::MatrixXcd W = lu.inverse();
  MatrixXd P = (W.adjoint() * W).real();
  const double scale = P.cwiseAbs().maxCoeff();
  if (!(scale > 0.0) || !std::isfinite(scale)) return std::nullopt;
  return metric_checked(s, P / scale);
}

// The Lyapunov metric: A'P + PA = -I, or where that P is badly conditioned (a stiff loop: fast
// modes' P entries are 1/(2 rate), the slow ones' 1/(2 decay)), A'P + PA = -Q with Q = diag(P)^-1
// from the first solution, which brings P's diagonal near one: every error bound here maps a
// state error into the metric through sqrt(cond P), and the tail and curvature bounds through
// kappa, so on a loop with modes 1e6 times apart the first metric made the upper bound
// thousands of times the peak (tests/specs/test_step_peak_certified.cpp). Where the modes are
// coupled (A = V D V^-1 with fast and slow D) neither Q helps (sqrt(cond P) 4e3..1e7 on the
// coupled test loops, which then needed more than 5e6 samples or gave bounds 67 % high); the
// modal metric (modal_metric) is then tried too (sqrt(cond P) <= cond(V): 8..8e3 there). Any
// P > 0 that passes the check is a valid metric; the best conditioned one is taken.
Metric make_metric(const System& s, const char* fn) {
  std::optional<Metric> mt = metric_for(s, VectorXd::Ones(s.n));
  if (!mt)
    throw NumericalError(fmt::format(
        "{}: the Lyapunov metric failed its check (A'P + PA is not proven negative definite); "
        "the loop is too ill-conditioned to bound its time response",
        fn));
  if (mt->cond_sqrt > 1e2) {
    const VectorXd q = mt->P.diagonal().cwiseInverse();
    if (q.allFinite() && (q.array() > 0.0).all()) {
      std::optional<Metric> scaled = metric_for(s, q / q.maxCoeff());
      if (scaled && scaled->cond_sqrt < mt->cond_sqrt) mt = std::move(scaled);
    }
  }
  if (mt->cond_sqrt > 1e2) {
    std::optional<Metric> modal = modal_metric(s);
    if (modal && modal->cond_sqrt < mt->cond_sqrt) mt = std::move(modal);
  }
  return std::move(*mt);
}

}  // namespace

namespace specs_detail {

namespace {

void dd_renormalize(DD& X) {
  for (Index i = 0; i < X.hi.size(); ++i) specs_detail::two_sum(X.hi(i), X.lo(i), X.hi(i), X.lo(i));
}

// X^2, to about (n eps)^2 of |X|^2: hi hi by Dot2 (specs_detail::dd_gemm), the cross terms in
// double (they are eps of it).
DD dd_square(const DD& X) {
  const Index n = X.hi.rows();
  DD Y(n, n);
  specs_detail::dd_gemm(Y.hi, Y.lo, X.hi, X.hi, 1.0);
  Y.lo.noalias() += X.hi * X.lo;
  Y.lo.noalias() += X.lo * X.hi;
  dd_renormalize(Y);
  return Y;
}

// e^M for ||M||_1 <= 1/8 by its Taylor series in double-double, summed until a term is below
// 1e-36 of the sum (at most 20 terms: (1/8)^21 / 21! < 2e-38). M = M + M_lo if M_lo is given
// (M_lo's products with the terms' high parts in double: they are eps of the rest).
DD dd_exp_taylor(const MatrixXd& M, const MatrixXd* M_lo = nullptr) {
  const Index n = M.rows();
  DD sum(MatrixXd::Identity(n, n));
  DD term = sum;
  for (int k = 1; k <= 20; ++k) {
    DD next(n, n);
    specs_detail::dd_gemm(next.hi, next.lo, term.hi, M, 1.0);
    next.lo.noalias() += term.lo * M;
    if (M_lo != nullptr) next.lo.noalias() += term.hi * *M_lo;
    const double dk = k;
    for (Index i = 0; i < next.hi.size(); ++i) {  // next / k: the remainder of hi / k is exact
      const double q = next.hi(i) / dk;
      const double r = std::fma(-q, dk, next.hi(i));
      specs_detail::two_sum(q, (r + next.lo(i)) / dk, next.hi(i), next.lo(i));
    }
    for (Index i = 0; i < sum.hi.size(); ++i) {
      double s_hi = 0.0, s_err = 0.0;
      specs_detail::two_sum(sum.hi(i), next.hi(i), s_hi, s_err);
      specs_detail::two_sum(s_hi, sum.lo(i) + (s_err + next.lo(i)), sum.hi(i), sum.lo(i));
    }
    term = std::move(next);
    if (term.hi.cwiseAbs().maxCoeff() <= 1e-36 * sum.hi.cwiseAbs().maxCoeff()) break;
  }
  return sum;
}

}  // namespace

// See specs/detail/accurate_exp.h.
DD accurate_exp(const MatrixXd& M) { return accurate_exp(M, 1.0); }

// See specs/detail/accurate_exp.h.
DD accurate_exp(const MatrixXd& A, double t) {
  const double a1 = A.size() == 0 ? 0.0 : A.cwiseAbs().colwise().sum().maxCoeff();
  const double l1 = a1 * std::abs(t);
  if (!A.allFinite() || !std::isfinite(t) || !(l1 <= 1e300))
    throw NumericalError("measures: the matrix exponential overflowed");
  // At ||A t||_1 <= 1/8 the rounding of A t moves e^{At} by ~eps/8 of its unit-sized entries.
  if (l1 <= 0.125) return DD(MatrixXd((A * t).exp()));
  const int squarings = static_cast<int>(std::ceil(std::log2(8.0 * l1)));
  const double ts = std::ldexp(t, -squarings);  // exact
  const Index n = A.rows();
  MatrixXd M_hi = A * ts, M_lo(n, n);  // A ts = M_hi + M_lo exactly (fma's remainder)
  for (Index i = 0; i < M_hi.size(); ++i) M_lo(i) = std::fma(A(i), ts, -M_hi(i));
  // With t a power of two (accurate_exp(M): t = 1) A ts is exact: no low part to carry.
  const bool exact = (M_lo.array() == 0.0).all();
  DD X = dd_exp_taylor(M_hi, exact ? nullptr : &M_lo);
  for (int i = 0; i < squarings; ++i) X = dd_square(X);
  return X;
}

}  // namespace specs_detail

namespace {

using specs_detail::accurate_exp;
using specs_detail::DD;
using specs_detail::dd_exp_taylor;
using specs_detail::dd_gemm;
using specs_detail::dd_square;

// Transition matrices e^{A h0 2^j}, computed on first use to about eps of their entries: at or
// below the level jb where ||A h||_1 <= 1/8 by Eigen's approximant (no squaring), above it by
// squaring e^{A h(jb)} in double-double level by level (accurate_exp's reasoning: the march's
// long steps on a stiff loop would otherwise carry 2^s eps of error where its bound counts a few
// ulps).
// First-order bound on one propagation step z -> fl(E z) in the P metric, per unit of ||z||_P,
// for E ~ e^{A h}: the product's rounding (n ulps of |E||z|) and E's own error (its rounding to
// double, and Eigen's approximant at the short steps: a few ulps of ||E||, one more per
// squaring), mapped into the metric through its condition.
double step_error_gain(const MatrixXd& A, double h, const MatrixXd& E, double cond_sqrt) {
  const double sq = std::max(0.0, std::log2(std::max(1.0, (A * h).norm())));
  return kEps * (static_cast<double>(A.rows()) + 10.0 + sq) * E.norm() * cond_sqrt;
}

class DyadicSteps {
 public:
  DyadicSteps(const MatrixXd& A, double h0, const Metric& mt) : A_(A), h0_(h0), mt_(mt) {
    const double l1 = A.cwiseAbs().colwise().sum().maxCoeff();
    jb_ = kMinStep;
    while (jb_ < kMaxStep && l1 * h(jb_ + 1) <= 0.125) ++jb_;
  }
  [[nodiscard]] double h(int j) const { return std::ldexp(h0_, j); }
  const MatrixXd& phi(int j) {
    auto it = phi_.find(j);
    if (it != phi_.end()) return it->second;
    MatrixXd E;
    if (j <= jb_) {
      E = (A_ * h(j)).exp();
    } else {
      if (chain_.empty()) chain_.push_back(dd_exp_taylor(A_ * h(jb_)));
      while (static_cast<int>(chain_.size()) <= j - jb_) chain_.push_back(dd_square(chain_.back()));
      E = chain_[static_cast<std::size_t>(j - jb_)].hi;
    }
    if (!E.allFinite()) throw NumericalError("measures: the matrix exponential overflowed");
    err_[j] = step_error_gain(A_, h(j), E, mt_.cond_sqrt);
    return phi_.emplace(j, std::move(E)).first->second;
  }
  // Bound on the P-norm error added by one step from a state of P-norm zP.
  [[nodiscard]] double step_error(int j, double zP) const { return err_.at(j) * zP; }
  // Upper bound on ||e^{A h(j)}||_P (induced): the computed Phi's, plus its error bound.
  double contraction(int j) {
    const MatrixXd& E = phi(j);  // fills err_[j]: sequenced before it is read
    return mt_.induced(E) + err_.at(j);
  }

 private:
  const MatrixXd& A_;
  double h0_;
  const Metric& mt_;
  int jb_ = kMinStep;
  std::vector<DD> chain_;  // e^{A h(jb_ + k)}, k = 0, 1, ...
  std::map<int, MatrixXd> phi_;
  std::map<int, double> err_;
};

int dyadic_floor(double h, double h0) {
  if (!(h > 0.0)) return kMinStep;
  if (std::isinf(h)) return kMaxStep;
  const double l = std::floor(std::log2(h / h0));
  return static_cast<int>(std::clamp(l, double(kMinStep), double(kMaxStep)));
}

double spectral_radius(const System& s) { return s.poles.cwiseAbs().maxCoeff(); }

// The marches' base step: the power of two at or below 1 / rho(A), so that every step's A h is
// A scaled exactly. On a stiff loop whose modes are coupled a rounded A h moves e^{Ah}'s slow
// response by ~eps ||A h||: on the coupled test loops the step peak's march then bounded 3 of
// 24 below the quad-precision peak. (Peak-to-peak's march takes the same steps.)
double dyadic_base(const System& s) {
  return std::ldexp(1.0, std::ilogb(1.0 / spectral_radius(s)));
}

void check_rel_tol(double rel_tol, const char* fn) {
  if (!(rel_tol >= 1e-14 && rel_tol <= 1e-2))
    throw InputError(fmt::format("{}: rel_tol must be in [1e-14, 1e-2]; found {}", fn, rel_tol));
}

}  // namespace

namespace specs_detail {

GramianTrace gramian_trace(const MatrixXd& A, const MatrixXd& B, const MatrixXd& C,
                           const MatrixXd& W, const MatrixXd& W_dual, bool discrete) {
  const Index n = A.rows();
  MatrixXd hi = MatrixXd::Zero(n, n), lo = MatrixXd::Zero(n, n);
  dd_gemm(hi, lo, B, MatrixXd(B.transpose()), 1.0);  // B B', exactly enough
  const MatrixXd At = A.transpose();
  if (discrete) {
    // A W A' - W + B B': A W in double-double, then both parts times A' (the low part's
    // product is 1e-16 of the high one's, so plain double suffices for it).
    MatrixXd aw_hi = MatrixXd::Zero(n, n), aw_lo = MatrixXd::Zero(n, n);
    dd_gemm(aw_hi, aw_lo, A, W, 1.0);
    dd_gemm(hi, lo, aw_hi, At, 1.0);
    lo.noalias() += aw_lo * At;
    for (Index j = 0; j < n; ++j)  // - W, each element by TwoSum, then renormalized
      for (Index i = 0; i < n; ++i) {
        double t = 0.0, t_err = 0.0;
        two_sum(hi(i, j), -W(i, j), t, t_err);
        two_sum(t, lo(i, j) + t_err, hi(i, j), lo(i, j));
      }
  } else {
    dd_gemm(hi, lo, A, W, 1.0);
    dd_gemm(hi, lo, W, At, 1.0);
  }
  GramianTrace out;
  out.residual = hi + lo;
  out.residual = 0.5 * (out.residual + out.residual.transpose()).eval();
  out.correction = W_dual.cwiseProduct(out.residual.transpose()).sum();  // trace(W_dual R)
  // trace(C W C') = sum_ik (C W)_ik C_ik: C W in double-double, the sum by Dot2.
  const Index p = C.rows();
  MatrixXd cw_hi = MatrixXd::Zero(p, n), cw_lo = MatrixXd::Zero(p, n);
  dd_gemm(cw_hi, cw_lo, C, W, 1.0);
  double s = 0.0, e = 0.0;
  for (Index k = 0; k < n; ++k)
    for (Index i = 0; i < p; ++i) {
      const double prod = cw_hi(i, k) * C(i, k);
      const double prod_err = std::fma(cw_hi(i, k), C(i, k), -prod);
      double t = 0.0, t_err = 0.0;
      two_sum(s, prod, t, t_err);
      s = t;
      e += t_err + prod_err + cw_lo(i, k) * C(i, k);
    }
  out.value = s + (e + out.correction);
  return out;
}

std::pair<double, double> refined_gramian_traces(const MatrixXd& A, const MatrixXd& B,
                                                 const MatrixXd& C, MatrixXd& Wc, MatrixXd& Wo,
                                                 bool discrete) {
  const MatrixXd At = A.transpose(), Bt = B.transpose(), Ct = C.transpose();
  const auto solve = [&](const MatrixXd& M, const MatrixXd& Q) {
    return discrete ? solve_discrete_lyapunov(M, Q).X : solve_lyapunov(M, Q).X;
  };
  const auto relative = [](const GramianTrace& g) {
    return std::abs(g.correction) / std::max(std::abs(g.value), 1e-300);
  };
  // The error left after the first-order correction is a fraction (the dual Gramian's relative
  // error where the residual lies) of the correction itself: once both corrections are below
  // 1e-12 of their traces, so is the error. Most loops need one refinement to get there; an
  // extremely non-normal one shrinks its corrections only tenfold per refinement (a review:
  // 0.055, 3.7e-3, 2.4e-4, ...), so refinement goes on while they shrink. Where they stall
  // above 1e-10 (a tenth of the verdicts' 1e-9), the value is refused, not returned.
  double last = std::numeric_limits<double>::infinity();
  for (int refinements = 0;; ++refinements) {
    const GramianTrace gc = gramian_trace(A, B, C, Wc, Wo, discrete);
    const GramianTrace go = gramian_trace(At, Ct, Bt, Wo, Wc, discrete);
    const double worst = std::max(relative(gc), relative(go));
    if (worst <= 1e-12) return {gc.value, go.value};
    if (!(worst < 0.5 * last) || refinements == 30) {
      if (worst <= 1e-10) return {gc.value, go.value};
      throw NumericalError(fmt::format(
          "H2: the Gramians' refinement stalls with a first-order correction of {:.3g} of the "
          "trace after {} refinements (an extremely non-normal or ill-conditioned loop): the "
          "value cannot be given to 1e-10",
          worst, refinements));
    }
    last = worst;
    Wc += solve(A, gc.residual);
    Wo += solve(At, go.residual);
  }
}

}  // namespace specs_detail

double h2_norm(const StateSpace& H) {
  const System s = prepare(H, "h2_norm");
  if (s.D.size() > 0 && s.D.cwiseAbs().maxCoeff() != 0.0) {
    throw InputError(fmt::format(
        "h2_norm: the H2 norm is infinite because D != 0 (max |D_ij| = {:.3e}); an H2 spec "
        "needs a strictly proper map",
        s.D.cwiseAbs().maxCoeff()));
  }
  if (s.n == 0 || s.m == 0 || s.p == 0) return 0.0;
  // Controllability and observability Gramians give the same trace; both are computed, as
  // an independent check of the Lyapunov solutions.
  MatrixXd Wc = solve_lyapunov(s.A, s.B * s.B.transpose()).X;
  MatrixXd Wo = solve_lyapunov(s.A.transpose(), s.C.transpose() * s.C).X;
  const auto [tc, to] = specs_detail::refined_gramian_traces(s.A, s.B, s.C, Wc, Wo, false);
  if (!(std::abs(tc - to) <= 1e-8 * std::max(std::abs(tc), std::abs(to)) + 1e-300)) {
    throw NumericalError(fmt::format(
        "h2_norm: controllability and observability Gramians disagree (trace {:.12e} vs "
        "{:.12e}): the Lyapunov equations are ill-conditioned",
        tc, to));
  }
  return std::sqrt(std::max(0.5 * (tc + to), 0.0));
}

namespace {

// x_hi + x_lo = A^-1 (b_hi + b_lo): LU's solution (lu: A's factorization) and two steps of
// iterative refinement with the residual in double-double (dd_gemm), to ~(cond(A) eps)^2.
void refined_solve(const Eigen::PartialPivLU<MatrixXd>& lu, const MatrixXd& A, const MatrixXd& b_hi,
                   const MatrixXd& b_lo, MatrixXd& x_hi, MatrixXd& x_lo) {
  const Index n = A.rows();
  x_hi = lu.solve(b_hi);
  x_lo = MatrixXd::Zero(n, 1);
  MatrixXd r_hi(n, 1), r_lo(n, 1);
  for (int step = 0; step < 2; ++step) {
    r_hi = b_hi;
    r_lo = b_lo;
    dd_gemm(r_hi, r_lo, A, x_hi, -1.0);
    dd_gemm(r_hi, r_lo, A, x_lo, -1.0);
    const VectorXd dx = lu.solve(r_hi + r_lo);
    for (Index i = 0; i < n; ++i) {
      double sum = 0.0, err = 0.0;
      specs_detail::two_sum(x_hi(i), dx(i), sum, err);
      specs_detail::two_sum(sum, x_lo(i) + err, x_hi(i), x_lo(i));
    }
  }
}

// The step's steady state z0 = A^-1 B u (A Hurwitz, so invertible) and y_inf = D u - C z0, both
// in double-double. LU alone leaves z0 off by ~cond(A) eps, and that error shifts y(t) by C dz
// at every t: on a stiff coupled loop (cond(A) ~ 1e9) the attained value came out above the
// true sup and the march started from another state. Two steps of iterative refinement with
// the residual B u - A z0 in double-double (dd_gemm) bring z0 to ~(cond(A) eps)^2 relative
// (Higham, Accuracy and Stability, sec. 12.1), well below an ulp for cond(A) < 1e12.
struct SteadyState {
  VectorXd z_hi, z_lo, y_hi, y_lo;
};

SteadyState steady_state(const System& s, const VectorXd& u) {
  const Eigen::PartialPivLU<MatrixXd> lu(s.A);
  const MatrixXd um = u;
  MatrixXd bu_hi = MatrixXd::Zero(s.n, 1), bu_lo = MatrixXd::Zero(s.n, 1);
  dd_gemm(bu_hi, bu_lo, s.B, um, 1.0);
  MatrixXd z_hi, z_lo;
  refined_solve(lu, s.A, bu_hi, bu_lo, z_hi, z_lo);
  MatrixXd y_hi = MatrixXd::Zero(s.p, 1), y_lo = MatrixXd::Zero(s.p, 1);
  dd_gemm(y_hi, y_lo, s.D, um, 1.0);
  dd_gemm(y_hi, y_lo, s.C, z_hi, -1.0);
  dd_gemm(y_hi, y_lo, s.C, z_lo, -1.0);
  return {z_hi, z_lo, y_hi, y_lo};
}

}  // namespace

StepPeak step_peak(const StateSpace& H, const VectorXd& input_scale, double rel_tol,
                   bool polish_peak) {
  check_rel_tol(rel_tol, "step_peak");
  const System s = prepare(H, "step_peak");
  const VectorXd u = input_scale.size() == 0 ? VectorXd::Ones(s.m) : input_scale;
  if (u.size() != s.m)
    throw InputError(
        fmt::format("step_peak: input_scale has {} entries but H has {} inputs", u.size(), s.m));
  if (!u.allFinite()) throw InputError("step_peak: input_scale holds NaN or inf");
  StepPeak out;
  const VectorXd Du = s.D * u;
  if (s.n == 0 || s.p == 0) {
    out.peak = out.upper = out.final_value = Du.norm();
    return out;
  }
  // y(t) = y_inf + C z(t), z(t) = e^{At} z0, z0 = A^-1 B u.
  const SteadyState ss = steady_state(s, u);
  const VectorXd& z0 = ss.z_hi;
  const VectorXd& yinf = ss.y_hi;
  out.final_value = (ss.y_hi + ss.y_lo).norm();
  const Metric mt = make_metric(s, "step_peak");
  const double kC = mt.kappa(s.C);
  const MatrixXd A2 = s.A * s.A;
  const double kA2 = mt.induced(A2);
  // A second, tighter bound on sup ||y''|| over an interval of width h starting from z (within
  // acc in the P metric): y''(t + tau) = C A^2 z + int_0^tau C A^3 e^{A sigma} z, so
  //   sup ||y''|| <= ||C A^2 z|| + kappa(C A^2) acc + h kC (||A^3 z||_P + ||A^3||_P acc),
  // with ||e^{A sigma} w||_P <= ||w||_P. Its leading term is the true curvature, where
  // kC ||A^2 z||_P can overestimate it by the metric's conditioning (1e6 on Table II loops), and
  // the refinement near the peak then needs ~sqrt(1e6) intervals per level instead of a few.
  // The products' rounding is bounded to first order (3 n ulps of |C| |A| |A| |z|).
  const MatrixXd CA2 = s.C * A2, A3 = A2 * s.A;
  const MatrixXd absCA2 = s.C.cwiseAbs() * (s.A.cwiseAbs() * s.A.cwiseAbs());
  const double kCA2 = mt.kappa(CA2), kA3 = mt.induced(A3);
  const double round_ca2 = 3.0 * static_cast<double>(s.n + 2) * kEps;
  // The march's products go through these buffers: it takes thousands of steps on a lightly
  // damped loop, and a temporary vector per product was most of its cost.
  VectorXd buf_n(s.n), buf_lz(s.n), buf_p(s.p);
  auto norm_P = [&](const VectorXd& v) {  // mt.norm(v)
    buf_lz.noalias() = mt.Lt * v;
    return buf_lz.norm();
  };
  auto norm_P_of = [&](const MatrixXd& M, const VectorXd& v) {  // mt.norm(M v)
    buf_n.noalias() = M * v;
    return norm_P(buf_n);
  };
  auto output_norm = [&](const VectorXd& zz) {  // ||y_inf + C z||
    buf_p.noalias() = s.C * zz;
    buf_p += yinf;
    return buf_p.norm();
  };
  auto taylor_curvature = [&](const VectorXd& zz, double a, double h) {
    buf_p.noalias() = CA2 * zz;
    double bound = buf_p.norm();
    buf_n = zz.cwiseAbs();
    buf_p.noalias() = absCA2 * buf_n;
    bound += round_ca2 * buf_p.norm();
    return bound + kCA2 * a + h * kC * (norm_P_of(A3, zz) + kA3 * a);
  };
  auto curvature = [&](const VectorXd& zz, double a, double h) {
    const double metric_bound = kC * (norm_P_of(A2, zz) + kA2 * a);
    return std::min(metric_bound, taylor_curvature(zz, a, h));
  };
  const double z0P = norm_P(z0);
  const double scale = out.final_value + kC * z0P;  // bound (ii) at t = 0
  if (!(scale > 0.0)) return out;                   // y = 0 for all t
  const double h0 = dyadic_base(s);
  DyadicSteps steps(s.A, h0, mt);

  double L = std::max(Du.norm(), out.final_value);  // best value so far (sampled or the limit)
  double best_t = Du.norm() >= out.final_value ? 0.0 : kInf;
  double best_h = 0.0;  // width of the sampling interval that gave best_t
  auto target = [&] { return L * (1.0 + 0.5 * rel_tol); };
  auto note = [&](double v, double t, double h) {
    if (v > L) L = v, best_t = t, best_h = h;
  };

  struct Interval {
    double t;
    int j;
    VectorXd z;  // state at t
    double acc;  // propagation error bound (P metric) at t
    double ya, yb, bound;
    int depth;
    double floor;  // kC x the propagation error bound in `bound`: no halving reduces it
    double curv;   // the curvature term h^2/8 sup||y''|| in `bound`
  };
  std::vector<Interval> pending;
  VectorXd z = z0, zn(s.n);
  double t = 0.0, acc = 0.0, ny = Du.norm();
  double unresolved_tail = 0.0;  // bound (ii) where the march stopped at its error floor
  // Restarts: z(t) = e^{At} z0 taken afresh (accurate_exp, one product), whose error bound is
  // one step's from z0 instead of the sum of every step's so far. On a stiff loop the march's
  // steps stay short (its curvature bound carries ||A^2||_P times that sum) and the sum grows
  // with them: a random stress loop (poles -2.5e4 .. -0.06) took 3e6 steps to t = 52 s, where
  // the sum reached the state and the march stopped at its error floor with an upper end 15.7
  // times the peak (now 5e-11 above it, in 210 restarts and 1.2 s instead of 12 s). A restart
  // is tried where the sum's share of the next interval's bound, kC acc, is above a tenth of
  // that interval's margin to the target (an interval it would keep from settling) and has
  // grown fourfold since the last restart (at most 256 of them, each a matrix exponential), and
  // kept where its bound is below half the sum.
  double acc_restarted = 0.0;
  int restarts = 0;
  for (long k = 0;; ++k) {
    double zP = norm_P(z);
    if (kC * acc > 0.1 * (target() - ny) && acc > 4.0 * acc_restarted && restarts < 256 &&
        t > 0.0) {
      ++restarts;
      DD Et(s.n, s.n);
      try {
        Et = accurate_exp(s.A, t);
      } catch (const NumericalError&) {
        Et.hi.setConstant(kInf);  // no restart: the march goes on as it is
      }
      if (Et.hi.allFinite()) {
        // One step of length t from z0, in the march's own model of a step.
        const double err = step_error_gain(s.A, t, Et.hi, mt.cond_sqrt) * z0P;
        if (err < 0.5 * acc) {
          buf_n.noalias() = Et.hi * z0;
          buf_n.noalias() += Et.lo * z0;
          z = buf_n;
          acc = err;
          ny = output_norm(z);
          zP = norm_P(z);
        }
      }
      acc_restarted = acc;
    }
    if (out.final_value + kC * (zP + acc) <= target()) break;  // (ii): nothing later can beat L
    // The state is below its own propagation error: marching on cannot bring (ii) closer to L
    // (the error floor, not rel_tol, decides the gap). (ii) bounds every later t here, with
    // the error: stop and report it. Marching on, the random stress specs ran to kMaxSamples
    // and threw ("remaining envelope 0" at t = 78,164 s), or left so many intervals to halve
    // that the work budget ran out and the rest kept their coarse bounds (an upper end 31 %
    // above the peak, a false "fails").
    if (zP <= acc) {
      unresolved_tail = out.final_value + kC * (zP + acc);
      break;
    }
    if (k >= kMaxSamples)
      throw NumericalError(fmt::format(
          "step_peak: more than {:.0e} samples needed to bound the response (t = {:.6g} s, "
          "remaining envelope {:.3g} of the best value {:.6g})",
          double(kMaxSamples), t, kC * zP / L, L));
    const double wP = norm_P_of(A2, z) + kA2 * acc;
    const double allowed = std::max(kCoarse * scale, target() - ny);
    const int j = dyadic_floor(wP > 0.0 ? std::sqrt(8.0 * allowed / (kC * wP)) : kInf, h0);
    const double h = steps.h(j);
    zn.noalias() = steps.phi(j) * z;
    // Errors made earlier decay with the dynamics: ||e^{A h} e||_P <= e^{-decay h / 2} ||e||_P.
    const double acc_n = acc * std::exp(-0.5 * mt.decay * h) + steps.step_error(j, zP + acc);
    const double nyn = output_norm(zn);
    note(nyn, t + h, h);
    const double curv = h * h / 8.0 * std::min(kC * wP, taylor_curvature(z, acc, h));
    const double bound = std::max(ny, nyn) + kC * acc_n + curv;  // (i)
    if (bound > target()) pending.push_back({t, j, z, acc, ny, nyn, bound, 0, kC * acc_n, curv});
    t += h;
    z = zn;
    acc = acc_n;
    ny = nyn;
  }
  // Halve every interval whose bound is above the best value, until none is (within a work
  // budget; what is left unresolved widens the reported interval).
  double unresolved = 0.0;
  long work = 0;
  while (!pending.empty()) {
    Interval iv = std::move(pending.back());
    pending.pop_back();
    if (iv.bound <= target()) continue;
    // At an endpoint within the propagation error of the target, halving cannot certify the
    // interval (a child keeps that endpoint and the error); once the curvature term is below
    // that error the bound is as tight as the march's accuracy allows: keep it as it is.
    if (std::max(iv.ya, iv.yb) + iv.floor > target() && iv.curv <= 0.125 * iv.floor) {
      unresolved = std::max(unresolved, iv.bound);
      continue;
    }
    if (iv.depth >= kMaxHalvings || iv.j - 1 < kMinStep || ++work > kMaxSamples) {
      unresolved = std::max(unresolved, iv.bound);
      continue;
    }
    const int j = iv.j - 1;
    const double h = steps.h(j);
    zn.noalias() = steps.phi(j) * iv.z;
    const VectorXd& zm = zn;
    const double acc_m = iv.acc + steps.step_error(j, norm_P(iv.z) + iv.acc);
    const double acc_b = acc_m + steps.step_error(j, norm_P(zm) + acc_m);
    const double ym = output_norm(zm);
    note(ym, iv.t + h, h);
    const double ca = curvature(iv.z, iv.acc, h), cm = curvature(zm, acc_m, h);
    const double bl = std::max(iv.ya, ym) + kC * acc_m + h * h / 8.0 * ca;
    const double br = std::max(ym, iv.yb) + kC * acc_b + h * h / 8.0 * cm;
    pending.push_back({iv.t, j, std::move(iv.z), iv.acc, iv.ya, ym, bl, iv.depth + 1, kC * acc_m,
                       h * h / 8.0 * ca});
    pending.push_back(
        {iv.t + h, j, zm, acc_m, ym, iv.yb, br, iv.depth + 1, kC * acc_b, h * h / 8.0 * cm});
  }
  out.upper = std::max({target(), unresolved, unresolved_tail});
  out.time = best_t;
  if (std::isinf(best_t)) {
    out.peak = out.final_value;
  } else {
    // The attained value, recomputed from e^{A t} directly (not from the march), at the best
    // sample and at the local maximum around it.
    // e^{At} z0 from accurate_exp: at t ~ the peak time ||A t|| is large on a stiff loop.
    // y_inf + C e^{At} z0 is summed in double-double (z0 and y_inf are double-double too):
    // before the peak y_inf and C e^{At} z0 nearly cancel on a stiff loop.
    MatrixXd w_hi(s.n, 1), w_lo(s.n, 1), y_hi(s.p, 1), y_lo(s.p, 1);
    const MatrixXd z0_hi = ss.z_hi, z0_lo = ss.z_lo;
    auto response_at = [&](double tt) {  // leaves e^{At} z0 in w_hi + w_lo, returns ||y(t)||
      const DD E = accurate_exp(s.A, tt);
      w_hi.setZero();
      w_lo.setZero();
      dd_gemm(w_hi, w_lo, E.hi, z0_hi, 1.0);
      dd_gemm(w_hi, w_lo, E.hi, z0_lo, 1.0);
      dd_gemm(w_hi, w_lo, E.lo, z0_hi, 1.0);
      y_hi = ss.y_hi;
      y_lo = ss.y_lo;
      dd_gemm(y_hi, y_lo, s.C, w_hi, 1.0);
      dd_gemm(y_hi, y_lo, s.C, w_lo, 1.0);
      return (y_hi + y_lo).norm();
    };
    out.peak = response_at(best_t);
    const VectorXd z_best = w_hi;
    if (polish_peak) {
      // The maximum is located by a golden section on the Taylor series of the response around
      // the best sample, y(best_t + tau) = y_inf + sum_k tau^k C A^k z_best / k!, where
      // ||A||_1 best_h <= 1 bounds its terms (the remainder after kTaylor terms is below
      // 1/(kTaylor+1)! = 8e-18 of ||C|| ||z_best||, the rounding of an exponential); wider
      // intervals take e^{A t} at every point. Either way the values reported, at the
      // section's last two points, are e^{A t}'s: the series only chooses where to look.
      constexpr int kTaylor = 18;
      const bool taylor = s.A.cwiseAbs().colwise().sum().maxCoeff() * best_h <= 1.0;
      MatrixXd coef(s.p, taylor ? kTaylor + 1 : 0);  // column k: C A^k z_best / k!
      if (taylor) {
        VectorXd w = z_best, w_next(s.n);
        for (int k = 0; k <= kTaylor; ++k) {
          coef.col(k).noalias() = s.C * w;
          w_next.noalias() = s.A * w;
          w = w_next / static_cast<double>(k + 1);
        }
      }
      VectorXd y_tau(s.p);
      auto exact = [&](double tt) { return response_at(tt); };
      auto located = [&](double tt) {
        if (!taylor) return exact(tt);
        const double tau = tt - best_t;
        y_tau = coef.col(kTaylor);
        for (int k = kTaylor - 1; k >= 0; --k) y_tau = y_tau * tau + coef.col(k);
        return (yinf + y_tau).norm();
      };
      double a = std::max(0.0, best_t - best_h), b = best_t + best_h;
      const double g = 0.5 * (std::sqrt(5.0) - 1.0);
      double x1 = b - g * (b - a), x2 = a + g * (b - a), f1 = located(x1), f2 = located(x2);
      for (int it = 0; it < 80 && b - a > 1e-15 * std::max(1.0, b); ++it) {
        if (f1 > f2) {
          b = x2, x2 = x1, f2 = f1, x1 = b - g * (b - a), f1 = located(x1);
        } else {
          a = x1, x1 = x2, f1 = f2, x2 = a + g * (b - a), f2 = located(x2);
        }
      }
      if (taylor) f1 = exact(x1), f2 = exact(x2);
      if (f1 > out.peak) out.peak = f1, out.time = x1;
      if (f2 > out.peak) out.peak = f2, out.time = x2;
    }
    if (out.final_value > out.peak) out.peak = out.final_value, out.time = kInf;
  }
  out.upper = std::max(out.upper, out.peak);
  return out;
}

namespace {

// ||h||_1 of one input-output pair h(t) = c e^{At} b (a minimal, balanced, stable SISO
// realization) as [lo, up]; see peak_to_peak in measures.h.
struct L1Pair {
  double lo = 0.0, up = 0.0;
};

class PairL1 {
 public:
  PairL1(const StateSpace& siso, double rel_tol)
      : A_(siso.A), b_(siso.B.col(0)), c_(siso.C.row(0)), rel_tol_(rel_tol) {
    const Index n = A_.rows();
    System s{A_, siso.B, siso.C, siso.D, n, 1, 1, eigenvalues_balanced(A_)};
    mt_ = make_metric(s, "peak_to_peak");
    // c A^-1, refined (as the step's z0): F = c A^-1 x is summed over every piece, and on a
    // stiff coupled loop c A^-1 from LU alone is off by ~cond(A) eps.
    const MatrixXd At = A_.transpose(), ct = c_.transpose();
    MatrixXd y_hi, y_lo;
    refined_solve(Eigen::PartialPivLU<MatrixXd>(At), At, ct, MatrixXd::Zero(n, 1), y_hi, y_lo);
    cAi_ = (y_hi + y_lo).transpose();
    kC_ = mt_.kappa(c_);
    kF_ = mt_.kappa(cAi_);
    A2_ = A_ * A_;
    kA2_ = mt_.induced(A2_);
    h0_ = dyadic_base(s);
    steps_ = std::make_unique<DyadicSteps>(A_, h0_, mt_);
  }

  // The forward march (pass 1): certified intervals are summed exactly, the others are kept
  // for refinement with their conservative bounds.
  void march() {
    VectorXd x = b_;
    double t = 0.0, acc = 0.0;
    double hv = c_.dot(x), Fv = cAi_.dot(x), mv = magnitude(x);
    // The tail after time T is bounded by kC (||x(T)||_P + acc) times 2 / decay, the integral
    // of e^{-decay s / 2}. The march ends once the state's own share of it is negligible; the
    // propagation error's share is no reason to march on: it decays only at the metric's
    // guaranteed rate, which on a badly conditioned metric is orders of magnitude below the
    // true one, and marching turns it into pieces' slack of the same total instead of tail.
    // (Marching on for it let the state underflow, and the step then jumped to h0 2^60 with a
    // slack of 1e40: a "certified" bound of 1e32 for a norm of 2e3.) Steps longer than 2 /
    // decay add nothing the tail bound does not already cover.
    const double tail_factor = 2.0 / mt_.decay;
    const int j_cap = dyadic_floor(tail_factor, h0_);
    bool prev_exact = false;
    for (long k = 0;; ++k) {
      const double xn_P = mt_.norm(x);
      const double xP = xn_P + acc;
      const double tail_x = kC_ * xn_P * tail_factor;
      // Once the state is below its own error bound, every further piece is uncertified at
      // the floor h kC acc, which the tail bound covers in less: it integrates at the true
      // decay (decay_integral()), the march at one piece per oscillation.
      if (tail_x <= 0.05 * rel_tol_ * res_.lo || xn_P == 0.0 || xn_P <= acc) break;
      if (k >= kMaxSamples)
        throw NumericalError(fmt::format(
            "peak_to_peak: more than {:.0e} samples needed to bound the impulse response "
            "(t = {:.6g} s, remaining tail bound {:.3g} of the value so far {:.6g})",
            double(kMaxSamples), t, tail_x / res_.lo, res_.lo));
      const double rate = std::sqrt(mt_.norm(A2_ * x) / xn_P);
      if (!(rate > 0.0) || !std::isfinite(rate)) break;  // x at the underflow: the tail bounds it
      const int j = std::min(dyadic_floor(0.5 / rate, h0_), j_cap);
      const VectorXd xn = steps_->phi(j) * x;
      const double hn = c_.dot(xn), Fn = cAi_.dot(xn), mn = magnitude(xn);
      const bool exact = add_piece(Piece{x, j, hv, hn, Fv, Fn, acc, 0.0, mv, mn});
      if (exact && !prev_exact) ++runs_;
      prev_exact = exact;
      acc = acc * std::exp(-0.5 * mt_.decay * steps_->h(j)) + steps_->step_error(j, xP);
      acc_max_ = std::max(acc_max_, acc);
      x = xn;
      hv = hn;
      Fv = Fn;
      mv = mn;
      t += steps_->h(j);
    }
    // Tail after the last sample: int_T^inf h = -c A^-1 x(T), and int_T^inf |h| <= kC xP
    // int_0^inf ||e^{As}||_P ds. Where the propagation error makes that bound matter, the
    // integral is bounded by the true decay rather than the metric's: with q = ||e^{AH}||_P < 1
    // (||e^{As}||_P <= 1 for every s), it is at most H (1 + q + q^2 + ...) = H / (1 - q).
    const double xP = mt_.norm(x) + acc;
    double factor = tail_factor;
    if (kC_ * xP * factor > 0.05 * rel_tol_ * res_.lo) factor = std::min(factor, decay_integral());
    res_.lo += std::abs(Fv);
    res_.up += std::max(std::abs(Fv) + 2.0 * static_cast<double>(A_.rows() + 2) * kEps * mv,
                        kC_ * xP * factor);
  }

  // Pass 2: halve the interval with the largest slack until the total slack is below
  // `target` (or the work budget is spent: the wider interval is then what is reported).
  void refine(double target) {
    long work = 0;
    while (slack_ > target && !queue_.empty() && work < kMaxRefinements) {
      Piece pc = queue_.top();
      queue_.pop();
      slack_ -= pc.slack;
      res_.lo -= std::abs(pc.Fb - pc.Fa);
      res_.up -= std::abs(pc.Fb - pc.Fa) + pc.slack;
      rounding_ -= piece_rounding(pc);
      --pieces_;
      --uncertified_;  // every queued piece is an uncertified one; its halves count anew
      // A piece whose slack is mostly the propagation error's floor h kC acc, which every
      // half keeps, is not worth halving (the budget goes to pieces that can improve), nor is
      // one at the shortest step.
      if (pc.j - 1 < kMinStep || steps_->h(pc.j) * kC_ * pc.acc >= 0.5 * pc.slack) {
        add_piece(pc, /*refinable=*/false);
        continue;
      }
      const int jm = pc.j - 1;
      const VectorXd xm = steps_->phi(jm) * pc.xa;
      const double acc_m = pc.acc + steps_->step_error(jm, mt_.norm(pc.xa) + pc.acc);
      acc_max_ = std::max(acc_max_, acc_m);
      const double hm = c_.dot(xm), Fm = cAi_.dot(xm), mm = magnitude(xm);
      const bool left = add_piece(Piece{pc.xa, jm, pc.ha, hm, pc.Fa, Fm, pc.acc, 0.0, pc.ma, mm});
      const bool right = add_piece(Piece{xm, jm, hm, pc.hb, Fm, pc.Fb, acc_m, 0.0, mm, pc.mb});
      // An exact half starts at most one new run of exact pieces (it may also join or merge
      // its neighbours' runs, which adds none).
      if (left || right) ++runs_;
      ++work;
    }
  }

  [[nodiscard]] L1Pair result() const {
    L1Pair r = res_;
    // Antiderivative values carry the propagation error once per run of exactly summed pieces
    // (a run telescopes to F at its two ends): at most the largest error bound of any sample
    // (the bound decays, so the last one may be smaller). Every run but the first follows an
    // uncertified piece, so there are at most uncertified_ + 1; runs_ counts them from above
    // where long stretches of uncertified pieces hold none.
    r.up += 2.0 * kF_ * acc_max_ * static_cast<double>(std::min(uncertified_ + 1, runs_));
    // The rounding of every piece, and of their sum (pieces_ additions of terms >= 0, each at
    // most one ulp of the partial sum): without it an exactly summed 0.5 came out 1 ulp low.
    r.up += std::max(rounding_, 0.0);
    r.up *= 1.0 + static_cast<double>(pieces_ + 4) * kEps;
    r.up = std::max(r.up, r.lo);
    return r;
  }
  [[nodiscard]] double lower() const { return res_.lo; }

 private:
  struct Piece {
    VectorXd xa;
    int j;
    double ha, hb, Fa, Fb, acc, slack;
    double ma = 0.0, mb = 0.0;  // |c A^-1| |x| at both ends: the scale of F's rounding
    bool operator<(const Piece& o) const { return slack < o.slack; }
  };
  // |c A^-1| |x|, bounding the rounding of F = c A^-1 x (a dot product of n terms).
  [[nodiscard]] double magnitude(const VectorXd& x) const {
    return cAi_.cwiseAbs().dot(x.cwiseAbs());
  }
  // Rounding of the exact pieces |F(b) - F(a)|: each F carries at most gamma_{n+1} |c A^-1||x|
  // (the dot product, and c A^-1 itself to first order), the difference one more ulp.
  [[nodiscard]] double piece_rounding(const Piece& pc) const {
    const double g = static_cast<double>(A_.rows() + 2) * kEps;
    return g * (pc.ma + pc.mb) + kEps * std::abs(pc.Fb - pc.Fa);
  }
  static constexpr long kMaxRefinements = 200'000;

  // min over dyadic H of H / (1 - ||e^{AH}||_P), an upper bound on int_0^inf ||e^{As}||_P ds
  // (kInf if no H contracts). Longer H past a contraction of 1e-2 only lengthen the bound.
  double decay_integral() {
    double best = kInf;
    for (int j = 0; j <= kMaxStep; ++j) {
      const double q = steps_->contraction(j);
      if (q < 1.0) best = std::min(best, steps_->h(j) / (1.0 - q));
      if (q < 1e-2) break;
    }
    return best;
  }

  // Sums one interval: exact where h cannot change sign (|h(a)|, |h(b)| above the
  // interpolation bound), else bounded: |int h| <= int |h| <= h (max(|h(a)|, |h(b)|) + delta).
  // Returns whether the piece was summed exactly.
  bool add_piece(Piece pc, bool refinable = true) {
    rounding_ += piece_rounding(pc);
    ++pieces_;
    const double h = steps_->h(pc.j);
    const double wa = mt_.norm(A2_ * pc.xa) + kA2_ * pc.acc;
    const double delta = h * h / 8.0 * kC_ * wa + kC_ * pc.acc;
    const double exact = std::abs(pc.Fb - pc.Fa);
    res_.lo += exact;
    if ((pc.ha > delta && pc.hb > delta) || (pc.ha < -delta && pc.hb < -delta)) {
      res_.up += exact;
      return true;
    }
    const double cons = h * (std::max(std::abs(pc.ha), std::abs(pc.hb)) + delta);
    pc.slack = std::max(cons - exact, 0.0);
    res_.up += exact + pc.slack;
    ++uncertified_;
    if (pc.slack > 0.0 && refinable) {
      slack_ += pc.slack;
      queue_.push(std::move(pc));
    }
    return false;
  }

  MatrixXd A_;
  VectorXd b_;
  Eigen::RowVectorXd c_, cAi_;
  double rel_tol_;
  Metric mt_;
  double kC_ = 0.0, kF_ = 0.0, kA2_ = 0.0, h0_ = 0.0, acc_max_ = 0.0, slack_ = 0.0;
  MatrixXd A2_;
  std::unique_ptr<DyadicSteps> steps_;
  std::priority_queue<Piece> queue_;
  L1Pair res_;
  long uncertified_ = 0;   // uncertified pieces in the sum
  long runs_ = 0;          // upper bound on the runs of consecutive exact pieces
  double rounding_ = 0.0;  // sum of piece_rounding over the current pieces
  long pieces_ = 0;
};

}  // namespace

PeakToPeak peak_to_peak(const StateSpace& H, double rel_tol) {
  check_rel_tol(rel_tol, "peak_to_peak");
  const System s = prepare(H, "peak_to_peak");
  PeakToPeak out;
  if (s.m == 0 || s.p == 0) return out;
  MatrixXd lo = s.D.cwiseAbs(), up = s.D.cwiseAbs();  // p x m: |D_ij| + ||h_ij||_1
  // Each input-output pair on its own minimal realization (SLICOT TB01PD): a pair that does
  // not see a mode contributes nothing from it, and a structurally zero pair has order 0.
  std::vector<std::unique_ptr<PairL1>> pairs(static_cast<std::size_t>(s.p * s.m));
  for (Index i = 0; i < s.p; ++i)
    for (Index j = 0; j < s.m; ++j) {
      if (s.n == 0) continue;
      const StateSpace siso =
          minimal_realization(StateSpace{s.A, s.B.col(j), s.C.row(i), MatrixXd::Zero(1, 1)});
      if (siso.n_states() == 0) continue;
      auto& pr = pairs[static_cast<std::size_t>(i * s.m + j)];
      pr = std::make_unique<PairL1>(balanced(siso), rel_tol);
      pr->march();
    }
  VectorXd rows = lo.rowwise().sum();
  for (Index i = 0; i < s.p; ++i)
    for (Index j = 0; j < s.m; ++j)
      if (const auto& pr = pairs[static_cast<std::size_t>(i * s.m + j)]) rows(i) += pr->lower();
  const double best = rows.maxCoeff();
  for (Index i = 0; i < s.p; ++i)
    for (Index j = 0; j < s.m; ++j)
      if (auto& pr = pairs[static_cast<std::size_t>(i * s.m + j)]) {
        pr->refine(0.2 * rel_tol * std::max(pr->lower(), best / static_cast<double>(s.m)));
        const L1Pair r = pr->result();
        lo(i, j) += r.lo;
        up(i, j) += r.up;
      }
  const VectorXd rows_lo = lo.rowwise().sum(), rows_up = up.rowwise().sum();
  out.norm = rows_lo.maxCoeff(&out.output);
  // The row sums' own rounding (m terms >= 0).
  out.upper = std::max(rows_up.maxCoeff() * (1.0 + static_cast<double>(s.m + 1) * kEps), out.norm);
  return out;
}

RobustMeasure robust_measure(const StateSpace& T_uw, const StateSpace& T_ew, double delta_D,
                             double delta_x, double rel_tol, HinfMode mode) {
  if (!(delta_D >= 0.0) || !(delta_x >= 0.0) || std::isinf(delta_D) || std::isinf(delta_x)) {
    throw InputError(
        fmt::format("robust_measure: delta_D and delta_x must be finite and >= 0; found {} and {}",
                    delta_D, delta_x));
  }
  RobustMeasure out;
  out.T_uw_norm = hinf_norm(T_uw, rel_tol, mode);
  out.T_ew_norm = hinf_norm(T_ew, rel_tol, mode);
  out.value = delta_D * out.T_uw_norm.upper + delta_x * out.T_ew_norm.upper;  // phi_ROBUST
  out.lower = delta_D * out.T_uw_norm.lower + delta_x * out.T_ew_norm.lower;
  return out;
}

}  // namespace ccs
