// CARE / LQR: closed forms, residuals, symmetric PSD P, stable closed loop, error messages.
#include <catch2/catch.hpp>

#include <Eigen/Dense>
#include <algorithm>
#include <cmath>
#include <random>
#include <string>
#include <tuple>
#include <vector>

#include "lqr/care.h"
#include "lqr/lqr.h"
#include "plant_models/errors.h"
#include "plant_models/lyapunov.h"
#include "random_parts.h"

using Eigen::MatrixXd;

// Checks both the exception type and its message (Catch2 v2 string matchers act on what()).
#define CHECK_THROWS_TYPE_WITH(expr, type, matcher) \
  do {                                              \
    CHECK_THROWS_AS(expr, type);                    \
    CHECK_THROWS_WITH(expr, matcher);               \
  } while (false)
using Eigen::VectorXd;

namespace {

double rel_err(double a, double b) { return std::abs(a - b) / std::abs(b); }

// Riccati residual, recomputed here from the returned P and K.
double riccati_residual(const MatrixXd& A, const MatrixXd& B, const MatrixXd& Q, const MatrixXd& R,
                        const MatrixXd& P) {
  const MatrixXd K = R.llt().solve(B.transpose() * P);
  const MatrixXd PA = P * A;
  const MatrixXd KRK = K.transpose() * R * K;
  return (PA.transpose() + PA - KRK + Q).norm() / (2 * PA.norm() + KRK.norm() + Q.norm());
}

void check_solution_properties(const MatrixXd& A, const MatrixXd& B, const MatrixXd& Q,
                               const MatrixXd& R, const ccs::CareSolution& s) {
  CHECK(s.relative_residual <= ccs::kCareResidualTol);
  CHECK(riccati_residual(A, B, Q, R, s.P) < 1e-12);
  CHECK((s.P - s.P.transpose()).norm() <= 1e-15 * s.P.norm());
  Eigen::SelfAdjointEigenSolver<MatrixXd> es(s.P);
  CHECK(es.eigenvalues().minCoeff() >= -1e-12 * es.eigenvalues().maxCoeff());
  const Eigen::VectorXcd cl = (A - B * s.K).eigenvalues();
  CHECK(cl.real().maxCoeff() < 0.0);
  CHECK(s.closed_loop_poles.real().maxCoeff() < 0.0);
  // K = R^-1 B^T P
  CHECK((s.K - R.llt().solve(B.transpose() * s.P)).norm() <= 1e-13 * s.K.norm());
}

}  // namespace

TEST_CASE("double integrator gain matches the closed form to 1e-12 over weights 1e-2..1e14",
          "[care]") {
  const auto [qp, qv, r] = GENERATE(table<double, double, double>({
      {1.0, 1.0, 1.0},
      {1e14, 1e7, 1.0},
      {4e12, 9.6e7, 1.0},   // Table II K1 lag axis: K_p = 2e6, K_d = 1e4
      {1e14, 2.48e9, 1.0},  // Table II K1 contour axes: K_p = 1e7, K_d = 5e4
      {1e7, 1e14, 1.0},
      {1e10, 1e8, 1e-2},
      {2.25e12, 6.1e7, 1.0},  // Table II K2 lag axis
      {1e14, 1e7, 1e3},
  }));
  MatrixXd A(2, 2), B(2, 1);
  A << 0, 1, 0, 0;
  B << 0, 1;
  const MatrixXd Q = VectorXd{{qp, qv}}.asDiagonal();
  const MatrixXd R = MatrixXd::Constant(1, 1, r);
  const ccs::CareSolution s = ccs::solve_care(A, B, Q, R);
  const double k1 = std::sqrt(qp / r);
  const double k2 = std::sqrt(qv / r + 2.0 * std::sqrt(qp / r));
  INFO("qp = " << qp << ", qv = " << qv << ", r = " << r << ", K = " << s.K);
  CHECK(rel_err(s.K(0, 0), k1) < 1e-12);
  CHECK(rel_err(s.K(0, 1), k2) < 1e-12);
  // P = r [k1 k2, k1; k1, k2]
  CHECK(rel_err(s.P(0, 0), r * k1 * k2) < 1e-12);
  CHECK(rel_err(s.P(0, 1), r * k1) < 1e-12);
  CHECK(rel_err(s.P(1, 1), r * k2) < 1e-12);
  check_solution_properties(A, B, Q, R, s);
}

