#pragma once
// Generator of hard random stable systems for the randomized cross-checks of the measures
// (the habit of SLICOT's and LAPACK's test programs): lightly damped modes down to a damping
// ratio of 1e-4, widely spread time scales, orders up to 20, MIMO up to 3 x 3, badly scaled
// inputs and outputs (1e-6..1e6), a feedthrough term in half the cases, and closed loops of
// open-loop unstable plants under LQR state feedback. Deterministic for a seed.

#include <Eigen/Dense>
#include <random>
#include <unsupported/Eigen/MatrixFunctions>

#include "lqr/lqr.h"
#include "plant_models/state_space.h"

namespace ccs_test {

/// The zero-order hold of (A, B) at T, in place: the exponential of the augmented matrix
/// [A B; 0 0] T (independent of ccs::discretize_zoh, which balances first).
inline void zoh_hold(Eigen::MatrixXd& A, Eigen::MatrixXd& B, double T) {
  const Eigen::Index n = A.rows(), m = B.cols();
  Eigen::MatrixXd M = Eigen::MatrixXd::Zero(n + m, n + m);
  M.topLeftCorner(n, n) = A * T;
  M.topRightCorner(n, m) = B * T;
  const Eigen::MatrixXd E = M.exp();
  A = E.topLeftCorner(n, n);
  B = E.topRightCorner(n, m);
}

struct RandomSystem {
  ccs::StateSpace H;
  bool unstable_plant_loop = false;
};

/// A random stable continuous-time system; with T > 0 its zero-order-hold discretization
/// (frequencies then span 1e-3..2 rad per sample).
inline RandomSystem random_system(std::mt19937& g, double T = 0.0) {
  using Eigen::MatrixXd;
  using Eigen::VectorXd;
  std::uniform_int_distribution<int> nd(1, 20), md(1, 3);
  std::uniform_real_distribution<double> U(0.0, 1.0);
  const int n = nd(g), m = md(g), p = md(g);
  const bool discrete = T > 0.0;
  // Uniform in [-1, 1], from g (not std::rand, so the sequence depends on the seed only).
  auto rnd = [&](int r, int c) {
    MatrixXd M(r, c);
    for (int j = 0; j < c; ++j)
      for (int i = 0; i < r; ++i) M(i, j) = 2.0 * U(g) - 1.0;
    return M;
  };
  RandomSystem out;
  MatrixXd A = MatrixXd::Zero(n, n);
  MatrixXd B = rnd(n, m), C = rnd(p, n);
  if (U(g) < 0.25 && n >= 2) {
    // An open-loop unstable plant (poles up to +w) stabilized by LQR state feedback: the
    // closed loop is non-normal and its poles are where the Riccati equation put them.
    out.unstable_plant_loop = true;
    const double w = discrete ? std::pow(10.0, -2.0 + 2.0 * U(g)) / T : std::pow(10.0, 3.0 * U(g));
    MatrixXd Ap = w * rnd(n, n);
    const MatrixXd Bu = rnd(n, std::max(1, m));
    const MatrixXd Q = MatrixXd::Identity(n, n) * std::pow(10.0, -2.0 + 4.0 * U(g));
    const MatrixXd R = MatrixXd::Identity(Bu.cols(), Bu.cols());
    const ccs::CareSolution sol = ccs::lqr(Ap, Bu, Q, R);
    A = Ap - Bu * sol.K;
  } else {
    int i = 0;
    while (i < n) {
      const double w =
          discrete ? std::pow(10.0, -3.0 + 3.3 * U(g)) / T : std::pow(10.0, -2.0 + 6.0 * U(g));
      const double zeta =
          U(g) < 0.3 ? std::pow(10.0, -4.0 + 3.0 * U(g)) : std::pow(10.0, -2.0 + 2.5 * U(g));
      if (i + 1 < n && zeta < 1.0) {
        const double re = -zeta * w, im = w * std::sqrt(1.0 - zeta * zeta);
        A(i, i) = re;
        A(i + 1, i + 1) = re;
        A(i, i + 1) = im;
        A(i + 1, i) = -im;
        i += 2;
      } else {
        A(i, i) = -w;
        i += 1;
      }
    }
    // A well-conditioned rotation times a wide diagonal scaling (which balancing undoes).
    const Eigen::HouseholderQR<MatrixXd> qr(rnd(n, n));
    const MatrixXd Qo = qr.householderQ();
    VectorXd dsc(n);
    for (int k = 0; k < n; ++k) dsc(k) = std::pow(10.0, -3.0 + 6.0 * U(g));
    const MatrixXd S =
        dsc.asDiagonal() * Qo * (MatrixXd::Identity(n, n) + 0.3 * rnd(n, n) / std::sqrt(n));
    A = S * A * S.inverse();
  }
  MatrixXd D = U(g) < 0.5 ? MatrixXd::Zero(p, m) : MatrixXd(0.1 * rnd(p, m));
  const double sb = std::pow(10.0, -6.0 + 12.0 * U(g)), sc = std::pow(10.0, -6.0 + 12.0 * U(g));
  B *= sb;
  C *= sc;
  D *= sb * sc;
  if (discrete) zoh_hold(A, B, T);
  out.H = ccs::StateSpace{A, B, C, D};
  return out;
}

}  // namespace ccs_test
