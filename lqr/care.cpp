#include "lqr/care.h"

#include <fmt/format.h>

#include <Eigen/Dense>
#include <algorithm>
#include <cmath>
#include <complex>
#include <cstddef>
#include <limits>
#include <vector>

#include "lqr/detail_checks.h"
#include "plant_models/errors.h"
#include "plant_models/lyapunov.h"
#include "plant_models/stability.h"

extern "C" {
// LAPACK (Fortran) prototypes; the trailing size_t are gfortran's hidden CHARACTER lengths.
void dgebal_(const char* job, const int* n, double* a, const int* lda, int* ilo, int* ihi,
             double* scale, int* info, std::size_t);
void dgees_(const char* jobvs, const char* sort, int (*select)(const double*, const double*),
            const int* n, double* a, const int* lda, int* sdim, double* wr, double* wi, double* vs,
            const int* ldvs, double* work, const int* lwork, int* bwork, int* info, std::size_t,
            std::size_t);
}

namespace ccs {

namespace {

using Eigen::Index;
using Eigen::MatrixXd;

constexpr double kEps = std::numeric_limits<double>::epsilon();

// Relative smallest singular value below which a PBH test counts a mode as uncontrollable
// (unobservable). Weakly controllable modes above it are accepted; the final residual and
// stability checks still guard the result.
constexpr double kPbhTol = 1e-10;

double min_singular_value(const Eigen::MatrixXcd& M) {
  // A real eigenvalue gives a real matrix: the real SVD is several times cheaper.
  if (M.imag().cwiseAbs().maxCoeff() == 0.0) {
    Eigen::JacobiSVD<MatrixXd> svd(M.real());
    return svd.singularValues()(svd.singularValues().size() - 1);
  }
  Eigen::JacobiSVD<Eigen::MatrixXcd> svd(M);
  return svd.singularValues()(svd.singularValues().size() - 1);
}

// The eigenvalues a PBH test must look at: those that are not stable by the project's rule
// (plant_models/stability.h: Re s < -(kDampingMargin |s| + kRoundingMargin rho), rho the
// spectral radius), so that a mode the rest of the project calls stable, however lightly
// damped or slow beside the fast ones, needs neither an input nor a weight; one of each
// conjugate pair (the rank test gives the same answer for both) and one of each
// (numerically) repeated value. (A margin of sqrt(eps) ||A|| before called a mode at
// -1.4e-4 + 0.046i unstable next to a fast one of ||A|| = 1e4 and refused the weights.)
std::vector<std::complex<double>> modes_to_test(const Eigen::VectorXcd& eig, double scale) {
  double rho = 0.0;
  for (Index i = 0; i < eig.size(); ++i) rho = std::max(rho, std::abs(eig(i)));
  std::vector<std::complex<double>> out;
  for (Index i = 0; i < eig.size(); ++i) {
    const std::complex<double> l = eig(i);
    const bool stable = l.real() < -(kDampingMargin * std::abs(l) + kRoundingMargin * rho);
    if (stable || l.imag() < 0.0) continue;
    bool seen = false;
    for (const auto& o : out) seen = seen || std::abs(o - l) <= 1e-12 * scale;
    if (!seen) out.push_back(l);
  }
  return out;
}

std::string fmt_complex(std::complex<double> z) {
  return fmt::format("{:.6g}{:+.6g}i", z.real(), z.imag());
}

// PBH tests on the modes modes_to_test() picks: (A, B) stabilizable and (Qh, A)
// detectable, where Qh is a square root of the state weight (so the rank test sees the
// weight's range with its own, not squared, conditioning).
// The tests do not depend on the units of u or of the cost: each column of B, and Qh as a
// whole, is first scaled to the norm of A (a column scaling of B and a scalar on Qh leave the
// ranks as they are), so that an input in units of 1e-8, or a weight pair q = r = 1e-15, is
// judged as the same problem in units of 1. (Compared with ||B|| and ||Qh|| as given, a
// plant at 1000 1/s with B = 1e-8 was called unstabilizable, and one with q = r = 1e-15
// undetectable: a random-spec stress run.) B's columns are input data, exact zeros where an
// input does not act; Qh is computed, so it is scaled as a whole, not row by row, which
// would lift its rounding in the unweighted directions.
void check_stabilizable_detectable(const MatrixXd& A, const MatrixXd& B_in, const MatrixXd& Ahat,
                                   const MatrixXd& Qh_in, CareRole role) {
  const Index n = A.rows();
  const Index m = B_in.cols();
  MatrixXd B = B_in;
  const double unit_a = A.norm() > 0.0 ? A.norm() : 1.0;
  for (Index j = 0; j < m; ++j) {
    const double nj = B.col(j).norm();
    if (nj > 0.0) B.col(j) *= unit_a / nj;
  }
  const double unit_ahat = Ahat.norm() > 0.0 ? Ahat.norm() : 1.0;
  const double nq = Qh_in.norm();
  const MatrixXd Qh = nq > 0.0 ? MatrixXd(Qh_in * (unit_ahat / nq)) : Qh_in;
  {
    const Eigen::VectorXcd eig = eigenvalues_balanced(A);
    Eigen::MatrixXcd M(n, n + m);
    const double scale = std::hypot(A.norm(), B.norm());
    for (const std::complex<double> l : modes_to_test(eig, A.norm())) {
      M.leftCols(n) = A.cast<std::complex<double>>() - l * Eigen::MatrixXcd::Identity(n, n);
      M.rightCols(m) = B.cast<std::complex<double>>();
      if (min_singular_value(M) <= kPbhTol * scale) {
        if (role == CareRole::kFilter)  // A, B here are the dual's A^T, C_y^T
          throw InputError(fmt::format(
              "solve_care: (C_y, A) is not detectable: the mode at lambda = {} (Re >= 0, or "
              "within the stability margin of plant_models/stability.h) is unobservable from "
              "the measurements y (PBH rank test), so no estimator can track it; measure it "
              "(a row of C_y that sees the mode)",
              fmt_complex(l)));
        throw InputError(fmt::format(
            "solve_care: (A, B) is not stabilizable: the mode at lambda = {} (Re >= 0, or within "
            "the stability margin of plant_models/stability.h) is "
            "uncontrollable from the inputs (PBH rank test), so no feedback can stabilize it",
            fmt_complex(l)));
      }
    }
  }
  {
    const Eigen::VectorXcd eig = eigenvalues_balanced(Ahat);
    Eigen::MatrixXcd M(2 * n, n);
    const double scale = std::hypot(Ahat.norm(), Qh.norm());
    for (const std::complex<double> l : modes_to_test(eig, Ahat.norm())) {
      M.topRows(n) = Ahat.cast<std::complex<double>>() - l * Eigen::MatrixXcd::Identity(n, n);
      M.bottomRows(n) = Qh.cast<std::complex<double>>();
      if (scale == 0.0 || min_singular_value(M) <= kPbhTol * scale) {
        if (role == CareRole::kFilter)  // Q here is the dual's B_w W B_w^T
          throw InputError(fmt::format(
              "solve_care: (A, B_w W^1/2) is not stabilizable: the mode at lambda = {} (Re >= "
              "0, or within the stability margin of plant_models/stability.h) is not reached by "
              "the process noise B_w W B_w^T (PBH rank test), so the Kalman filter would not "
              "correct it and its error would not decay; give that mode process noise (the "
              "LQG sample's w intensity, or a column of B_w that drives it)",
              fmt_complex(l)));
        throw InputError(fmt::format(
            "solve_care: (Q, A) is not detectable: the mode at lambda = {} (Re >= 0, or within "
            "the stability margin of plant_models/stability.h) is "
            "unobservable in the state weight Q - N R^-1 N^T, so the LQR cost does not see it "
            "and the optimal control would leave it unstable; give that mode a positive weight",
            fmt_complex(l)));
      }
    }
  }
}

int select_stable(const double* wr, const double* /*wi*/) { return *wr < 0.0 ? 1 : 0; }

// Stable invariant subspace of the Hamiltonian by balancing (dgebal, scaling only, so that
// the subspace is recovered by the diagonal scaling) and an ordered real Schur form (dgees).
MatrixXd hamiltonian_schur_solution(const MatrixXd& Ahat, const MatrixXd& G, const MatrixXd& Qhat) {
  const Index n = Ahat.rows();
  const int n2 = static_cast<int>(2 * n);
  MatrixXd H(2 * n, 2 * n);
  H << Ahat, -G, -Qhat, -Ahat.transpose();
  int ilo = 0, ihi = 0, info = 0;
  std::vector<double> s(2 * n);
  dgebal_("S", &n2, H.data(), &n2, &ilo, &ihi, s.data(), &info, 1);
  if (info != 0) throw NumericalError(fmt::format("solve_care: dgebal info = {}", info));

  MatrixXd V(2 * n, 2 * n);
  std::vector<double> wr(2 * n), wi(2 * n);
  std::vector<int> bwork(2 * n);
  int sdim = 0;
  int lwork = -1;
  double wq = 0.0;
  dgees_("V", "S", select_stable, &n2, H.data(), &n2, &sdim, wr.data(), wi.data(), V.data(), &n2,
         &wq, &lwork, bwork.data(), &info, 1, 1);
  lwork = static_cast<int>(wq);
  std::vector<double> work(static_cast<std::size_t>(lwork));
  dgees_("V", "S", select_stable, &n2, H.data(), &n2, &sdim, wr.data(), wi.data(), V.data(), &n2,
         work.data(), &lwork, bwork.data(), &info, 1, 1);
  if (info != 0 && info <= n2) {
    throw NumericalError(
        fmt::format("solve_care: Schur form of the Hamiltonian failed (dgees info = {})", info));
  }
  if (info == n2 + 1 || info == n2 + 2 || sdim != static_cast<int>(n)) {
    double min_abs_re = std::numeric_limits<double>::infinity();
    for (int i = 0; i < n2; ++i) min_abs_re = std::min(min_abs_re, std::abs(wr[i]));
    throw NumericalError(fmt::format(
        "solve_care: the Hamiltonian has {} eigenvalues in Re < 0 but needs {} (smallest |Re| = "
        "{:.3e}): it has eigenvalues on the imaginary axis, i.e. a mode on the axis that is "
        "uncontrollable or unobservable in Q; no stabilizing solution exists",
        sdim, n, min_abs_re));
  }
  MatrixXd X1 = V.topLeftCorner(n, n);
  MatrixXd X2 = V.bottomLeftCorner(n, n);
  for (Index i = 0; i < n; ++i) {
    X1.row(i) *= s[i];
    X2.row(i) *= s[n + i];
  }
  // P = X2 X1^-1 <=> X1^T P = X2^T (P symmetric).
  Eigen::FullPivLU<MatrixXd> lu(X1.transpose());
  if (lu.rank() < n) {
    throw NumericalError(
        "solve_care: the stable invariant subspace of the Hamiltonian is not a graph (X1 "
        "singular); no stabilizing solution");
  }
  MatrixXd P = lu.solve(X2.transpose());
  return 0.5 * (P + P.transpose());
}

struct Terms {
  MatrixXd K, res;
  double rel = 0.0;
};

// Ric(P) = A^T P + P A - K^T R K + Q with K = R^-1 (B^T P + N^T).
Terms riccati_terms(const MatrixXd& A, const MatrixXd& B, const MatrixXd& Q, const MatrixXd& R,
                    const Eigen::LLT<MatrixXd>& R_llt, const MatrixXd& N, const MatrixXd& P) {
  Terms t;
  t.K = R_llt.solve(B.transpose() * P + N.transpose());
  const MatrixXd PA = P * A;
  const MatrixXd KRK = t.K.transpose() * R * t.K;
  t.res = PA.transpose() + PA - KRK + Q;
  t.res = 0.5 * (t.res + t.res.transpose()).eval();
  const double denom = 2.0 * PA.norm() + KRK.norm() + Q.norm();
  t.rel = denom > 0.0 ? t.res.norm() / denom : 0.0;
  return t;
}

// CareSolution::relative_residual of (P, K) in the original coordinates; K = R^-1 (B'P + N'),
// so the cross term is inside K'RK.
double relative_residual(const MatrixXd& A, const MatrixXd& Q, const MatrixXd& R, const MatrixXd& P,
                         const MatrixXd& K) {
  const MatrixXd PA = P * A;
  const MatrixXd KRK = K.transpose() * R * K;
  const MatrixXd res = PA.transpose() + PA - KRK + Q;
  const double denom = 2.0 * PA.norm() + KRK.norm() + Q.norm();
  return denom > 0.0 ? res.norm() / denom : 0.0;
}

}  // namespace

CareSolution solve_care(const MatrixXd& A, const MatrixXd& B, const MatrixXd& Q_in,
                        const MatrixXd& R_in, const MatrixXd& N, CareRole role) {
  const Index n = A.rows();
  if (A.cols() != n) {
    throw InputError(
        fmt::format("solve_care: A must be square; found ({}, {})", A.rows(), A.cols()));
  }
  detail::check_shape("solve_care", A, "A", n, n);
  if (B.rows() != n) detail::check_shape("solve_care", B, "B", n, B.cols());
  const Index m = B.cols();
  detail::check_shape("solve_care", B, "B", n, m);
  detail::check_shape("solve_care", Q_in, "Q", n, n);
  detail::check_shape("solve_care", R_in, "R", m, m);
  detail::check_shape("solve_care", N, "N", n, m);
  if (n == 0 || m == 0) {
    throw InputError(
        fmt::format("solve_care: needs at least one state and one input; found "
                    "n = {}, m = {}",
                    n, m));
  }
  const MatrixXd Q = detail::symmetric_or_throw("solve_care", Q_in, "Q");
  const MatrixXd R = detail::symmetric_or_throw("solve_care", R_in, "R");
  {
    Eigen::SelfAdjointEigenSolver<MatrixXd> es(R, Eigen::EigenvaluesOnly);
    const double lmin = es.eigenvalues()(0), lmax = es.eigenvalues()(m - 1);
    if (!(lmin > static_cast<double>(m) * kEps * std::abs(lmax)) || !(lmax > 0.0)) {
      throw InputError(
          fmt::format("solve_care: R is not positive definite: eigenvalues in "
                      "[{:.6g}, {:.6g}] (the input weight must be R = R^T > 0)",
                      lmin, lmax));
    }
  }

  // Input scaling u = E u_s with E = diag(2^k) ~ diag(R)^-1/2: exact in floating point.
  Eigen::VectorXd e(m);
  for (Index j = 0; j < m; ++j) e(j) = detail::pow2(1.0 / std::sqrt(R(j, j)));
  const MatrixXd Rs = e.asDiagonal() * R * e.asDiagonal();
  const MatrixXd Bs = B * e.asDiagonal();
  const MatrixXd Ns = N * e.asDiagonal();
  const Eigen::LLT<MatrixXd> Rs_llt(Rs);
  if (Rs_llt.info() != Eigen::Success) {
    throw InputError("solve_care: R is not positive definite (Cholesky factorization failed)");
  }

  const MatrixXd RinvNt = Rs_llt.solve(Ns.transpose());
  const MatrixXd Ahat = A - Bs * RinvNt;
  const MatrixXd G = Bs * Rs_llt.solve(Bs.transpose());
  MatrixXd Qhat = Q - Ns * RinvNt;
  Qhat = 0.5 * (Qhat + Qhat.transpose()).eval();
  MatrixXd Qh;  // symmetric square root of Qhat
  {
    Eigen::SelfAdjointEigenSolver<MatrixXd> es(Qhat);
    const double lmin = es.eigenvalues()(0), lmax = es.eigenvalues()(n - 1);
    const double scale = Q.norm() + Ns.norm() * RinvNt.norm();
    if (lmin < -1e3 * static_cast<double>(n) * kEps * scale) {
      throw InputError(fmt::format(
          "solve_care: the cost weight [Q N; N^T R] is not positive semidefinite: Q - N R^-1 N^T "
          "has eigenvalue {:.6g} (largest {:.6g})",
          lmin, lmax));
    }
    Qh = es.eigenvectors() * es.eigenvalues().cwiseMax(0.0).cwiseSqrt().asDiagonal() *
         es.eigenvectors().transpose();
  }
  check_stabilizable_detectable(A, B, Ahat, Qh, role);

  // A problem that decouples exactly (detail::riccati_parts: e.g. the three axes of the
  // Frenet-frame error plant under diagonal weights) is solved part by part, so that P and K are
  // block diagonal in exact zeros. The Schur form of the whole Hamiltonian mixes parts whose
  // eigenvalues coincide (two identical axes) and leaves couplings of rounding size (~1e-22 against
  // gains of 1e8), which the loops built from K then carry: the measures (specs/hinf_norm.h) and
  // minimal realizations can no longer split them by axis.
  const auto solve_part = [role](const MatrixXd& Ap, const MatrixXd& Bp, const MatrixXd& Qp,
                                 const MatrixXd& Rp, const MatrixXd& Np) {
    return solve_care(Ap, Bp, Qp, Rp, Np, role);
  };
  const auto accept = [&](CareSolution& sol) {
    sol.relative_residual = relative_residual(A, Q, R, sol.P, sol.K);
    sol.closed_loop_poles = (A - B * sol.K).eigenvalues();
    return sol.relative_residual <= kCareResidualTol &&
           sol.closed_loop_poles.real().maxCoeff() < 0.0;
  };
  if (auto sol = detail::solve_by_parts<CareSolution>(A, B, Q, R, N, solve_part, accept))
    return *sol;

  const MatrixXd P0 = hamiltonian_schur_solution(Ahat, G, Qhat);

  // State scaling x = D x_s with D = diag(2^k) ~ diag(P0)^-1/2, so that P_s = D P D has unit
  // diagonal: with weights from 1e7 to 1e14 the entries of P span ~1e7, which the Newton
  // correction then resolves to rounding level relative to each entry's own size.
  const double pmax = P0.diagonal().cwiseAbs().maxCoeff();
  Eigen::VectorXd d = Eigen::VectorXd::Ones(n);
  if (pmax > 0.0) {
    for (Index i = 0; i < n; ++i) {
      d(i) = detail::pow2(1.0 / std::sqrt(std::max(std::abs(P0(i, i)), kEps * pmax)));
    }
  }
  const Eigen::VectorXd dinv = d.cwiseInverse();
  const MatrixXd At = dinv.asDiagonal() * A * d.asDiagonal();
  const MatrixXd Bt = dinv.asDiagonal() * Bs;
  const MatrixXd Qt = d.asDiagonal() * Q * d.asDiagonal();
  const MatrixXd Nt = d.asDiagonal() * Ns;
  MatrixXd Pt = d.asDiagonal() * P0 * d.asDiagonal();

  // Newton (Kleinman) steps in defect-correction form: A_c^T dP + dP A_c = -Ric(P).
  Terms t = riccati_terms(At, Bt, Qt, Rs, Rs_llt, Nt, Pt);
  MatrixXd best_P = Pt;
  Terms best = t;
  int steps = 0;
  constexpr int kMaxNewton = 12;
  for (int k = 0; k < kMaxNewton; ++k) {
    if (best.rel <= kEps) break;
    const MatrixXd Ac = At - Bt * t.K;
    MatrixXd dP;
    try {
      dP = solve_lyapunov(Ac.transpose(), t.res).X;
    } catch (const NumericalError&) {
      break;  // A_c singular in the Lyapunov sense: keep the best iterate, checked below
    }
    Pt += dP;
    Pt = 0.5 * (Pt + Pt.transpose()).eval();
    ++steps;
    const double prev = t.rel;
    t = riccati_terms(At, Bt, Qt, Rs, Rs_llt, Nt, Pt);
    if (t.rel < best.rel) {
      best = t;
      best_P = Pt;
    }
    // Quadratic convergence has ended once a step no longer halves the residual.
    if (!(t.rel < 0.5 * prev) || dP.norm() <= kEps * Pt.norm()) break;
  }

  CareSolution sol;
  sol.newton_steps = steps;
  const MatrixXd Ac_t = At - Bt * best.K;
  sol.closed_loop_poles = Ac_t.eigenvalues();
  sol.P = dinv.asDiagonal() * best_P * dinv.asDiagonal();
  sol.K = e.asDiagonal() * best.K * dinv.asDiagonal();
  // The residual is judged in the scaled coordinates, where rounding is uniform; the unscaled
  // figure is reported (it is the same up to rounding in forming it).
  sol.relative_residual = relative_residual(A, Q, R, sol.P, sol.K);
  if (!(best.rel <= kCareResidualTol) || !(sol.relative_residual <= kCareResidualTol)) {
    throw NumericalError(fmt::format(
        "solve_care: residual check failed after {} Newton steps: relative residual {:.3e} > "
        "{:.1e}",
        steps, std::max(best.rel, sol.relative_residual), kCareResidualTol));
  }
  {
    Eigen::SelfAdjointEigenSolver<MatrixXd> es(best_P, Eigen::EigenvaluesOnly);
    const double lmin = es.eigenvalues()(0), lmax = es.eigenvalues()(n - 1);
    if (lmin < -1e3 * static_cast<double>(n) * kEps * std::max(lmax, 1.0)) {
      throw NumericalError(fmt::format(
          "solve_care: solution is not positive semidefinite (scaled eigenvalues in [{:.3e}, "
          "{:.3e}])",
          lmin, lmax));
    }
  }
  const double max_re = sol.closed_loop_poles.real().maxCoeff();
  if (!(max_re < 0.0)) {
    throw NumericalError(fmt::format(
        "solve_care: closed loop A - B K is not stable (largest real part of its poles {:.6g})",
        max_re));
  }
  return sol;
}

CareSolution solve_care(const MatrixXd& A, const MatrixXd& B, const MatrixXd& Q,
                        const MatrixXd& R) {
  return solve_care(A, B, Q, R, MatrixXd::Zero(A.rows(), B.cols()));
}

}  // namespace ccs
