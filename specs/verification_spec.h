#pragma once
// The `[verification]` table of a spec file: how `synthesize` verifies K* (and the samples) in
// the simulation of the full nonlinear 3-PPRS machine. Every key is optional except `path`;
// angles in the file are in degrees where the key says `_deg`, otherwise SI (m, s, rad/s, N).
//
// clang-format off
//   [verification]
//   path = "hemisphere"          # hemisphere | line | circle | helix | figure_eight
//   duration_s = 20.0            # default: the path's own duration
//   substeps = 1                 # RK4 steps per servo tick
//   integrator = "rk4"           # rk4 | rk4_frozen_model (the model once per step; see
//                                # verification/simulation.h PlantIntegrator)
//   delay_ticks = 0              # 0 or 1: one-tick computation delay
//   spindle_rpm = 0.0            # rotor speed (rpm); spindle_ramp_s > 0 ramps up from 0
//   gyro_compensation = true     # the control law compensates the rotor's gyroscopic force
//   estimator = "circular"       # contour error for the control law: circular (Eqs. 30-37) |
//                                # projection (F^T e)
//   orientation_kp = [..3..]     # 1/s^2, PD gains of the Euler angles (alpha, beta, gamma)
//   orientation_kd = [..3..]     # 1/s
//   force_limit_N = 0            # actuator limits (0 = none)
//   torque_limit_Nm = 0
//   quantization_m = 0           # encoder resolution of the sliders (m) and carriages (rad)
//   quantization_rad = 0
//   encoder_noise_m = 0          # white noise (std dev) on the slider (m) and carriage (rad)
//   encoder_noise_rad = 0        # encoder readings, before their quantization: it reaches the
//                                # pose through the kinematics (J), as a real drive's does
//   noise_m = 0                  # white measurement noise (std dev) on p (m), the angles (rad),
//   noise_rad = 0                # p_dot (m/s) and the angle rates (rad/s)
//   noise_velocity = 0
//   noise_angular_velocity = 0
//   velocity = "measured"        # measured | differentiated (backward difference of the
//                                # measured pose, noise included)
//   seed = 1
//   plant_mass_scale = 1.0       # every plant mass = scale x the controller model's
//   singularity = "refuse"       # refuse | warn, when the path comes near a parallel singularity
//   compare_samples = true       # also simulate every sample controller
//
//   [verification.plant]         # the simulated machine differs from the controller's model
//   scale = { m_platform = 1.1, l_link = 1.001 }  # factors on [machine] masses and lengths
//   joint_offset = [..6..]       # encoder zero errors theta_1..3 (rad), d_1..3 (m)
//   spindle_speed_error = 0.0    # relative: the rotor spins (1 + e) x the speed compensated for
//   viscous_friction = [..6..]   # N m s/rad (carriages), N s/m (sliders)
//   coulomb_friction = [..6..]   # N m, N (smoothed below 1e-4 rad/s, m/s)
//   actuator_lag_s = 0.0         # first-order drive lag (time constant)
//   payload_kg = 0.0             # point mass at the tool tip
//   both_directions = true       # also run the mirrored mismatch (f -> 1/f, offsets negated)
//
//   [verification.hemisphere]    # Eqs. 56-57: radius, centre, sigma_centre_deg,
//                                # sigma_amplitude_deg, sigma_rate, omega_rate, gamma_deg
//   [verification.line] / [verification.circle] / [verification.helix] /
//   [verification.figure_eight]  # (a lemniscate: two inflections at its crossing point)
//                                # see trajectories/reference_path.h
//   [verification.limits]        # max_contour_error_m (true contour error),
//                                # max_lag_error_true_m, max_lag_error_estimated_m,
//                                # max_saturated_ticks
//   [verification.studies]       # path, gyro, circular_vs_true, contour_vs_axial, table_v
//                                # (true/false), spindle_sweep_rpm = [..]
// clang-format on

#include <Eigen/Core>
#include <optional>
#include <string>
#include <utility>
#include <vector>

#include "trajectories/reference_path.h"

namespace toml {
inline namespace v3 {
class table;
}
}  // namespace toml

namespace ccs {

/// `[verification.plant]`: how the simulated machine differs from the controller's model (the
/// controller keeps the nominal `[machine]`). Every item is optional; see the schema above.
struct PlantMismatchSpec {
  bool given = false;  ///< the table is present
  /// Factors on `[machine]` parameters (masses and lengths), in file order: (name, factor).
  std::vector<std::pair<std::string, double>> scale;
  Eigen::Matrix<double, 6, 1> joint_offset = Eigen::Matrix<double, 6, 1>::Zero();  ///< rad, m
  double spindle_speed_error = 0.0;  ///< relative: the rotor spins (1 + e) x the assumed speed
  Eigen::Matrix<double, 6, 1> viscous_friction = Eigen::Matrix<double, 6, 1>::Zero();
  Eigen::Matrix<double, 6, 1> coulomb_friction = Eigen::Matrix<double, 6, 1>::Zero();
  double actuator_lag_s = 0.0;
  double payload_kg = 0.0;
  /// Also simulate the mirrored mismatch (factors f -> 1/f, offsets and the speed error negated;
  /// friction, lag and payload are physical and stay): lighter and heavier, both seen.
  bool both_directions = true;
};

struct VerificationSpec {
  PathKind path_kind = PathKind::hemisphere;
  HemispherePathParams hemisphere;
  LinePathParams line;
  CirclePathParams circle;
  HelixPathParams helix;
  FigureEightPathParams figure_eight;
  std::optional<double> duration_s;
  int substeps = 1;
  bool frozen_model = false;  // integrator = "rk4_frozen_model"
  int delay_ticks = 0;
  double spindle_rpm = 0.0;
  double spindle_ramp_s = 0.0;
  bool gyro_compensation = true;
  bool circular_estimator = true;
  Eigen::Vector3d orientation_kp = Eigen::Vector3d::Constant(1e6);
  Eigen::Vector3d orientation_kd = Eigen::Vector3d::Constant(2e3);
  double force_limit_N = 0.0;
  double torque_limit_Nm = 0.0;
  double quantization_m = 0.0, quantization_rad = 0.0, noise_m = 0.0, noise_rad = 0.0;
  double noise_velocity = 0.0, noise_angular_velocity = 0.0;  // m/s, rad/s
  double encoder_noise_m = 0.0, encoder_noise_rad = 0.0;      // m, rad
  bool velocity_differentiated = false;  // velocity = "differentiated": backward difference
  PlantMismatchSpec plant;
  unsigned seed = 1;
  double plant_mass_scale = 1.0;
  bool refuse_singular = true;
  bool compare_samples = true;
  // limits: a verification that exceeds one makes `synthesize` exit 1
  std::optional<double> max_contour_error_m, max_lag_error_true_m, max_lag_error_estimated_m;
  std::optional<long long> max_saturated_ticks;
  // studies (the paper's Figs. 6-11)
  bool study_path = true, study_gyro = true, study_circular_vs_true = true,
       study_contour_vs_axial = true, study_table_v = true;
  std::vector<double> spindle_sweep_rpm;  // empty = no sweep
  std::string key_path = "verification";

  /// The reference path these settings describe. @throws InputError (from the path's checks).
  [[nodiscard]] ReferencePath make_path() const;
};

/// Reads a `[verification]` table. @throws InputError "file:line:col: verification.key: ..."
[[nodiscard]] VerificationSpec verification_from_toml(const toml::table& table,
                                                      const std::string& file);

}  // namespace ccs
