#pragma once
// The 3-PPRS machine built a second time, in an independent multibody engine (MuJoCo, Debian's
// libmujoco-dev), from the same Machine parameters, to check plant_models/pkm_dynamics.h
// (issue 11, item 3): "is the plant model itself right, checked by something we did not write?"
//
// What MuJoCo builds and what is ours:
// - MuJoCo's model is the open tree of the machine: per chain a carriage (hinge about the world
//   z axis through the base centre), a slider on it (slide along z at radius r_base) and a link
//   (hinge about the carriage's tangent axis t_i at B_i); the platform on a free joint, the
//   rotor on a hinge about the tool axis. Masses and inertias come from MuJoCo's own geometry
//   (cylinder geoms of the given radius, length and mass: inertiafromgeom), the carriage, rail
//   and slider as point masses (spheres of 10 um radius: their 4e-11 m^2 x mass is ~4e-9 of
//   m r_base^2). The three closed chains are MuJoCo `connect` equality constraints between the
//   link ends and the platform's spherical-joint points.
// - The dynamics come from MuJoCo: its mass matrix (mj_fullM), bias forces (Coriolis,
//   centrifugal, gravity: qfrc_bias), recursive Newton-Euler (mj_rne) and point Jacobians
//   (mj_jac). The closure is imposed exactly, not through MuJoCo's soft constraint solver: the
//   tree's equations M qdd + c = S tau_qa + G^T lambda + e_rotor tau_rotor with the closure
//   G qdd = -G_dot qd (G: the relative Jacobian of each link end and its platform point, from
//   mj_jac; G_dot qd by a central difference of G qd along qd) and the rotor's prescribed
//   relative acceleration. MuJoCo's own constraint residual (efc_pos of the `connect`
//   constraints) is checked at every state set.
// - Ours: only the conversion between the task coordinates x = [p; ZYZ Euler angles] and the
//   platform's free joint (written here from the definitions, not from plant_models), and the
//   XML placement of the tree at a start pose (from our inverse kinematics; MuJoCo then solves
//   the closure itself by Newton on its own kinematics, and the connect anchors are checked).
//
// Units and signs as in plant_models/machine.h: tau_qa = [torques about z of the carriages
// (N m); vertical forces of the sliders (N)], the spindle speed xi_dot relative to the
// platform about the tool axis a = R e_z (rad/s).

#include <Eigen/Core>
#include <memory>
#include <string>

#include "plant_models/machine.h"
#include "plant_models/pkm_dynamics.h"
#include "trajectories/reference_path.h"

namespace ccs {

class MujocoPkm {
 public:
  /// Builds the MuJoCo model of `machine` with the tree placed at the pose x0 (inside the
  /// workspace). @throws InputError if x0 is outside the workspace; NumericalError if MuJoCo
  /// refuses the model or the closure does not converge.
  MujocoPkm(const Machine& machine, const Vector6d& x0);
  ~MujocoPkm();
  MujocoPkm(const MujocoPkm&) = delete;
  MujocoPkm& operator=(const MujocoPkm&) = delete;

  /// The MuJoCo XML (MJCF) the model was built from.
  [[nodiscard]] const std::string& xml() const { return xml_; }

  /// Sets the tree to the platform pose x, velocity x_dot (m, rad; m/s, rad/s) and spindle
  /// speed xi_dot: the chains by Newton on MuJoCo's closure residual (to 1e-13 m), their rates
  /// from the closure's velocity equation. @throws NumericalError if the closure fails or
  /// MuJoCo's connect residual exceeds 1e-10 m.
  void set_state(const Vector6d& x, const Vector6d& xdot, double xi_dot);

  /// Actuator forces tau_qa for the task acceleration x_ddot and spin acceleration xi_ddot at
  /// the state set last (MuJoCo's RNE on the tree, the closure forces solved for).
  [[nodiscard]] Vector6d inverse_dynamics(const Vector6d& xddot, double xi_ddot);

  /// Task acceleration x_ddot for the actuator forces tau_qa at the state set last.
  [[nodiscard]] Vector6d forward_dynamics(const Vector6d& tau_qa, double xi_ddot);

  /// Largest |efc_pos| of MuJoCo's connect constraints at the state set last (m).
  [[nodiscard]] double connect_residual() const { return connect_residual_; }

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
  std::string xml_;
  double connect_residual_ = 0.0;
};

/// The comparison along a path (pkm-model --cross-check and tests/cross_check): at each of
/// `points` poses of the path the relative differences ||ours - MuJoCo|| / ||MuJoCo|| of the
/// inverse dynamics (tau_qa for the path's acceleration) and of the forward dynamics (x_ddot for
/// those forces plus a 10 % perturbation), then an open-loop run of `run_s` seconds from the
/// path's start under the path's feedforward forces (our inverse dynamics of the reference at
/// each RK4 stage time, the same for both), integrated by the same RK4 (step `step_s`) on both
/// models, compared by the final pose difference relative to the distance travelled.
struct CrossCheckResult {
  double spindle_rpm = 0.0;
  int points = 0;
  double max_rel_inverse = 0.0;  ///< max over points of |tau_ours - tau_mj| / |tau_mj|
  double max_rel_forward = 0.0;  ///< max over points of |xdd_ours - xdd_mj| / |xdd_mj|
  /// max over points of |ID_ours(xdd_mj) - tau| / |tau|: the forward comparison in force space,
  /// free of the conditioning of M (x_ddot stacks m/s^2 and rad/s^2, and the task-space M of
  /// this machine spans decades).
  double max_rel_forward_backward = 0.0;
  double max_connect_residual = 0.0;  ///< m, MuJoCo's own constraint residual
  double run_s = 0.0, step_s = 0.0;
  double run_travel = 0.0;      ///< |x_end - x_start| of our run (m and rad stacked)
  double run_difference = 0.0;  ///< |x_end,ours - x_end,mj|
  [[nodiscard]] double run_rel() const { return run_difference / run_travel; }
};

/// MuJoCo's version string ("2.2.2").
[[nodiscard]] std::string mujoco_version();

/// @throws as MujocoPkm; InputError if the path leaves the workspace.
[[nodiscard]] CrossCheckResult cross_check_path(const Machine& machine, const ReferencePath& path,
                                                double spindle_rpm, int points = 21,
                                                double run_s = 0.2, double step_s = 1e-4);

}  // namespace ccs
