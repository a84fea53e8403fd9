// LQG output feedback (lqr/lqg.h): the controller against the scalar closed form, and on random
// MIMO plants (unstable, badly scaled, fewer measurements than states, D_yu != 0) its loop's
// H2 cost -- by an independent Lyapunov solve of the loop formed here by hand -- equals the
// separation formula, and no perturbation of its gains does better (H2 optimality).
#include <catch2/catch.hpp>

#include <Eigen/Dense>
#include <cmath>
#include <random>

#include "lqr/lqg.h"
#include "plant_models/errors.h"
#include "plant_models/lyapunov.h"

using namespace ccs;
using Eigen::MatrixXd;

namespace {

struct Case {
  MatrixXd A, G, B_u, C_y, D_yu, Q, R, W, V;
  Eigen::VectorXd scale;  // the states' scales (the loop is evaluated in unit-scaled states)
};

// Symmetric square root of a PSD matrix.
MatrixXd sqrtm(const MatrixXd& M) {
  Eigen::SelfAdjointEigenSolver<MatrixXd> e(0.5 * (M + M.transpose()));
  return e.eigenvectors() * e.eigenvalues().cwiseMax(0.0).cwiseSqrt().asDiagonal() *
         e.eigenvectors().transpose();
}

// The loop of the plant x' = A x + G W^1/2 w1 + B_u u, y = C_y x + D_yu u + V^1/2 w2 with the
// controller (Ak, Bk, Ck, 0), output z = [Q^1/2 x; R^1/2 u]; its squared H2 norm from the
// controllability Gramian. Built from the matrices, not from the library's loop algebra.
// +inf if the loop is not stable.
double loop_h2_squared(const Case& c, const MatrixXd& Ak, const MatrixXd& Bk, const MatrixXd& Ck) {
  const Eigen::Index n = c.A.rows(), nk = Ak.rows(), nw = c.G.cols(), ny = c.C_y.rows();
  MatrixXd Acl(n + nk, n + nk);
  Acl << c.A, c.B_u * Ck, Bk * c.C_y, Ak + Bk * c.D_yu * Ck;
  if (Eigen::EigenSolver<MatrixXd>(Acl).eigenvalues().real().maxCoeff() >= 0.0)
    return std::numeric_limits<double>::infinity();
  MatrixXd Bcl = MatrixXd::Zero(n + nk, nw + ny);
  Bcl.topLeftCorner(n, nw) = c.G * sqrtm(c.W);
  Bcl.bottomRightCorner(nk, ny) = Bk * sqrtm(c.V);
  MatrixXd Ccl = MatrixXd::Zero(n + c.R.rows(), n + nk);
  Ccl.topLeftCorner(n, n) = sqrtm(c.Q);
  Ccl.bottomRightCorner(c.R.rows(), nk) = sqrtm(c.R) * Ck;
  // In the states x = S x~, xhat = S xhat~ (S = diag(scale)): an exact similarity that takes the
  // 6 decades of scale out of the Lyapunov equation (unscaled, its two Gramians disagree by
  // 4e-6 on some of these loops).
  Eigen::VectorXd t(n + nk);
  t << c.scale, c.scale;
  const MatrixXd At = t.cwiseInverse().asDiagonal() * Acl * t.asDiagonal();
  const MatrixXd Bt = t.cwiseInverse().asDiagonal() * Bcl, Ct = Ccl * t.asDiagonal();
  const MatrixXd Wc = solve_lyapunov(At, Bt * Bt.transpose()).X;
  return (Ct * Wc * Ct.transpose()).trace();
}

Case random_case(std::mt19937& rng) {
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  std::uniform_int_distribution<int> dn(2, 6);
  const int n = dn(rng);
  const int nu = std::uniform_int_distribution<int>(1, std::max(1, n - 1))(rng);
  const int ny = std::uniform_int_distribution<int>(1, std::max(1, n - 1))(rng);
  const int nw = std::uniform_int_distribution<int>(1, n)(rng);
  Case c;
  // State scales over 6 decades; A with unstable modes.
  Eigen::VectorXd s(n);
  for (int i = 0; i < n; ++i) s(i) = std::pow(10.0, 3.0 * u(rng));
  c.scale = s;
  c.A = MatrixXd::NullaryExpr(n, n, [&] { return u(rng); }) + 0.3 * MatrixXd::Identity(n, n);
  c.A = s.asDiagonal() * c.A * s.cwiseInverse().asDiagonal();
  c.G = s.asDiagonal() * MatrixXd::NullaryExpr(n, nw, [&] { return u(rng); });
  c.B_u = s.asDiagonal() * MatrixXd::NullaryExpr(n, nu, [&] { return u(rng); });
  c.C_y = MatrixXd::NullaryExpr(ny, n, [&] { return u(rng); }) * s.cwiseInverse().asDiagonal();
  c.D_yu = 0.5 * MatrixXd::NullaryExpr(ny, nu, [&] { return u(rng); });
  const MatrixXd sq = MatrixXd::NullaryExpr(n, n, [&] { return u(rng); });
  c.Q = s.cwiseInverse().asDiagonal() * (sq * sq.transpose() + 0.1 * MatrixXd::Identity(n, n)) *
        s.cwiseInverse().asDiagonal();
  const MatrixXd sr = MatrixXd::NullaryExpr(nu, nu, [&] { return u(rng); });
  c.R = sr * sr.transpose() + 0.5 * MatrixXd::Identity(nu, nu);
  const MatrixXd sw = MatrixXd::NullaryExpr(nw, nw, [&] { return u(rng); });
  c.W = sw * sw.transpose() + 0.1 * MatrixXd::Identity(nw, nw);
  const MatrixXd sv = MatrixXd::NullaryExpr(ny, ny, [&] { return u(rng); });
  c.V = std::pow(10.0, 2.0 * u(rng)) * (sv * sv.transpose() + 0.5 * MatrixXd::Identity(ny, ny));
  return c;
}

}  // namespace

