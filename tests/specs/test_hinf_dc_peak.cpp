// H-infinity norms whose peak is at w = 0 (a low-pass loop: the contour-position error of an
// axis) certify at the 1e-10 gap at the first try. Just above such a norm the Hamiltonian's
// eigenvalue pair at 0 splits only by ~sqrt(gamma / norm - 1), below its rounding on a badly
// scaled loop, and neither SB02OD nor the ordered Schur form finds the stabilizing solution;
// the certificate then continues it from a gamma farther from the norm (specs/hinf_norm.cpp,
// continued_candidate). The value is checked against the DC gain and a grid in quadruple
// precision, so a continuation that certified too low a bound would fail here too.
#include <catch2/catch.hpp>

#include <Eigen/Dense>
#include <cmath>
#include <random>

#include "plant_models/stability.h"
#include "plant_models/state_space.h"
#include "quad_sigma.h"
#include "specs/hinf_norm.h"

using Eigen::MatrixXd;

namespace {

// The norm is sigma_max at w = 0 (the caller makes sure of it): upper must not be below it, and
// nothing on a grid from 1e-6 to 1e6 rad/s may exceed upper. Returns whether the norm was
// certified at the first try, at the 1e-10 gap.
bool check_dc_peaked(const ccs::StateSpace& h, double& worst_gap) {
  const ccs::HinfNorm r = ccs::hinf_norm(h, 1e-10);
  const ccs::StateSpace hb = ccs::balanced(h);
  const double dc = ccs_test::sigma_max_quad(hb, 0.0);
  INFO("DC gain (quad) " << dc << ", lower " << r.lower << ", upper " << r.upper << ", gap "
                         << r.gap() << ", tries " << r.certificate_tries);
  CHECK(r.upper >= dc * (1.0 - 1e-15));
  CHECK(r.lower <= dc * (1.0 + 1e-13));
  for (int j = -60; j <= 60; ++j)
    CHECK(ccs_test::sigma_max_quad(hb, std::pow(10.0, j / 10.0)) <= r.upper * (1.0 + 1e-15));
  worst_gap = std::max(worst_gap, r.gap());
  // The first try's gap: rel_tol, plus where the double evaluation at the witness overstated
  // sigma_max, by which `lower` is lowered to the extended evaluation (up to 1.1e-12 here).
  return r.certificate_tries == 1 && r.gap() <= 1.1e-10;
}

// The contour-position axis loop of mmt_3pprs_generated.toml's K* at one rounding of its search
// (6 states, entries from 0.05 to 8e7, peak at w = 0): without the continuation it certified
// after 4 tries at a gap of 3.2e-9.
ccs::StateSpace default_axis_loop() {
  ccs::StateSpace h;
  h.A.resize(6, 6);
  h.A << 0, 1, 0, 0, 0, 0,                                                     //
      -83029921.343629941, -51973.296868136516, 0, 0, 0, -359592.05404612521,  //
      -79823.176005139292, 0.048289484915591679, -52669.098088349521, -61799.90405944232,
      -70065.923404226676, -32696.301961401379,  //
      -94523.509507394236, 0.13766909165820562, 2219.7473622940379, 1624.3738655224006,
      -1800.8785968358716, 11165.952548876587,  //
      -134272.83935309181, 1.3650487134284766, 0, -838.9895509171713, -8907.5312752859973,
      17392.58457482879,  //
      9528.8243386076647, -2.7000275393086, 0, 0, 22866.263067377422, -45582.995995359692;
  h.B = MatrixXd::Zero(6, 1);
  h.B(1, 0) = 1.0;
  h.C = MatrixXd::Zero(1, 6);
  h.C(0, 0) = 1.0;
  h.D = MatrixXd::Zero(1, 1);
  return h;
}

}  // namespace

TEST_CASE(
    "the default spec's DC-peaked axis loop certifies its H-infinity norm at the 1e-10 gap at "
    "the first try") {
  double worst_gap = 0.0;
  CHECK(check_dc_peaked(default_axis_loop(), worst_gap));
}

