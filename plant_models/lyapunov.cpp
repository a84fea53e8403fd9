#include "plant_models/lyapunov.h"

#include <fmt/format.h>

#include <Eigen/Dense>
#include <algorithm>
#include <cstddef>
#include <vector>

#include "plant_models/errors.h"

extern "C" {
// LAPACK (Fortran) prototypes; the trailing size_t are gfortran's hidden CHARACTER lengths.
void dgees_(const char* jobvs, const char* sort, int (*select)(const double*, const double*),
            const int* n, double* a, const int* lda, int* sdim, double* wr, double* wi, double* vs,
            const int* ldvs, double* work, const int* lwork, int* bwork, int* info, std::size_t,
            std::size_t);
void dtrsyl_(const char* trana, const char* tranb, const int* isgn, const int* m, const int* n,
             const double* a, const int* lda, const double* b, const int* ldb, double* c,
             const int* ldc, double* scale, int* info, std::size_t, std::size_t);
// SLICOT: op(A)' X op(A) - X = scale C (DICO = 'D').
void sb03md_(const char* dico, const char* job, const char* fact, const char* trana, const int* n,
             double* a, const int* lda, double* u, const int* ldu, double* c, const int* ldc,
             double* scale, double* sep, double* ferr, double* wr, double* wi, int* iwork,
             double* dwork, const int* ldwork, int* info, std::size_t, std::size_t, std::size_t,
             std::size_t);
}

