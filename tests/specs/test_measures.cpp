// Closed-loop measures against closed forms and independent numerical references.
#include <catch2/catch.hpp>

#include <Eigen/Dense>
#include <cmath>
#include <vector>

#include "plant_models/errors.h"
#include "plant_models/state_space.h"
#include "specs/measures.h"

using ccs::StateSpace;
using Eigen::MatrixXd;
using Eigen::VectorXd;

namespace {

double rel_err(double a, double b) { return std::abs(a - b) / std::abs(b); }

// A certified interval [lo, up] contains `exact` (to rounding) and is at most `tol` wide.
bool brackets(double lo, double up, double exact, double tol) {
  const double r = 1e-12 * std::abs(exact);
  return lo <= exact + r && up >= exact - r && up <= exact * (1 + tol) + r &&
         lo >= exact * (1 - tol) - r;
}
template <class N>
bool hinf_brackets(const N& hi, double exact, double tol) {
  return brackets(hi.lower, hi.upper, exact, tol);
}

// k / (s + a)
StateSpace first_order(double a, double k = 1.0) {
  return {MatrixXd::Constant(1, 1, -a), MatrixXd::Constant(1, 1, 1.0), MatrixXd::Constant(1, 1, k),
          MatrixXd::Zero(1, 1)};
}

// (c1 s + c0) / (s^2 + a1 s + a0), companion form.
StateSpace second_order(double a1, double a0, double c0, double c1 = 0.0) {
  MatrixXd A(2, 2), B(2, 1), C(1, 2);
  A << 0, 1, -a0, -a1;
  B << 0, 1;
  C << c0, c1;
  return {A, B, C, MatrixXd::Zero(1, 1)};
}

// Block-diagonal stack of SISO systems into a MIMO diagonal system.
StateSpace diag_stack(const std::vector<StateSpace>& gs) {
  Eigen::Index n = 0, m = 0, p = 0;
  for (const auto& g : gs) {
    n += g.n_states();
    m += g.n_inputs();
    p += g.n_outputs();
  }
  StateSpace h{MatrixXd::Zero(n, n), MatrixXd::Zero(n, m), MatrixXd::Zero(p, n),
               MatrixXd::Zero(p, m)};
  Eigen::Index i = 0, j = 0, k = 0;
  for (const auto& g : gs) {
    h.A.block(i, i, g.n_states(), g.n_states()) = g.A;
    h.B.block(i, j, g.n_states(), g.n_inputs()) = g.B;
    h.C.block(k, i, g.n_outputs(), g.n_states()) = g.C;
    h.D.block(k, j, g.n_outputs(), g.n_inputs()) = g.D;
    i += g.n_states();
    j += g.n_inputs();
    k += g.n_outputs();
  }
  return h;
}

}  // namespace

TEST_CASE("first-order 1/(s+a): H2, Hinf, step peak and L1 closed forms", "[measures]") {
  const double a = GENERATE(1e-2, 1.0, 37.0, 1e4);
  const StateSpace h = first_order(a);
  CHECK(rel_err(ccs::h2_norm(h), 1.0 / std::sqrt(2.0 * a)) < 1e-10);
  const auto hi = ccs::hinf_norm(h);
  CHECK(hinf_brackets(hi, 1.0 / a, 1e-10));
  CHECK(hi.peak_frequency == 0.0);
  const auto sp = ccs::step_peak(h);
  CHECK(rel_err(sp.peak, 1.0 / a) < 1e-10);  // approached as t -> inf
  CHECK(rel_err(sp.final_value, 1.0 / a) < 1e-10);
  CHECK(rel_err(ccs::peak_to_peak(h).norm, 1.0 / a) < 1e-10);
}

TEST_CASE("second-order resonance: Hinf closed form for zeta < 1/sqrt(2)", "[measures]") {
  const double zeta = GENERATE(1e-3, 0.05, 0.3, 0.6, 0.7);
  const double w = GENERATE(1.0, 1414.2);
  const double k = 3.0;
  const StateSpace h = second_order(2 * zeta * w, w * w, k);
  const auto hi = ccs::hinf_norm(h);
  const double expect = k / (2 * zeta * std::sqrt(1 - zeta * zeta) * w * w);
  INFO("zeta = " << zeta << ", w = " << w);
  CHECK(hinf_brackets(hi, expect, 1e-9));
  CHECK(rel_err(hi.peak_frequency, w * std::sqrt(1 - 2 * zeta * zeta)) < 1e-4);
  // H2^2 = k^2 / (4 zeta w^3)
  CHECK(rel_err(ccs::h2_norm(h), k / std::sqrt(4 * zeta * w * w * w)) < 1e-10);
}

