#pragma once
// LQR sample controllers (paper Sec. 4.2, Table II: the sample controllers K_j are LQR designs).
//
// Sign convention. LQR here is u = -K x, minimizing the integral of
// x^T Q x + 2 x^T N u + u^T R u for x_dot = A x + B u.
// The paper's controller is u = K y (Fig. 3, Eq. (47)) with the minus sign inside P_yu: the
// frenet_error plant has eps_ddot = -u + d, i.e. x_dot = A x + B_u u with B_u = -[0; I].
// With u = K_paper x the closed loop is A + B_u K_paper; the LQR design for the input matrix
// -B_u, u = -K_lqr x, gives A + (-B_u)(-K_lqr) = A + B_u K_lqr. So a paper gain is
//     K_paper = lqr(A, -B_u, Q, R).K    (for the Frenet plant: lqr(A, [0; I], Q, R).K).
// For the 3-axis double integrator (states [eps; eps_dot], 6 states, B = [0; I]) and
// Q = diag(q_p, q_v), R = r I the gain is K = [sqrt(q_p / r), sqrt(q_v / r + 2 sqrt(q_p / r))]
// per axis, so Table II's K_p = 2e6, K_d = 1e4 needs q_p = 4e12, q_v = 9.6e7 (r = 1).

#include <Eigen/Core>

#include "lqr/care.h"
#include "plant_models/state_space.h"

namespace ccs {

/// LQR gain and diagnostics (P, closed-loop poles, CARE residual, Newton steps) for
/// x_dot = A x + B u, u = -K x; K is n_u x n_x. Solves the CARE by solve_care.
/// N may be empty (0 x 0), meaning no cross term.
/// @throws InputError / NumericalError as solve_care.
[[nodiscard]] CareSolution lqr(const Eigen::MatrixXd& A, const Eigen::MatrixXd& B,
                               const Eigen::MatrixXd& Q, const Eigen::MatrixXd& R,
                               const Eigen::MatrixXd& N = Eigen::MatrixXd());

/// As above for the plant's (A, B); its C and D are not used (state feedback).
/// @throws InputError if the plant does not validate, and as solve_care.
[[nodiscard]] CareSolution lqr(const StateSpace& plant, const Eigen::MatrixXd& Q,
                               const Eigen::MatrixXd& R,
                               const Eigen::MatrixXd& N = Eigen::MatrixXd());

}  // namespace ccs
