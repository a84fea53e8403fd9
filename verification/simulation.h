#pragma once
// Sampled-data simulation of the full nonlinear 3-PPRS machine under the deployable control law
// (issue 4, item 4; paper Sec. 4.3, Fig. 4).
//
// Plant: the machine model of plant_models/pkm_dynamics.h,
//   M(x) x_ddot + h(x, x_dot) + g(x) + tau_gyro(x, x_dot, xi_dot, xi_ddot) = J^-T tau_qa + tau_ext,
// with its own Machine (e.g. scaled_masses() of the controller's: model mismatch), integrated on
// the 12-dim state [x; x_dot] by classical fixed-step RK4, `substeps` steps per servo tick.
// Servo loop, per tick k at t_k = k T (T = 1 / servo_rate_hz):
//   1. the plant is evaluated at (x_k, x_dot_k) (this is also RK4's first stage);
//   2. sensors: encoder noise and quantization of q_a (through the sensor model's forward
//      kinematics when there is one, else mapped to the pose to first order by J, error
//      O(|dq|^2)), Gaussian noise on x and x_dot (seeded std::mt19937_64: deterministic),
//      optional backward-difference velocity;
//   3. the ControlLaw (exactly the deployable component) computes tau_qa from the reference
//      sample at t_k and the measurement;
//   4. with computation_delay the command computed at tick k is applied during tick k + 1 (the
//      first tick applies its own command); each channel is clipped to +-actuator_limit and a
//      clipped tick is counted (never silently);
//   5. the applied tau_qa is held (zero-order hold) while the plant is integrated to t_k+1;
//      the spindle speed xi_dot(t) = xi_dot0 + xi_ddot t and the task-space disturbance
//      tau_ext(t) are evaluated at each RK4 stage time.
// Per tick it computes the true contour error (track_closest_point(), else closest_point(), on
// the reference path, started from the previous tick's parameter + T) and the statistics; every
// record_every-th tick it stores the time series (preallocated; no heap allocation inside the tick
// loop). The machine starts on the path: x(0) = x_ref(0) (+ initial_offset), x_dot(0) =
// x_ref_dot(0).
//
// Integration accuracy: with forces held over the tick, the plant is a smooth open-loop
// rigid-body motion inside each tick (time scale ~ path, not loop), so one RK4 step per tick has
// a local error ~ T^5 |x^(5)| / 120 ~ 1e-20 m at 10 kHz. The default substeps = 1 is backed by
// the step-halving test (tests/verification): halving the step changes the max true contour
// error by far less than 1 %.

#include <Eigen/Core>
#include <array>
#include <cstdint>
#include <functional>
#include <limits>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "control/control_law.h"
#include "plant_models/pkm_dynamics.h"
#include "trajectories/contour_error.h"
#include "trajectories/frenet.h"
#include "trajectories/reference_path.h"

