#include <catch2/catch.hpp>

#include <Eigen/Eigenvalues>
#include <algorithm>
#include <cmath>
#include <random>

#include "plant_models/errors.h"
#include "plant_models/generalized_plant.h"
#include "plant_models/state_space.h"

using namespace ccs;

namespace {
Eigen::MatrixXd paper_gain(double kp_t, double kd_t, double kp_n, double kd_n) {
  Eigen::MatrixXd K = Eigen::MatrixXd::Zero(3, 6);
  K(0, 0) = kp_t, K(1, 1) = kp_n, K(2, 2) = kp_n;
  K(0, 3) = kd_t, K(1, 4) = kd_n, K(2, 5) = kd_n;
  return K;
}
}  // namespace

TEST_CASE("frenet_error plant has the channel layout and sizes of Eq. (40)") {
  const GeneralizedPlant P = frenet_error_plant({2.0, 0.0, 0.0});
  CHECK(P.n_x() == 6);
  CHECK(P.n_w() == 3);
  CHECK(P.n_u() == 3);
  CHECK(P.n_z() == 12);
  CHECK(P.n_y() == 6);
  CHECK(P.z_names[9] == "f_t");
  CHECK(channel_index(P.w_names, "d_b") == 2);
  CHECK(channel_index(P.z_names, "nope") == -1);
  // eps_ddot = -u + d: B_u = [0; -I], B_w = [0; I]
  CHECK(P.B_u(3, 0) == -1.0);
  CHECK(P.B_w(3, 0) == 1.0);
  CHECK(P.D_zu(9, 0) == 2.0);  // f = m_eff u
}

TEST_CASE("frenet_error plant with noise adds six measurement channels into y only") {
  const GeneralizedPlant P = frenet_error_plant({1.0, 1e-7, 1e-5});
  REQUIRE(P.n_w() == 9);
  CHECK(P.w_names[3] == "v_eps_t");
  CHECK(P.D_yw(0, 3) == 1e-7);
  CHECK(P.D_yw(3, 6) == 1e-5);
  CHECK(P.B_w.rightCols(6).isZero());
}

TEST_CASE("frenet_error plant rejects non-physical parameters") {
  CHECK_THROWS_AS(frenet_error_plant({0.0, 0.0, 0.0}), InputError);
  CHECK_THROWS_AS(frenet_error_plant({1.0, -1.0, 0.0}), InputError);
}

TEST_CASE(
    "closed loop with a static paper gain has the characteristic polynomial s^2 + K_d s + K_p per "
    "axis") {
  const GeneralizedPlant P = frenet_error_plant({1.0, 0.0, 0.0});
  const ClosedLoop cl = closed_loop(P, StateSpace::gain(paper_gain(2e6, 1e4, 10e6, 5e4)));
  REQUIRE(cl.internally_stable);
  // DC gain d_t -> eps_t = 1/K_p; d_n -> eps_dot_n = 0; d_t -> u_t = 1 (u cancels d at rest)
  const Eigen::MatrixXd G = dc_gain(cl.H);
  CHECK(G(0, 0) == Approx(1.0 / 2e6).epsilon(1e-12));
  CHECK(G(1, 1) == Approx(1.0 / 10e6).epsilon(1e-12));
  CHECK(std::abs(G(4, 1)) < 1e-18);
  CHECK(G(6, 0) == Approx(1.0).epsilon(1e-12));
  // poles of the t axis: roots of s^2 + 1e4 s + 2e6
  const Eigen::VectorXcd p = poles(cl.H);
  const double r1 = -5000.0 + std::sqrt(25e6 - 2e6), r2 = -5000.0 - std::sqrt(25e6 - 2e6);
  int found = 0;
  for (Eigen::Index i = 0; i < p.size(); ++i)
    if (std::abs(p(i) - std::complex<double>(r1, 0)) < 1e-6 * std::abs(r1) ||
        std::abs(p(i) - std::complex<double>(r2, 0)) < 1e-6 * std::abs(r2))
      ++found;
  CHECK(found == 2);
}

TEST_CASE("closed loop names the unstable modes of a destabilizing gain") {
  const GeneralizedPlant P = frenet_error_plant({1.0, 0.0, 0.0});
  const ClosedLoop cl = closed_loop(P, StateSpace::gain(paper_gain(-4.0, 0.0, 1.0, 1.0)));
  CHECK_FALSE(cl.internally_stable);
  CHECK(cl.max_real_pole == Approx(2.0).epsilon(1e-9));
  CHECK_THAT(cl.message, Catch::Contains("unstable modes") && Catch::Contains("s = 2"));
}

