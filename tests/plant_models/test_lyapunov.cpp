// Continuous Lyapunov equation A X + X A^T + Q = 0.
#include <catch2/catch.hpp>

#include <Eigen/Dense>
#include <cmath>

#include "plant_models/errors.h"
#include "plant_models/lyapunov.h"

using Eigen::MatrixXd;

// Checks both the exception type and its message (Catch2 v2 string matchers act on what()).
#define CHECK_THROWS_TYPE_WITH(expr, type, matcher) \
  do {                                              \
    CHECK_THROWS_AS(expr, type);                    \
    CHECK_THROWS_WITH(expr, matcher);               \
  } while (false)

TEST_CASE("lyapunov: scalar and diagonal closed forms", "[lyapunov]") {
  // a x + x a + q = 0 -> x = -q / (2 a)
  const auto sol =
      ccs::solve_lyapunov(MatrixXd::Constant(1, 1, -3.0), MatrixXd::Constant(1, 1, 2.0));
  CHECK(std::abs(sol.X(0, 0) - 1.0 / 3.0) < 1e-15);
  // Diagonal A: X_ij = -Q_ij / (a_i + a_j)
  const Eigen::VectorXd a{{-1.0, -1e3, -1e-2}};
  MatrixXd Q(3, 3);
  Q << 1, 2, 3, 2, 5, 6, 3, 6, 9;
  const auto s2 = ccs::solve_lyapunov(a.asDiagonal(), Q);
  for (int i = 0; i < 3; ++i)
    for (int j = 0; j < 3; ++j)
      CHECK(std::abs(s2.X(i, j) + Q(i, j) / (a(i) + a(j))) <=
            1e-14 * std::abs(Q(i, j) / (a(i) + a(j))));
}

TEST_CASE("lyapunov: Gramian of a damped oscillator matches the closed form", "[lyapunov]") {
  // x_dot = [0 1; -w^2 -2 z w] x + [0; 1] u: Wc = diag(1/(4 z w^3), 1/(4 z w)).
  const double w = 1414.2, z = 0.3;
  MatrixXd A(2, 2);
  A << 0, 1, -w * w, -2 * z * w;
  MatrixXd B(2, 1);
  B << 0, 1;
  const auto s = ccs::solve_lyapunov(A, B * B.transpose());
  CHECK(std::abs(s.X(0, 0) - 1 / (4 * z * w * w * w)) < 1e-12 / (4 * z * w * w * w));
  CHECK(std::abs(s.X(1, 1) - 1 / (4 * z * w)) < 1e-12 / (4 * z * w));
  CHECK(std::abs(s.X(0, 1)) < 1e-14 * s.X.norm());
  CHECK(s.relative_residual < 1e-14);
}

TEST_CASE("lyapunov: random non-normal stable A, residual and symmetry", "[lyapunov]") {
  std::srand(7);
  const int n = 9;
  MatrixXd M = MatrixXd::Random(n, n);
  const MatrixXd A = M - (M.eigenvalues().real().maxCoeff() + 0.5) * MatrixXd::Identity(n, n);
  const MatrixXd C = MatrixXd::Random(3, n);
  const MatrixXd Q = C.transpose() * C;
  const auto s = ccs::solve_lyapunov(A, Q);
  CHECK((A * s.X + s.X * A.transpose() + Q).norm() <= 1e-13 * (2 * A.norm() * s.X.norm()));
  CHECK(s.X == s.X.transpose());
  Eigen::SelfAdjointEigenSolver<MatrixXd> es(s.X);
  CHECK(es.eigenvalues().minCoeff() > -1e-13 * es.eigenvalues().maxCoeff());
  // Non-symmetric Q works too (general Sylvester form).
  const MatrixXd Qn = MatrixXd::Random(n, n);
  const auto s2 = ccs::solve_lyapunov(A, Qn);
  CHECK((A * s2.X + s2.X * A.transpose() + Qn).norm() <= 1e-13 * (2 * A.norm() * s2.X.norm()));
}

TEST_CASE("lyapunov: singular equations and bad sizes are reported", "[lyapunov][errors]") {
  MatrixXd A(2, 2);
  A << 0, 1, -1, 0;  // eigenvalues +-i: lambda_1 + lambda_2 = 0
  CHECK_THROWS_AS(ccs::solve_lyapunov(A, MatrixXd::Identity(2, 2)), ccs::NumericalError);
  CHECK_THROWS_TYPE_WITH(ccs::solve_lyapunov(MatrixXd::Identity(2, 2), MatrixXd::Identity(3, 3)),
                         ccs::InputError,
                         Catch::Matchers::Contains("expected (2, 2) but found (3, 3)"));
  CHECK_THROWS_AS(ccs::solve_lyapunov(MatrixXd::Zero(2, 3), MatrixXd::Identity(2, 2)),
                  ccs::InputError);
}
