#pragma once
// The deployable servo-tick control law of the 3-PPRS machine (paper Sec. 3.2, Fig. 4):
// feedback linearization (Eq. 39) with the controller's own model of the machine, contour/lag
// control in the Frenet frame (Eqs. 41-43) by a discrete linear controller (a static gain such as
// the paper's Table II K1, or the combined K* exported by the toolkit), PD control of the Euler
// angles, and an `axial` comparison mode (plain Cartesian PD, the paper's Fig. 10).
//
// Conventions (those of plant_models/machine.h and trajectories/reference_path.h):
// - SI units. Pose x = [p (m); alpha, beta, gamma (rad, ZYZ)], x_dot = [m/s; rad/s]. The Euler
//   angles of the measurement and of the reference must be unwrapped consistently (no 2 pi
//   jumps between them): e_o is formed as a plain difference.
// - Model: M x_ddot + h + g + tau_gyro = J^-T tau_qa + tau_ext (pkm_dynamics.h), J^-1 = dq_a/dx.
//   The law computes the task force tau_x and the actuator forces tau_qa with J^-T tau_qa = tau_x,
//   i.e. tau_qa = J^T tau_x: theta_i torques about z (N m), d_i vertical forces (N).
// - Errors: e = x_ref - x (Eq. 40), world frame; F = [t n b] is the path frame of the reference
//   sample (trajectories/frenet.h: the Frenet frame on the hemisphere, circle and helix, the
//   rotation-minimizing frame on the line and figure eight, smooth through inflections), a
//   function of the sample only (no state); eps = [eps_t (lag), eps_n, eps_b (contour)] in the
//   frame F' the law works in (below).
// - Linear controller sign (plant_models/generalized_plant.h): v = K y with y = [eps; eps_dot],
//   and the loop below realizes the frenet_error plant eps_ddot = -v + d, so positive K_p, K_d give
//   eps_ddot + K_d eps_dot + K_p eps = d (Eq. 42).
//
// One frame throughout, as the paper does (Eqs. 36, 41 and 43 all use its rotated frame):
//   F' = F R_theta, with R_theta the circular approximation's rotation (Eqs. 33-35, in the
//   frame's coordinates, trajectories/contour_error.h) for ContourEstimate::circular, and
//   R_theta = I (F' = F) for ContourEstimate::frame_projection. theta is held over the tick
//   (R_theta_dot taken as 0), so F'_dot = F_dot R_theta and F'_ddot = F_ddot R_theta.
// Derivation of the position correction (Eq. 43 with the frame-rate terms, signs checked):
//   eps = F'^T e = R_theta^T F^T e,                                                  (Eq. 36)
//   eps_dot = F'^T e_dot + F'_dot^T e = R_theta^T (F^T e_dot + F_dot^T e),           (Eq. 41)
//   eps_ddot = F'^T e_ddot + 2 F'_dot^T e_dot + F'_ddot^T e.
//   Feedback linearization makes x_ddot = x_ddot_ref + u_x, so e_ddot = -u_x (Eq. 40) and
//   eps_ddot = -F'^T u_x + 2 F'_dot^T e_dot + F'_ddot^T e. Requiring eps_ddot = -v gives
//   F'^T u_x = v + 2 F'_dot^T e_dot + F'_ddot^T e, and since F' is orthonormal:
//     u_x,pos = F' (v + 2 F'_dot^T e_dot + F'_ddot^T e)
//             = F (R_theta v + 2 F_dot^T e_dot + F_ddot^T e).                          (Eq. 43)
//   The frame-rate terms do not depend on theta; only v is turned back by R_theta.
//   With a disturbance acceleration a_d (x_ddot = x_ddot_ref + u_x + a_d) the error obeys
//   eps_ddot = -v - F'^T a_d exactly (theta held), i.e. d = -F'^T a_d in the frenet_error plant.
// What is approximated:
//   1. The frame is the reference sample's (at x_ref(t)), not the closest point's: eps_n, eps_b
//      are the contour error only to O(lag^2 / rho) (see trajectories/contour_error.h).
//   2. ContourEstimate::circular (the default, as in the paper): theta (~ lag / rho) moves with
//      the error, and holding it drops R_theta_dot^T F^T e from eps_dot (and its derivative from
//      eps_ddot). theta_dot ~ e_dot_t / rho + lag rho_dot / rho^2, so that is second order in the
//      error, O(|e| |e_dot| / rho + |e|^2 |rho_dot| / rho^2): eps_dot is the time derivative of
//      eps to that order (tests/control: "eps_dot is the time derivative of eps"). Until issue
//      12 eps was F'^T e but eps_dot, the frame-rate terms and the output mapping used F: eps_dot
//      then differed from d(eps)/dt at first order, by about theta |e_dot|, and v acted along
//      F instead of F'. ContourEstimate::frame_projection (theta = 0) makes Eqs. 41-43 exact.
//   3. Feedback linearization uses the controller's model (M, h, g, tau_gyro of its own Machine)
//      at the measured state and is held over the tick (zero-order hold): e_ddot = -u_x holds at
//      the sampling instant; model mismatch, the change of M, h, x_ddot_ref within the tick
//      (jerk * T / 2 on average) and the one-tick hold of v act as the disturbance d.
//   4. The discrete K* is the zero-order-hold discretization of the continuous design; the
//      sampled loop is stable only if T is small enough for the gains (see
//      verification/simulation.h, sampled_loop_check()).
//
// Real-time use: construct once (all allocation happens there), call reset() before a run, then
// update() once per servo tick. update() is noexcept, allocates nothing, does no I/O, and costs
// about 2.5 us (conditioning check on) or 1.5 us (off) on the machines we measured
// (bench/bench_control.cpp). Not thread-safe: one instance per servo loop.