TEST_CASE("over-damped second order: Hinf at DC", "[measures]") {
  const double zeta = GENERATE(0.7072, 1.0, 3.0);
  const double w = 50.0;
  const StateSpace h = second_order(2 * zeta * w, w * w, 1.0);
  const auto hi = ccs::hinf_norm(h);
  CHECK(hinf_brackets(hi, 1.0 / (w * w), 1e-10));
  CHECK(hi.peak_frequency < 1e-3 * w);
}

TEST_CASE("step overshoot of w^2/(s^2 + 2 zeta w s + w^2) matches 1 + exp(-zeta pi/sqrt(1-z^2))",
          "[measures]") {
  const double zeta = GENERATE(0.02, 0.2, 0.5, 0.9);
  const double w = GENERATE(1.0, 3e3);
  const StateSpace h = second_order(2 * zeta * w, w * w, w * w);
  const auto sp = ccs::step_peak(h);
  const double wd = w * std::sqrt(1 - zeta * zeta);
  CHECK(rel_err(sp.peak, 1.0 + std::exp(-zeta * M_PI / std::sqrt(1 - zeta * zeta))) < 1e-10);
  CHECK(
      brackets(sp.peak, sp.upper, 1.0 + std::exp(-zeta * M_PI / std::sqrt(1 - zeta * zeta)), 1e-9));
  CHECK(rel_err(sp.time, M_PI / wd) < 1e-6);
  CHECK(rel_err(sp.final_value, 1.0) < 1e-12);
  // Critically damped / over-damped: no overshoot, the peak is the final value.
  const StateSpace od = second_order(2 * 1.5 * w, w * w, w * w);
  const auto spo = ccs::step_peak(od);
  CHECK(rel_err(spo.peak, 1.0) < 1e-12);
  CHECK(std::isinf(spo.time));
}

TEST_CASE("step peak with a feedthrough term and input scaling", "[measures]") {
  // H = 1 - 1/(s+1): y(t) = e^-t for a unit step, peak 1 at t = 0.
  const StateSpace h{MatrixXd::Constant(1, 1, -1.0), MatrixXd::Constant(1, 1, 1.0),
                     MatrixXd::Constant(1, 1, -1.0), MatrixXd::Constant(1, 1, 1.0)};
  const auto sp = ccs::step_peak(h, VectorXd::Constant(1, 2.5));
  CHECK(rel_err(sp.peak, 2.5) < 1e-14);
  CHECK(sp.time == 0.0);
  CHECK(sp.final_value < 1e-14);
  CHECK_THROWS_AS(ccs::step_peak(h, VectorXd::Ones(2)), ccs::InputError);
  // Its L1 norm: |D| + ||e^-t||_1 = 2; its Hinf norm: sup |jw/(jw+1)| = 1 at w -> inf.
  CHECK(rel_err(ccs::peak_to_peak(h).norm, 2.0) < 1e-10);
  const auto hi = ccs::hinf_norm(h);
  CHECK(hinf_brackets(hi, 1.0, 1e-10));
  CHECK(std::isinf(hi.peak_frequency));
}

