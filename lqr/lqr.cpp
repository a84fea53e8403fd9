#include "lqr/lqr.h"

namespace ccs {

CareSolution lqr(const Eigen::MatrixXd& A, const Eigen::MatrixXd& B, const Eigen::MatrixXd& Q,
                 const Eigen::MatrixXd& R, const Eigen::MatrixXd& N) {
  if (N.size() == 0) return solve_care(A, B, Q, R);
  return solve_care(A, B, Q, R, N);
}

CareSolution lqr(const StateSpace& plant, const Eigen::MatrixXd& Q, const Eigen::MatrixXd& R,
                 const Eigen::MatrixXd& N) {
  plant.validate("lqr plant");
  return lqr(plant.A, plant.B, Q, R, N);
}

}  // namespace ccs
