#pragma once
// Input checks and exact scalings shared by the Riccati solvers (internal to lqr/).

#include <fmt/format.h>

#include <Eigen/Core>
#include <algorithm>
#include <cmath>
#include <cstddef>
#include <limits>
#include <vector>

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

/// The parts of a Riccati equation (CARE or DARE) that no entry of A, B, Q, R or N couples:
/// the connected components of the graph on the n states and m inputs whose edges are the
/// nonzero entries (exact zeros only). Each part's states and inputs ascending; one part when
/// nothing decouples, none when some part has no state or no input (no equation of its own).
struct RiccatiPart {
  std::vector<Eigen::Index> states, inputs;
};

inline std::vector<RiccatiPart> riccati_parts(const Eigen::MatrixXd& A, const Eigen::MatrixXd& B,
                                              const Eigen::MatrixXd& Q, const Eigen::MatrixXd& R,
                                              const Eigen::MatrixXd& N) {
  const Eigen::Index n = A.rows(), m = B.cols();
  std::vector<Eigen::Index> parent(static_cast<std::size_t>(n + m));
  for (Eigen::Index i = 0; i < n + m; ++i) parent[static_cast<std::size_t>(i)] = i;
  const auto root = [&](Eigen::Index i) {
    while (parent[static_cast<std::size_t>(i)] != i)
      i = parent[static_cast<std::size_t>(i)] =
          parent[static_cast<std::size_t>(parent[static_cast<std::size_t>(i)])];
    return i;
  };
  const auto join = [&](Eigen::Index a, Eigen::Index b) {
    a = root(a), b = root(b);
    if (a != b) parent[static_cast<std::size_t>(std::max(a, b))] = std::min(a, b);
  };
  for (Eigen::Index j = 0; j < n; ++j)
    for (Eigen::Index i = 0; i < n; ++i)
      if (A(i, j) != 0.0 || Q(i, j) != 0.0) join(i, j);
  for (Eigen::Index k = 0; k < m; ++k)
    for (Eigen::Index i = 0; i < n; ++i)
      if (B(i, k) != 0.0 || N(i, k) != 0.0) join(i, n + k);
  for (Eigen::Index l = 0; l < m; ++l)
    for (Eigen::Index k = 0; k < m; ++k)
      if (R(k, l) != 0.0) join(n + k, n + l);
  std::vector<RiccatiPart> parts;
  std::vector<Eigen::Index> part_of(static_cast<std::size_t>(n + m), -1);
  for (Eigen::Index i = 0; i < n + m; ++i) {
    const Eigen::Index r = root(i);
    if (part_of[static_cast<std::size_t>(r)] < 0) {
      part_of[static_cast<std::size_t>(r)] = static_cast<Eigen::Index>(parts.size());
      parts.emplace_back();
    }
    RiccatiPart& part = parts[static_cast<std::size_t>(part_of[static_cast<std::size_t>(r)])];
    (i < n ? part.states : part.inputs).push_back(i < n ? i : i - n);
  }
  for (const RiccatiPart& part : parts)
    if (part.states.empty() || part.inputs.empty()) return {};
  return parts;
}

/// P (n x n) and K (m x n) assembled from each part's solve(A_p, B_p, Q_p, R_p, N_p), block
/// diagonal in exact zeros, newton_steps the largest of the parts'. An exception of a part's
/// solve propagates (the solvers then solve the whole problem as one).
template <class Solution, class Solve>
Solution assemble_parts(const std::vector<RiccatiPart>& parts, const Eigen::MatrixXd& A,
                        const Eigen::MatrixXd& B, const Eigen::MatrixXd& Q,
                        const Eigen::MatrixXd& R, const Eigen::MatrixXd& N, Solve&& solve) {
  Solution sol;
  sol.P = Eigen::MatrixXd::Zero(A.rows(), A.rows());
  sol.K = Eigen::MatrixXd::Zero(B.cols(), A.rows());
  for (const RiccatiPart& part : parts) {
    const Solution sub =
        solve(A(part.states, part.states), B(part.states, part.inputs), Q(part.states, part.states),
              R(part.inputs, part.inputs), N(part.states, part.inputs));
    sol.P(part.states, part.states) = sub.P;
    sol.K(part.inputs, part.states) = sub.K;
    sol.newton_steps = std::max(sol.newton_steps, sub.newton_steps);
  }
  return sol;
}

}  // namespace ccs::detail
