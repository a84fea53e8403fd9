#pragma once
// Internal to specs/: a Gramian's trace to double precision, shared by h2_norm (measures.cpp)
// and h2_norm_sampled (measures_sampled.cpp).

#include <Eigen/Core>
#include <utility>

namespace ccs::specs_detail {

struct GramianTrace {
  double value = 0.0;        // trace(C W* C') for the exact Gramian W*, to first order in W's error
  double correction = 0.0;   // the first-order part, trace(W_dual R)
  Eigen::MatrixXd residual;  // R = A W + W A' + B B' (continuous) or A W A' - W + B B' (discrete)
};

/// trace(C W* C') where W* solves A W + W A' + B B' = 0 (continuous) or A W A' - W + B B' = 0
/// (discrete), from a computed W and a computed dual Gramian W_dual (A' Y + Y A + C' C = 0, or
/// A' Y A - Y + C' C = 0). Everything whose rounding would not be an error of W is in
/// double-double (dd_gemm): B B' and the residual R, and trace(C W C') itself, so that
/// cancellation (a mode B excites strongly and C sees only faintly) costs nothing. Then
/// trace(C W* C') = trace(C W C') + trace(Y* R) exactly, and with the computed W_dual for Y*
/// the error is second order: (error of W_dual) x (error of W). A caller whose correction is
/// not small refines W (W + the solution for R) and calls again.
/// Preconditions: A, W and W_dual are n x n, B has n rows, C has n columns.
[[nodiscard]] GramianTrace gramian_trace(const Eigen::MatrixXd& A, const Eigen::MatrixXd& B,
                                         const Eigen::MatrixXd& C, const Eigen::MatrixXd& W,
                                         const Eigen::MatrixXd& W_dual, bool discrete);

/// Both traces of the H2 norm, trace(C Wc* C') and trace(B' Wo* B), by gramian_trace, from the
/// computed Gramians Wc (of A, B) and Wo (of A', C'). While either first-order correction
/// exceeds 1e-12 of its trace, each Gramian is refined by the Lyapunov solution for its
/// residual, as long as the corrections keep shrinking (without it a strongly non-normal chain
/// kept 7.8e-11 of error).
/// @throws NumericalError if a refining Lyapunov solve fails its checks, or the corrections
///         stall above 1e-10 of the traces (the value would not be accurate to that).
[[nodiscard]] std::pair<double, double> refined_gramian_traces(const Eigen::MatrixXd& A,
                                                               const Eigen::MatrixXd& B,
                                                               const Eigen::MatrixXd& C,
                                                               Eigen::MatrixXd& Wc,
                                                               Eigen::MatrixXd& Wo, bool discrete);

}  // namespace ccs::specs_detail