TEST_CASE("3-axis 6-state double integrator reproduces Table II gains through lqr()", "[care]") {
  // States [eps_l, eps_n, eps_b, eps_l_dot, eps_n_dot, eps_b_dot]; Table II K1:
  // K_p = diag(2e6, 1e7, 1e7), K_d = diag(1e4, 5e4, 5e4).
  const VectorXd kp{{2e6, 1e7, 1e7}};
  const VectorXd kd{{1e4, 5e4, 5e4}};
  const VectorXd qp = kp.cwiseProduct(kp);
  const VectorXd qv = kd.cwiseProduct(kd) - 2.0 * kp;
  MatrixXd A = MatrixXd::Zero(6, 6), Bu = MatrixXd::Zero(6, 3);
  A.topRightCorner(3, 3).setIdentity();
  Bu.bottomRows(3) = -MatrixXd::Identity(3, 3);  // frenet_error plant: eps_ddot = -u + d
  VectorXd qdiag(6);
  qdiag << qp, qv;
  const MatrixXd Q = qdiag.asDiagonal();
  const MatrixXd R = MatrixXd::Identity(3, 3);
  // Paper convention u = K y: the paper gain is the LQR gain of (A, -B_u).
  const ccs::CareSolution s = ccs::lqr(A, -Bu, Q, R);
  for (int i = 0; i < 3; ++i) {
    CHECK(rel_err(s.K(i, i), kp(i)) < 1e-12);
    CHECK(rel_err(s.K(i, 3 + i), kd(i)) < 1e-12);
  }
  MatrixXd off = s.K;
  for (int i = 0; i < 3; ++i) off(i, i) = off(i, 3 + i) = 0.0;
  CHECK(off.cwiseAbs().maxCoeff() <= 1e-12 * s.K.cwiseAbs().maxCoeff());
  check_solution_properties(A, -Bu, Q, R, s);
  // The paper's closed loop A + B_u K_paper is stable.
  CHECK((A + Bu * s.K).eigenvalues().real().maxCoeff() < 0.0);
}

TEST_CASE("coupled 5-state 2-input CARE agrees with an independent Kleinman iteration", "[care]") {
  // Unstable, coupled, non-symmetric A with a cross term N. The reference is computed
  // independently below by Kleinman's iteration (full Lyapunov solves, no Hamiltonian).
  MatrixXd A(5, 5);
  A << 0.2, 1.0, 0.0, -0.3, 0.0,  //
      -1.0, 0.1, 2.0, 0.0, 0.5,   //
      0.0, -0.4, -0.5, 1.0, 0.0,  //
      0.3, 0.0, -1.5, 0.05, 1.0,  //
      0.0, 0.7, 0.0, -2.0, -1.0;
  MatrixXd B(5, 2);
  B << 1, 0, 0, 0.5, 0.3, 0, 0, 1, 0.2, -0.4;
  MatrixXd Cq(3, 5);
  Cq << 1, 0, 0, 0, 1, 0, 2, 0, 1, 0, 0, 0, 1, 0, 0.5;
  const MatrixXd Q = Cq.transpose() * Cq + 0.1 * MatrixXd::Identity(5, 5);
  MatrixXd R(2, 2);
  R << 2.0, 0.3, 0.3, 1.0;
  MatrixXd N(5, 2);
  N << 0.1, 0, 0, 0.05, 0, 0, 0.02, 0, 0, 0.1;
  const ccs::CareSolution s = ccs::solve_care(A, B, Q, R, N);

  // Kleinman iteration from the stabilizing gain K0 = 10 B^T (A - B K0 Hurwitz, checked).
  MatrixXd K = 10.0 * B.transpose();
  REQUIRE((A - B * K).eigenvalues().real().maxCoeff() < 0.0);
  const MatrixXd Rinv = R.inverse();
  MatrixXd P;
  for (int it = 0; it < 60; ++it) {
    const MatrixXd Ac = A - B * K;
    const MatrixXd W = Q - N * K - K.transpose() * N.transpose() + K.transpose() * R * K;
    P = ccs::solve_lyapunov(Ac.transpose(), W).X;
    K = Rinv * (B.transpose() * P + N.transpose());
  }
  CHECK((s.P - P).norm() <= 1e-10 * P.norm());
  CHECK((s.K - K).norm() <= 1e-10 * K.norm());
  // Residual with the cross term.
  const MatrixXd PA = s.P * A;
  const MatrixXd PBN = s.P * B + N;
  const MatrixXd res = PA.transpose() + PA - PBN * R.llt().solve(PBN.transpose()) + Q;
  CHECK(res.norm() <= 1e-12 * (2 * PA.norm() + Q.norm()));
  CHECK(s.relative_residual <= ccs::kCareResidualTol);
  CHECK((A - B * s.K).eigenvalues().real().maxCoeff() < 0.0);
  CHECK(s.K.isApprox(R.llt().solve(B.transpose() * s.P + N.transpose()), 1e-13));
}

