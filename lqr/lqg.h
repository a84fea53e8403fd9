#pragma once
// Output-feedback H2 (LQG) sample controllers: an LQR state feedback on a Kalman filter's
// estimate (separation principle), for plants that do not measure the whole state.
//
// Plant: x_dot = A x + B_w w + B_u u, y = C_y x + D_yu u + (measurement noise). The filter
// assumes process noise B_w w with w white of intensity W (n_w x n_w) and measurement noise of
// intensity V (n_y x n_y, positive definite):
//   filter CARE  A Y + Y A^T - Y C_y^T V^-1 C_y Y + B_w W B_w^T = 0,  L = Y C_y^T V^-1,
//   control CARE A^T X + X A - X B_u R^-1 B_u^T X + Q = 0,            F = R^-1 B_u^T X,
// and the controller, u = K y in the paper's convention (plant_models/generalized_plant.h),
//   xhat_dot = (A - B_u F - L C_y + L D_yu F) xhat + L y,   u = -F xhat,
// i.e. K = (A - B_u F - L C_y + L D_yu F, L, -F, 0), of order n_x. With z = [Q^1/2 x; R^1/2 u]
// and w = [W^-1/2-scaled process noise; V^-1/2-scaled measurement noise] it is the H2-optimal
// controller, of squared H2 cost tr(X B_w W B_w^T) + tr(Y F^T R F).

#include <Eigen/Core>

#include "lqr/care.h"
#include "plant_models/state_space.h"

namespace ccs {

struct LqgSolution {
  StateSpace K;                  // the controller y -> u (u = K y), n_x states
  CareSolution control;          // X, F = control.K, its residual
  CareSolution filter;           // Y = filter.P, L^T = filter.K, its residual
  Eigen::MatrixXd L;             // n_x x n_y filter gain
  double h2_cost_squared = 0.0;  // tr(X B_w W B_w^T) + tr(Y F^T R F)
};

/// The LQG controller above. Sizes: A n x n, B_w n x n_w, B_u n x n_u, C_y n_y x n,
/// D_yu n_y x n_u, Q n x n, R n_u x n_u, W n_w x n_w, V n_y x n_y.
/// Preconditions: (A, B_u) stabilizable and (Q, A) detectable; (A, C_y) detectable and
/// (A, B_w W^1/2) stabilizable; R, V > 0; Q, W >= 0.
/// @throws InputError / NumericalError as solve_care (each names which Riccati equation).
[[nodiscard]] LqgSolution lqg(const Eigen::MatrixXd& A, const Eigen::MatrixXd& B_w,
                              const Eigen::MatrixXd& B_u, const Eigen::MatrixXd& C_y,
                              const Eigen::MatrixXd& D_yu, const Eigen::MatrixXd& Q,
                              const Eigen::MatrixXd& R, const Eigen::MatrixXd& W,
                              const Eigen::MatrixXd& V);

}  // namespace ccs
