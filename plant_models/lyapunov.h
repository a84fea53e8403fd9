#pragma once
// Continuous-time Lyapunov equation A X + X A^T + Q = 0 (Bartels-Stewart: real Schur form of A
// by LAPACK dgees, then the quasi-triangular Sylvester equation by LAPACK dtrsyl), and its
// discrete-time form A X A^T - X + Q = 0 (SLICOT SB03MD).

#include <Eigen/Core>

namespace ccs {

struct LyapunovSolution {
  Eigen::MatrixXd X;         // n x n solution; symmetric when Q is
  double relative_residual;  // ||A X + X A^T + Q||_F / (2 ||A||_F ||X||_F + ||Q||_F)
};

/// Solves A X + X A^T + Q = 0 for X. A and Q are n x n (n = 0 gives an empty X). A unique
/// solution needs lambda_i(A) + lambda_j(A) != 0 for all i, j (e.g. A Hurwitz). For the
/// controllability Gramian pass (A, B B^T); for the observability Gramian (A^T, C^T C).
/// The solution is checked: relative_residual <= kLyapunovResidualTol.
/// @throws InputError if the sizes do not fit or an entry is NaN/inf.
/// @throws NumericalError if the Schur form fails, the equation is (numerically) singular
///         (lambda_i + lambda_j ~ 0), or the residual check fails.
[[nodiscard]] LyapunovSolution solve_lyapunov(const Eigen::MatrixXd& A, const Eigen::MatrixXd& Q);

/// Solves the discrete (Stein) equation A X A^T - X + Q = 0 for X by SLICOT SB03MD (DICO = 'D',
/// Bartels-Stewart on the real Schur form). A unique solution needs lambda_i(A) lambda_j(A) != 1
/// (e.g. A Schur stable, spectral radius < 1). For the controllability Gramian of
/// x[k+1] = A x[k] + B u[k] pass (A, B B^T); for the observability Gramian (A^T, C^T C).
/// relative_residual = ||A X A^T - X + Q||_F / (||A||_F^2 ||X||_F + ||X||_F + ||Q||_F) is
/// checked against kLyapunovResidualTol.
/// @throws InputError if the sizes do not fit or an entry is NaN/inf.
/// @throws NumericalError if SB03MD fails (nearly reciprocal eigenvalues) or the residual
///         check fails.
[[nodiscard]] LyapunovSolution solve_discrete_lyapunov(const Eigen::MatrixXd& A,
                                                       const Eigen::MatrixXd& Q);

/// Residual threshold of solve_lyapunov, relative to the sizes of the terms. Bartels-Stewart is
/// backward stable, so residuals are O(n eps); 1e-11 leaves room for n up to ~100.
inline constexpr double kLyapunovResidualTol = 1e-11;

}  // namespace ccs
