// DARE and the sampled-cost LQR (lqrd): closed forms, an independent value iteration, the
// Van Loan exponential of the sampled cost, and a long simulation of the continuous cost.
#include <catch2/catch.hpp>

#include <Eigen/Dense>
#include <algorithm>
#include <cmath>
#include <random>
#include <unsupported/Eigen/MatrixFunctions>
#include <vector>

#include "lqr/care.h"
#include "lqr/dare.h"
#include "plant_models/errors.h"
#include "random_parts.h"

using Eigen::MatrixXd;
using Eigen::VectorXd;

namespace {

// The DARE residual recomputed here from P alone (K formed independently of the solver).
double dare_residual(const MatrixXd& A, const MatrixXd& B, const MatrixXd& Q, const MatrixXd& R,
                     const MatrixXd& N, const MatrixXd& P) {
  const MatrixXd G = R + B.transpose() * P * B;
  const MatrixXd F = A.transpose() * P * B + N;
  const MatrixXd res = A.transpose() * P * A - P - F * G.inverse() * F.transpose() + Q;
  return res.norm() / ((A.transpose() * P * A).norm() + P.norm() + Q.norm());
}

MatrixXd random_matrix(std::mt19937& rng, int r, int c) {
  std::normal_distribution<double> nd;
  MatrixXd M(r, c);
  for (int i = 0; i < r; ++i)
    for (int j = 0; j < c; ++j) M(i, j) = nd(rng);
  return M;
}

// Continuous cost int_0^t_end x'Qx + u'Ru dt of x_dot = A x + B u with u[k] = -K x[kT] held,
// by RK4 with `sub` steps per period on the state augmented by the running cost.
double simulated_cost(const MatrixXd& A, const MatrixXd& B, const MatrixXd& Q, const MatrixXd& R,
                      const MatrixXd& K, const VectorXd& x0, double T, int periods, int sub) {
  const auto n = A.rows();
  VectorXd x = x0;
  double J = 0.0;
  const double h = T / sub;
  for (int k = 0; k < periods; ++k) {
    const VectorXd u = -K * x;
    const VectorXd Bu = B * u;
    const double uRu = u.dot(R * u);
    auto f = [&](const VectorXd& s, VectorXd& ds, double& dj) {
      ds = A * s + Bu;
      dj = s.dot(Q * s) + uRu;
    };
    for (int i = 0; i < sub; ++i) {
      VectorXd k1(n), k2(n), k3(n), k4(n);
      double j1, j2, j3, j4;
      f(x, k1, j1);
      f(x + 0.5 * h * k1, k2, j2);
      f(x + 0.5 * h * k2, k3, j3);
      f(x + h * k3, k4, j4);
      x += h / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4);
      J += h / 6.0 * (j1 + 2 * j2 + 2 * j3 + j4);
    }
  }
  return J;
}

}  // namespace

TEST_CASE("scalar DARE matches its closed form, stable and unstable a, weights 1e-6..1e12",
          "[dare]") {
  const auto [a, b, q, r] = GENERATE(table<double, double, double, double>({
      {0.5, 1.0, 1.0, 1.0},
      {1.5, 1.0, 1.0, 1.0},
      {-3.0, 0.2, 1e12, 1.0},
      {0.999, 1e-3, 1e-6, 1.0},
      {1.0, 1.0, 1.0, 1e-6},
      {2.0, 5.0, 1e-3, 1e3},
  }));
  const MatrixXd A = MatrixXd::Constant(1, 1, a), B = MatrixXd::Constant(1, 1, b);
  const MatrixXd Q = MatrixXd::Constant(1, 1, q), R = MatrixXd::Constant(1, 1, r);
  const ccs::DareSolution s = ccs::solve_dare(A, B, Q, R, MatrixXd::Zero(1, 1));
  // b^2 P^2 + (r (1 - a^2) - q b^2) P - q r = 0, positive root (stable form of the formula).
  const double c1 = r * (1.0 - a * a) - q * b * b;
  const double disc = std::sqrt(c1 * c1 + 4.0 * b * b * q * r);
  const double P = c1 <= 0.0 ? (disc - c1) / (2.0 * b * b) : 2.0 * q * r / (c1 + disc);
  INFO("a = " << a << ", b = " << b << ", q = " << q << ", r = " << r << ", P = " << s.P);
  CHECK(std::abs(s.P(0, 0) - P) <= 1e-12 * P);
  CHECK(std::abs(s.K(0, 0) - a * b * P / (r + b * b * P)) <= 1e-12 * std::abs(s.K(0, 0)));
  CHECK(std::abs(a - b * s.K(0, 0)) < 1.0);
}