TEST_CASE("LQG of a scalar plant: the controller of the closed-form Riccati solutions",
          "[lqr][lqg]") {
  // x' = a x + u + w, y = x + n: X = r (a + sqrt(a^2 + q / r)), F = X / r; Y = v (a + sqrt(a^2 +
  // w / v)), L = Y / v; K = (a - F - L, L, -F, 0).
  const double a = 1.5, q = 4.0, r = 0.5, w = 3.0, v = 0.02;
  const auto m = [](double x) { return MatrixXd::Constant(1, 1, x); };
  const LqgSolution s = lqg(m(a), m(1.0), m(1.0), m(1.0), m(0.0), m(q), m(r), m(w), m(v));
  const double F = a + std::sqrt(a * a + q / r), L = a + std::sqrt(a * a + w / v);
  CHECK(s.control.K(0, 0) == Approx(F).epsilon(1e-12));
  CHECK(s.L(0, 0) == Approx(L).epsilon(1e-12));
  CHECK(s.K.A(0, 0) == Approx(a - F - L).epsilon(1e-12));
  CHECK(s.K.B(0, 0) == Approx(L).epsilon(1e-12));
  CHECK(s.K.C(0, 0) == Approx(-F).epsilon(1e-12));
  CHECK(s.K.D(0, 0) == 0.0);
  const double X = r * F, Y = v * L;
  CHECK(s.h2_cost_squared == Approx(X * w + Y * F * r * F).epsilon(1e-12));
}