TEST_CASE("lightly damped oscillator chain with badly scaled states solves accurately", "[care]") {
  // Two masses with stiffness 1e6 N/m, states in m and m/s, inputs in N; the optimal cost
  // spans many orders of magnitude.
  const double k = 1e6, m1 = 0.5, m2 = 2.0, c = 1.0;
  MatrixXd A = MatrixXd::Zero(4, 4);
  A(0, 2) = A(1, 3) = 1.0;
  A(2, 0) = -2 * k / m1;
  A(2, 1) = k / m1;
  A(3, 0) = k / m2;
  A(3, 1) = -k / m2;
  A(2, 2) = -c / m1;
  A(3, 3) = -c / m2;
  MatrixXd B = MatrixXd::Zero(4, 1);
  B(2, 0) = 1.0 / m1;
  const MatrixXd Q = VectorXd{{1e12, 1e12, 1e2, 1e2}}.asDiagonal();
  const MatrixXd R = MatrixXd::Constant(1, 1, 1e-2);
  const ccs::CareSolution s = ccs::solve_care(A, B, Q, R);
  check_solution_properties(A, B, Q, R, s);
}

TEST_CASE("unstabilizable (A, B) is an InputError naming the mode", "[care][errors]") {
  MatrixXd A(2, 2), B(2, 1);
  A << 1, 0, 0, -1;
  B << 0, 1;  // the unstable mode at +1 is not reachable
  const MatrixXd Q = MatrixXd::Identity(2, 2), R = MatrixXd::Identity(1, 1);
  CHECK_THROWS_TYPE_WITH(
      ccs::solve_care(A, B, Q, R), ccs::InputError,
      Catch::Matchers::Contains("not stabilizable") && Catch::Matchers::Contains("lambda = 1"));
}

TEST_CASE("undetectable (Q, A) with an unstable unobservable mode is an InputError",
          "[care][errors]") {
  MatrixXd A(2, 2), B(2, 1);
  A << 1, 0, 0, -1;
  B << 1, 1;
  const MatrixXd Q = VectorXd{{0.0, 1.0}}.asDiagonal();  // mode +1 not weighted
  const MatrixXd R = MatrixXd::Identity(1, 1);
  CHECK_THROWS_TYPE_WITH(
      ccs::solve_care(A, B, Q, R), ccs::InputError,
      Catch::Matchers::Contains("not detectable") && Catch::Matchers::Contains("lambda = 1"));
  // The double integrator without position weight: the mode at 0 is unobservable.
  MatrixXd A2(2, 2), B2(2, 1);
  A2 << 0, 1, 0, 0;
  B2 << 0, 1;
  const MatrixXd Q2 = VectorXd{{0.0, 1e7}}.asDiagonal();
  CHECK_THROWS_AS(ccs::solve_care(A2, B2, Q2, R), ccs::InputError);
}