TEST_CASE(
    "random MIMO DAREs (unstable, cross term, states scaled 1e-6..1e6) agree with value "
    "iteration and satisfy the equation to 1e-12",
    "[dare]") {
  std::mt19937 rng(20261215);
  for (int trial = 0; trial < 40; ++trial) {
    const int n = 2 + trial % 6, m = 1 + trial % 3;
    MatrixXd A = random_matrix(rng, n, n);
    A *= (trial % 2 ? 1.3 : 0.8) / A.eigenvalues().cwiseAbs().maxCoeff();  // unstable or not
    const MatrixXd B = random_matrix(rng, n, m);
    const MatrixXd Cq = random_matrix(rng, n, n);
    MatrixXd Q = Cq.transpose() * Cq + 0.1 * MatrixXd::Identity(n, n);
    const MatrixXd Rh = random_matrix(rng, m, m);
    MatrixXd R = Rh.transpose() * Rh + MatrixXd::Identity(m, m);
    MatrixXd N = trial % 3 == 0 ? MatrixXd(0.1 * random_matrix(rng, n, m)) : MatrixXd::Zero(n, m);
    // Keep [Q N; N' R] >= 0: Q - N R^-1 N' >= 0 with the 0.1 I margin.
    {
      const MatrixXd S = Q - N * R.inverse() * N.transpose();
      if (Eigen::SelfAdjointEigenSolver<MatrixXd>(S).eigenvalues().minCoeff() <= 0.0) N.setZero();
    }
    // Reference on the well-scaled problem: value iteration of the Riccati difference equation.
    MatrixXd P = Q;
    for (int it = 0; it < 20000; ++it) {
      const MatrixXd G = R + B.transpose() * P * B;
      const MatrixXd F = A.transpose() * P * B + N;
      const MatrixXd Pn = A.transpose() * P * A - F * G.ldlt().solve(F.transpose()) + Q;
      const bool done = (Pn - P).norm() <= 1e-15 * Pn.norm();
      P = 0.5 * (Pn + Pn.transpose());
      if (done) break;
    }
    // Badly scaled coordinates: x = S x_s with S = diag(10^k), k in -6..6.
    VectorXd s(n);
    for (int i = 0; i < n; ++i) s(i) = std::pow(10.0, -6.0 + 12.0 * i / std::max(1, n - 1));
    const MatrixXd As = s.cwiseInverse().asDiagonal() * A * s.asDiagonal();
    const MatrixXd Bs = s.cwiseInverse().asDiagonal() * B;
    const MatrixXd Qs = s.asDiagonal() * Q * s.asDiagonal();
    const MatrixXd Ns = s.asDiagonal() * N;
    const ccs::DareSolution sol = ccs::solve_dare(As, Bs, Qs, R, Ns);
    const MatrixXd P_back = s.cwiseInverse().asDiagonal() * sol.P * s.cwiseInverse().asDiagonal();
    INFO("trial " << trial << " n = " << n << " m = " << m);
    CHECK((P_back - P).norm() <= 1e-9 * P.norm());
    CHECK(sol.relative_residual <= ccs::kDareResidualTol);
    CHECK(dare_residual(A, B, Q, R, N, P_back) <= 1e-12);
    CHECK((As - Bs * sol.K).eigenvalues().cwiseAbs().maxCoeff() < 1.0);
  }
}

