#pragma once
// A brute-force reference for the sampled-data loop's step response (specs/measures_sampled.h),
// simulated from the definitions and sharing nothing with sampled_closed_loop: per period,
// y[k] = C_y x + D_yw w, u[k] = C_K x_K + D_K y[k], x_K <- A_K x_K + B_K y[k], and the continuous
// plant driven by the held (w, u[k]) over `sub` sub-steps of its own matrix exponential.
// Header-only, for the tests of specs/ and synthesis/.

#include <Eigen/Dense>
#include <algorithm>
#include <cmath>
#include <unsupported/Eigen/MatrixFunctions>
#include <vector>

#include "plant_models/generalized_plant.h"

namespace ccs_test {

// q_dot = Mg q for q = [x; w; u] with w and u held: the plant between two samples.
inline Eigen::MatrixXd held_generator(const ccs::GeneralizedPlant& P) {
  const Eigen::Index n = P.n_x(), nw = P.n_w(), nu = P.n_u();
  Eigen::MatrixXd Mg = Eigen::MatrixXd::Zero(n + nw + nu, n + nw + nu);
  Mg.topLeftCorner(n, n) = P.A;
  Mg.block(0, n, n, nw) = P.B_w;
  Mg.block(0, n + nw, n, nu) = P.B_u;
  return Mg;
}

// The rows `outputs` of z (all of them if empty).
inline Eigen::VectorXd pick(const Eigen::VectorXd& z, const std::vector<int>& outputs) {
  if (outputs.empty()) return z;
  Eigen::VectorXd out(static_cast<Eigen::Index>(outputs.size()));
  for (std::size_t i = 0; i < outputs.size(); ++i)
    out(static_cast<Eigen::Index>(i)) = z(outputs[i]);
  return out;
}

// max ||z_outputs|| over the sub-step grid of `periods` periods of the step w (all of P's w
// channels), and z at each sampling instant (all outputs).
struct BruteStep {
  double max_norm = 0.0;
  std::vector<Eigen::VectorXd> z_samples;
};
inline BruteStep brute_step(const ccs::GeneralizedPlant& P, const ccs::StateSpace& Kd, double T,
                            const Eigen::VectorXd& w, long periods, int sub,
                            const std::vector<int>& outputs = {}) {
  using Eigen::VectorXd;
  const Eigen::Index n = P.n_x(), nw = P.n_w(), nu = P.n_u();
  const Eigen::MatrixXd E = (held_generator(P) * (T / sub)).exp();
  VectorXd x = VectorXd::Zero(n), xk = VectorXd::Zero(Kd.n_states()), q(n + nw + nu);
  BruteStep b;
  for (long k = 0; k < periods; ++k) {
    const VectorXd y = P.C_y * x + P.D_yw * w;
    const VectorXd u = Kd.C * xk + Kd.D * y;
    xk = (Kd.A * xk + Kd.B * y).eval();
    q << x, w, u;
    for (int j = 0; j <= sub; ++j) {
      const VectorXd z = P.C_z * q.head(n) + P.D_zw * w + P.D_zu * u;
      if (j == 0) b.z_samples.push_back(z);
      b.max_norm = std::max(b.max_norm, pick(z, outputs).norm());
      if (j < sub) q = (E * q).eval();
    }
    x = q.head(n);
  }
  return b;
}

// ||z_outputs|| at one time t of the same simulation (its own exponential over the last part),
// from the period that starts at floor(t/T) T -- or, with left_limit, the left limit at t, from
// the period before.
inline double brute_value_at(const ccs::GeneralizedPlant& P, const ccs::StateSpace& Kd, double T,
                             const Eigen::VectorXd& w, double t, bool left_limit = false,
                             const std::vector<int>& outputs = {}) {
  using Eigen::VectorXd;
  const Eigen::Index n = P.n_x(), nw = P.n_w(), nu = P.n_u();
  const Eigen::MatrixXd Mg = held_generator(P);
  const Eigen::MatrixXd E = (Mg * T).exp();
  long periods = static_cast<long>(std::floor(t / T));
  if (left_limit) --periods;
  const double tau = t - static_cast<double>(periods) * T;
  VectorXd x = VectorXd::Zero(n), xk = VectorXd::Zero(Kd.n_states()), q(n + nw + nu), u;
  for (long k = 0; k <= periods; ++k) {
    const VectorXd y = P.C_y * x + P.D_yw * w;
    u = Kd.C * xk + Kd.D * y;
    xk = (Kd.A * xk + Kd.B * y).eval();
    q << x, w, u;
    if (k == periods) break;
    x = (E * q).head(n);
  }
  q = ((Mg * tau).exp() * q).eval();
  return pick(P.C_z * q.head(n) + P.D_zw * w + P.D_zu * u, outputs).norm();
}

}  // namespace ccs_test
