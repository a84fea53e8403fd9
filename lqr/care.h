#pragma once
// Continuous-time algebraic Riccati equation (CARE) of the LQR problem
//
//   A^T P + P A - (P B + N) R^-1 (B^T P + N^T) + Q = 0,
//
// whose stabilizing solution P gives the LQR gain K = R^-1 (B^T P + N^T) for u = -K x, which
// minimizes the integral of x^T Q x + 2 x^T N u + u^T R u. Sizes: A n x n, B n x m, Q n x n,
// R m x m, N n x m. Units follow the state and input (P has units of cost / (state)^2).

#include <Eigen/Core>

namespace ccs {

struct CareSolution {
  Eigen::MatrixXd P;                   // n x n stabilizing solution, symmetric PSD
  Eigen::MatrixXd K;                   // m x n gain R^-1 (B^T P + N^T), for u = -K x
  Eigen::VectorXcd closed_loop_poles;  // eigenvalues of A - B K, all in Re < 0
  // ||Ric(P)||_F / (||A^T P||_F + ||P A||_F + ||K^T R K||_F + ||Q||_F), in the original
  // (unscaled) coordinates; at most kCareResidualTol.
  double relative_residual = 0.0;
  int newton_steps = 0;  // Newton (Kleinman) refinement steps taken after the Schur solution
};

/// Solves the CARE above for its stabilizing solution (cross term N = 0).
/// Method: input scaling to unit diag(R); ordered real Schur form (LAPACK dgebal + dgees) of the
/// Hamiltonian [A - B R^-1 N^T, -B R^-1 B^T; -(Q - N R^-1 N^T), -(A - B R^-1 N^T)^T] for an
/// initial P; then a diagonal state scaling that brings diag(P) to one, and Newton steps in
/// defect-correction form (A_c^T dP + dP A_c = -Ric(P), A_c = A - B K) until the correction
/// stagnates at rounding level. The result is checked: residual, symmetry, P >= 0, A - B K
/// Hurwitz. A problem whose states and inputs split into parts that no nonzero entry of A, B,
/// Q, R or N couples is solved part by part (P and K block diagonal in exact zeros), after the
/// whole problem's validation; the assembled solution's residual and closed loop are checked
/// again, and where a part fails a check of its own or the assembly fails these, the whole
/// problem is solved as one (so that such an input gets what it did before).
/// Preconditions: R = R^T > 0; [Q N; N^T R] >= 0; (A, B) stabilizable; (Q - N R^-1 N^T, A)
/// detectable (every mode with Re >= 0 is seen by the cost).
/// @throws InputError for wrong sizes (python-control style message), NaN/inf, Q or R not
///         symmetric, R not positive definite, [Q N; N^T R] not PSD, (A, B) not stabilizable,
///         (Q, A) not detectable (naming the offending eigenvalue).
/// @throws NumericalError if the Hamiltonian has eigenvalues on the imaginary axis, or the
///         residual / PSD / stability check fails after refinement.
[[nodiscard]] CareSolution solve_care(const Eigen::MatrixXd& A, const Eigen::MatrixXd& B,
                                      const Eigen::MatrixXd& Q, const Eigen::MatrixXd& R);

/// Whose Riccati equation solve_care solves, for the words of its refusals only: kControl an
/// LQR's; kFilter a Kalman filter's, given as the control equation of the dual system
/// (A^T, C^T, B_w W B_w^T, V), whose "not stabilizable" is a mode the measurements do not see
/// and whose "not detectable" is a mode the process noise does not reach.
enum class CareRole { kControl, kFilter };

/// As above with the cross term N (n x m).
[[nodiscard]] CareSolution solve_care(const Eigen::MatrixXd& A, const Eigen::MatrixXd& B,
                                      const Eigen::MatrixXd& Q, const Eigen::MatrixXd& R,
                                      const Eigen::MatrixXd& N, CareRole role = CareRole::kControl);

/// Relative residual accepted by solve_care (measured as in CareSolution::relative_residual).
/// Newton refinement reaches O(n eps) on well-posed problems; 1e-10 flags genuine trouble.
inline constexpr double kCareResidualTol = 1e-10;

}  // namespace ccs