TEST_CASE(
    "H-infinity norms peaked at w = 0 are certified, most at the 1e-10 gap at the first try, on "
    "40 perturbations of that loop, badly scaled") {
  // Every entry of A off its first row times 1 + 1e-3 N(0, 1) (the loop stays stable and
  // peaked at w = 0, which the grid in check_dc_peaked confirms), then the states scaled by
  // powers of two over 2^-12 .. 2^12 (an exact similarity).
  std::mt19937 rng(23);
  std::uniform_real_distribution<double> uni(0.0, 1.0);
  std::normal_distribution<double> nd;
  const ccs::StateSpace h0 = default_axis_loop();
  int first_try = 0, systems = 0;
  double worst_gap = 0.0;
  for (int trial = 0; trial < 40; ++trial) {
    ccs::StateSpace h = h0;
    for (int i = 1; i < 6; ++i)
      for (int j = 0; j < 6; ++j) h.A(i, j) *= 1.0 + 1e-3 * nd(rng);
    if (!ccs::continuous_stability(h.A).stable()) continue;
    Eigen::VectorXd sc(6);
    for (int i = 0; i < 6; ++i) sc(i) = std::ldexp(1.0, static_cast<int>(-12 + 24 * uni(rng)));
    h.A = sc.asDiagonal() * h.A * sc.cwiseInverse().asDiagonal();
    h.B = sc.asDiagonal() * h.B;
    h.C = h.C * sc.cwiseInverse().asDiagonal();
    INFO("trial " << trial);
    if (check_dc_peaked(h, worst_gap)) ++first_try;
    ++systems;
  }
  // Measured: 34 of 40 at the first try, the others within a gap of 3.2e-8 (their check's margin
  // stays below the regularization: the Newton refinement converges slowly this close to a
  // DC peak); without the continuation 15 of 40.
  INFO(first_try << " of " << systems << " at the first try, widest gap " << worst_gap);
  CHECK(systems == 40);
  CHECK(first_try >= 32);
  CHECK(worst_gap <= 3.2e-8);
}

TEST_CASE(
    "H-infinity norms peaked at w = 0 certify at the 1e-10 gap at the first try on 60 random "
    "badly scaled low-pass MIMO loops") {
  // H(s) = B'(sI - S)^-1 B with S symmetric negative definite: in S's eigenbasis every entry of
  // H(jw) is a sum of b_i b_j' / (jw + l_i), so sigma_max(H(jw)) <= sigma_max(H(0)) and the peak
  // is at w = 0 exactly. Rates l_i spread over 1 .. 1e5 rad/s (the flat DC peak of a loop with
  // fast and slow modes), then the states scaled by powers of two over 2^-20 .. 2^20 (an exact
  // similarity: the realization the certificate sees is badly scaled, the map is the same).
  std::mt19937 rng(19);
  std::uniform_real_distribution<double> uni(0.0, 1.0);
  std::normal_distribution<double> nd;
  int first_try = 0, systems = 0;
  double worst_gap = 0.0;
  for (int trial = 0; trial < 60; ++trial) {
    const int n = 2 + trial % 7, m = 1 + trial % 2;
    const MatrixXd G = MatrixXd::NullaryExpr(n, n, [&] { return nd(rng); });
    const Eigen::HouseholderQR<MatrixXd> qr(G);
    const MatrixXd Q = qr.householderQ();
    Eigen::VectorXd rate(n);
    for (int i = 0; i < n; ++i) rate(i) = std::pow(10.0, 5.0 * uni(rng));
    rate(0) = 1.0;
    MatrixXd S = -(Q * rate.asDiagonal() * Q.transpose());
    S = (0.5 * (S + S.transpose())).eval();  // symmetric to the bit
    const MatrixXd B = MatrixXd::NullaryExpr(n, m, [&] { return nd(rng); });
    Eigen::VectorXd sc(n);
    for (int i = 0; i < n; ++i) sc(i) = std::ldexp(1.0, static_cast<int>(-20 + 40 * uni(rng)));
    ccs::StateSpace h;
    h.A = sc.asDiagonal() * S * sc.cwiseInverse().asDiagonal();
    h.B = sc.asDiagonal() * B;
    h.C = B.transpose() * sc.cwiseInverse().asDiagonal();
    h.D = MatrixXd::Zero(m, m);
    INFO("trial " << trial << ", n = " << n << ", m = " << m);
    if (check_dc_peaked(h, worst_gap)) ++first_try;
    ++systems;
  }
  INFO(first_try << " of " << systems << " at the first try");
  CHECK(first_try == systems);
}
