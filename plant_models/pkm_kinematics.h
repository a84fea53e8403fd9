#pragma once
// Kinematics of the 3-PPRS machine (paper Sec. 2.1, Eqs. 1-3): inverse kinematics of the active and
// passive joints, the analytic inverse Jacobian J^-1 = dq_a/dx, its inverse J, conditioning and
// parallel-singularity status, velocity-level quantities and forward kinematics by Newton.
// Frames, units and joint order: see plant_models/machine.h.
//
// Pinocchio-style split: `Machine` is read-only; `PkmKinematics` is a caller-owned workspace that
// the functions below fill. Everything here is fixed-size: no heap allocation on these paths
// (exceptions are only built on failure).

#include <Eigen/Core>
#include <array>
#include <cmath>

#include "plant_models/machine.h"

namespace ccs {

using Vector6d = Eigen::Matrix<double, 6, 1>;
using Matrix6d = Eigen::Matrix<double, 6, 6>;
using Matrix36d = Eigen::Matrix<double, 3, 6>;

/// R = Rz(alpha) Ry(beta) Rz(gamma) (ZYZ Euler angles, rad).
[[nodiscard]] Eigen::Matrix3d rotation_zyz(double alpha, double beta, double gamma);

/// Eq. 19: omega = H(alpha, beta) [alpha_dot, beta_dot, gamma_dot], omega in the world frame.
[[nodiscard]] Eigen::Matrix3d euler_rate_matrix_zyz(double alpha, double beta);

/// Why a pose cannot be evaluated (a pose outside the workspace is bad input, not a result).
enum class PoseIssue {
  none,
  not_finite,        ///< x holds NaN or inf
  euler_singular,    ///< |sin beta| < sin(beta_min): the ZYZ angles (and M) are singular
  link_unreachable,  ///< |r_b - rho_i| >= l_link: chain i cannot reach C_i
  on_base_axis,      ///< rho_i ~ 0: C_i on the z axis, theta_i undefined (serial singularity)
};

/// Result of check_pose(): `issue` and the chain concerned (-1 when not chain-specific), plus the
/// smallest reach margin l_link - |r_b - rho_i| over the chains (m; negative when out of reach).
struct PoseCheck {
  PoseIssue issue = PoseIssue::none;
  int chain = -1;
  double reach_margin = 0.0;
  [[nodiscard]] bool ok() const { return issue == PoseIssue::none; }
};

/// Workspace check of pose x without throwing (for planners that probe poses).
[[nodiscard]] PoseCheck check_pose(const Machine& machine, const Vector6d& x);

/// Parallel-singularity status of an evaluation, judged on the dimensionless J^-1 (see below).
enum class SingularityStatus {
  ok,             ///< sigma_min >= machine.singular_sigma_warn
  near_singular,  ///< 0 < sigma_min < singular_sigma_warn: J is large and inaccurate
  singular,       ///< J^-1 numerically singular: J is not computed (set to NaN)
};

[[nodiscard]] const char* to_string(SingularityStatus s);

/// Workspace of the kinematics. Filled in three stages (each requires the previous one):
/// inverse_kinematics() -> pose level and J^-1; jacobian_and_conditioning() -> J and margins;
/// kinematic_rates() -> velocity level and the bias accelerations (J^-1)_dot x_dot.
struct PkmKinematics {
  // --- inverse_kinematics(): pose level ---
  Vector6d x = Vector6d::Zero();                    ///< task pose [p (m); alpha, beta, gamma (rad)]
  Eigen::Matrix3d R = Eigen::Matrix3d::Identity();  ///< platform orientation
  Eigen::Matrix3d H = Eigen::Matrix3d::Zero();      ///< Eq. 19
  Eigen::Vector3d axis = Eigen::Vector3d::UnitZ();  ///< tool axis R e_z
  double sin_beta = 0.0;                            ///< sin(beta); cos(beta) is R(2, 2)
  std::array<Eigen::Vector3d, 3> s{};               ///< R c_i (m)
  std::array<Eigen::Vector3d, 3> C{};               ///< spherical joints C_i (m)
  std::array<Eigen::Vector3d, 3> B{};               ///< revolute joints B_i (m)
  std::array<Eigen::Vector3d, 3> u{};  ///< radial unit vector (cos theta_i, sin theta_i, 0)
  std::array<Eigen::Vector3d, 3> e{};  ///< tangential unit vector = revolute axis t_i
  std::array<Matrix36d, 3> G{};        ///< dC_i/dx = [I, -[s_i]x H]
  Eigen::Vector3d rho = Eigen::Vector3d::Zero();  ///< hypot(C_ix, C_iy) (m)
  /// The passive revolute angles phi_i = acos(cos_phi_i) in (0, pi) (rad), Eq. 2, on demand:
  /// the model needs only their cosines and sines (three acos less per pose level).
  [[nodiscard]] Eigen::Vector3d phi() const {
    return {std::acos(cos_phi[0]), std::acos(cos_phi[1]), std::acos(cos_phi[2])};
  }
  Eigen::Vector3d cos_phi = Eigen::Vector3d::Zero(), sin_phi = Eigen::Vector3d::Zero();
  Vector6d q_a = Vector6d::Zero();     ///< [theta_1..3 (rad), d_1..3 (m)], Eq. 2
  Matrix6d Jinv = Matrix6d::Zero();    ///< dq_a/dx (Eq. 3), analytic
  Matrix36d Jphi = Matrix36d::Zero();  ///< dphi/dx
  double reach_margin = 0.0;           ///< min_i l_link - |r_b - rho_i| (m)