namespace ccs {

/// rpm -> rad/s.
[[nodiscard]] constexpr double rpm_to_rad_per_s(double rpm) {
  return rpm * 0.10471975511965977462;  // 2 pi / 60
}

/// A copy of `machine` with every mass (carriage, rail, slider, link, platform, rotor) times
/// `factor`; the inertias follow (they are computed from mass and dimensions). For plant/model
/// mismatch: a uniform scale s perturbs M by (s - 1) M, the multiplicative delta_D of the robust
/// spec. @throws InputError if factor is not finite and > 0.
[[nodiscard]] Machine scaled_masses(const Machine& machine, double factor);

/// Spindle speed: constant (xi_ddot = 0) or ramped, xi_dot(t) = xi_dot0 + xi_ddot t.
struct SpindleProfile {
  double xi_dot0 = 0.0;  ///< rad/s (rpm_to_rad_per_s(rpm))
  double xi_ddot = 0.0;  ///< rad/s^2, until ramp_end
  /// s: from here on the speed holds at xi_dot0 + xi_ddot ramp_end (a ramp up to a set speed).
  double ramp_end = std::numeric_limits<double>::infinity();
  bool operator==(const SpindleProfile&) const = default;
  [[nodiscard]] SpindleState at(double t) const {
    return t < ramp_end ? SpindleState{xi_dot0 + xi_ddot * t, xi_ddot}
                        : SpindleState{xi_dot0 + xi_ddot * ramp_end, 0.0};
  }
};

enum class VelocityMeasurement {
  exact,                ///< the true x_dot (plus noise_velocity / noise_angular_velocity)
  backward_difference,  ///< (x_meas,k - x_meas,k-1) / T; the first tick uses the true x_dot
};

/// Sensor imperfections (all 0 / exact = ideal sensors).
struct SensorModel {
  double encoder_resolution_theta = 0.0;  ///< carriage encoders, rad per count (0 = off)
  double encoder_resolution_d = 0.0;      ///< slider encoders, m per count (0 = off)
  /// White noise on the encoder readings (std dev), added before the quantization: a real
  /// drive's noise is in its joints, so it reaches the pose through J (amplified where J^-1 is
  /// badly conditioned), unlike noise_position. The joint velocities are not affected (the
  /// velocity is exact unless `velocity` differentiates the noisy pose). Per tick the normal
  /// deviates are drawn carriage 1..3 (if encoder_noise_theta > 0), slider 1..3 (if
  /// encoder_noise_d > 0), then the pose noise's.
  double encoder_noise_theta = 0.0;     ///< carriage encoders, rad
  double encoder_noise_d = 0.0;         ///< slider encoders, m
  double noise_position = 0.0;          ///< std dev of white noise on p, m
  double noise_angle = 0.0;             ///< ... on the Euler angles, rad
  double noise_velocity = 0.0;          ///< ... on p_dot, m/s
  double noise_angular_velocity = 0.0;  ///< ... on the Euler rates, rad/s
  VelocityMeasurement velocity = VelocityMeasurement::exact;
  std::uint64_t seed = 1;  ///< std::mt19937_64 seed (runs are deterministic)
};

/// How the simulated machine differs from the controller's model beyond its Machine parameters
/// (which simulate() takes as `plant`; the controller keeps its own). All zero / 1 / unset = a
/// plant that is exactly its Machine. Conventions: joint order theta_1..3 (carriage angle, rad;
/// generalized force N m), d_1..3 (slider height, m; force N).
struct PlantImperfections {
  /// Encoder zero errors: the drive reads q_a + joint_offset (rad, m). Needs sensor_model.
  Vector6d joint_offset = Vector6d::Zero();
  /// The rotor's true speed (and acceleration) is this factor times the spindle profile, which
  /// is what the controller's gyroscopic compensation is told.
  double spindle_speed_factor = 1.0;
  /// Joint friction, applied against q_a_dot: viscous b_i q_dot_i (N m s/rad, N s/m) and
  /// Coulomb F_i tanh(q_dot_i / kCoulombSmoothing) (N m, N).
  Vector6d viscous_friction = Vector6d::Zero();
  Vector6d coulomb_friction = Vector6d::Zero();
  /// Drive bandwidth: the applied force follows the command through a first-order lag of this
  /// time constant (s; 0 = ideal). Integrated exactly over each tick (the command is held).
  double actuator_lag_s = 0.0;
  /// A point mass at the tool tip (kg): adds payload_kg to M's translation block and its weight
  /// to g (exact: the tool tip is the task coordinate p, so there is no coupling term).
  double payload_kg = 0.0;
  /// When set, the drive measures as a real one does: the pose is the forward kinematics of
  /// this machine (the controller's model) from the plant's joint positions q_a (+ offsets,
  /// + encoder noise, + quantization), and the velocity is J_model q_a_dot. Needed when the
  /// plant's geometry differs from the model's; unset, the sensors see the plant's pose
  /// directly.
  std::optional<Machine> sensor_model;

