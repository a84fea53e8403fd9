// evaluate_dynamics() is evaluate() without J and the conditioning estimate; it runs the same
// code, so everything it fills must equal evaluate()'s bit for bit.
#include <catch2/catch.hpp>

#include <cmath>
#include <numbers>
#include <random>

#include "plant_models/pkm_dynamics.h"
#include "plant_models/errors.h"

using namespace ccs;

namespace {

double rel(const Eigen::MatrixXd& a, const Eigen::MatrixXd& b) {
  return (a - b).norm() / std::max(b.norm(), 1e-300);
}

}  // namespace

TEST_CASE("evaluate_dynamics equals evaluate bit for bit on random poses, rates and spin") {
  const double pi = std::numbers::pi;
  std::mt19937_64 rng(7);
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  Machine m;
  m.m_link = 0.41;  // a non-default machine, so a parameter mix-up cannot cancel out
  m.r_pf = 0.012;
  PkmData ref, fast;
  int checked = 0;
  for (int n = 0; n < 300; ++n) {
    const double sigma = pi / 4 + 0.3 * u(rng), omega = pi * u(rng);
    Vector6d x;
    x << 0.03 * std::cos(sigma) * std::cos(omega) + 0.004 * u(rng),
        0.03 * std::cos(sigma) * std::sin(omega) + 0.004 * u(rng),
        -0.08 + 0.03 * std::sin(sigma) + 0.004 * u(rng), omega + 0.1 * u(rng),
        pi / 2 - sigma + 0.1 * u(rng), 0.3 * u(rng);
    if (!check_pose(m, x).ok()) continue;
    Vector6d xd;
    for (int i = 0; i < 6; ++i) xd[i] = (i < 3 ? 0.05 : 2.0) * u(rng);
    const SpindleState sp{2.6e4 * u(rng), 1e3 * u(rng)};
    evaluate(m, x, xd, sp, ref);
    evaluate_dynamics(m, x, xd, sp, fast);
    CHECK(rel(fast.M, ref.M) == 0.0);
    CHECK(rel(fast.h, ref.h) == 0.0);
    CHECK(rel(fast.g, ref.g) == 0.0);
    CHECK(rel(fast.tau_gyro, ref.tau_gyro) == 0.0);
    CHECK(rel(fast.kin.Jinv, ref.kin.Jinv) == 0.0);
    CHECK(rel(fast.kin.qddot_bias, ref.kin.qddot_bias) == 0.0);
    ++checked;
  }
  CHECK(checked > 200);
}

TEST_CASE("evaluate_dynamics rejects a pose outside the workspace and a non-finite rate") {
  Machine m;
  PkmData d;
  Vector6d x;
  x << 0.0, 0.0, -0.08, 0.0, 0.0, 0.0;  // beta = 0: Euler angles singular
  CHECK_THROWS_AS(evaluate_dynamics(m, x, Vector6d::Zero(), {}, d), InputError);
  x << 0.0212132, 0.0, -0.0587868, 0.0, 0.785398, 0.0;
  Vector6d xd = Vector6d::Zero();
  xd[2] = std::nan("");
  CHECK_THROWS_AS(evaluate_dynamics(m, x, xd, {}, d), InputError);
  CHECK_THROWS_AS(evaluate_dynamics(m, x, Vector6d::Zero(), {std::nan(""), 0.0}, d), InputError);
}