TEST_CASE(
    "closed loop of a dynamic controller equals the static one when the controller's states are "
    "hidden") {
  const GeneralizedPlant P = frenet_error_plant({1.0, 0.0, 0.0});
  const Eigen::MatrixXd K = paper_gain(2e6, 1e4, 10e6, 5e4);
  // A stable controller state that is driven by y but never reaches u: H must not change.
  StateSpace Kd{Eigen::MatrixXd::Constant(1, 1, -3.0), Eigen::MatrixXd::Ones(1, 6),
                Eigen::MatrixXd::Zero(3, 1), K};
  const ClosedLoop a = closed_loop(P, StateSpace::gain(K));
  const ClosedLoop b = closed_loop(P, Kd);
  REQUIRE(b.internally_stable);
  for (double w : {0.0, 10.0, 1e3, 1e5}) {
    CHECK((freq_response(a.H, w) - freq_response(b.H, w)).norm() <=
          1e-12 * freq_response(a.H, w).norm());
  }
}

TEST_CASE("closed loop rejects a controller of the wrong size with the expected shape") {
  const GeneralizedPlant P = frenet_error_plant({1.0, 0.0, 0.0});
  CHECK_THROWS_WITH(closed_loop(P, StateSpace::gain(Eigen::MatrixXd::Zero(3, 5))),
                    Catch::Contains("expected 3 outputs x 6 inputs") && Catch::Contains("3 x 5"));
}

TEST_CASE(
    "minimal realization removes uncontrollable and unobservable states and keeps the transfer "
    "function") {
  // G(s) = 1/(s+1) realized with an extra unobservable mode at -2 and an uncontrollable one at -5.
  StateSpace g;
  g.A = Eigen::MatrixXd::Zero(3, 3);
  g.A.diagonal() << -1.0, -2.0, -5.0;
  g.B = (Eigen::MatrixXd(3, 1) << 1.0, 1.0, 0.0).finished();
  g.C = (Eigen::MatrixXd(1, 3) << 1.0, 0.0, 1.0).finished();
  g.D = Eigen::MatrixXd::Zero(1, 1);
  const StateSpace m = minimal_realization(g);
  REQUIRE(m.n_states() == 1);
  CHECK(m.A(0, 0) == Approx(-1.0).epsilon(1e-12));
  for (double w : {0.0, 0.5, 3.0, 100.0})
    CHECK(std::abs(freq_response(m, w)(0, 0) - freq_response(g, w)(0, 0)) < 1e-13);
}

TEST_CASE("zero-order-hold discretization is exact for a first-order system") {
  StateSpace g{Eigen::MatrixXd::Constant(1, 1, -50.0), Eigen::MatrixXd::Constant(1, 1, 2.0),
               Eigen::MatrixXd::Constant(1, 1, 3.0), Eigen::MatrixXd::Zero(1, 1)};
  const double T = 1e-4;
  const StateSpace d = discretize_zoh(g, T);
  CHECK(d.A(0, 0) == Approx(std::exp(-50.0 * T)).epsilon(1e-14));
  CHECK(d.B(0, 0) == Approx(2.0 * (1.0 - std::exp(-50.0 * T)) / 50.0).epsilon(1e-12));
  CHECK_THROWS_AS(discretize_zoh(g, 0.0), InputError);
}

TEST_CASE(
    "zero-order-hold discretization does not depend on the inputs' units: B's columns scaled "
    "by 1e-8..1e8 give the same Ad and Bd, column by column, as unit columns") {
  // The exponential of [A B; 0 0] T with ||B T|| = 1e7 takes ~23 more squarings than A T needs,
  // each adding its rounding to Ad: 1e-9 relative (measured) before the inputs were scaled.
  std::mt19937 g(77u);
  std::uniform_real_distribution<double> U(-1.0, 1.0);
  for (int trial = 0; trial < 200; ++trial) {
    INFO("trial " << trial);
    const int n = 1 + trial % 6, m = 1 + trial % 3;
    Eigen::MatrixXd A(n, n), B0(n, m);
    for (int j = 0; j < n; ++j)
      for (int i = 0; i < n; ++i) A(i, j) = U(g);
    if (n >= 2 && trial % 4 == 0) A.topLeftCorner(2, 2) << -1e-4, 30.0, -30.0, -1e-4;
    for (int j = 0; j < m; ++j)
      for (int i = 0; i < n; ++i) B0(i, j) = U(g);
    B0 = B0.colwise().normalized().eval();
    const double T = std::pow(10.0, -2.0 + 2.5 * (0.5 + 0.5 * U(g))) / A.operatorNorm();
    Eigen::VectorXd s(m);
    for (int j = 0; j < m; ++j) s(j) = std::pow(10.0, 8.0 * U(g));
    const Eigen::MatrixXd Bs = B0 * s.asDiagonal();
    const Eigen::MatrixXd C = Eigen::MatrixXd::Identity(n, n), D = Eigen::MatrixXd::Zero(n, m);
    const StateSpace d0 = discretize_zoh(StateSpace{A, B0, C, D}, T);
    const StateSpace ds = discretize_zoh(StateSpace{A, Bs, C, D}, T);
    const double err_a = (ds.A - d0.A).norm() / d0.A.norm();
    INFO("Ad: relative difference " << err_a);
    CHECK(err_a <= 1e-13);
    for (int j = 0; j < m; ++j) {
      const double err_b = (ds.B.col(j) / s(j) - d0.B.col(j)).norm() / d0.B.col(j).norm();
      INFO("Bd column " << j << " (scale " << s(j) << "): relative difference " << err_b);
      CHECK(err_b <= 1e-13);
    }
  }
}