  /// Slip velocity below which Coulomb friction is smoothed (rad/s, m/s): the tanh keeps the
  /// plant smooth for RK4. Near zero slip it damps like a viscous F_i / 1e-4 (5e3 N s/m for
  /// 0.5 N), which over a 20 us tick of a ~1 kg body is a step h b / m ~ 0.1, well inside RK4's
  /// stability region.
  static constexpr double kCoulombSmoothing = 1e-4;
  [[nodiscard]] bool ideal() const;
};

/// How the plant is integrated over a step (the applied force's time course is exact in both).
enum class PlantIntegrator {
  rk4,  ///< classical RK4, the model evaluated at every stage (4 evaluations per step)
  /// RK4 with the model's coefficients (M, h, g, tau_gyro, J^-1) from the step's start and the
  /// force, friction and disturbance at each stage (1 evaluation per step). Over a 20 us tick
  /// the pose moves ~1e-6 of the link length, so the frozen coefficients are off by ~1e-6
  /// relative for part of a tick; the step-halving check measures what it changes.
  rk4_frozen_model,
};

struct SimulationOptions {
  double servo_rate_hz = 10000.0;  ///< Hz
  int substeps = 1;                ///< RK4 steps per servo tick (>= 1)
  PlantIntegrator integrator = PlantIntegrator::rk4;
  double duration = 0.0;           ///< s; 0 = the path's duration()
  bool computation_delay = false;  ///< apply each command one tick late
  /// |tau_qa_i| limit: theta_i torques (N m), d_i forces (N). +inf = no limit.
  Vector6d actuator_limit = Vector6d::Constant(std::numeric_limits<double>::infinity());
  SensorModel sensors;
  PlantImperfections imperfections;
  SpindleProfile spindle;
  Vector6d disturbance = Vector6d::Zero();  ///< constant task-space tau_ext (N, N m)
  /// The machine starts at x_ref(0) + initial_offset (m, rad), velocity x_ref_dot(0): an initial
  /// error whose decay shows the loop's own dynamics.
  Vector6d initial_offset = Vector6d::Zero();
  /// Optional time-varying task-space disturbance added to `disturbance` (must not allocate
  /// per call if the run is to stay allocation-free).
  std::function<Vector6d(double)> disturbance_fn;
  int record_every = 1;  ///< time-series decimation (>= 1); statistics use every tick
  /// Per-tick true-contour search: Newton from the previous parameter plus a tick
  /// (track_closest_point(), within `window` of it, its own 8 iterations); where that declines,
  /// the scan of this narrow window around it; a result at the window edge is retried with the
  /// default (wide) ClosestPointOptions and counted.
  ClosestPointOptions contour_search{0.005, 5, 60};
  /// The run stops with status diverged when the true contour error exceeds this (m).
  double divergence_limit = 1e-3;
  /// The reference's samples and frames at the run's ticks, read once for a batch of runs on
  /// the same path (tabulate_reference()). Used where it was read from a path identical() to
  /// the run's, at this servo rate, and covers every tick; otherwise the run reads the path
  /// itself. The same bits either way.
  std::shared_ptr<const ReferenceTicks> reference_ticks;
  bool singularity_scan = true;            ///< run scan_path_singularity() first
  double singularity_scan_spacing = 1e-3;  ///< s

