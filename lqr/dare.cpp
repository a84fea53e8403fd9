#include "lqr/dare.h"

#include <fmt/format.h>

#include <Eigen/Dense>
#include <algorithm>
#include <cmath>
#include <cstddef>
#include <limits>
#include <vector>

#include "lqr/detail_checks.h"
#include "plant_models/errors.h"
#include "plant_models/lyapunov.h"
#include "plant_models/state_space.h"

extern "C" {
// SLICOT (Fortran); the trailing size_t are gfortran's hidden CHARACTER lengths.
void sb02od_(const char* dico, const char* jobb, const char* fact, const char* uplo,
             const char* jobl, const char* sort, const int* n, const int* m, const int* p,
             double* a, const int* lda, double* b, const int* ldb, double* q, const int* ldq,
             double* r, const int* ldr, double* l, const int* ldl, double* rcond, double* x,
             const int* ldx, double* alfar, double* alfai, double* beta, double* s, const int* lds,
             double* t, const int* ldt, double* u, const int* ldu, const double* tol, int* iwork,
             double* dwork, const int* ldwork, int* bwork, int* info, std::size_t, std::size_t,
             std::size_t, std::size_t, std::size_t, std::size_t);
}

namespace ccs {

namespace {

using Eigen::Index;
using Eigen::MatrixXd;

constexpr double kEps = std::numeric_limits<double>::epsilon();
constexpr const char* kFn = "solve_dare";

// The stabilizing solution by SLICOT SB02OD (discrete, B and R given, cross term L = N).
MatrixXd sb02od_solution(const MatrixXd& A_in, const MatrixXd& B_in, const MatrixXd& Q_in,
                         const MatrixXd& R_in, const MatrixXd& N_in) {
  const int n = static_cast<int>(A_in.rows()), m = static_cast<int>(B_in.cols()), p = 1;
  const int n2m = 2 * n + m, ldu = 2 * n, ldr = std::max(1, m);
  MatrixXd A = A_in, B = B_in, Q = Q_in, R = R_in, L = N_in;  // SB02OD works on copies
  MatrixXd X(n, n), S(n2m, n2m), T(n2m, 2 * n), U(2 * n, 2 * n);
  Eigen::VectorXd alfar(2 * n), alfai(2 * n), beta(2 * n);
  std::vector<int> iwork(static_cast<std::size_t>(std::max({1, m, 2 * n}))),
      bwork(static_cast<std::size_t>(2 * n));
  const int ldwork = 4 * std::max({7 * (2 * n + 1) + 16, 16 * n, 2 * n + m, 3 * m}) + 8 * n2m * n2m;
  std::vector<double> dwork(static_cast<std::size_t>(ldwork));
  double rcond = 0.0, tol = 0.0;
  int info = 0;
  sb02od_("D", "B", "N", "U", "N", "S", &n, &m, &p, A.data(), &n, B.data(), &n, Q.data(), &n,
          R.data(), &ldr, L.data(), &n, &rcond, X.data(), &n, alfar.data(), alfai.data(),
          beta.data(), S.data(), &n2m, T.data(), &n2m, U.data(), &ldu, &tol, iwork.data(),
          dwork.data(), &ldwork, bwork.data(), &info, 1, 1, 1, 1, 1, 1);
  if (info != 0 || !X.allFinite()) {
    const char* why =
        info == 1   ? "the extended pencil is singular"
        : info == 2 ? "the QZ algorithm failed"
        : info == 3 ? "the eigenvalues could not be reordered"
        : info == 4 ? "the pencil has eigenvalues on the unit circle (a mode on the unit circle "
                      "that the cost does not see or the input cannot reach): no stabilizing "
                      "solution"
        : info == 5 ? "the stable deflating subspace is not a graph (no stabilizing solution)"
        : info == 6 ? "the pencil does not have n stable eigenvalues (A, B not stabilizable or "
                      "(Q, A) not detectable)"
                    : "the solution is not finite";
    throw NumericalError(fmt::format("{}: SLICOT SB02OD failed (info = {}): {}", kFn, info, why));
  }
  return 0.5 * (X + X.transpose());
}

struct Terms {
  MatrixXd K, res;
  double rel = 0.0;
};

// Res(P) = A'PA - P - (A'PB + N)(R + B'PB)^-1 (B'PA + N') + Q and K = (R + B'PB)^-1 (B'PA + N').
Terms dare_terms(const MatrixXd& A, const MatrixXd& B, const MatrixXd& Q, const MatrixXd& R,
                 const MatrixXd& N, const MatrixXd& P) {
  Terms t;
  const MatrixXd PB = P * B;
  const MatrixXd G = R + B.transpose() * PB;
  const MatrixXd F = A.transpose() * PB + N;  // n x m
  const Eigen::LDLT<MatrixXd> G_ldlt(0.5 * (G + G.transpose()));
  t.K = G_ldlt.solve(F.transpose());
  const MatrixXd APA = A.transpose() * P * A;
  const MatrixXd KGK = F * t.K;
  t.res = APA - P - KGK + Q;
  t.res = 0.5 * (t.res + t.res.transpose()).eval();
  const double denom = APA.norm() + P.norm() + KGK.norm() + Q.norm();
  t.rel = denom > 0.0 ? t.res.norm() / denom : 0.0;
  if (!t.K.allFinite()) t.rel = std::numeric_limits<double>::infinity();
  return t;
}

}  // namespace

DareSolution solve_dare(const MatrixXd& A, const MatrixXd& B, const MatrixXd& Q_in,
                        const MatrixXd& R_in, const MatrixXd& N) {
  const Index n = A.rows();
  if (A.cols() != n)
    throw InputError(fmt::format("{}: A must be square; found ({}, {})", kFn, A.rows(), A.cols()));
  detail::check_shape(kFn, A, "A", n, n);
  if (B.rows() != n) detail::check_shape(kFn, B, "B", n, B.cols());
  const Index m = B.cols();
  detail::check_shape(kFn, Q_in, "Q", n, n);
  detail::check_shape(kFn, R_in, "R", m, m);
  detail::check_shape(kFn, N, "N", n, m);
  if (n == 0 || m == 0)
    throw InputError(
        fmt::format("{}: needs at least one state and one input; found n = {}, m = {}", kFn, n, m));
  const MatrixXd Q = detail::symmetric_or_throw(kFn, Q_in, "Q");
  const MatrixXd R = detail::symmetric_or_throw(kFn, R_in, "R");
  {
    Eigen::SelfAdjointEigenSolver<MatrixXd> es(R, Eigen::EigenvaluesOnly);
    const double lmin = es.eigenvalues()(0), lmax = es.eigenvalues()(m - 1);
    if (!(lmin > static_cast<double>(m) * kEps * std::abs(lmax)) || !(lmax > 0.0))
      throw InputError(fmt::format(
          "{}: R is not positive definite: eigenvalues in [{:.6g}, {:.6g}] (the input weight "
          "must be R = R^T > 0)",
          kFn, lmin, lmax));
  }

  // A DARE that decouples exactly is solved part by part, as solve_care does (lqr/care.cpp):
  // P and K block diagonal in exact zeros.
  const auto solve_part = [](const MatrixXd& Ap, const MatrixXd& Bp, const MatrixXd& Qp,
                             const MatrixXd& Rp,
                             const MatrixXd& Np) { return solve_dare(Ap, Bp, Qp, Rp, Np); };
  const auto accept = [&](DareSolution& sol) {
    sol.relative_residual = dare_terms(A, B, Q, R, N, sol.P).rel;
    sol.closed_loop_poles = (A - B * sol.K).eigenvalues();
    return sol.relative_residual <= kDareResidualTol &&
           sol.closed_loop_poles.cwiseAbs().maxCoeff() < 1.0;
  };
  if (auto sol = detail::solve_by_parts<DareSolution>(A, B, Q, R, N, solve_part, accept))
    return *sol;

  // Input scaling u = E u_s, E = diag(2^k) ~ diag(R)^-1/2 (exact).
  Eigen::VectorXd e(m);
  for (Index j = 0; j < m; ++j) e(j) = detail::pow2(1.0 / std::sqrt(R(j, j)));
  const MatrixXd Rs = e.asDiagonal() * R * e.asDiagonal();
  const MatrixXd Bs = B * e.asDiagonal();
  const MatrixXd Ns = N * e.asDiagonal();
  // SB02OD does not scale: balance (A, B, Q^1/2) first (exact powers of two), x = S x_1.
  MatrixXd P0;
  {
    const Eigen::SelfAdjointEigenSolver<MatrixXd> es(Q);
    const MatrixXd Qh =
        es.eigenvalues().cwiseMax(0.0).cwiseSqrt().asDiagonal() * es.eigenvectors().transpose();
    const Eigen::VectorXd s1 = balancing_scaling(StateSpace{A, Bs, Qh, MatrixXd::Zero(n, m)});
    const Eigen::VectorXd s1inv = s1.cwiseInverse();
    const MatrixXd P1 =
        sb02od_solution(s1inv.asDiagonal() * A * s1.asDiagonal(), s1inv.asDiagonal() * Bs,
                        s1.asDiagonal() * Q * s1.asDiagonal(), Rs, s1.asDiagonal() * Ns);
    P0 = s1inv.asDiagonal() * P1 * s1inv.asDiagonal();
  }

  // State scaling x = D x_s, D = diag(2^k) ~ diag(P0)^-1/2, so that P_s = D P D has unit diagonal
  // and the Newton correction resolves every entry to rounding relative to its own size.
  const double pmax = P0.diagonal().cwiseAbs().maxCoeff();
  Eigen::VectorXd d = Eigen::VectorXd::Ones(n);
  if (pmax > 0.0)
    for (Index i = 0; i < n; ++i)
      d(i) = detail::pow2(1.0 / std::sqrt(std::max(std::abs(P0(i, i)), kEps * pmax)));
  const Eigen::VectorXd dinv = d.cwiseInverse();
  const MatrixXd At = dinv.asDiagonal() * A * d.asDiagonal();
  const MatrixXd Bt = dinv.asDiagonal() * Bs;
  const MatrixXd Qt = d.asDiagonal() * Q * d.asDiagonal();
  const MatrixXd Nt = d.asDiagonal() * Ns;
  MatrixXd Pt = d.asDiagonal() * P0 * d.asDiagonal();

  // Newton (Hewer) steps in defect-correction form.
  Terms t = dare_terms(At, Bt, Qt, Rs, Nt, Pt);
  MatrixXd best_P = Pt;
  Terms best = t;
  int steps = 0;
  constexpr int kMaxNewton = 12;
  for (int k = 0; k < kMaxNewton; ++k) {
    if (best.rel <= kEps) break;
    const MatrixXd Ac = At - Bt * t.K;
    MatrixXd dP;
    try {
      dP = solve_discrete_lyapunov(Ac.transpose(), t.res).X;  // Ac' dP Ac - dP + Res = 0
    } catch (const NumericalError&) {
      break;  // keep the best iterate, checked below
    }
    Pt += dP;
    Pt = 0.5 * (Pt + Pt.transpose()).eval();
    ++steps;
    const double prev = t.rel;
    t = dare_terms(At, Bt, Qt, Rs, Nt, Pt);
    if (t.rel < best.rel) {
      best = t;
      best_P = Pt;
    }
    if (!(t.rel < 0.5 * prev) || dP.norm() <= kEps * Pt.norm()) break;
  }

  DareSolution sol;
  sol.newton_steps = steps;
  sol.closed_loop_poles = (At - Bt * best.K).eigenvalues();
  sol.P = dinv.asDiagonal() * best_P * dinv.asDiagonal();
  sol.K = e.asDiagonal() * best.K * dinv.asDiagonal();
  sol.relative_residual = dare_terms(A, B, Q, R, N, sol.P).rel;
  // Judged in the scaled coordinates, where rounding is uniform; the unscaled figure is reported
  // and checked too (it differs only by the rounding of forming it).
  if (!(best.rel <= kDareResidualTol) || !(sol.relative_residual <= kDareResidualTol))
    throw NumericalError(fmt::format(
        "{}: residual check failed after {} Newton steps: relative residual {:.3e} > {:.1e}", kFn,
        steps, std::max(best.rel, sol.relative_residual), kDareResidualTol));
  {
    Eigen::SelfAdjointEigenSolver<MatrixXd> es(best_P, Eigen::EigenvaluesOnly);
    const double lmin = es.eigenvalues()(0), lmax = es.eigenvalues()(n - 1);
    if (lmin < -1e3 * static_cast<double>(n) * kEps * std::max(lmax, 1.0))
      throw NumericalError(fmt::format(
          "{}: solution is not positive semidefinite (scaled eigenvalues in [{:.3e}, {:.3e}])", kFn,
          lmin, lmax));
  }
  const double rho = sol.closed_loop_poles.cwiseAbs().maxCoeff();
  if (!(rho < 1.0))
    throw NumericalError(
        fmt::format("{}: closed loop A - B K is not stable (spectral radius {:.12g})", kFn, rho));
  return sol;
}

SampledCost sampled_cost(const MatrixXd& A, const MatrixXd& B, const MatrixXd& Q, const MatrixXd& R,
                         const MatrixXd& N_in, double T) {
  constexpr const char* fn = "sampled_cost";
  if (!(T > 0.0) || !std::isfinite(T))
    throw InputError(fmt::format("{}: sample time must be > 0 s, found {}", fn, T));
  const Index n = A.rows(), m = B.cols();
  detail::check_shape(fn, A, "A", n, n);
  detail::check_shape(fn, B, "B", n, m);
  detail::check_shape(fn, Q, "Q", n, n);
  detail::check_shape(fn, R, "R", m, m);
  const MatrixXd N = N_in.size() == 0 ? MatrixXd::Zero(n, m) : N_in;
  detail::check_shape(fn, N, "N", n, m);
  MatrixXd W(n + m, n + m);
  W << Q, N, N.transpose(), R;

  SampledCost out;
  const StateSpace sys{A, B, MatrixXd::Zero(0, n), MatrixXd::Zero(0, m)};
  const StateSpace full = discretize_zoh(sys, T);
  out.Ad = full.A;
  out.Bd = full.B;
  // Panels with ||A_bal h||_1 <= 1/4: on each the integrand's entries are entire functions whose
  // Taylor terms beyond degree 23 are below (1/2)^24 / 24! relative, so 12-point Gauss-Legendre is
  // exact to rounding. F(t) is taken by discretize_zoh (balanced, exact scaling back).
  const double a_norm = balanced(StateSpace{A, B, MatrixXd::Identity(n, n), MatrixXd::Zero(n, m)})
                            .A.cwiseAbs()
                            .colwise()
                            .sum()
                            .maxCoeff();
  const double want = std::ceil(4.0 * a_norm * T);
  if (!(want <= 1e6))
    throw NumericalError(fmt::format(
        "{}: ||A|| T = {:.3g} needs more than 1e6 quadrature panels; the servo period is far "
        "longer than the plant's fastest dynamics",
        fn, a_norm * T));
  const int panels = std::max(1, static_cast<int>(want));
  static constexpr double xg[12] = {-0.9815606342467192, -0.9041172563704749, -0.7699026741943047,
                                    -0.5873179542866175, -0.3678314989981802, -0.1252334085114689,
                                    0.1252334085114689,  0.3678314989981802,  0.5873179542866175,
                                    0.7699026741943047,  0.9041172563704749,  0.9815606342467192};
  static constexpr double wg[12] = {0.0471753363865118, 0.1069393259953184, 0.1600783285433462,
                                    0.2031674267230659, 0.2334925365383548, 0.2491470458134028,
                                    0.2491470458134028, 0.2334925365383548, 0.2031674267230659,
                                    0.1600783285433462, 0.1069393259953184, 0.0471753363865118};
  const double h = T / panels;
  // F(t0 + tau) = F(tau) F(t0): the 12 node exponentials once, the panel start by one product
  // per panel (F(h) from discretize_zoh as well).
  const auto augmented = [&](double tau) {
    const StateSpace d = discretize_zoh(sys, tau);
    MatrixXd F = MatrixXd::Identity(n + m, n + m);
    F.topLeftCorner(n, n) = d.A;
    F.topRightCorner(n, m) = d.B;
    return F;
  };
  std::vector<MatrixXd> nodes;
  for (int q = 0; q < 12; ++q) nodes.push_back(augmented(0.5 * h * (xg[q] + 1.0)));
  const MatrixXd step = panels > 1 ? augmented(h) : MatrixXd::Identity(n + m, n + m);
  MatrixXd acc = MatrixXd::Zero(n + m, n + m);
  MatrixXd start = MatrixXd::Identity(n + m, n + m);
  for (int p = 0; p < panels; ++p) {
    for (int q = 0; q < 12; ++q) {
      const MatrixXd F = nodes[static_cast<std::size_t>(q)] * start;
      acc.noalias() += (0.5 * h * wg[q]) * (F.transpose() * W * F);
    }
    if (p + 1 < panels) start = step * start;
  }
  acc = 0.5 * (acc + acc.transpose()).eval();
  out.Qd = acc.topLeftCorner(n, n);
  out.Nd = acc.topRightCorner(n, m);
  out.Rd = acc.bottomRightCorner(m, m);
  return out;
}

DareSolution lqr_sampled(const MatrixXd& A, const MatrixXd& B, const MatrixXd& Q, const MatrixXd& R,
                         const MatrixXd& N, double T) {
  const SampledCost c = sampled_cost(A, B, Q, R, N, T);
  return solve_dare(c.Ad, c.Bd, c.Qd, c.Rd, c.Nd);
}

}  // namespace ccs
