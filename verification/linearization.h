#pragma once
// Linearization check (plant kind "pkm_linearized"): the feedback-linearized nonlinear error
// dynamics of the 3-PPRS machine, linearized numerically at points of the reference path into
// the uniform framework's P_zw/P_zu/P_yw/P_yu form (paper Fig. 3), to compare with the ideal
// frenet_error plant of Eq. (40) that the design assumes.
//
// The error map at reference time t0 (Frenet frame F of the reference, position error
// e = p_ref - p, eps = F^T e, eps_dot = F^T e_dot + F_dot^T e, Eq. 41): the controller applies
//   tau = M_hat (x_ddot_ref + [u_x; 0]) + h_hat + g_hat + tau_gyro_hat,   (Eq. 39)
//   u_x = F (v + 2 F_dot^T e_dot + F_ddot^T e)                             (Eq. 43 as corrected)
// and the plant answers with x_ddot = M^-1 (tau - h - g - tau_gyro); then
//   eps_ddot = F^T (a_ref - p_ddot) + 2 F_dot^T e_dot + F_ddot^T e.
// With M_hat = M (and the same h, g, gyro) this is eps_ddot = -v exactly, the ideal plant.
// Central differences in (eps, eps_dot, v) give eps_ddot ~ A21 eps + A22 eps_dot + B v; the
// orientation is held on its reference (the orientation loop is assumed ideal here).

#include <Eigen/Core>
#include <vector>

#include "plant_models/generalized_plant.h"
#include "plant_models/machine.h"
#include "trajectories/reference_path.h"

namespace ccs {

struct LinearizationPoint {
  double t = 0.0;                   // s, reference time
  Eigen::Matrix3d A_eps;            // d eps_ddot / d eps (ideal: 0), 1/s^2
  Eigen::Matrix3d A_eps_dot;        // d eps_ddot / d eps_dot (ideal: 0), 1/s
  Eigen::Matrix3d B_u;              // d eps_ddot / d v (ideal: -I)
  double deviation = 0.0;           // max abs entry of [A_eps A_eps_dot B_u] - ideal, scaled:
                                    // A_eps by 1/w0^2, A_eps_dot by 1/w0 (w0 = 1e3 rad/s)
  double input_perturbation = 0.0;  // ||(-B_u) - I||_2: the multiplicative input uncertainty
};

struct LinearizationOptions {
  double mass_scale = 1.0;  // plant masses = mass_scale x the controller model's
  double spindle_rpm = 0.0;
  bool gyro_compensation = true;
  double step_eps = 1e-7;  // m, central-difference step on eps (and eps_dot in m/s x 1e3)
};

/// Linearizes the error dynamics at each reference time in `times`. `model` is the controller's
/// machine; the plant is `model` with every mass scaled by options.mass_scale.
/// @throws InputError if a time is outside the path or a pose is outside the workspace.
[[nodiscard]] std::vector<LinearizationPoint> linearize_error_dynamics(
    const Machine& model, const ReferencePath& path, const std::vector<double>& times,
    const LinearizationOptions& options);

/// The frenet_error plant (same channels as frenet_error_plant(params)) with A and B_u taken
/// from a linearization point: A = [0 I; A_eps A_eps_dot], B_u = [0; B_u].
[[nodiscard]] GeneralizedPlant linearized_error_plant(const FrenetErrorParams& params,
                                                      const LinearizationPoint& point);

}  // namespace ccs