TEST_CASE("L1 of an oscillatory impulse response with many sign changes", "[measures]") {
  // h(t) = e^{-s t} sin(wd t): 1/((s+sig)^2 + wd^2) scaled by wd. ~50 sign changes matter.
  const double sig = 0.3, wd = 10.0;
  const StateSpace h = second_order(2 * sig, sig * sig + wd * wd, wd);
  // Closed form: lobes decay by q = e^{-sig pi/wd}; first lobe area A0.
  const double q = std::exp(-sig * M_PI / wd);
  const double A0 = wd * (1 + q) / (sig * sig + wd * wd);
  const double closed = A0 / (1 - q);
  // Independent numerical reference: composite Simpson on |h| with 2e6 panels over 150 s.
  const int N = 2000000;
  const double T = 150.0, dt = T / N;
  double ref = 0.0;
  for (int i = 0; i <= N; ++i) {
    const double t = i * dt;
    const double v = std::abs(std::exp(-sig * t) * std::sin(wd * t));
    ref += (i == 0 || i == N ? 1.0 : (i % 2 ? 4.0 : 2.0)) * v;
  }
  ref *= dt / 3.0;
  REQUIRE(rel_err(ref, closed) < 1e-8);  // the reference itself is sound
  const auto p2p = ccs::peak_to_peak(h);
  CHECK(rel_err(p2p.norm, closed) < 1e-9);
  CHECK(brackets(p2p.norm, p2p.upper, closed, 1e-9));
  CHECK(rel_err(p2p.norm, ref) < 1e-7);
  // Non-oscillatory but sign-changing: h = 3 e^-t - 5 e^-4t (one sign change at t = ln(5/3)/3).
  MatrixXd A(2, 2), B(2, 1), C(1, 2);
  A << -1, 0, 0, -4;
  B << 1, 1;
  C << 3, -5;
  const StateSpace h2{A, B, C, MatrixXd::Zero(1, 1)};
  const double tr = std::log(5.0 / 3.0) / 3.0;
  const double s_tr = 3 * (1 - std::exp(-tr)) - 5.0 / 4.0 * (1 - std::exp(-4 * tr));
  const double s_inf = 3.0 - 5.0 / 4.0;
  CHECK(rel_err(ccs::peak_to_peak(h2).norm, std::abs(s_tr) + std::abs(s_inf - s_tr)) < 1e-10);
}

TEST_CASE("MIMO: norms of a diagonal system and sums over inputs", "[measures]") {
  const StateSpace g1 = first_order(2.0, 3.0);                    // 3/(s+2)
  const StateSpace g2 = second_order(2 * 0.1 * 5.0, 25.0, 25.0);  // resonant, zeta = 0.1
  const StateSpace h = diag_stack({g1, g2});
  const double h2_1 = 3.0 / std::sqrt(4.0), h2_2 = 25.0 / std::sqrt(4 * 0.1 * 125.0);
  CHECK(rel_err(ccs::h2_norm(h), std::hypot(h2_1, h2_2)) < 1e-10);
  const double hinf2 = 1.0 / (2 * 0.1 * std::sqrt(1 - 0.01));
  CHECK(hinf_brackets(ccs::hinf_norm(h), std::max(1.5, hinf2), 1e-9));
  // Step on both inputs: y = (y1, y2), y1 = 1.5 (1 - e^-2t), y2 = unit step overshoot response.
  // Reference: dense evaluation of the closed forms, then the golden-section peak.
  auto ynorm = [](double t) {
    const double y1 = 1.5 * (1 - std::exp(-2 * t));
    const double z = 0.1, w = 5.0, wd = w * std::sqrt(1 - z * z);
    const double y2 =
        1 - std::exp(-z * w * t) * (std::cos(wd * t) + z / std::sqrt(1 - z * z) * std::sin(wd * t));
    return std::hypot(y1, y2);
  };
  double best = 0, tb = 0;
  for (int i = 0; i <= 200000; ++i) {
    const double t = i * 1e-4;
    if (ynorm(t) > best) best = ynorm(t), tb = t;
  }
  double lo = tb - 1e-4, hi = tb + 1e-4;
  for (int it = 0; it < 100; ++it) {
    const double m1 = lo + (hi - lo) * 0.382, m2 = lo + (hi - lo) * 0.618;
    (ynorm(m1) < ynorm(m2) ? lo : hi) = (ynorm(m1) < ynorm(m2) ? m1 : m2);
  }
  const auto sp = ccs::step_peak(h);
  CHECK(rel_err(sp.peak, ynorm(0.5 * (lo + hi))) < 1e-12);
  CHECK(std::abs(sp.time - 0.5 * (lo + hi)) < 1e-6);
  // Peak-to-peak of a 1 x 2 row [g1, g1] is twice ||g1||_1; of the diagonal system, the max.
  StateSpace row = diag_stack({g1, g1});
  row.C = MatrixXd{{3.0, 3.0}};
  row.D = MatrixXd::Zero(1, 2);
  CHECK(rel_err(ccs::peak_to_peak(row).norm, 3.0) < 1e-10);
  const auto p = ccs::peak_to_peak(h);
  const double q = std::exp(-0.1 * M_PI / std::sqrt(0.99));
  // ||g2||_1 for the impulse response 25/wd e^{-sig t} sin(wd t), sig = 0.5, wd = 5 sqrt(.99)
  const double sig = 0.5, wd = 5.0 * std::sqrt(0.99);
  const double l1_g2 = 25.0 / wd * wd * (1 + q) / (sig * sig + wd * wd) / (1 - q);
  CHECK(rel_err(p.norm, std::max(1.5, l1_g2)) < 1e-9);
  CHECK(p.output == (l1_g2 > 1.5 ? 1 : 0));
}

