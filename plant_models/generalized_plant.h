#pragma once
// The generalized plant of the uniform framework (paper Fig. 3, Eq. 46):
//
//   x_dot = A x + B_w w + B_u u
//   z     = C_z x + D_zw w + D_zu u        [z; y] = [P_zw P_zu; P_yw P_yu] [w; u]
//   y     = C_y x + D_yw w + D_yu u
//
// with named channels. SIGN CONVENTION (kept everywhere in this project): the controller is
// u = K y (positive feedback, the paper's Eq. 47); any minus sign lives in the plant. For the
// frenet_error plant eps_ddot = -u + d (Eq. 40), so B_u = [0; -I] and a static K = [K_p K_d]
// with positive entries gives eps_ddot + K_d eps_dot + K_p eps = d (Eq. 42). An LQR gain
// (u = -K_lqr x) computed for (A, B_u) is therefore used as K = -K_lqr C_y^-1.

#include <Eigen/Core>
#include <string>
#include <vector>

#include "plant_models/stability.h"
#include "plant_models/state_space.h"

namespace ccs {

struct GeneralizedPlant {
  std::string kind;  // "frenet_error" or "state_space"
  Eigen::MatrixXd A, B_w, B_u, C_z, D_zw, D_zu, C_y, D_yw, D_yu;
  std::vector<std::string> w_names, u_names, z_names, y_names;
  std::vector<std::string> z_units;  // one per z channel ("m", "m/s", "N", or "" when unknown)

  [[nodiscard]] Eigen::Index n_x() const { return A.rows(); }
  [[nodiscard]] Eigen::Index n_w() const { return B_w.cols(); }
  [[nodiscard]] Eigen::Index n_u() const { return B_u.cols(); }
  [[nodiscard]] Eigen::Index n_z() const { return C_z.rows(); }
  [[nodiscard]] Eigen::Index n_y() const { return C_y.rows(); }

  /// P_yu = (A, B_u, C_y, D_yu), the part the controller closes the loop around.
  [[nodiscard]] StateSpace p_yu() const { return StateSpace{A, B_u, C_y, D_yu}; }

  /// Throws InputError if the blocks do not fit together, hold NaN/inf, or the channel
  /// names are missing, duplicated or of the wrong count.
  void validate() const;
};

/// Parameters of the paper's feedback-linearized error plant in the Frenet frame (Eq. 40).
struct FrenetErrorParams {
  double m_eff = 1.0;          // kg: effective task mass, f = m_eff u (N); > 0
  double noise_eps = 0.0;      // m: scale of the position-measurement noise channels (0 = none)
  double noise_eps_dot = 0.0;  // m/s: scale of the velocity-measurement noise channels
};

/// The three-axis (t = lag, n = contour, b = binormal) double-integrator error plant of
/// Eq. (40): states x = [eps_t eps_n eps_b eps_dot_t eps_dot_n eps_dot_b] (m, m/s), control
/// u = commanded correction acceleration (m/s^2) with eps_ddot = -u + d, disturbances
/// w = [d_t d_n d_b] (m/s^2) plus, when a noise scale is > 0, six noise channels
/// v_eps_* (m) and v_eps_dot_* (m/s) entering y. z = [eps; eps_dot; u; f = m_eff u],
/// y = [eps; eps_dot] (+ noise). Throws InputError if m_eff <= 0 or a noise scale < 0.
[[nodiscard]] GeneralizedPlant frenet_error_plant(const FrenetErrorParams& params);

/// Index of `name` in `names`, or -1.
[[nodiscard]] int channel_index(const std::vector<std::string>& names, const std::string& name);

/// Closed loop of a generalized plant and a controller u = K y (paper Eq. 47).
struct ClosedLoop {
  StateSpace H;  // w -> z; states [x; x_K]
  bool internally_stable = false;
  StabilityClass stability = StabilityClass::kUnstable;
  double max_real_pole = 0.0;  // rad/s
  std::string message;         // names the unstable or marginal modes when not stable
};

/// H = P_zw + P_zu K (I - P_yu K)^-1 P_yw (Eq. 47) for a static or dynamic K (n_u outputs,
/// n_y inputs), realized on the states [x; x_K]. Internal stability is judged on the
/// eigenvalues of the closed-loop A by the project's rule (plant_models/stability.h: decay
/// rate above a damping ratio of 1e-8; marginal loops are not stable). Throws InputError on
/// size mismatch and NumericalError if I - D_K D_yu is singular (ill-posed loop).
[[nodiscard]] ClosedLoop closed_loop(const GeneralizedPlant& plant, const StateSpace& K);

/// The sampled-data loop that runs on the servo (period T, s). Convention, stated once: the
/// controller reads y at t = kT and applies u[k] at once; a zero-order hold keeps u[k] and
/// w[k] constant over [kT, (k+1)T). w is held like u, which makes the discrete plant exact for
/// piecewise-constant disturbances (a step disturbance is one). [Ad | Bwd Bud] come from one
/// matrix exponential of [A B_w B_u; 0 0 0] T; C and D are unchanged.
struct SampledLoop {
  double T = 0.0;   // s
  StateSpace H;     // discrete w[k] -> z[k] at t = kT (after u[k] is applied); states [x; x_K]
  StateSpace hold;  // discrete w[k] -> p[k] = [x[k]; w[k]; u[k]] on the same states: what the
                    // continuous plant starts each period from (x in the balanced coordinates
                    // of A, B, C_z below: an exact power-of-two scaling of the plant's states)
  // The continuous plant, to evaluate z between samples: with q(0) = p[k],
  //   q_dot = [A B; 0 0] q,  z(kT + tau) = [C_z D_z] q(tau),  tau in [0, T].
  Eigen::MatrixXd A, B, C_z, D_z;  // B = [B_w B_u], D_z = [D_zw D_zu]
  bool stable = false;             // by the project's discrete rule (plant_models/stability.h)
  StabilityClass stability = StabilityClass::kUnstable;
  double spectral_radius = 0.0;
  std::string message;  // names the unstable or marginal modes when not stable
};

/// The sampled-data closed loop of `plant` and the discrete controller Kd (u[k] = Kd y[k],
/// states updated once per period), as described at SampledLoop. Throws InputError if T <= 0 or
/// the sizes do not fit, NumericalError if the loop is ill-posed (I - D_K D_yu singular).
[[nodiscard]] SampledLoop sampled_closed_loop(const GeneralizedPlant& plant, const StateSpace& Kd,
                                              double T);

/// The rows `outputs` and columns `inputs` of a system (channel indices).
[[nodiscard]] StateSpace select_channels(const StateSpace& sys, const std::vector<int>& inputs,
                                         const std::vector<int>& outputs);

}  // namespace ccs