TEST_CASE(
    "a lightly damped slow mode that no input reaches and no weight sees is accepted beside a "
    "fast one (stable by the project's rule), a marginal one is still refused",
    "[care][errors]") {
  // Block diagonal: a slow mode at -1.4e-4 +- 0.046i (damping ratio 3e-3) that neither B nor Q
  // touches, and a fast mass-spring-damper of ||A|| ~ 1e8 that they do. A margin of
  // sqrt(eps) ||A|| (1.5 here) took the slow mode for an unstable one and refused the problem.
  const auto problem = [](double re_slow) {
    MatrixXd A = MatrixXd::Zero(4, 4);
    A(0, 0) = A(1, 1) = re_slow;
    A(0, 1) = 0.046;
    A(1, 0) = -0.046;
    A(2, 3) = 1.0;
    A(3, 2) = -1e8;
    A(3, 3) = -2e3;
    MatrixXd B = MatrixXd::Zero(4, 1);
    B(3, 0) = 1e4;
    const MatrixXd Q = VectorXd{{0.0, 0.0, 1e10, 1.0}}.asDiagonal();
    return std::tuple{A, B, Q};
  };
  const MatrixXd R = MatrixXd::Identity(1, 1);
  {
    const auto [A, B, Q] = problem(-1.4e-4);
    const ccs::CareSolution s = ccs::solve_care(A, B, Q, R);
    check_solution_properties(A, B, Q, R, s);
    // The slow mode is left where it is (no input reaches it).
    CHECK(s.P.topLeftCorner(2, 2).norm() <= 1e-12 * s.P.norm());
  }
  {
    // Damping ratio 1e-9: marginal by the project's rule, and unreachable: refused.
    const auto [A, B, Q] = problem(-4.6e-11);
    CHECK_THROWS_TYPE_WITH(ccs::solve_care(A, B, Q, R), ccs::InputError,
                           Catch::Matchers::Contains("not stabilizable") &&
                               Catch::Matchers::Contains("stability margin"));
  }
}

TEST_CASE(
    "the stabilizability and detectability tests do not depend on the units of u or of the "
    "cost: the scalar LQR matches its closed form with B = 1e-8 and with q = r = 1e-15",
    "[care][errors]") {
  // x_dot = a x + b u, cost q x^2 + r u^2: K = (a + sqrt(a^2 + q b^2 / r)) / b.
  const double a = 1000.0;
  const auto closed_form = [&](double b, double q, double r) {
    return (a + std::sqrt(a * a + q * b * b / r)) / b;
  };
  const auto gain = [&](double b, double q, double r) {
    const MatrixXd A = MatrixXd::Constant(1, 1, a), B = MatrixXd::Constant(1, 1, b);
    const MatrixXd Q = MatrixXd::Constant(1, 1, q), R = MatrixXd::Constant(1, 1, r);
    const ccs::CareSolution s = ccs::solve_care(A, B, Q, R);
    CHECK(s.relative_residual <= ccs::kCareResidualTol);
    return s.K(0, 0);
  };
  // u in units of 1e-8 (B = 1e-8, the weight on u 1e16 times smaller, so R = 1 with Q = 1e16):
  // the problem B = 1, q = r = 1. Refused as unstabilizable when ||B|| was compared with ||A||.
  CHECK(gain(1e-8, 1e16, 1.0) == Approx(closed_form(1e-8, 1e16, 1.0)).epsilon(1e-12));
  // The cost in units of 1e-15: refused as undetectable when ||Q^1/2|| was compared with ||A||.
  CHECK(gain(1.0, 1e-15, 1e-15) == Approx(closed_form(1.0, 1.0, 1.0)).epsilon(1e-12));
  CHECK(gain(1.0, 1.0, 1.0) == Approx(closed_form(1.0, 1.0, 1.0)).epsilon(1e-12));
}

