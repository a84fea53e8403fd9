#pragma once
// Task-space rigid-body dynamics of the 3-PPRS machine by energy equivalence (paper Sec. 2.2,
// Eqs. 4-13) with the spindle rotor's gyroscopic force (Sec. 2.3, Eqs. 14-27).
//
// Equation of motion (task space, x = [p; alpha, beta, gamma], see plant_models/machine.h):
//   M(x) x_ddot + h(x, x_dot) + g(x) + tau_gyro(x, x_dot, xi_dot, xi_ddot) = J^-T tau_qa + tau_ext
// - M: the 6x6 mass matrix, T = 0.5 x_dot^T M x_dot summed over all bodies (rotor without spin).
// - h = C(x, x_dot) x_dot with C in Christoffel form (M_dot - 2 C skew-symmetric).
// - g = dU/dx, U = sum m g0 z_com (gravity g0 along -z; Eq. 21 is garbled in the paper).
// - tau_gyro: the rotor spin terms of the Lagrangian L_spin = I_zz xi_dot (cos(beta) alpha_dot +
//   gamma_dot) (the rotor is axisymmetric, so its tensor does not depend on xi); Eqs. 24 and 26:
//   rows alpha, beta, gamma = I_zz (xi_ddot cos b - xi_dot b_dot sin b), I_zz xi_dot a_dot sin b,
//   I_zz xi_ddot; zero in the position rows. At constant spin it does no work.
// - tau_qa: actuator torques about z (N m, theta_i) and forces (N, d_i); tau_ext: external task
//   force/torque in the coordinates of x (N; N m conjugate to the Euler angles).
//
// Computation: M from body Jacobians (each body velocity = Jacobian * x_dot, analytic);
// h from the bias accelerations (J_dot x_dot, analytic second-order kinematics):
// h = sum J_v^T m a_bias + J_w^T (I w_dot_bias + w x I w). The full Christoffel matrix C needs
// dM/dx, obtained by forward-mode automatic differentiation (exact to rounding) in a separate call,
// christoffel(), because it costs more than the 2 us servo-tick budget of evaluate().

#include "plant_models/pkm_kinematics.h"

