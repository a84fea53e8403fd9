#pragma once
// Input checks and exact scalings shared by the Riccati solvers (internal to lqr/).

#include <fmt/format.h>

#include <Eigen/Core>
#include <algorithm>
#include <cmath>
#include <cstddef>
#include <exception>
#include <limits>
#include <optional>
#include <vector>

#include "plant_models/errors.h"
#include "plant_models/state_space.h"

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
  // decoupled_blocks' graph on a system with the equation's structure: A's and Q's entries
  // between states, B's and N's between states and inputs, and R's between inputs through one
  // auxiliary output per input (D = |R|, whose diagonal R > 0 fills). |x| + |y| is zero only
  // where both are.
  const StateSpace graph{A.cwiseAbs() + Q.cwiseAbs(), B.cwiseAbs() + N.cwiseAbs(),
                         Eigen::MatrixXd::Zero(B.cols(), A.rows()), R.cwiseAbs()};
  std::vector<RiccatiPart> parts;
  for (const DecoupledBlock& b : decoupled_blocks(graph)) {
    if (b.states.empty() || b.inputs.empty()) return {};
    parts.push_back({b.states, b.inputs});
  }
  return parts;
}

/// The solution of an equation that decouples (riccati_parts), part by part: P and K block
/// diagonal in exact zeros from each part's solve(A_p, B_p, Q_p, R_p, N_p), newton_steps the
/// largest of the parts'; `accept(sol)` fills the whole solution's residual and closed-loop
/// poles and says whether they pass the whole problem's checks. Empty when the equation does
/// not decouple, when a part's solve throws (its thresholds are the part's, not the whole's)
/// or when `accept` refuses: the caller then solves the whole problem as one, so that such an
/// input gets the same solution or the same error as without the parts. Call it after the
/// whole problem's validation.
template <class Solution, class Solve, class Accept>
std::optional<Solution> solve_by_parts(const Eigen::MatrixXd& A, const Eigen::MatrixXd& B,
                                       const Eigen::MatrixXd& Q, const Eigen::MatrixXd& R,
                                       const Eigen::MatrixXd& N, Solve&& solve, Accept&& accept) {
  const std::vector<RiccatiPart> parts = riccati_parts(A, B, Q, R, N);
  if (parts.size() < 2) return std::nullopt;
  Solution sol;
  sol.P = Eigen::MatrixXd::Zero(A.rows(), A.rows());
  sol.K = Eigen::MatrixXd::Zero(B.cols(), A.rows());
  try {
    for (const RiccatiPart& part : parts) {
      const Solution sub = solve(A(part.states, part.states), B(part.states, part.inputs),
                                 Q(part.states, part.states), R(part.inputs, part.inputs),
                                 N(part.states, part.inputs));
      sol.P(part.states, part.states) = sub.P;
      sol.K(part.inputs, part.states) = sub.K;
      sol.newton_steps = std::max(sol.newton_steps, sub.newton_steps);
    }
  } catch (const std::exception&) {
    return std::nullopt;
  }
  if (!accept(sol)) return std::nullopt;
  return sol;
}

}  // namespace ccs::detail
