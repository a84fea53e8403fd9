#pragma once
// Internal to specs/: the first-order correction of a trace through a Gramian, shared by
// h2_norm (measures.cpp) and h2_norm_sampled (measures_sampled.cpp).

#include <Eigen/Core>

namespace ccs::specs_detail {

/// trace(W_dual R) with R = A W + W A' + Q (continuous) or A W A' - W + Q (discrete) the
/// residual of the computed Gramian W, evaluated in double-double (dd_gemm), so that R is
/// accurate to double precision relative to itself. For the exact W* = W + dX,
/// trace(M dX) = trace(W_dual* R) when W_dual* solves the dual equation with M on its right
/// (A' Y + Y A + M = 0, or A' Y A - Y + M = 0); a computed W_dual makes the error second order.
/// So trace(M W) + this is trace(M W*) up to (error of W_dual) x (error of W), where trace(M W)
/// alone carries the Lyapunov solver's whole error (1.6e-9 relative on a review's 12-state loop).
/// Preconditions: A, W, Q and W_dual are n x n.
[[nodiscard]] double gramian_trace_correction(const Eigen::MatrixXd& A, const Eigen::MatrixXd& W,
                                              const Eigen::MatrixXd& Q,
                                              const Eigen::MatrixXd& W_dual, bool discrete);

}  // namespace ccs::specs_detail