namespace ccs {

/// The spindle's prescribed rotation about the tool axis relative to the platform.
struct SpindleState {
  double xi_dot = 0.0;   ///< spin rate, rad/s (rpm * 2 pi / 60)
  double xi_ddot = 0.0;  ///< spin acceleration, rad/s^2
};

/// Workspace of one full evaluation (caller-owned, reused every tick; fixed-size, no heap).
struct PkmData {
  PkmKinematics kin;              ///< IK, J^-1, J, conditioning, rates (see pkm_kinematics.h)
  Matrix6d M = Matrix6d::Zero();  ///< task-space mass matrix (kg, kg m, kg m^2 blocks)
  Vector6d h = Vector6d::Zero();  ///< C x_dot (N, N m)
  Vector6d g = Vector6d::Zero();  ///< dU/dx (N, N m)
  Vector6d tau_gyro = Vector6d::Zero();  ///< rotor gyroscopic generalized force (N m rows 4-6)
  double kinetic_energy = 0.0;           ///< 0.5 x_dot^T M x_dot (J), rotor spin excluded
  double potential_energy = 0.0;         ///< U (J); carriages and rails at z = 0 contribute 0
};

/// One full evaluation at (x, x_dot, spindle): IK, J^-1, J, conditioning and status, rates, M, h,
/// g, tau_gyro and the energies. About 1.2 us (BENCHMARKS.md); no heap allocation.
/// @throws InputError when x is outside the workspace (see inverse_kinematics()) or x_dot is not
/// finite. A pose near or at a parallel singularity is a result: check data.kin.status.
void evaluate(const Machine& machine, const Vector6d& x, const Vector6d& xdot,
              const SpindleState& spindle, PkmData& data);

/// evaluate() without J and the conditioning estimate (about half of its cost): what a
/// feedback-linearizing controller and a plant integrator need every tick. Fills data.kin's pose
/// and velocity levels (q_a, J^-1, rates, bias accelerations) and data.M, h, g, tau_gyro and the
/// energies exactly as evaluate() does; leaves data.kin.J, sigma_min, sigma_max, cond,
/// det_Jinv_scaled and status as they were (call jacobian_and_conditioning() when needed).
/// No heap allocation. @throws as evaluate().
void evaluate_dynamics(const Machine& machine, const Vector6d& x, const Vector6d& xdot,
                       const SpindleState& spindle, PkmData& data);
/// The same along a trajectory, its inverse kinematics from `anchor` (KinematicsAnchor in
/// pkm_kinematics.h: the pose level to an ulp of libm's, three sincos and three atan2 less).
void evaluate_dynamics(const Machine& machine, const Vector6d& x, const Vector6d& xdot,
                       const SpindleState& spindle, PkmData& data, KinematicsAnchor& anchor);

/// evaluate_dynamics() at the pose whose pose level data.kin already holds (inverse_kinematics()
/// at data.kin.x, or forward_kinematics()'s kinematics_at_x): everything evaluate_dynamics()
/// computes after its inverse kinematics, bit for bit the same from inverse_kinematics()'s pose
/// level (from the forward kinematics' with a chord, to rounding: KinematicsAnchor). No heap
/// allocation.
/// @throws InputError when x_dot or the spindle state is not finite.
void dynamics_at_pose(const Machine& machine, const Vector6d& xdot, const SpindleState& spindle,
                      PkmData& data);

/// Inverse dynamics in task space at the pose whose pose level data.kin holds (as for
/// dynamics_at_pose()): returns M(x) x_ddot + h(x, x_dot) + g(x) (N, N m), Eq. 39 without the
/// gyroscopic and external forces, without forming M. The body forces of h are evaluated with
/// each body's whole acceleration (its Jacobian times x_ddot added to its bias), which sums to
/// M x_ddot + h; equal to data.M * x_ddot + data.h + data.g from dynamics_at_pose() to rounding
/// (tests/plant_models/test_pkm_dynamics.cpp). About half of dynamics_at_pose()'s cost. Fills
/// data.kin's velocity level, data.g and data.tau_gyro as dynamics_at_pose() does; leaves data.M,
/// data.h and the energies as they were. x_ddot is not checked: a non-finite one gives a
/// non-finite result. No heap allocation.
/// @throws InputError when x_dot or the spindle state is not finite.
[[nodiscard]] Vector6d inverse_dynamics_at_pose(const Machine& machine, const Vector6d& xdot,
                                                const Vector6d& xddot, const SpindleState& spindle,
                                                PkmData& data);

/// M(x) alone, computed from x (used for checks and by christoffel()). @throws as evaluate().
[[nodiscard]] Matrix6d mass_matrix(const Machine& machine, const Vector6d& x);

/// dM/dx_k, k = 0..5, by forward-mode automatic differentiation of mass_matrix().
[[nodiscard]] std::array<Matrix6d, 6> mass_matrix_derivatives(const Machine& machine,
                                                              const Vector6d& x);

/// The Christoffel-form C(x, x_dot): C_ij = sum_k 0.5 (dM_ij/dx_k + dM_ik/dx_j - dM_jk/dx_i)
/// x_dot_k, so that C x_dot = h and M_dot - 2C is skew-symmetric. About 5x the cost of evaluate().
/// @throws as evaluate().
[[nodiscard]] Matrix6d christoffel(const Machine& machine, const Vector6d& x, const Vector6d& xdot);

/// Potential energy U(x) = sum m g0 z_com (J).
[[nodiscard]] double potential_energy(const Machine& machine, const Vector6d& x);

/// Active-joint-space form (Eq. 4): tau_qa = M_q q_a_ddot + h_q + g_q + gyro_q with
/// M_q = J^T M J, h_q = J^T (h - M J (J^-1)_dot x_dot), g_q = J^T g, gyro_q = J^T tau_gyro
/// (tau_ext = 0). Units: rows theta_i in N m, rows d_i in N.
struct JointSpaceDynamics {
  Matrix6d M = Matrix6d::Zero();
  Vector6d h = Vector6d::Zero();
  Vector6d g = Vector6d::Zero();
  Vector6d tau_gyro = Vector6d::Zero();
};

/// Requires evaluate(). @throws NumericalError if data.kin.status == singular (J undefined).
[[nodiscard]] JointSpaceDynamics joint_space_dynamics(const PkmData& data);

/// Forward dynamics: x_ddot = M^-1 ((J^-1)^T tau_qa + tau_ext - h - g - tau_gyro) from a completed
/// evaluate(). Uses J^-1 only, so it is defined at parallel singularities too.
/// @throws NumericalError if M is not positive definite (Cholesky fails).
[[nodiscard]] Vector6d forward_dynamics(const PkmData& data, const Vector6d& tau_qa,
                                        const Vector6d& tau_ext);

/// M^-1 of a symmetric positive definite 6 x 6 matrix (the mass matrix) by Cholesky, M = L L^T,
/// M^-1 = L^-T L^-1, reading M's lower triangle only; `inverse` exactly symmetric. Accurate to a
/// few cond(M) eps (tests/plant_models/test_pkm_dynamics.cpp, against a long double inverse on
/// random matrices up to cond 1e12, badly scaled). Returns false, `inverse` unspecified, where a
/// pivot is <= 0: Eigen's LLT test, so NaN entries pass through as NaN, and near cond 1/eps
/// either may accept or refuse where the other does not (their rounding differs).
/// No heap allocation.
[[nodiscard]] bool spd_inverse(const Matrix6d& M, Matrix6d& inverse) noexcept;

/// Inverse dynamics: tau_qa = J^T (M x_ddot + h + g + tau_gyro - tau_ext).
/// @throws NumericalError if data.kin.status == singular.
[[nodiscard]] Vector6d inverse_dynamics(const PkmData& data, const Vector6d& xddot,
                                        const Vector6d& tau_ext);

}  // namespace ccs