#include <Eigen/Core>
#include <string>

#include "plant_models/pkm_dynamics.h"
#include "plant_models/state_space.h"
#include "trajectories/frenet.h"
#include "trajectories/reference_path.h"

namespace ccs {

/// The paper's Table II controller 1: K_p = diag(2e6, 10e6, 10e6) 1/s^2, K_d = diag(1e4, 5e4, 5e4)
/// 1/s, as K = [K_p K_d] (3 x 6, v = K [eps; eps_dot]). Note: with a zero-order hold its
/// normal/binormal loop (K_d T = 5 at 10 kHz) is unstable below a 25 kHz servo rate (discrete
/// double integrator: stable iff 0 < K_p T^2 / 2 < K_d T < 2 for diagonal gains).
[[nodiscard]] Matrix36d table_ii_k1();

/// K = [diag(kp) diag(kd)] (3 x 6).
[[nodiscard]] Matrix36d diagonal_pd_gain(const Eigen::Vector3d& kp, const Eigen::Vector3d& kd);

/// A discrete linear controller on y = [eps; eps_dot] (6 inputs, m and m/s) with output v
/// (3, m/s^2, Frenet frame), u = K y sign convention:
///   x_K[k+1] = Ad x_K[k] + Bd y[k],   v[k] = Cd x_K[k] + Dd y[k],   x_K[0] = 0.
/// A static gain has n_x = 0 (Ad, Bd, Cd empty) and Dd = K. sample_time (s) is the period the
/// discrete matrices were made for (0 = not tied to a period: static gains).
struct DiscreteController {
  Eigen::MatrixXd Ad;  ///< n_x x n_x
  Eigen::MatrixXd Bd;  ///< n_x x 6
  Eigen::MatrixXd Cd;  ///< 3 x n_x
  Eigen::MatrixXd Dd;  ///< 3 x 6
  double sample_time = 0.0;

  [[nodiscard]] Eigen::Index n_states() const { return Ad.rows(); }
  [[nodiscard]] bool is_static() const { return Ad.rows() == 0; }