namespace ccs {

namespace {

void check_finite(const Eigen::MatrixXd& M, const char* name) {
  if (!M.allFinite()) {
    throw InputError(fmt::format("solve_lyapunov: {} holds NaN or inf", name));
  }
}

}  // namespace

LyapunovSolution solve_lyapunov(const Eigen::MatrixXd& A, const Eigen::MatrixXd& Q) {
  const Eigen::Index n = A.rows();
  if (A.cols() != n) {
    throw InputError(
        fmt::format("solve_lyapunov: A must be square; found ({}, {})", A.rows(), A.cols()));
  }
  if (Q.rows() != n || Q.cols() != n) {
    throw InputError(fmt::format(
        "solve_lyapunov: incompatible dimensions of Q; expected ({}, {}) but found ({}, {})", n, n,
        Q.rows(), Q.cols()));
  }
  check_finite(A, "A");
  check_finite(Q, "Q");
  if (n == 0) return {Eigen::MatrixXd(0, 0), 0.0};

  // Real Schur form A = U T U^T (dgees returns T in the Schur canonical form dtrsyl needs).
  const int ni = static_cast<int>(n);
  Eigen::MatrixXd T = A;
  Eigen::MatrixXd U(n, n);
  std::vector<double> wr(n), wi(n);
  int sdim = 0, info = 0;
  int lwork = -1;
  double work_query = 0.0;
  dgees_("V", "N", nullptr, &ni, T.data(), &ni, &sdim, wr.data(), wi.data(), U.data(), &ni,
         &work_query, &lwork, nullptr, &info, 1, 1);
  lwork = static_cast<int>(work_query);
  std::vector<double> work(static_cast<std::size_t>(lwork));
  dgees_("V", "N", nullptr, &ni, T.data(), &ni, &sdim, wr.data(), wi.data(), U.data(), &ni,
         work.data(), &lwork, nullptr, &info, 1, 1);
  if (info != 0) {
    throw NumericalError(
        fmt::format("solve_lyapunov: real Schur form of A failed (dgees info = {})", info));
  }

  // T Y + Y T^T = -U^T Q U, then X = U Y U^T.
  Eigen::MatrixXd Y = -(U.transpose() * Q * U);
  const int isgn = 1;
  double scale = 1.0;
  dtrsyl_("N", "T", &isgn, &ni, &ni, T.data(), &ni, T.data(), &ni, Y.data(), &ni, &scale, &info, 1,
          1);
  if (info < 0) {
    throw NumericalError(fmt::format("solve_lyapunov: dtrsyl argument {} invalid", -info));
  }
  if (info == 1 || scale == 0.0) {
    throw NumericalError(
        "solve_lyapunov: A and -A^T have (nearly) common eigenvalues, so A X + X A^T + Q = 0 "
        "has no unique solution (is A Hurwitz?)");
  }
  LyapunovSolution sol;
  sol.X = U * (Y / scale) * U.transpose();
  if (Q == Q.transpose()) {  // exact symmetry of Q: X is symmetric in exact arithmetic
    sol.X = 0.5 * (sol.X + sol.X.transpose()).eval();
  }
  if (!sol.X.allFinite()) {
    throw NumericalError(
        "solve_lyapunov: solution overflowed (A nearly singular in the sense "
        "lambda_i + lambda_j ~ 0)");
  }
  const double denom = 2.0 * A.norm() * sol.X.norm() + Q.norm();
  const double res = (A * sol.X + sol.X * A.transpose() + Q).norm();
  sol.relative_residual = denom > 0.0 ? res / denom : 0.0;
  if (!(sol.relative_residual <= kLyapunovResidualTol)) {
    throw NumericalError(fmt::format(
        "solve_lyapunov: residual check failed, relative residual {:.3e} > {:.1e} (the equation "
        "is ill-conditioned: A has eigenvalues with lambda_i + lambda_j ~ 0)",
        sol.relative_residual, kLyapunovResidualTol));
  }
  return sol;
}

LyapunovSolution solve_discrete_lyapunov(const Eigen::MatrixXd& A, const Eigen::MatrixXd& Q) {
  const Eigen::Index n = A.rows();
  if (A.cols() != n)
    throw InputError(fmt::format("solve_discrete_lyapunov: A must be square; found ({}, {})",
                                 A.rows(), A.cols()));
  if (Q.rows() != n || Q.cols() != n)
    throw InputError(
        fmt::format("solve_discrete_lyapunov: incompatible dimensions of Q; expected "
                    "({}, {}) but found ({}, {})",
                    n, n, Q.rows(), Q.cols()));
  check_finite(A, "A");
  check_finite(Q, "Q");
  if (n == 0) return {Eigen::MatrixXd(0, 0), 0.0};
  // TRANA = 'T': op(A) = A^T, so SB03MD solves A X A^T - X = scale C; C = -Q.
  const int ni = static_cast<int>(n);
  Eigen::MatrixXd a = A, u(n, n), c = -0.5 * (Q + Q.transpose());
  std::vector<double> wr(n), wi(n);
  std::vector<int> iwork(static_cast<std::size_t>(n * n));
  const int ldwork = static_cast<int>(std::max<Eigen::Index>(1, 2 * n * n + 3 * n));
  std::vector<double> dwork(static_cast<std::size_t>(ldwork));
  double scale = 1.0, sep = 0.0, ferr = 0.0;
  int info = 0;
  sb03md_("D", "X", "N", "T", &ni, a.data(), &ni, u.data(), &ni, c.data(), &ni, &scale, &sep, &ferr,
          wr.data(), wi.data(), iwork.data(), dwork.data(), &ldwork, &info, 1, 1, 1, 1);
  if (info < 0)
    throw NumericalError(fmt::format("solve_discrete_lyapunov: SB03MD argument {} invalid", -info));
  if (info > 0 || scale == 0.0)
    throw NumericalError(fmt::format(
        "solve_discrete_lyapunov: SB03MD failed (info = {}): A has (nearly) reciprocal "
        "eigenvalues, so A X A^T - X + Q = 0 has no unique solution (is A Schur stable?)",
        info));
  LyapunovSolution sol;
  sol.X = c / scale;
  sol.X = 0.5 * (sol.X + sol.X.transpose()).eval();
  if (!sol.X.allFinite()) throw NumericalError("solve_discrete_lyapunov: the solution overflowed");
  const double an = A.norm();
  const double denom = (an * an + 1.0) * sol.X.norm() + Q.norm();
  const double res = (A * sol.X * A.transpose() - sol.X + Q).norm();
  sol.relative_residual = denom > 0.0 ? res / denom : 0.0;
  if (!(sol.relative_residual <= kLyapunovResidualTol))
    throw NumericalError(fmt::format(
        "solve_discrete_lyapunov: residual check failed, relative residual {:.3e} > {:.1e} (the "
        "equation is ill-conditioned: A has eigenvalues with lambda_i lambda_j ~ 1)",
        sol.relative_residual, kLyapunovResidualTol));
  return sol;
}

}  // namespace ccs
