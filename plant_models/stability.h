#pragma once
// The project's one definition of "stable", used wherever stability decides something: the
// closed loop of a sample or of K* (Eq. 47), the measures (defined for stable maps only), the
// sampled loop at the servo rate, and the verification.
//
// A pole counts as stable when it lies inside the stability region WITH A MARGIN:
//   continuous time, pole s:    Re s     < -(kDampingMargin |s|     + kRoundingMargin rho)
//   discrete time,   pole z:    log |z|  < -(kDampingMargin |log z| + kRoundingMargin)
// with rho the spectral radius of A. The discrete rule is the continuous one applied to the
// equivalent pole s T = log z, so a loop and its sampled version are judged alike.
// Why these numbers: a mode with damping ratio below 1e-8 rings for more than 1e7 periods and
// amplifies its input by more than 5e7; its computed real part is no longer distinguishable
// from the rounding of the eigenvalue solver on a realistic model, so the loop is reported as
// marginal rather than measured. 1000 ulps of rho is the absolute resolution of the balanced
// eigenvalue problem (LAPACK dgeev, error ~ eps ||A|| per eigenvalue for a balanced A).
// Lightly damped modes down to a damping ratio of 1e-7 are stable by this rule and measured.
//
// Eigenvalues always come from LAPACK dgeev, which balances (permutes and scales) the matrix
// first; Eigen's unbalanced EigenSolver fails to converge on rare badly scaled loops.

#include <Eigen/Core>
#include <complex>
#include <string>

namespace ccs {

inline constexpr double kDampingMargin = 1e-8;
inline constexpr double kRoundingMargin = 1e3 * 2.220446049250313e-16;

/// Eigenvalues of a real square matrix by LAPACK dgeev (balanced). Real eigenvalues have an
/// imaginary part of exactly 0; complex pairs are adjacent, positive imaginary part first.
/// @throws NumericalError if A holds NaN/inf or the QR algorithm does not converge.
[[nodiscard]] Eigen::VectorXcd eigenvalues_balanced(const Eigen::MatrixXd& A);

enum class StabilityClass {
  kStable,    ///< every pole inside the region with the margin above
  kMarginal,  ///< no pole outside, but one within the margin of the boundary
  kUnstable,  ///< a pole on or outside the boundary (Re s >= 0, |z| >= 1)
};

struct Stability {
  StabilityClass status = StabilityClass::kStable;
  Eigen::VectorXcd poles;  // all eigenvalues of A (continuous: rad/s; discrete: z)
  /// continuous: max Re s (rad/s, -inf without states); discrete: spectral radius (0 without
  /// states).
  double abscissa = 0.0;
  std::string message;  // empty when stable; else names the offending poles

  [[nodiscard]] bool stable() const { return status == StabilityClass::kStable; }
};

/// Stability of x_dot = A x by the rule above.
[[nodiscard]] Stability continuous_stability(const Eigen::MatrixXd& A);

/// Stability of x[k+1] = A x[k] by the rule above.
[[nodiscard]] Stability discrete_stability(const Eigen::MatrixXd& A);

/// "s = -187.938" or "s = -1.2+3.4j": a pole for a message, with an imaginary part below 1e-9
/// of its magnitude (rounding of a near-double real eigenvalue) printed as 0.
[[nodiscard]] std::string format_pole(std::complex<double> p, const char* var = "s");

}  // namespace ccs
