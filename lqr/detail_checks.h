#pragma once
// Input checks and exact scalings shared by the Riccati solvers (internal to lqr/).

#include <fmt/format.h>

#include <Eigen/Core>
#include <cmath>
#include <limits>

#include "plant_models/errors.h"

namespace ccs::detail {

/// Throws InputError "<fn>: incompatible dimensions of <name> ..." or "... holds NaN or inf".
inline void check_shape(const char* fn, const Eigen::MatrixXd& M, const char* name,
                        Eigen::Index rows, Eigen::Index cols) {
  if (M.rows() != rows || M.cols() != cols)
    throw InputError(fmt::format(
        "{}: incompatible dimensions of {} matrix; expected ({}, {}) but found ({}, {})", fn, name,
        rows, cols, M.rows(), M.cols()));
  if (!M.allFinite()) throw InputError(fmt::format("{}: {} holds NaN or inf", fn, name));
}

/// The symmetric part of M, or InputError if M is not symmetric to rounding.
inline Eigen::MatrixXd symmetric_or_throw(const char* fn, const Eigen::MatrixXd& M,
                                          const char* name) {
  const double asym = (M - M.transpose()).norm();
  if (asym > 100.0 * std::numeric_limits<double>::epsilon() * M.norm())
    throw InputError(
        fmt::format("{}: {} must be symmetric; ||{} - {}^T||_F = {:.3e} relative to ||{}||_F = "
                    "{:.3e}",
                    fn, name, name, name, asym, name, M.norm()));
  return 0.5 * (M + M.transpose());
}

/// Nearest power of two, so that diagonal scalings by it are exact in floating point.
inline double pow2(double x) { return std::exp2(std::round(std::log2(x))); }

}  // namespace ccs::detail