  /// v = K y.
  [[nodiscard]] static DiscreteController static_gain(const Matrix36d& K);
  /// From a discrete state space (e.g. CombinedResult::K_star_discrete with
  /// CombinedResult::sample_time). @throws InputError as validate().
  [[nodiscard]] static DiscreteController from_state_space(const StateSpace& discrete,
                                                           double sample_time);
  /// From the row-major arrays of an exported gains.h (ccs_kstar_Ad, _Bd, _Cd, _Dd with
  /// CCS_KSTAR_NX, CCS_KSTAR_NU, CCS_KSTAR_NY and ccs_kstar_sample_time): M[i * cols + j] is
  /// row i, column j. Ad, Bd, Cd may be null when nx == 0 (gains.h omits them).
  /// @throws InputError if nu != 3, ny != 6, nx < 0, a needed array is null, or as validate().
  [[nodiscard]] static DiscreteController from_arrays(int nx, int nu, int ny, const double* Ad,
                                                      const double* Bd, const double* Cd,
                                                      const double* Dd, double sample_time);

  /// @throws InputError naming `what` when the matrices do not fit (expected shapes (n, n),
  /// (n, 6), (3, n), (3, 6)), hold NaN/inf, or sample_time < 0 / is not finite (also when the
  /// controller is dynamic and sample_time == 0).
  void validate(const std::string& what = "control law: linear controller") const;
};

enum class ControlMode {
  contour_lag,  ///< Eqs. 41-43: the linear controller acts on the Frenet-frame error
  axial,        ///< plain Cartesian PD on e with diagonal gains (paper Fig. 10 comparison)
};
enum class ContourEstimate {
  circular,          ///< eps = F'^T e, the circular approximation of Eq. 36 (paper; default)
  frame_projection,  ///< eps = F^T e (exact Eqs. 41-43, no curvature correction)
};
[[nodiscard]] const char* to_string(ControlMode m);
[[nodiscard]] const char* to_string(ContourEstimate e);

/// Configuration, validated once in the ControlLaw constructor.
struct ControlLawConfig {
  ControlMode mode = ControlMode::contour_lag;
  ContourEstimate estimate = ContourEstimate::circular;
  /// Add the model's tau_gyro to tau_x (Eq. 39's tau_C).
  bool gyro_compensation = true;
  /// Evaluate the full model each tick (evaluate(): J, sigma_min of J^-1 and the singularity
  /// status in the diagnostics, +1 us). Off: only J^-1 and the inverse dynamics
  /// (inverse_dynamics_at_pose());
  /// a singular J^-1 is still detected by the force mapping (non-finite or status singular).
  bool conditioning_check = true;
  /// With the check on: compute the sigma_min estimate every tick (ControlOutput::sigma_min).
  /// Off: only the status it decides, the same status, from a cheaper bound where that suffices
  /// (ConditioningDetail::status; sigma_min is then NaN on most ticks). The simulation uses it
  /// off: it needs only the status.
  bool conditioning_values = true;
  /// Linear contour/lag controller (contour_lag mode). Default: Table II K1, static.
  DiscreteController linear = DiscreteController::static_gain(table_ii_k1());
  /// Euler-angle PD: u_x,o = kp_o e_o + kd_o e_o_dot, e_o = x_ref,o - x_o (1/s^2, 1/s).
  /// Default kp = 1e6, kd = 2e3: each angle critically damped at 1000 rad/s (poles (s + 1e3)^2),
  /// a bandwidth between the lag (~200 rad/s) and contour (~1e4-5e4 rad/s) loops of K1, with
  /// K_d T = 0.2 at 10 kHz (far inside the sampled stability limit K_d T < 2).
  Eigen::Vector3d kp_orientation = Eigen::Vector3d::Constant(1e6);
  Eigen::Vector3d kd_orientation = Eigen::Vector3d::Constant(2e3);
  /// Axial mode PD on e (world x, y, z): u_x,pos = kp_axial e + kd_axial e_dot (1/s^2, 1/s).
  /// Default: the paper's Table V controller 1 (1e6, 9e3 on every axis).
  Eigen::Vector3d kp_axial = Eigen::Vector3d::Constant(1e6);
  Eigen::Vector3d kd_axial = Eigen::Vector3d::Constant(9e3);