TEST_CASE("R not positive definite is an InputError", "[care][errors]") {
  MatrixXd A(2, 2), B(2, 2);
  A << 0, 1, 0, 0;
  B = MatrixXd::Identity(2, 2);
  const MatrixXd Q = MatrixXd::Identity(2, 2);
  MatrixXd R(2, 2);
  R << 1, 2, 2, 1;  // indefinite
  CHECK_THROWS_TYPE_WITH(ccs::solve_care(A, B, Q, R), ccs::InputError,
                         Catch::Matchers::Contains("R is not positive definite"));
  R << 1, 0, 0, 0;  // singular
  CHECK_THROWS_TYPE_WITH(ccs::solve_care(A, B, Q, R), ccs::InputError,
                         Catch::Matchers::Contains("R is not positive definite"));
  R << 1, 0.5, 0, 1;  // not symmetric
  CHECK_THROWS_TYPE_WITH(ccs::solve_care(A, B, Q, R), ccs::InputError,
                         Catch::Matchers::Contains("R must be symmetric"));
}

TEST_CASE("wrong sizes are InputErrors with expected and found shapes", "[care][errors]") {
  MatrixXd A(2, 2), B(2, 1);
  A << 0, 1, 0, 0;
  B << 0, 1;
  const MatrixXd R = MatrixXd::Identity(1, 1);
  CHECK_THROWS_TYPE_WITH(ccs::solve_care(A, B, MatrixXd::Identity(2, 3), R), ccs::InputError,
                         Catch::Matchers::Contains("Q matrix; expected (2, 2) but found (2, 3)"));
  CHECK_THROWS_TYPE_WITH(ccs::solve_care(A, MatrixXd::Ones(3, 1), MatrixXd::Identity(2, 2), R),
                         ccs::InputError, Catch::Matchers::Contains("B matrix"));
  CHECK_THROWS_TYPE_WITH(ccs::solve_care(A, B, MatrixXd::Identity(2, 2), MatrixXd::Identity(2, 2)),
                         ccs::InputError,
                         Catch::Matchers::Contains("R matrix; expected (1, 1) but found (2, 2)"));
  CHECK_THROWS_TYPE_WITH(ccs::solve_care(A, B, MatrixXd::Identity(2, 2), R, MatrixXd::Zero(1, 2)),
                         ccs::InputError,
                         Catch::Matchers::Contains("N matrix; expected (2, 1) but found (1, 2)"));
  CHECK_THROWS_TYPE_WITH(ccs::solve_care(MatrixXd::Zero(2, 3), B, MatrixXd::Identity(2, 2), R),
                         ccs::InputError, Catch::Matchers::Contains("A must be square"));
}

TEST_CASE("an indefinite cost weight (Q, N, R) is an InputError", "[care][errors]") {
  MatrixXd A(2, 2), B(2, 1);
  A << 0, 1, 0, 0;
  B << 0, 1;
  const MatrixXd Q = MatrixXd::Identity(2, 2);
  const MatrixXd R = MatrixXd::Identity(1, 1);
  MatrixXd N(2, 1);
  N << 2.0, 0.0;  // Q - N R^-1 N^T has eigenvalue -3
  CHECK_THROWS_TYPE_WITH(ccs::solve_care(A, B, Q, R, N), ccs::InputError,
                         Catch::Matchers::Contains("not positive semidefinite"));
}

TEST_CASE("imaginary-axis unobservable mode is reported, not returned", "[care][errors]") {
  // Undamped oscillator, the oscillation is not weighted: Hamiltonian eigenvalues on the axis.
  MatrixXd A(2, 2), B(2, 1);
  A << 0, 1, -1, 0;
  B << 0, 1;
  const MatrixXd Q = MatrixXd::Zero(2, 2);
  CHECK_THROWS_AS(ccs::solve_care(A, B, Q, MatrixXd::Identity(1, 1)), ccs::InputError);
}