  // --- jacobian_and_conditioning() ---
  Matrix6d J = Matrix6d::Zero();  ///< (J^-1)^-1 = dx/dq_a; NaN when status == singular
  /// Conditioning of J^-1 in consistent units: the singular values of the dimensionless
  /// S_q J^-1 S_x^-1 with S_q = diag(r_b I3, I3) (carriage arc length r_b theta_i, m) and
  /// S_x = diag(I3, r_pf I3) (a platform rotation moves the joints by r_pf * angle, m): actuator
  /// motion (m) per platform motion (m). The raw J^-1 mixes rad/m, m/rad, ... and its condition
  /// number mostly measures the units (see exact_conditioning()). sigma_min -> 0 at a parallel
  /// singularity. Fast estimates, relative error < 1.5e-3 (see the .cpp); sigma_min is estimated
  /// from above. NaN where ConditioningDetail::status decided the status without them.
  double sigma_min = 0.0, sigma_max = 0.0, cond = 0.0;
  double det_Jinv_scaled = 0.0;  ///< det(S_q J^-1 S_x^-1); changes sign across the singularity
  SingularityStatus status = SingularityStatus::ok;

  // --- kinematic_rates(): velocity level ---
  Vector6d xdot = Vector6d::Zero();
  Eigen::Vector3d omega = Eigen::Vector3d::Zero();  ///< platform angular velocity (world, rad/s)
  Vector6d qdot_a = Vector6d::Zero();
  Eigen::Vector3d phidot = Eigen::Vector3d::Zero();
  Eigen::Vector3d rhodot = Eigen::Vector3d::Zero();
  std::array<Eigen::Vector3d, 3> Cdot{};
  /// Bias accelerations (the value at x_ddot = 0): C_i, q_a = (J^-1)_dot x_dot, phi, platform.
  std::array<Eigen::Vector3d, 3> Cddot_bias{};
  Vector6d qddot_bias = Vector6d::Zero();
  Eigen::Vector3d phiddot_bias = Eigen::Vector3d::Zero();
  Eigen::Vector3d omegadot_bias = Eigen::Vector3d::Zero();  ///< H_dot eta_dot
};

/// Eq. 1-2 and the analytic J^-1 at pose x (m, rad); fills the pose-level part of `k`.
/// theta_i is in (-pi, pi]. @throws InputError naming the chain and the margin when
/// check_pose(machine, x) reports an issue. Machine is assumed validated.
void inverse_kinematics(const Machine& machine, const Vector6d& x, PkmKinematics& k);

/// A pose whose Euler angles' cos and sin and joint angles theta_i (and C_i's base-plane
/// coordinates) libm computed, from which pose levels within 1e-3 rad of it take theirs: sin and
/// cos by the angle sum with the series of cos d - 1 and sin d, theta_i as the anchor's plus
/// the small angle from its C_i (atan's series), instead of three sincos and three atan2. Each
/// such value is one step from libm's, so errors do not add up from one pose level to the next;
/// the pose level is inverse_kinematics()' to an ulp (the joint angles and the rows of J^-1 to a
/// few eps times |C_i| / rho_i: tests/plant_models/test_pkm_kinematics.cpp), not bit for bit.
/// Within 1e-12 (relative) of a workspace boundary the pose level is libm's, so that it fails
/// exactly where check_pose() does. For a trajectory's pose levels (the simulated plant's, the
/// drive's forward kinematics); a new one starts invalid, and any pose can be given to it.
struct KinematicsAnchor {
  Eigen::Vector3d eta = Eigen::Vector3d::Zero();
  std::array<double, 6> trig{};  ///< cos and sin of alpha, beta, gamma
  std::array<double, 3> cx{}, cy{}, theta{};
  bool valid = false;
};

/// inverse_kinematics() along a trajectory: from `anchor` where x's Euler angles and joint
/// angles are within 1e-3 rad of its, else by libm, and x becomes the anchor (KinematicsAnchor).
/// @throws as inverse_kinematics().
void inverse_kinematics(const Machine& machine, const Vector6d& x, PkmKinematics& k,
                        KinematicsAnchor& anchor);

/// What jacobian_and_conditioning() works out beside J.
enum class ConditioningDetail {
  estimates,  ///< the estimates sigma_min, sigma_max, cond and the status from them
  /// The status alone, the same as with `estimates`: where the Frobenius norms of the
  /// dimensionless J^-1 and of its inverse decide it (sigma_min >= 1 / ||S_x J S_q^-1||_F is
  /// above the warning threshold and far from singular, the usual case: one pass over each
  /// matrix instead of the estimates' matrix powers) sigma_min, sigma_max and cond are NaN;
  /// elsewhere the estimates are computed and decide, as with `estimates`.
  status,
};

/// J = (J^-1)^-1 (Gauss-Jordan, partial pivoting), the (dimensionless) sigma_min, sigma_max, cond
/// of J^-1 and the singularity status (see ConditioningDetail). Requires inverse_kinematics().
/// Never throws: a singular J^-1 is a result (status == singular, J = NaN).
void jacobian_and_conditioning(const Machine& machine, PkmKinematics& k,
                               ConditioningDetail detail = ConditioningDetail::estimates);

/// Exact singular values (JacobiSVD, descending) of the raw and the dimensionless J^-1, for
/// reports; ~10 us, not for the servo tick.
struct Conditioning {
  Vector6d singular_values_raw = Vector6d::Zero();  ///< raw J^-1 (mixed units)
  Vector6d singular_values = Vector6d::Zero();      ///< S_q J^-1 S_x^-1 (dimensionless)
  double cond_raw = 0.0, cond = 0.0;
};

/// Requires inverse_kinematics().
[[nodiscard]] Conditioning exact_conditioning(const Machine& machine, const PkmKinematics& k);

/// Velocity level at x_dot (m/s, rad/s): q_a_dot = J^-1 x_dot, phi_dot, omega, and the bias
/// accelerations (second derivatives at x_ddot = 0). Requires inverse_kinematics().
void kinematic_rates(const Machine& machine, const Vector6d& xdot, PkmKinematics& k);

/// Options of forward_kinematics(); tolerances on the last Newton step and on the joint residual
/// (theta residual wrapped to (-pi, pi]).
struct FkOptions {
  int max_iterations = 30;
  double tol_length = 1e-12;  ///< m (positions, d_i)
  double tol_angle = 1e-12;   ///< rad (Euler angles, theta_i)
};

struct FkResult {
  Vector6d x = Vector6d::Zero();  ///< pose with IK(x) = q_a
  int iterations = 0;
  double residual_length = 0.0;  ///< max |d_i(x) - d_i| (m)
  double residual_angle = 0.0;   ///< max |theta_i(x) - theta_i| (rad)
};

/// Forward kinematics: the pose x with IK(x) = q_a, by Newton iteration on the analytic J^-1 from
/// `x_guess` (converges in a handful of iterations from a nearby guess; finds the assembly branch
/// nearest the guess). Steps that leave the workspace are halved.
/// @throws InputError if q_a or x_guess is not finite or x_guess is outside the workspace;
/// NumericalError (with the iteration count and residual) if it does not converge to the
/// tolerances or J^-1 becomes singular on the way. Never returns an unconverged pose.
[[nodiscard]] FkResult forward_kinematics(const Machine& machine, const Vector6d& q_a,
                                          const Vector6d& x_guess, const FkOptions& options = {});
/// The same, also giving the pose level of inverse_kinematics() at the returned pose (what the
/// last Newton iteration computed there), so that a caller needing J^-1 there saves that call.
/// With an FkChord (the overloads below), the guess's joints and the chord steps' pose levels
/// take the Euler angles' sin and cos and the joint angles theta_i from the chord's anchor
/// (KinematicsAnchor): the pose level is then inverse_kinematics()' to an ulp, not bit for bit.
[[nodiscard]] FkResult forward_kinematics(const Machine& machine, const Vector6d& q_a,
                                          const Vector6d& x_guess, const FkOptions& options,
                                          PkmKinematics& kinematics_at_x);

/// Warm start of forward_kinematics() from one call to the next along a trajectory (the drive
/// reads the pose through the model every servo tick): J = (J^-1)^-1 at the previous call's
/// pose. With it the iteration first takes chord steps x -= J r, with no factorization (between
/// poses one tick apart J changes by about 1e-6 relative, so each step gains about six digits),
/// and goes on with the damped Newton iteration above if a step leaves the workspace or reduces
/// the residual less than tenfold. Converged means the same as for Newton (the last step and the
/// residual within the tolerances; with a tenfold contraction the distance to the solution is at
/// most 0.11 times the last step), or the residual within the tolerances and the next chord step
/// J r within half of them (the distance is then at most 1.11 times that step, 0.56 times the
/// tolerances; all these bounds are to first order, above the floor that the residual's rounding
/// sets, the conditioning times eps, ~1e-12 at the worst poses of the paper's path). On return J is
/// the Jacobian at the returned pose, so a caller can map joint rates to pose rates there; valid is
/// false until a call has succeeded, or when J^-1 was exactly singular there.
struct FkChord {
  Matrix6d J = Matrix6d::Zero();
  bool valid = false;
  /// What J was made from: the Gauss-Jordan inverse S_x J S_q^-1 of the dimensionless
  /// S_q J^-1 S_x^-1, and that matrix's determinant (for conditioning_from_chord()).
  Matrix6d J_scaled = Matrix6d::Zero();
  double det_Jinv_scaled = 0.0;
  /// The squared Frobenius norms of S_q J^-1 S_x^-1 and of J_scaled (conditioning_from_chord()'s
  /// status test needs no more of them).
  double Jinv_scaled_norm2 = 0.0, J_scaled_norm2 = 0.0;
  /// The forward kinematics' anchor (KinematicsAnchor): its guesses' joints and its chord
  /// steps' pose levels within 1e-3 rad of it take their trig and joint angles from it. Set and
  /// used by forward_kinematics(); a new FkChord starts without one.
  KinematicsAnchor anchor;
};
[[nodiscard]] FkResult forward_kinematics(const Machine& machine, const Vector6d& q_a,
                                          const Vector6d& x_guess, const FkOptions& options,
                                          PkmKinematics& kinematics_at_x, FkChord& chord);
/// The same from `x_guess`, or from `x_fallback` where x_guess is outside the workspace (a guess
/// extrapolated along the trajectory, and the last pose as the fallback): the result of the call
/// above with whichever of the two is inside, without a workspace check of its own first.
/// @throws InputError if both are outside (then as the call above from x_fallback).
[[nodiscard]] FkResult forward_kinematics(const Machine& machine, const Vector6d& q_a,
                                          const Vector6d& x_guess, const Vector6d& x_fallback,
                                          const FkOptions& options, PkmKinematics& kinematics_at_x,
                                          FkChord& chord);

/// jacobian_and_conditioning() from the inverse that forward_kinematics() has just computed at
/// the pose it returned: `k` is that call's kinematics_at_x and `chord` its chord, valid. The
/// same results bit for bit, without a second Gauss-Jordan inverse (what a controller reading
/// the pose through the same model needs every tick). Never throws; @pre chord.valid.
void conditioning_from_chord(const Machine& machine, const FkChord& chord, PkmKinematics& k,
                             ConditioningDetail detail = ConditioningDetail::estimates);

}  // namespace ccs