  /// @throws InputError naming the field (gains must be finite and >= 0; see
  /// DiscreteController::validate()).
  void validate() const;
};

/// Outcome of one tick. Anything but ok / near_singular means tau_qa = 0 was output and the
/// controller state was not advanced: the caller must stop the machine (e-stop / brake).
enum class ControlStatus {
  ok,
  near_singular,        ///< sigma_min of J^-1 below machine.singular_sigma_warn (check on)
  singular,             ///< J^-1 singular: tau_qa undetermined
  invalid_measurement,  ///< x, x_dot, the spindle state or the reference not finite
  outside_workspace,    ///< check_pose() rejects the measured pose (see pkm_kinematics.h)
};
[[nodiscard]] const char* to_string(ControlStatus s);

/// Everything a tick computed (for logging, the simulation's records and the report figures).
struct ControlOutput {
  Vector6d tau_qa = Vector6d::Zero();  ///< actuator forces: theta_i torques (N m), d_i forces (N)
  ControlStatus status = ControlStatus::ok;
  Eigen::Vector3d e = Eigen::Vector3d::Zero();      ///< x_ref - x (position), m
  Eigen::Vector3d e_dot = Eigen::Vector3d::Zero();  ///< m/s
  Eigen::Vector3d e_o = Eigen::Vector3d::Zero();    ///< Euler-angle error, rad
  /// Error in the frame F' = F R_theta [lag, contour n', contour b'] (m, m/s): the controller's
  /// y, eps = F'^T e and eps_dot = F'^T e_dot + F'_dot^T e (theta held). Computed in axial mode
  /// as well (for comparison), with the configured estimate.
  Eigen::Vector3d eps = Eigen::Vector3d::Zero();
  Eigen::Vector3d eps_dot = Eigen::Vector3d::Zero();
  double contour_estimate = 0.0;  ///< Eq. 37: sqrt(eps_n^2 + eps_b^2), m
  double lag_estimate = 0.0;      ///< Eq. 37: |eps_t|, m
  double rho = 0.0;               ///< radius of curvature of the reference (Eq. 30), m
  FrenetStatus frame_status = FrenetStatus::regular;
  /// F' = F R_theta, the frame eps, eps_dot and v are expressed in (F itself with
  /// frame_projection); columns t', n', b'.
  Eigen::Matrix3d frame = Eigen::Matrix3d::Identity();
  Eigen::Vector3d v = Eigen::Vector3d::Zero();  ///< linear controller output (along F'), m/s^2
  Vector6d u_x = Vector6d::Zero();              ///< task correction acceleration (m/s^2, rad/s^2)
  Vector6d x_ddot_cmd = Vector6d::Zero();       ///< x_ddot_ref + u_x
  Vector6d tau_x = Vector6d::Zero();            ///< Eq. 39 task force (N) / torque (N m)
  Vector6d tau_gyro = Vector6d::Zero();  ///< model gyro torque (compensated or not), N m rows 4-6
  /// sigma_min of the dimensionless J^-1 at the measured pose (NaN when conditioning_check is
  /// off, and with conditioning_values off where the status was decided without it).
  double sigma_min = 0.0;
  /// A dynamic linear controller was called with dt differing from its sample_time by more than
  /// 1e-6 relative (its discrete matrices are then used anyway).
  bool timing_mismatch = false;
};

/// The controller's model's kinematics at the measured pose, as the drive's own reading of the
/// pose through that model has just computed them (forward_kinematics()'s kinematics_at_x and
/// chord): handed to update() so that it does not repeat them. Used only if `model` equals the
/// law's model, `pose->x` is the measured x and the chord is valid; otherwise update() computes
/// everything itself. The results are the same to rounding either way: forward_kinematics()'s
/// kinematics at x are inverse_kinematics()' to an ulp (its chord steps start from the guess's
/// trig), which moves the task-space outputs by a few eps and tau_qa = J^T tau_x by a few eps
/// times cond(J^-1) (tests/control/test_control_law.cpp).
struct ModelKinematicsAtPose {
  const Machine* model = nullptr;
  const PkmKinematics* pose = nullptr;
  const FkChord* chord = nullptr;
};

class ControlLaw {
 public:
  /// `model` is the controller's own copy of the machine (may differ from the real one).
  /// @throws InputError from model.validate() or config.validate().
  ControlLaw(const Machine& model, const ControlLawConfig& config);

