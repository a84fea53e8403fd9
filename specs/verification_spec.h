#pragma once
// The `[verification]` table of a spec file: how `synthesize` verifies K* (and the samples) in
// the simulation of the full nonlinear 3-PPRS machine. Every key is optional except `path`;
// angles in the file are in degrees where the key says `_deg`, otherwise SI (m, s, rad/s, N).
//
//   [verification]
//   path = "hemisphere"            # hemisphere | line | circle | helix
//   duration_s = 20.0              # default: the path's own duration
//   substeps = 1                   # RK4 steps per servo tick
//   delay_ticks = 0                # 0 or 1: one-tick computation delay
//   spindle_rpm = 0.0              # rotor speed (rpm); spindle_ramp_s > 0 ramps up from 0
//   gyro_compensation = true       # the control law compensates the rotor's gyroscopic force
//   estimator = "circular"         # contour error for the control law: circular (Eqs. 30-37) |
//   projection (F^T e) orientation_kp = [..3..]       # 1/s^2, PD gains of the Euler angles (alpha,
//   beta, gamma) orientation_kd = [..3..]       # 1/s force_limit_N = 0, torque_limit_Nm = 0   #
//   actuator limits (0 = none) quantization_m = 0, quantization_rad = 0, noise_m = 0, noise_rad =
//   0, seed = 1 plant_mass_scale = 1.0         # plant masses = scale x the controller model's
//   (mismatch) singularity = "refuse"         # refuse | warn, when the path comes near a parallel
//   singularity compare_samples = true         # also simulate every sample controller
//   [verification.hemisphere]      # Eqs. 56-57: radius, centre, sigma_centre_deg,
//   sigma_amplitude_deg,
//                                  # sigma_rate, omega_rate, gamma_deg
//   [verification.line] / [verification.circle] / [verification.helix]   # see
//   trajectories/reference_path.h [verification.limits]          # max_contour_error_m,
//   max_lag_error_m, max_saturated_ticks [verification.studies]         # path = true, gyro = true,
//   spindle_sweep_rpm = [..], circular_vs_true = true,
//                                  # contour_vs_axial = true, table_v = true

#include <Eigen/Core>
#include <optional>
#include <string>
#include <vector>

#include "trajectories/reference_path.h"

namespace toml {
inline namespace v3 {
class table;
}
}  // namespace toml

namespace ccs {

struct VerificationSpec {
  PathKind path_kind = PathKind::hemisphere;
  HemispherePathParams hemisphere;
  LinePathParams line;
  CirclePathParams circle;
  HelixPathParams helix;
  std::optional<double> duration_s;
  int substeps = 1;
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
  unsigned seed = 1;
  double plant_mass_scale = 1.0;
  bool refuse_singular = true;
  bool compare_samples = true;
  // limits: a verification that exceeds one makes `synthesize` exit 1
  std::optional<double> max_contour_error_m, max_lag_error_m;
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