TEST_CASE(
    "LQG on 60 random MIMO plants: the loop's H2 cost equals the separation formula, and no "
    "perturbed gain does better",
    "[lqr][lqg]") {
  std::mt19937 rng(2026);
  std::normal_distribution<double> g(0.0, 1.0);
  int checked = 0;
  for (int trial = 0; trial < 60; ++trial) {
    const Case c = random_case(rng);
    INFO("trial " << trial << ", n = " << c.A.rows());
    LqgSolution s;
    try {
      s = lqg(c.A, c.G, c.B_u, c.C_y, c.D_yu, c.Q, c.R, c.W, c.V);
    } catch (const InputError&) {
      continue;  // a random (A, C_y) may be undetectable or (A, B_u) unstabilizable: refused
    }
    ++checked;
    CHECK(s.control.relative_residual <= kCareResidualTol);
    CHECK(s.filter.relative_residual <= kCareResidualTol);
    const double J = loop_h2_squared(c, s.K.A, s.K.B, s.K.C);
    REQUIRE(std::isfinite(J));
    CHECK(J == Approx(s.h2_cost_squared).epsilon(1e-7));
    // Optimality: any other filter or state-feedback gain costs more (to second order).
    const MatrixXd F = s.control.K, L = s.L;
    for (int p = 0; p < 6; ++p) {
      const MatrixXd dF = 1e-3 * F.norm() *
                          MatrixXd::NullaryExpr(F.rows(), F.cols(), [&] { return g(rng); }) /
                          std::sqrt(static_cast<double>(F.size()));
      const MatrixXd dL = 1e-3 * L.norm() *
                          MatrixXd::NullaryExpr(L.rows(), L.cols(), [&] { return g(rng); }) /
                          std::sqrt(static_cast<double>(L.size()));
      const MatrixXd F2 = p % 2 == 0 ? MatrixXd(F + dF) : F;
      const MatrixXd L2 = p % 3 == 0 ? L : MatrixXd(L + dL);
      const MatrixXd Ak = c.A - c.B_u * F2 - L2 * c.C_y + L2 * c.D_yu * F2;
      const double J2 = loop_h2_squared(c, Ak, L2, -F2);
      CHECK(J2 >= J * (1.0 - 1e-9));
    }
  }
  CHECK(checked >= 40);
}

TEST_CASE("LQG refuses an undetectable measurement and names the filter equation", "[lqr][lqg]") {
  // y sees only x1 of two decoupled unstable modes: (A, C_y) is not detectable.
  MatrixXd A(2, 2), B(2, 1), C(1, 2);
  A << 1.0, 0.0, 0.0, 2.0;
  B << 1.0, 1.0;
  C << 1.0, 0.0;
  CHECK_THROWS_WITH(
      lqg(A, B, B, C, MatrixXd::Zero(1, 1), MatrixXd::Identity(2, 2), MatrixXd::Identity(1, 1),
          MatrixXd::Identity(1, 1), MatrixXd::Identity(1, 1)),
      Catch::Contains("Kalman filter") && Catch::Contains("(C_y, A) is not detectable") &&
          Catch::Contains("lambda = 2") && Catch::Contains("measurements y"));
}

TEST_CASE(
    "LQG refuses process noise that does not reach an unstable mode, in the filter's words, not "
    "the control equation's",
    "[lqr][lqg]") {
  // w drives only x1 of two decoupled unstable modes; u and y see both. The filter equation is
  // the control one of the dual system, whose "state weight" is B_w W B_w^T: its refusal must
  // name the process noise, not ask for a positive (control) weight.
  MatrixXd A(2, 2), B_w(2, 1), B_u(2, 1), C(1, 2);
  A << 1.0, 0.0, 0.0, 2.0;
  B_w << 1.0, 0.0;
  B_u << 1.0, 1.0;
  C << 1.0, 1.0;
  CHECK_THROWS_WITH(
      lqg(A, B_w, B_u, C, MatrixXd::Zero(1, 1), MatrixXd::Identity(2, 2), MatrixXd::Identity(1, 1),
          MatrixXd::Identity(1, 1), MatrixXd::Identity(1, 1)),
      Catch::Contains("Kalman filter") && Catch::Contains("lambda = 2") &&
          Catch::Contains("process noise") && !Catch::Contains("positive weight"));
}