  /// @throws InputError naming the option (rates, counts, limits > 0, noise >= 0, ...).
  void validate() const;
};

// ------------------------------------------------------------------------------------------
// Checks before simulating
// ------------------------------------------------------------------------------------------

/// A time interval of the path where sigma_min of the dimensionless J^-1 (pkm_kinematics.h) is
/// below the machine's singular_sigma_warn, or the pose is outside the workspace.
struct SingularityInterval {
  double t_begin = 0.0, t_end = 0.0;  ///< s (scan samples)
  double sigma_min = 0.0;             ///< smallest sampled value (0 outside the workspace)
  double t_at_min = 0.0;              ///< s
  Vector6d pose_at_min = Vector6d::Zero();
  bool outside_workspace = false;  ///< some pose in the interval failed check_pose()
};

struct SingularityScan {
  double spacing = 0.0;           ///< s
  double warn_threshold = 0.0;    ///< machine.singular_sigma_warn
  std::vector<double> t;          ///< s
  std::vector<double> sigma_min;  ///< per sample (0 where the pose is outside the workspace)
  double min_sigma = 0.0;
  double t_at_min = 0.0;
  Vector6d pose_at_min = Vector6d::Zero();
  std::vector<SingularityInterval> near_singular;
  [[nodiscard]] bool ok() const { return near_singular.empty(); }
};

/// sigma_min of J^-1 along the path's poses at t = 0, spacing, ..., duration (and duration
/// itself), with the intervals below machine.singular_sigma_warn. ~1.3 us per sample.
/// @throws InputError if spacing or duration is not finite and > 0.
[[nodiscard]] SingularityScan scan_path_singularity(const Machine& machine,
                                                    const ReferencePath& path, double spacing,
                                                    double duration);

/// Stability of the sampled error loops (frame rotation within a tick neglected): per axis the
/// double integrator eps_ddot = -v under a zero-order hold of period T, closed by the configured
/// linear controller (contour_lag) or the axial PD, and the Euler-angle PD loop, each with the
/// LoopModel's drive lag and damping and first with G = I (the machine as the controller models
/// it), then coupled with the LoopModel's G; with one_tick_delay the command is applied one tick
/// late. Stable by discrete_stability() (balanced dgeev, marginal counts as not stable). E.g.
/// diagonal PD without delay or lag: stable iff 0 < K_p T^2 / 2 < K_d T < 2; Table II K1 needs
/// T < 4e-5 s (> 25 kHz); with one tick of delay K1 at 50 kHz has radius 1.00101 (unstable).
struct SampledLoopCheck {
  double spectral_radius_position = 0.0;     ///< decoupled position loop (G = I)
  double spectral_radius_orientation = 0.0;  ///< decoupled Euler-angle loop (G = I)
  /// The largest of the two above and of the coupled 6-axis loop with the LoopModel's G, D and
  /// actuator lag: the nominal loops (G = I, the machine as modelled) and the mismatched one must
  /// all be stable, so that a loop stable only on a heavier machine does not pass.
  double spectral_radius = 0.0;
  bool stable = false;  ///< by discrete_stability() (plant_models/stability.h): marginal fails
  std::string message;  ///< names the unstable loop and what was modelled
};

/// What the sampled error loop sees of the plant beyond the ideal double integrators, frozen at
/// one pose of the path: e_ddot = -G a - D e_dot, with e = [eps (Frenet frame); Euler-angle
/// error], a the applied command (the controller's output through the actuator lag) and
///   G = P^T M_plant^-1 (J_plant^-1)^T J_model^T M_model P,  D = P^T M_plant^-1 J^-T B J^-1 P,
/// P = diag(F, I), F the path frame, B the viscous joint friction (Coulomb friction is left out:
/// it damps only near zero slip). G = I, D = 0, S = I when the model is exact.
struct LoopModel {
  Matrix6d G = Matrix6d::Identity();
  Matrix6d D = Matrix6d::Zero();  ///< 1/s
  /// What the drive measures of the error: S e (S = P^T J_model J_plant^-1 P when the pose is
  /// measured through the model's kinematics; I otherwise).
  Matrix6d S = Matrix6d::Identity();
  double actuator_lag_s = 0.0;           ///< s
  bool differentiated_velocity = false;  ///< the rate is the backward difference of S e
};

/// @throws InputError if T is not finite and > 0, the config is invalid or the model holds
/// NaN/inf or a negative lag.
[[nodiscard]] SampledLoopCheck sampled_loop_check(const ControlLawConfig& config, double T,
                                                  bool one_tick_delay, const LoopModel& model = {});

// ------------------------------------------------------------------------------------------
// Simulation
// ------------------------------------------------------------------------------------------

enum class SimulationStatus {
  completed,
  diverged,           ///< contour error above divergence_limit, state not finite or pose
                      ///< outside the workspace (see message and t_end)
  controller_failed,  ///< the control law returned singular / outside_workspace / invalid
};
[[nodiscard]] const char* to_string(SimulationStatus s);

/// Time series, one entry per recorded tick (record_every), at the tick start t_k.
struct SimulationTrace {
  std::vector<double> t;                  ///< s
  std::vector<Vector6d> x, x_ref;         ///< plant pose and reference pose (m, rad)
  std::vector<Eigen::Vector3d> eps;       ///< controller's Frenet error estimate (m)
  std::vector<double> contour_true;       ///< shortest distance to the path (m)
  std::vector<double> contour_estimated;  ///< Eq. 37 from the controller (m)
  std::vector<double> lag;                ///< |eps_t| from the controller (m)
  std::vector<double> lag_true;           ///< |p_ref(t) - p(t_closest)| (m)
  std::vector<Vector6d> tau_x;            ///< controller's task force / torque (N, N m)
  std::vector<Vector6d> tau_qa;           ///< commanded actuator forces after clipping (N m, N); a
                                          ///< drive lag, if any, follows them
  std::vector<Eigen::Vector3d> tau_gyro;  ///< plant gyroscopic torque on alpha, beta, gamma (N m)
  std::vector<double> sigma_min;          ///< dimensionless J^-1 at the plant pose
  std::vector<double> spindle_speed;      ///< xi_dot (rad/s)
};

struct SimulationResult {
  SimulationStatus status = SimulationStatus::completed;
  std::string message;  ///< empty when completed
  double servo_rate_hz = 0.0;
  double duration_s = 0.0;  ///< simulated machine time (t_end when stopped early)
  int substeps = 0;
  std::size_t ticks = 0;

