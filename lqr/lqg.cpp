#include "lqr/lqg.h"

#include <fmt/format.h>

#include <string>

#include "plant_models/errors.h"

namespace ccs {

LqgSolution lqg(const Eigen::MatrixXd& A, const Eigen::MatrixXd& B_w, const Eigen::MatrixXd& B_u,
                const Eigen::MatrixXd& C_y, const Eigen::MatrixXd& D_yu, const Eigen::MatrixXd& Q,
                const Eigen::MatrixXd& R, const Eigen::MatrixXd& W, const Eigen::MatrixXd& V) {
  const Eigen::Index n = A.rows();
  if (A.cols() != n || B_w.rows() != n || B_u.rows() != n || C_y.cols() != n ||
      D_yu.rows() != C_y.rows() || D_yu.cols() != B_u.cols() || W.rows() != B_w.cols() ||
      W.cols() != B_w.cols() || V.rows() != C_y.rows() || V.cols() != C_y.rows())
    throw InputError(fmt::format(
        "lqg: inconsistent sizes (A {}x{}, B_w {}x{}, B_u {}x{}, C_y {}x{}, D_yu {}x{}, W {}x{}, "
        "V {}x{})",
        A.rows(), A.cols(), B_w.rows(), B_w.cols(), B_u.rows(), B_u.cols(), C_y.rows(), C_y.cols(),
        D_yu.rows(), D_yu.cols(), W.rows(), W.cols(), V.rows(), V.cols()));
  LqgSolution s;
  const auto named = [](const char* which, auto&& solve) {
    try {
      return solve();
    } catch (const InputError& e) {
      throw InputError(fmt::format("{}: {}", which, e.what()));
    } catch (const NumericalError& e) {
      throw NumericalError(fmt::format("{}: {}", which, e.what()));
    }
  };
  s.control = named("LQG state feedback (control Riccati equation)",
                    [&] { return solve_care(A, B_u, Q, R); });
  // The filter equation is the control one of the dual system (A^T, C_y^T).
  const Eigen::MatrixXd BWB = B_w * W * B_w.transpose();
  s.filter = named("LQG Kalman filter (filter Riccati equation)", [&] {
    return solve_care(A.transpose(), C_y.transpose(), 0.5 * (BWB + BWB.transpose()), V,
                      Eigen::MatrixXd::Zero(n, C_y.rows()), CareRole::kFilter);
  });
  const Eigen::MatrixXd& F = s.control.K;
  s.L = s.filter.K.transpose();
  s.K = StateSpace{A - B_u * F - s.L * C_y + s.L * D_yu * F, s.L, -F,
                   Eigen::MatrixXd::Zero(B_u.cols(), C_y.rows())};
  s.h2_cost_squared = (s.control.P * BWB).trace() + (s.filter.P * F.transpose() * R * F).trace();
  return s;
}

}  // namespace ccs