TEST_CASE("badly scaled closed loops: 1e7 gains, 1e-7 outputs", "[measures]") {
  // 1/(s^2 + 1e4 s + 2e6): over-damped, Hinf = 1/2e6 = 5e-7 at DC.
  const StateSpace lp = second_order(1e4, 2e6, 1.0);
  CHECK(hinf_brackets(ccs::hinf_norm(lp), 5e-7, 1e-10));
  CHECK(rel_err(ccs::h2_norm(lp), std::sqrt(1.0 / (2 * 1e4 * 2e6))) < 1e-10);
  CHECK(rel_err(ccs::step_peak(lp).peak, 5e-7) < 1e-10);
  CHECK(rel_err(ccs::peak_to_peak(lp).norm, 5e-7) < 1e-10);  // h >= 0: L1 = DC gain
  // s/(s^2 + 1e4 s + 2e6): band-pass, Hinf = 1/1e4 exactly at w = sqrt(2e6).
  const StateSpace bp = second_order(1e4, 2e6, 0.0, 1.0);
  const auto hb = ccs::hinf_norm(bp);
  CHECK(hinf_brackets(hb, 1e-4, 1e-10));
  CHECK(rel_err(hb.peak_frequency, std::sqrt(2e6)) < 1e-4);
  CHECK(rel_err(ccs::h2_norm(bp), std::sqrt(1.0 / (2 * 1e4))) < 1e-10);
  // A paper-like error loop: e = w / (s^2 + K_d s + K_p) with K_p = 1e7, K_d = 5e4, outputs in
  // m (1e-7) and a control channel u = (K_p + K_d s) e (gains 1e7).
  const double kp = 1e7, kd = 5e4;
  const StateSpace e = second_order(kd, kp, 1.0);
  const StateSpace u = second_order(kd, kp, kp, kd);
  CHECK(hinf_brackets(ccs::hinf_norm(e), 1.0 / kp, 1e-10));  // zeta = 7.9 > 1/sqrt(2): at DC
  CHECK(rel_err(ccs::step_peak(e).peak, 1.0 / kp) < 1e-10);
  // u/w = (kp + kd s)/(s^2 + kd s + kp): |.|^2 = (kp^2 + kd^2 w^2)/((kp - w^2)^2 + kd^2 w^2)
  double best = 0;
  for (int i = 0; i <= 400000; ++i) {
    const double w = std::pow(10.0, -2.0 + 8.0 * i / 400000.0);
    best = std::max(best, std::sqrt((kp * kp + kd * kd * w * w) /
                                    ((kp - w * w) * (kp - w * w) + kd * kd * w * w)));
  }
  const double hu = ccs::hinf_norm(u).upper;
  INFO("hinf " << hu << ", grid " << best << ", rel " << (best - hu) / best);
  CHECK(hu * (1 + 1e-10) >= best);  // the certified bracket [norm, (1 + rel_tol) norm]
  CHECK(rel_err(hu, best) < 1e-8);
  // Output scaling by 1e-7 and 1e7 scales every norm exactly.
  StateSpace small = bp;
  small.C *= 1e-7;
  StateSpace big = bp;
  big.C *= 1e7;
  CHECK(hinf_brackets(ccs::hinf_norm(small), 1e-11, 1e-10));
  CHECK(hinf_brackets(ccs::hinf_norm(big), 1e3, 1e-10));
  CHECK(rel_err(ccs::peak_to_peak(small).norm, 1e-7 * ccs::peak_to_peak(bp).norm) < 1e-10);
}