TEST_CASE("a DARE without a stabilizing solution is a NumericalError, bad sizes an InputError",
          "[dare][errors]") {
  MatrixXd A(2, 2), B(2, 1);
  A << 1.2, 0, 0, 0.5;
  B << 0, 1;  // the unstable mode 1.2 is not reachable
  const MatrixXd Q = MatrixXd::Identity(2, 2), R = MatrixXd::Identity(1, 1);
  CHECK_THROWS_AS(ccs::solve_dare(A, B, Q, R, MatrixXd::Zero(2, 1)), ccs::NumericalError);
  CHECK_THROWS_AS(ccs::solve_dare(A, B, Q, MatrixXd::Identity(2, 2), MatrixXd::Zero(2, 1)),
                  ccs::InputError);
  CHECK_THROWS_AS(ccs::solve_dare(A, B, Q, -R, MatrixXd::Zero(2, 1)), ccs::InputError);
}

TEST_CASE("the sampled cost equals the Van Loan exponential of its definition to 1e-12",
          "[dare][lqrd]") {
  // Independent route: expm([-At' W; 0 At] T) = [. E12; 0 Phi], W_d = Phi' E12 (Van Loan 1978),
  // on moderately scaled random plants where a plain exponential is accurate.
  std::mt19937 rng(7);
  for (int trial = 0; trial < 20; ++trial) {
    const int n = 2 + trial % 4, m = 1 + trial % 2;
    const MatrixXd A = random_matrix(rng, n, n), B = random_matrix(rng, n, m);
    const MatrixXd Cq = random_matrix(rng, n, n);
    const MatrixXd Q = Cq.transpose() * Cq;
    const MatrixXd R = MatrixXd::Identity(m, m);
    const MatrixXd N = 0.1 * random_matrix(rng, n, m);
    const double T = trial % 2 ? 0.05 : 1.5;  // one panel, and several
    const ccs::SampledCost c = ccs::sampled_cost(A, B, Q, R, N, T);
    const int nm = n + m;
    MatrixXd At = MatrixXd::Zero(nm, nm);
    At.topLeftCorner(n, n) = A;
    At.topRightCorner(n, m) = B;
    MatrixXd W(nm, nm);
    W << Q, N, N.transpose(), R;
    MatrixXd M = MatrixXd::Zero(2 * nm, 2 * nm);
    M.topLeftCorner(nm, nm) = -At.transpose() * T;
    M.topRightCorner(nm, nm) = W * T;
    M.bottomRightCorner(nm, nm) = At * T;
    const MatrixXd E = M.exp();
    const MatrixXd Phi = E.bottomRightCorner(nm, nm);
    const MatrixXd Wd = Phi.transpose() * E.topRightCorner(nm, nm);
    MatrixXd mine(nm, nm);
    mine << c.Qd, c.Nd, c.Nd.transpose(), c.Rd;
    INFO("trial " << trial << " T = " << T);
    CHECK((mine - Wd).norm() <= 1e-12 * Wd.norm());
    CHECK((c.Ad - Phi.topLeftCorner(n, n)).norm() <= 1e-13 * Phi.norm());
    CHECK((c.Bd - Phi.topRightCorner(n, m)).norm() <= 1e-13 * Phi.norm());
  }
}