TEST_CASE("a CARE that decouples is solved part by part, with exact zeros between the parts",
          "[care][parts]") {
  // Three parts of random sizes (one a lightly damped oscillator, weights over 8 decades), the
  // states and inputs interleaved by a random permutation. The reference is the same problem
  // with one coupling entry of 1e-300 in Q, which the whole Hamiltonian's Schur form solves:
  // the part-by-part gain must be its gain to rounding, with every cross-part entry an exact
  // zero where the coupled solve leaves rounding there.
  std::mt19937 g(1224u);
  std::uniform_real_distribution<double> U(-1.0, 1.0);
  const auto block_a = [&](std::mt19937& r, int k, int nk) {
    MatrixXd Ak = MatrixXd::NullaryExpr(nk, nk, [&] { return U(r); });
    if (k == 0 && nk >= 2) Ak.topLeftCorner(2, 2) << -1e-3, 50.0, -50.0, -1e-3;
    return Ak;
  };
  for (int trial = 0; trial < 40; ++trial) {
    INFO("trial " << trial);
    const ccs_test::DecoupledRiccati d =
        ccs_test::random_decoupled_riccati(g, 2 + trial % 2, block_a);
    const ccs::CareSolution split = ccs::lqr(d.A, d.B, d.Q, d.R);
    const ccs::CareSolution coupled = ccs::lqr(d.A, d.B, d.coupled_q(), d.R);
    // The solver's own checks, recomputed here (check_solution_properties' 1e-13 on
    // K = R^-1 B^T P is for well-scaled problems: these have P up to 1e8 and both solves miss
    // it alike, by up to 5e-13).
    CHECK(split.relative_residual <= ccs::kCareResidualTol);
    CHECK(riccati_residual(d.A, d.B, d.Q, d.R, split.P) <= 1e-12);
    CHECK((split.P - split.P.transpose()).norm() == 0.0);
    CHECK((d.A - d.B * split.K).eigenvalues().real().maxCoeff() < 0.0);
    CHECK((split.K - coupled.K).norm() <= 1e-9 * coupled.K.norm());
    CHECK((split.P - coupled.P).norm() <= 1e-9 * coupled.P.norm());
    d.check_block_diagonal(split.P, split.K);
  }
}

TEST_CASE("a decoupled CARE whose part fails a check of its own gets the whole solve's answer",
          "[care][parts]") {
  // Q = diag(1e6, q) with q a rounding-negative weight: the whole problem's validation accepts
  // it (relative to ||Q|| = 1e6), the second part alone would not. Solved as one, as before the
  // part-by-part solve: the same solution for q = -1e-26, the same error for q = -1e-9 (P not
  // PSD), as the problem coupled by 1e-300.
  const MatrixXd A = -MatrixXd::Identity(2, 2), B = MatrixXd::Identity(2, 2),
                 R = MatrixXd::Identity(2, 2);
  for (const double q : {-1e-26, -1e-9}) {
    INFO("q = " << q);
    MatrixXd Q = MatrixXd::Zero(2, 2);
    Q(0, 0) = 1e6;
    Q(1, 1) = q;
    MatrixXd Qc = Q;
    Qc(0, 1) = Qc(1, 0) = 1e-300;
    if (q == -1e-26) {
      const ccs::CareSolution split = ccs::lqr(A, B, Q, R), coupled = ccs::lqr(A, B, Qc, R);
      CHECK((split.K - coupled.K).norm() <= 1e-14 * coupled.K.norm());
      CHECK((split.P - coupled.P).norm() <= 1e-14 * coupled.P.norm());
    } else {
      CHECK_THROWS_AS(ccs::lqr(A, B, Qc, R), ccs::NumericalError);
      CHECK_THROWS_AS(ccs::lqr(A, B, Q, R), ccs::NumericalError);
    }
  }
}