TEST_CASE("robust measure is delta_D ||T_uw|| + delta_x ||T_ew||", "[measures]") {
  const StateSpace tuw = second_order(0.2, 1.0, 1.0);  // zeta = 0.1
  const StateSpace tew = first_order(4.0);
  const auto r = ccs::robust_measure(tuw, tew, 0.1, 2.0);
  const double n1 = 1.0 / (2 * 0.1 * std::sqrt(0.99));
  CHECK(hinf_brackets(r.T_uw_norm, n1, 1e-9));
  CHECK(hinf_brackets(r.T_ew_norm, 0.25, 1e-9));
  CHECK(brackets(r.lower, r.value, 0.1 * n1 + 2.0 * 0.25, 1e-9));
  CHECK_THROWS_AS(ccs::robust_measure(tuw, tew, -0.1, 2.0), ccs::InputError);
}

TEST_CASE("unstable or marginal closed loops and infinite H2 are InputErrors", "[measures]") {
  const StateSpace unstable = second_order(-0.1, 4.0, 1.0);  // poles in Re > 0
  const StateSpace marginal = second_order(0.0, 4.0, 1.0);   // poles on the axis
  for (const StateSpace& h : {unstable, marginal, first_order(-1.0)}) {
    CHECK_THROWS_AS(ccs::h2_norm(h), ccs::InputError);
    CHECK_THROWS_AS(ccs::hinf_norm(h), ccs::InputError);
    CHECK_THROWS_AS(ccs::step_peak(h), ccs::InputError);
    CHECK_THROWS_AS(ccs::peak_to_peak(h), ccs::InputError);
  }
  CHECK_THROWS_WITH(ccs::h2_norm(unstable), Catch::Matchers::Contains("not stable"));
  StateSpace withd = first_order(1.0);
  withd.D(0, 0) = 0.5;
  CHECK_THROWS_WITH(ccs::h2_norm(withd), Catch::Matchers::Contains("infinite"));
  CHECK_THROWS_AS(ccs::hinf_norm(first_order(1.0), 0.0), ccs::InputError);
}

TEST_CASE("static gains and zero systems", "[measures]") {
  const StateSpace g = StateSpace::gain(MatrixXd{{3.0, -4.0}});
  CHECK(hinf_brackets(ccs::hinf_norm(g), 5.0, 1e-14));
  CHECK(rel_err(ccs::peak_to_peak(g).norm, 7.0) < 1e-14);
  CHECK(rel_err(ccs::step_peak(g).peak, 1.0) < 1e-14);
  StateSpace z = first_order(1.0);
  z.C.setZero();
  CHECK(ccs::hinf_norm(z).upper == 0.0);
  CHECK(ccs::h2_norm(z) == 0.0);
  CHECK(ccs::peak_to_peak(z).norm == 0.0);
}

#include <unsupported/Eigen/MatrixFunctions>

namespace {

// A coupled 6-state, 2-input, 3-output closed loop: the 2-axis double integrator under a
// coupled PD law with gains ~1e6-1e7 and outputs in m (small), velocity and force.
StateSpace coupled_loop() {
  // Entry by entry: GCC 12 warns falsely (-Wmaybe-uninitialized) on a vectorized block copy
  // of a comma-initialized matrix.
  const double k[2][4] = {{4e6, 1e6, 4e3, 5e2}, {-5e5, 9e6, -2e2, 3e3}};
  MatrixXd K(2, 4);
  MatrixXd A = MatrixXd::Zero(6, 6);
  A.block(0, 2, 2, 2).setIdentity();
  for (int i = 0; i < 2; ++i)
    for (int j = 0; j < 4; ++j) K(i, j) = k[i][j], A(2 + i, j) = -k[i][j];
  A(4, 4) = -800.0;  // a measurement filter state
  A(5, 5) = -2500.0;
  A(4, 0) = 800.0;
  A(5, 1) = 2500.0;
  A(2, 4) = -2e5;
  MatrixXd B = MatrixXd::Zero(6, 2);
  B(2, 0) = 1.0;
  B(3, 1) = 1.0;
  B(3, 0) = 0.3;
  MatrixXd C = MatrixXd::Zero(3, 6);
  C(0, 0) = 1.0;
  C(0, 1) = 0.5;
  C(1, 3) = 1.0;
  C.row(2) = K.row(0) * MatrixXd::Identity(4, 6);
  return {A, B, C, MatrixXd::Zero(3, 2)};
}

}  // namespace