TEST_CASE("series and parallel connections compose frequency responses") {
  StateSpace a{Eigen::MatrixXd::Constant(1, 1, -1.0), Eigen::MatrixXd::Ones(1, 1),
               Eigen::MatrixXd::Ones(1, 1), Eigen::MatrixXd::Zero(1, 1)};
  StateSpace b{Eigen::MatrixXd::Constant(1, 1, -3.0), Eigen::MatrixXd::Ones(1, 1),
               Eigen::MatrixXd::Constant(1, 1, 2.0), Eigen::MatrixXd::Constant(1, 1, 0.5)};
  for (double w : {0.0, 1.0, 10.0}) {
    const auto fa = freq_response(a, w)(0, 0), fb = freq_response(b, w)(0, 0);
    CHECK(std::abs(freq_response(series(a, b), w)(0, 0) - fa * fb) < 1e-14);
    CHECK(std::abs(freq_response(parallel(a, b, 0.3, 0.7), w)(0, 0) - (0.3 * fa + 0.7 * fb)) <
          1e-14);
  }
}

TEST_CASE("a minimal realization of a decoupled system keeps its parts apart") {
  // Three parts (each with an unobservable and an uncontrollable mode of its own) interleaved
  // by a permutation of the states, plus a part without inputs or outputs. Reduced part by
  // part: the same order as TB01PD on the same system made one part by a coupling entry of
  // 1e-300, the same transfer function, and every entry between parts an exact zero
  // (decoupled_blocks finds the three parts again).
  std::mt19937 g(24u);
  std::uniform_real_distribution<double> U(-1.0, 1.0);
  for (int trial = 0; trial < 20; ++trial) {
    INFO("trial " << trial);
    const int parts = 3, per = 4, n = parts * per + 1;
    Eigen::MatrixXd A = Eigen::MatrixXd::Zero(n, n), B = Eigen::MatrixXd::Zero(n, parts),
                    C = Eigen::MatrixXd::Zero(parts, n);
    for (int k = 0; k < parts; ++k) {
      const int o = k * per;
      A.block(o, o, per, per) = Eigen::MatrixXd::NullaryExpr(per, per, [&] { return U(g); });
      A.block(o, o, per, per).diagonal().array() -= 3.0;
      // State o + 2 unobservable (an input but no output, and no coupling to the others),
      // state o + 3 uncontrollable (an output but no input or coupling).
      for (const int s : {o + 2, o + 3}) {
        A.block(o, s, per, 1).setZero();
        A.block(s, o, 1, per).setZero();
      }
      A(o + 2, o + 2) = -2.0 - trial;
      A(o + 3, o + 3) = -5.0;
      B(o, k) = U(g), B(o + 1, k) = U(g), B(o + 2, k) = U(g);
      C(k, o) = U(g), C(k, o + 1) = U(g), C(k, o + 3) = U(g);
    }
    A(n - 1, n - 1) = -1.0;  // a part of its own: no input, no output
    Eigen::PermutationMatrix<Eigen::Dynamic> ps(n);
    ps.setIdentity();
    std::shuffle(ps.indices().data(), ps.indices().data() + n, g);
    const StateSpace sys{ps * A * ps.transpose(), ps * B, C * ps.transpose(),
                         Eigen::MatrixXd::Zero(parts, parts)};
    // An explicit rank tolerance: at TB01PD's default (N^2 eps) its staircase keeps one of
    // these exactly removable modes in some trials, whole or by parts alike (rounding of the
    // orthogonal transformations at ~10 eps).
    const double tol = 1e-10;
    const StateSpace split = minimal_realization(sys, tol);
    StateSpace one = sys;
    // Part 0's first state driven by 1e-300 times part 1's first (permuted indices): the same
    // map to 1e-300, two parts joined.
    one.A(ps.indices()(0), ps.indices()(per)) = 1e-300;
    REQUIRE(decoupled_blocks(one).size() < decoupled_blocks(sys).size());
    const StateSpace coupled = minimal_realization(one, tol);
    CHECK(split.n_states() == parts * 2);
    CHECK(split.n_states() == coupled.n_states());
    CHECK(decoupled_blocks(split).size() == static_cast<std::size_t>(parts));
    for (const double w : {0.0, 0.3, 2.0, 40.0}) {
      const Eigen::MatrixXcd h = freq_response(sys, w);
      CHECK((freq_response(split, w) - h).norm() <= 1e-12 * h.norm());
    }
  }
}
