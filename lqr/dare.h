#pragma once
// Discrete-time algebraic Riccati equation (DARE) of the discrete LQR problem
//
//   A^T P A - P - (A^T P B + N) (R + B^T P B)^-1 (B^T P A + N^T) + Q = 0,
//
// whose stabilizing solution P gives K = (R + B^T P B)^-1 (B^T P A + N^T) for u[k] = -K x[k],
// which minimizes sum_k x^T Q x + 2 x^T N u + u^T R u for x[k+1] = A x[k] + B u[k]. And the
// sampled-cost LQR (MATLAB's lqrd): the continuous LQR cost integrated exactly over each period
// of a zero-order hold, which makes the discrete problem the continuous one restricted to held
// inputs.

#include <Eigen/Core>

namespace ccs {

struct DareSolution {
  Eigen::MatrixXd P;                   // n x n stabilizing solution, symmetric PSD
  Eigen::MatrixXd K;                   // m x n gain, u[k] = -K x[k]
  Eigen::VectorXcd closed_loop_poles;  // eigenvalues of A - B K, all inside the unit circle
  // ||Res(P)||_F / (||A^T P A||_F + ||P||_F + ||K^T (R + B^T P B) K||_F + ||Q||_F), in the
  // original coordinates; at most kDareResidualTol.
  double relative_residual = 0.0;
  int newton_steps = 0;  // Newton (Hewer) refinement steps after the Schur solution
};

/// Solves the DARE above for its stabilizing solution. Method: input scaling to unit diag(R);
/// SLICOT SB02OD (DICO = 'D', generalized Schur method on the extended pencil, so a singular A
/// is fine) for an initial P; a diagonal state scaling that brings diag(P) to one; Newton steps
/// in defect-correction form (A_c^T dP A_c - dP + Res(P) = 0, A_c = A - B K, by
/// solve_discrete_lyapunov) until the correction stagnates. Checked: residual, P >= 0, A - B K
/// Schur stable (spectral radius < 1). A DARE that decouples exactly is solved part by part,
/// as solve_care does (P and K block diagonal in exact zeros; the whole solution checked again,
/// the whole solved as one where a part or the assembly fails a check).
/// Preconditions: R = R^T > 0, [Q N; N^T R] >= 0, (A, B) stabilizable, (Q, A) detectable.
/// @throws InputError for wrong sizes, NaN/inf, Q or R not symmetric, R not positive definite.
/// @throws NumericalError if SB02OD fails (no stabilizing solution: a mode on the unit circle
///         unseen by the cost or not reachable) or a check fails after refinement.
[[nodiscard]] DareSolution solve_dare(const Eigen::MatrixXd& A, const Eigen::MatrixXd& B,
                                      const Eigen::MatrixXd& Q, const Eigen::MatrixXd& R,
                                      const Eigen::MatrixXd& N);

/// Relative residual accepted by solve_dare.
inline constexpr double kDareResidualTol = 1e-10;

/// The sampled cost of a continuous LQR problem over one period T of a zero-order hold:
///   [Q_d N_d; N_d^T R_d] = int_0^T F(t)^T [Q N; N^T R] F(t) dt,  F(t) = expm([A B; 0 0] t),
/// so that sum_k [x;u][k]^T W_d [x;u][k] is the continuous cost int x^T Q x + 2 x^T N u + u^T R u
/// dt of the held input, exactly. Computed by composite 12-point Gauss-Legendre quadrature of
/// the definition (F(t) from discretize_zoh, in balanced coordinates), on panels short enough
/// that the integrand is a polynomial of degree < 24 to rounding (||A_bal|| h <= 1/4; the panel
/// starts propagated by products of F(h)); symmetrized. NumericalError beyond 1e6 panels.
struct SampledCost {
  Eigen::MatrixXd Ad, Bd;      // ZOH discretization of (A, B) at T
  Eigen::MatrixXd Qd, Rd, Nd;  // the sampled cost
};
/// @throws InputError if T <= 0 or the sizes do not fit.
[[nodiscard]] SampledCost sampled_cost(const Eigen::MatrixXd& A, const Eigen::MatrixXd& B,
                                       const Eigen::MatrixXd& Q, const Eigen::MatrixXd& R,
                                       const Eigen::MatrixXd& N, double T);

/// The sampled-cost LQR (lqrd): the DARE of sampled_cost(A, B, Q, R, N, T). u[k] = -K x[k] held
/// over [kT, (k+1)T) minimizes the continuous cost among held inputs; x0^T P x0 is that cost.
/// N may be empty (no cross term). @throws as sampled_cost and solve_dare.
[[nodiscard]] DareSolution lqr_sampled(const Eigen::MatrixXd& A, const Eigen::MatrixXd& B,
                                       const Eigen::MatrixXd& Q, const Eigen::MatrixXd& R,
                                       const Eigen::MatrixXd& N, double T);

}  // namespace ccs