TEST_CASE(
    "the sampled-cost LQR gives the continuous cost of a long simulation of the held "
    "loop, and no nearby gain does better (Table II weights at 50 kHz)",
    "[dare][lqrd]") {
  // One Frenet axis: eps_ddot = u (B = [0; 1] in the LQR convention), Table II K1 contour
  // weights q_p = 1e14, q_v = 2.48e9, r = 1, sampled at T = 2e-5 s (K_d T = 1).
  MatrixXd A(2, 2), B(2, 1);
  A << 0, 1, 0, 0;
  B << 0, 1;
  const MatrixXd Q = VectorXd{{1e14, 2.48e9}}.asDiagonal();
  const MatrixXd R = MatrixXd::Identity(1, 1);
  const double T = 2e-5;
  const ccs::DareSolution s = ccs::lqr_sampled(A, B, Q, R, MatrixXd(), T);
  const VectorXd x0{{1e-6, -2e-4}};  // 1 um and -0.2 mm/s
  const int periods = 4000;          // 80 ms: the loop decays by ~e^-80 (poles ~1e3..5e4 rad/s)
  const double J_sim = simulated_cost(A, B, Q, R, s.K, x0, T, periods, 64);
  const double J_pred = x0.dot(s.P * x0);
  INFO("J_sim = " << J_sim << ", x0' P x0 = " << J_pred << ", K = " << s.K);
  CHECK(std::abs(J_sim - J_pred) <= 1e-9 * J_pred);
  // Optimality: perturbed gains cost more in the same simulation.
  for (int i = 0; i < 2; ++i)
    for (const double f : {0.98, 1.02}) {
      MatrixXd K = s.K;
      K(0, i) *= f;
      CHECK(simulated_cost(A, B, Q, R, K, x0, T, periods, 64) > J_sim);
    }
  // The continuous LQR is its limit: at T = 2e-8 the gains agree to ~K_d T.
  const ccs::CareSolution c = ccs::solve_care(A, B, Q, R);
  const ccs::DareSolution fine = ccs::lqr_sampled(A, B, Q, R, MatrixXd(), 2e-8);
  CHECK((fine.K - c.K).norm() <= 1e-3 * c.K.norm());
  CHECK((s.K - c.K).norm() > 1e-2 * c.K.norm());  // at 50 kHz the sampled design differs
}

TEST_CASE("a DARE that decouples is solved part by part, with exact zeros between the parts",
          "[dare][parts]") {
  // As the CARE's test: two or three parts (an unstable one among them), weights over 8
  // decades, states and inputs interleaved; the reference is the same DARE with a 1e-300
  // coupling in Q, which SB02OD solves as one.
  std::mt19937 g(2412u);
  // Spectral radius up to 1.3: some parts open-loop unstable.
  const auto block_a = [](std::mt19937& r, int, int nk) {
    return MatrixXd(1.3 / std::sqrt(nk) * random_matrix(r, nk, nk) / 2.0);
  };
  for (int trial = 0; trial < 40; ++trial) {
    INFO("trial " << trial);
    const ccs_test::DecoupledRiccati d =
        ccs_test::random_decoupled_riccati(g, 2 + trial % 2, block_a);
    const MatrixXd N = MatrixXd::Zero(d.B.rows(), d.B.cols());
    const ccs::DareSolution split = ccs::solve_dare(d.A, d.B, d.Q, d.R, N);
    const ccs::DareSolution coupled = ccs::solve_dare(d.A, d.B, d.coupled_q(), d.R, N);
    CHECK(split.relative_residual <= ccs::kDareResidualTol);
    // Recomputed here in the original coordinates, where forming it loses digits (up to
    // 1.1e-11 on these weights, the coupled solve's alike, against the solvers' own 1e-16):
    // the solver's acceptance bound.
    CHECK(dare_residual(d.A, d.B, d.Q, d.R, N, split.P) <= ccs::kDareResidualTol);
    CHECK(split.closed_loop_poles.cwiseAbs().maxCoeff() < 1.0);
    CHECK((split.K - coupled.K).norm() <= 1e-9 * coupled.K.norm());
    CHECK((split.P - coupled.P).norm() <= 1e-9 * coupled.P.norm());
    d.check_block_diagonal(split.P, split.K);
  }
}