  /// The same with the linear controller taken from gains.h-style row-major arrays
  /// (replaces config.linear; see DiscreteController::from_arrays()).
  /// @throws InputError as from_arrays() and the constructor above.
  ControlLaw(const Machine& model, ControlLawConfig config, int nx, int nu, int ny,
             const double* Ad, const double* Bd, const double* Cd, const double* Dd,
             double sample_time);

  /// Zeroes the linear controller's state. Call before a run. (The frame has no state: it is a
  /// function of the reference sample.)
  void reset() noexcept;

  /// One servo tick: reference sample `ref` at the current time (position derivatives up to
  /// snap, for F_dot and F_ddot; Euler angles and rates), measured pose x and velocity xdot,
  /// spindle state, and dt = time since the previous tick (s; only checked against a dynamic
  /// controller's sample_time). Returns the actuator forces and the diagnostics of this tick
  /// (a reference to an internal buffer, valid until the next update()). noexcept, no heap.
  const ControlOutput& update(const PathSample& ref, const Vector6d& x, const Vector6d& xdot,
                              const SpindleState& spindle, double dt) noexcept;
  /// The same, with the model's kinematics at x already known (see ModelKinematicsAtPose) and,
  /// if ref_frame is not null, the reference's frame: it must be frenet_frame(ref) (a reference
  /// generator that has it, e.g. tabulate_reference()).
  const ControlOutput& update(const PathSample& ref, const Vector6d& x, const Vector6d& xdot,
                              const SpindleState& spindle, double dt,
                              const ModelKinematicsAtPose& known,
                              const FrenetFrame* ref_frame = nullptr) noexcept;

  [[nodiscard]] const ControlOutput& last() const noexcept { return out_; }
  [[nodiscard]] const ControlLawConfig& config() const noexcept { return config_; }
  [[nodiscard]] const Machine& model() const noexcept { return model_; }
  /// Current state of the linear controller (n_x entries).
  [[nodiscard]] const Eigen::VectorXd& controller_state() const noexcept { return xk_; }
  /// The law's own kinematics of its model. A drive that computes the model's pose level at
  /// the pose it measures (forward_kinematics' output) may compute it here and pass this as
  /// ModelKinematicsAtPose::pose: update() then uses it in place instead of copying 2.3 kB per
  /// tick. update() rewrites the velocity level, and J and the conditioning when
  /// conditioning_check is on (otherwise they are stale and unused); without a known pose it
  /// rewrites the whole.
  [[nodiscard]] PkmKinematics& kinematics_workspace() noexcept { return data_.kin; }

 private:
  void fail(ControlStatus s) noexcept;

  Machine model_;
  ControlLawConfig config_;
  Matrix36d Dd_;        // fixed-size copy of config_.linear.Dd
  Eigen::VectorXd xk_;  // controller state
  Eigen::VectorXd xk_next_;
  PkmData data_;
  ControlOutput out_;
};

}  // namespace ccs