TEST_CASE("coupled 6-state MIMO loop: measures agree with brute-force references", "[measures]") {
  const StateSpace h = coupled_loop();
  REQUIRE(h.A.eigenvalues().real().maxCoeff() < 0.0);
  const Eigen::Index n = 6;
  // Impulse responses at dense times by the matrix exponential of A dt (independent of the
  // measures' grid and balancing).
  const double T = 0.2;
  const int N = 400000;  // even, for Simpson
  const double dt = T / N;
  const MatrixXd Phi = (h.A * dt).exp();
  MatrixXd X = h.B;  // e^{A t} B
  MatrixXd l1 = MatrixXd::Zero(3, 2);
  double h2sq = 0.0;
  MatrixXd S = MatrixXd::Zero(n, 2);  // step states, by the trapezoid-free exact recursion
  const MatrixXd Gam = [&] {
    MatrixXd aug = MatrixXd::Zero(n + 2, n + 2);
    aug.topLeftCorner(n, n) = h.A * dt;
    aug.topRightCorner(n, 2) = h.B * dt;
    return MatrixXd(aug.exp().topRightCorner(n, 2));
  }();
  double step_best = 0.0;
  for (int i = 0; i <= N; ++i) {
    const MatrixXd Hi = h.C * X;
    const double wgt = (i == 0 || i == N) ? 1.0 : (i % 2 ? 4.0 : 2.0);
    l1 += wgt * Hi.cwiseAbs();
    h2sq += wgt * Hi.squaredNorm();
    step_best = std::max(step_best, (h.C * S * VectorXd::Ones(2)).norm());
    X = Phi * X;
    S = Phi * S + Gam;
  }
  l1 *= dt / 3.0;
  h2sq *= dt / 3.0;
  // The slowest pole decays by e^-40 or more within T.
  REQUIRE(-h.A.eigenvalues().real().maxCoeff() * T > 40.0);
  CHECK(rel_err(ccs::h2_norm(h), std::sqrt(h2sq)) < 1e-8);
  const auto p = ccs::peak_to_peak(h);
  const VectorXd rows = l1.rowwise().sum();
  Eigen::Index worst = 0;
  rows.maxCoeff(&worst);
  // Simpson with dt = 5e-7 s resolves the kinks of |h| at its zeros to ~dt^2 |h'|.
  CHECK(rel_err(p.norm, rows.maxCoeff()) < 1e-6);
  CHECK(p.output == worst);
  const auto sp = ccs::step_peak(h);
  CHECK(sp.peak >= step_best * (1 - 1e-12));
  CHECK(rel_err(sp.peak, step_best) < 1e-8);
  // Hinf against a dense logarithmic frequency sweep.
  double best = 0.0;
  for (int i = 0; i <= 20000; ++i) {
    const double w = std::pow(10.0, -1.0 + 7.0 * i / 20000.0);
    Eigen::MatrixXcd M = (std::complex<double>(0, w) * Eigen::MatrixXcd::Identity(n, n) -
                          h.A.cast<std::complex<double>>());
    const Eigen::MatrixXcd G =
        h.C.cast<std::complex<double>>() * M.partialPivLu().solve(h.B.cast<std::complex<double>>());
    best = std::max(best, Eigen::JacobiSVD<Eigen::MatrixXcd>(G).singularValues()(0));
  }
  const auto hi = ccs::hinf_norm(h);
  CHECK(hi.upper * (1 + 1e-10) >= best);
  CHECK(hi.lower >= best * (1 - 1e-12));  // the attained value is at least any sampled one
  CHECK(rel_err(hi.upper, best) < 1e-4);  // the sweep itself is only that fine
}