  double max_contour_error_true = 0.0;  ///< m
  double t_max_contour_error_true = 0.0;
  double rms_contour_error_true = 0.0;        ///< m, over all ticks
  double max_contour_error_estimated = 0.0;   ///< Eq. 37 (controller's estimate), m
  double max_lag_error = 0.0;                 ///< |eps_t| (controller's estimate), m
  double peak_task_force = 0.0;               ///< max |tau_x(1:3)|, N
  double peak_task_torque = 0.0;              ///< max |tau_x(4:6)|, N m
  Vector6d peak_actuator = Vector6d::Zero();  ///< max |tau_qa_i| commanded (before clipping)
  std::size_t saturated_ticks = 0;            ///< ticks with any channel clipped
  std::array<std::size_t, 6> saturated_ticks_per_joint{};
  /// max over ticks of |tau_gyro(4:6)| / |tau_x(4:6)| (plant gyro torque against the controller's
  /// Euler-angle torque; the paper's Fig. 7 reports ~5 %).
  double gyro_to_control_torque_ratio = 0.0;
  double peak_gyro_torque = 0.0;           ///< max |tau_gyro(4:6)|, N m
  std::size_t near_singular_ticks = 0;     ///< controller reported near_singular
  std::size_t contour_search_retries = 0;  ///< narrow closest-point window was not enough
  /// ticks whose wide retry still ended at a window edge: their contour error is an upper
  /// bound of the true one (the distance to a path point), not the shortest distance
  std::size_t contour_search_failures = 0;
  /// True lag error: the path length between the reference p(t) and the closest point
  /// p(t_closest), approximated by the chord |p(t) - p(t_closest)| (exact to O(lag^3 / rho^2)).
  double max_lag_error_true = 0.0;  ///< m
  std::size_t timing_mismatch_ticks = 0;

  SampledLoopCheck loop_check;  ///< sampled_loop_check() of the controller at this rate
  SingularityScan singularity;  ///< empty unless options.singularity_scan
  SimulationTrace trace;
};

/// Runs the closed loop of `plant` and `controller` (reset() first) along `path`.
/// Legitimate outcomes (divergence, controller failure, a path near a singularity) are in the
/// result. @throws InputError for invalid options or a plant machine that fails validate(), or
/// if the path's start pose is outside the plant's workspace; NumericalError if the plant's M
/// is not positive definite.
[[nodiscard]] SimulationResult simulate(const Machine& plant, ControlLaw& controller,
                                        const ReferencePath& path,
                                        const SimulationOptions& options);

}  // namespace ccs
