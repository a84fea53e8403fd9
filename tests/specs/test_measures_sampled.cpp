// The sampled-loop measures (specs/measures_sampled.h) against independent computations on
// random hard loops (lightly damped and unstable open-loop plants, states scaled by 1e-7..1e7,
// MIMO, static and dynamic discrete controllers): a brute-force simulation of the continuous
// plant with held inputs (its own matrix exponential per sub-step, the controller run sample by
// sample, no lifting and no loop algebra shared with sampled_closed_loop), direct sums of the
// pulse response, a dense evaluation on the unit circle, and a Kronecker solve of the discrete
// Lyapunov equation.
#include <catch2/catch.hpp>

#include <fmt/format.h>

#include <Eigen/Dense>
#include <cmath>
#include <complex>
#include <random>
#include <unsupported/Eigen/MatrixFunctions>
#include <vector>

#include "lqr/lqr.h"
#include "plant_models/errors.h"
#include "plant_models/generalized_plant.h"
#include "plant_models/lyapunov.h"
#include "specs/detail/step_peak_sampled_march.h"
#include "specs/measures_sampled.h"
#include "tests/common/sampled_reference.h"

using ccs::GeneralizedPlant;
using ccs::SampledLoop;
using ccs::StateSpace;
using Eigen::MatrixXd;
using Eigen::VectorXd;

namespace {

struct Case {
  GeneralizedPlant P;
  GeneralizedPlant P_unscaled;  // the same maps before the state scaling (for the reference)
  StateSpace Kd;
  double T = 0.0;
};

MatrixXd rnd(std::mt19937& g, Eigen::Index r, Eigen::Index c) {
  std::uniform_real_distribution<double> U(-1.0, 1.0);
  MatrixXd M(r, c);
  for (Eigen::Index j = 0; j < c; ++j)
    for (Eigen::Index i = 0; i < r; ++i) M(i, j) = U(g);
  return M;
}

// A random plant (n states, all measured), stabilized by a continuous LQR gain used as the
// static part of a discrete controller, with a random stable dynamic part in half the cases,
// sampled at a T that puts the loop's fastest pole at 0.05..1 rad per sample.
Case random_case(std::mt19937& g) {
  std::uniform_real_distribution<double> U(0.0, 1.0);
  std::uniform_int_distribution<int> nd(1, 6), md(1, 3);
  const int n = nd(g), nu = md(g), nw = md(g), nz = md(g);
  MatrixXd A = rnd(g, n, n);
  const double kind = U(g);
  if (kind < 0.3 && n >= 2) {  // a lightly damped mode
    const double w = std::pow(10.0, 2.0 * U(g)), zeta = std::pow(10.0, -4.0 + 2.0 * U(g));
    A.topLeftCorner(2, 2) << -zeta * w, w, -w, -zeta * w;
  } else if (kind < 0.6) {  // unstable open loop
    A += 0.5 * MatrixXd::Identity(n, n);
  }
  const MatrixXd Bu = rnd(g, n, nu);
  const MatrixXd Q = MatrixXd::Identity(n, n) * std::pow(10.0, -1.0 + 2.0 * U(g));
  const ccs::CareSolution sol = ccs::lqr(A, Bu, Q, MatrixXd::Identity(nu, nu));
  const MatrixXd Acl = A - Bu * sol.K;
  const double fastest = Acl.eigenvalues().cwiseAbs().maxCoeff();
  Case c;
  c.T = (0.05 + 0.95 * U(g)) / fastest;
  GeneralizedPlant& P = c.P;
  P.A = A;
  P.B_w = rnd(g, n, nw);
  P.B_u = Bu;
  P.C_z = rnd(g, nz, n);
  P.D_zw = U(g) < 0.5 ? MatrixXd::Zero(nz, nw) : MatrixXd(0.1 * rnd(g, nz, nw));
  P.D_zu = U(g) < 0.5 ? MatrixXd::Zero(nz, nu) : MatrixXd(0.1 * rnd(g, nz, nu));
  P.C_y = MatrixXd::Identity(n, n);
  P.D_yw = U(g) < 0.5 ? MatrixXd::Zero(n, nw) : MatrixXd(0.1 * rnd(g, n, nw));
  P.D_yu = MatrixXd::Zero(n, nu);
  if (U(g) < 0.5) {
    c.Kd = StateSpace::gain(-sol.K);
  } else {
    const int nk = md(g);
    MatrixXd Ak = MatrixXd::Zero(nk, nk);
    for (int i = 0; i < nk; ++i) Ak(i, i) = 0.9 * (2.0 * U(g) - 1.0);
    const double s = 0.05 * sol.K.norm();
    c.Kd = StateSpace{Ak, rnd(g, nk, n), s * rnd(g, nu, nk), -sol.K};
  }
  // Badly scaled states: x -> diag(d) x with d in 1e-7..1e7. The transfer functions do not
  // change; the brute-force reference runs on the unscaled copy, so that its own matrix
  // exponential is accurate.
  c.P_unscaled = P;
  VectorXd d(n);
  for (int i = 0; i < n; ++i) d(i) = std::pow(10.0, -7.0 + 14.0 * U(g));
  const MatrixXd S = d.asDiagonal(), Si = d.cwiseInverse().asDiagonal();
  P.A = Si * P.A * S;
  P.B_w = Si * P.B_w;
  P.B_u = Si * P.B_u;
  P.C_z = P.C_z * S;
  P.C_y = P.C_y * S;
  // fmt::format, not "w" + std::to_string(i): GCC 12 warns falsely (-Wrestrict) on the latter.
  for (int i = 0; i < nw; ++i) P.w_names.push_back(fmt::format("w{}", i));
  for (int i = 0; i < nu; ++i) P.u_names.push_back(fmt::format("u{}", i));
  for (int i = 0; i < nz; ++i) P.z_names.push_back(fmt::format("z{}", i));
  for (int i = 0; i < n; ++i) P.y_names.push_back(fmt::format("y{}", i));
  return c;
}

std::vector<int> all(Eigen::Index k) {
  std::vector<int> v(static_cast<std::size_t>(k));
  for (std::size_t i = 0; i < v.size(); ++i) v[i] = static_cast<int>(i);
  return v;
}

// The brute-force reference (tests/common/sampled_reference.h) on the unscaled copy.
ccs_test::BruteStep brute_step(const Case& c, const VectorXd& w, long periods, int sub) {
  return ccs_test::brute_step(c.P_unscaled, c.Kd, c.T, w, periods, sub);
}
double brute_value_at(const Case& c, const VectorXd& w, double t, bool left_limit = false) {
  return ccs_test::brute_value_at(c.P_unscaled, c.Kd, c.T, w, t, left_limit);
}

// A double integrator x'' = b_u u + w, z = x, y = (x, x'): the paper's axis error plant.
GeneralizedPlant double_integrator(double b_u) {
  GeneralizedPlant P;
  P.kind = "state_space";
  P.A = (MatrixXd(2, 2) << 0.0, 1.0, 0.0, 0.0).finished();
  P.B_w = (MatrixXd(2, 1) << 0.0, 1.0).finished();
  P.B_u = (MatrixXd(2, 1) << 0.0, b_u).finished();
  P.C_z = (MatrixXd(1, 2) << 1.0, 0.0).finished();
  P.D_zw = MatrixXd::Zero(1, 1);
  P.D_zu = MatrixXd::Zero(1, 1);
  P.C_y = MatrixXd::Identity(2, 2);
  P.D_yw = MatrixXd::Zero(2, 1);
  P.D_yu = MatrixXd::Zero(2, 1);
  P.w_names = {"d"};
  P.u_names = {"u"};
  P.z_names = {"e"};
  P.y_names = {"e", "e_dot"};
  return P;
}

}  // namespace

TEST_CASE("solve_discrete_lyapunov agrees with a Kronecker solve on random stable matrices",
          "[sampled]") {
  std::mt19937 g(11);
  for (int trial = 0; trial < 50; ++trial) {
    const int n = 1 + trial % 7;
    MatrixXd A = rnd(g, n, n);
    A *= 0.95 / A.eigenvalues().cwiseAbs().maxCoeff();
    const MatrixXd B = rnd(g, n, 2);
    const MatrixXd Q = B * B.transpose();
    const ccs::LyapunovSolution s = ccs::solve_discrete_lyapunov(A, Q);
    // vec(A X A') = (A kron A) vec(X): (I - A kron A) vec(X) = vec(Q).
    MatrixXd K(n * n, n * n);
    for (int i = 0; i < n; ++i)
      for (int j = 0; j < n; ++j) K.block(i * n, j * n, n, n) = A(i, j) * A;
    const VectorXd x = (MatrixXd::Identity(n * n, n * n) - K)
                           .fullPivLu()
                           .solve(Eigen::Map<const VectorXd>(Q.data(), n * n));
    const MatrixXd X = Eigen::Map<const MatrixXd>(x.data(), n, n);
    CHECK((s.X - X).norm() <= 1e-10 * X.norm());
    CHECK(s.relative_residual <= ccs::kLyapunovResidualTol);
  }
  MatrixXd unstable = MatrixXd::Identity(2, 2);
  CHECK_THROWS_AS(ccs::solve_discrete_lyapunov(unstable, MatrixXd::Identity(2, 2)),
                  ccs::NumericalError);
}

TEST_CASE(
    "sampled measures on 150 random hard loops agree with a brute-force sampled-data "
    "simulation, direct pulse-response sums and a dense unit-circle sweep",
    "[sampled]") {
  std::mt19937 g(2026);
  int checked = 0, skipped_unstable = 0, dynamic = 0, lightly_damped = 0;
  double worst_step_gap = 0.0;
  for (int trial = 0; checked < 150 && trial < 2000; ++trial) {
    const Case c = random_case(g);
    const SampledLoop L = ccs::sampled_closed_loop(c.P, c.Kd, c.T);
    if (!L.stable) {
      ++skipped_unstable;
      continue;
    }
    ++checked;
    dynamic += c.Kd.is_static() ? 0 : 1;
    const double rho = L.spectral_radius;
    if (rho > 0.999) ++lightly_damped;
    INFO("trial " << trial << ", n = " << c.P.n_x() << ", rho = " << rho << ", T = " << c.T);
    const std::vector<int> in = all(c.P.n_w()), out = all(c.P.n_z());
    const StateSpace& H = L.H;

    // The pulse response h[0] = D, h[k] = C A^{k-1} B, summed directly far into its tail.
    const long K = std::min<long>(2'000'000, static_cast<long>(60.0 / (1.0 - rho)) + 100);
    double h2sum = H.D.squaredNorm();
    MatrixXd l1 = H.D.cwiseAbs();
    MatrixXd X = H.B;
    for (long k = 1; k < K && X.norm() > 1e-300; ++k) {
      const MatrixXd h = H.C * X;
      h2sum += h.squaredNorm();
      l1 += h.cwiseAbs();
      X = (H.A * X).eval();
    }
    const double h2 = ccs::h2_norm_sampled(L, in, out);
    CHECK(std::abs(h2 * h2 * c.T - h2sum) <= 1e-8 * h2sum + 1e-300);
    // The direct sum lies in the certified interval, and the interval is narrow (its width is
    // mostly the first-order rounding bound of the long march on lightly damped loops).
    const ccs::PeakToPeak p2p = ccs::peak_to_peak_sampled(L, in, out);
    const double l1max = l1.rowwise().sum().maxCoeff();
    CHECK(p2p.upper >= l1max * (1.0 - 1e-12));
    CHECK(p2p.norm <= l1max * (1.0 + 1e-12));
    CHECK(p2p.gap() <= 1e-5);

    // H-infinity: never below sigma_max on a dense grid of the unit circle, and the witness.
    const ccs::HinfNorm hn = ccs::hinf_norm_sampled(L, in, out);
    double dense = 0.0;
    for (int i = 0; i <= 4000; ++i) {
      const double th = M_PI * i / 4000.0;
      const Eigen::MatrixXcd Hz = H.C.cast<std::complex<double>>() *
                                      (std::exp(std::complex<double>(0.0, th)) *
                                           Eigen::MatrixXcd::Identity(H.n_states(), H.n_states()) -
                                       H.A.cast<std::complex<double>>())
                                          .partialPivLu()
                                          .solve(H.B.cast<std::complex<double>>()) +
                                  H.D.cast<std::complex<double>>();
      dense = std::max(dense, Eigen::JacobiSVD<Eigen::MatrixXcd>(Hz).singularValues()(0));
    }
    CHECK(hn.upper >= dense * (1.0 - 1e-12));
    CHECK(hn.upper >= hn.lower);
    CHECK(hn.peak_frequency <= M_PI / c.T * (1.0 + 1e-12));

    // The step response, between samples included, against the brute-force simulation.
    VectorXd w(c.P.n_w());
    for (Eigen::Index i = 0; i < w.size(); ++i) w(i) = 0.5 + 0.25 * static_cast<double>(i);
    const ccs::StepPeak sp = ccs::step_peak_sampled(L, in, out, w);
    // The periods settled from their two ends give the results of the march through every
    // point, to the bit.
    const ccs::StepPeak every =
        ccs::specs_detail::step_peak_sampled_march(L, in, out, w, 1e-10, false);
    CHECK(sp.peak == every.peak);
    CHECK(sp.upper == every.upper);
    CHECK(sp.final_value == every.final_value);
    CHECK((sp.time == every.time || (std::isinf(sp.time) && std::isinf(every.time))));
    CHECK(sp.periods == every.periods);
    const long periods = std::min<long>(200'000, static_cast<long>(40.0 / (1.0 - rho)) + 50);
    const ccs_test::BruteStep b = brute_step(c, w, periods, 64);
    REQUIRE(std::isfinite(b.max_norm));
    // Certified: nothing on the reference's T/64 grid is above the bound. Attained: the
    // reference evaluated at the reported peak time gives the reported peak. Narrow: the
    // interval [peak, upper] is the requested 1e-10 plus the march's rounding bound.
    CHECK(sp.upper >= b.max_norm * (1.0 - 1e-12));
    CHECK(sp.peak <= sp.upper);
    if (std::isfinite(sp.time)) {
      // At (or within rounding of) a sampling instant the peak may be the left limit there.
      const double at = brute_value_at(c, w, sp.time);
      const double near = std::round(sp.time / c.T);
      const bool instant = near >= 1.0 && std::abs(sp.time / c.T - near) <= 1e-9;
      const double at_left = instant ? brute_value_at(c, w, near * c.T, true) : at;
      CHECK(std::min(std::abs(at - sp.peak), std::abs(at_left - sp.peak)) <= 1e-9 * sp.peak);
    } else {
      CHECK(std::abs(sp.peak - sp.final_value) <= 1e-12 * sp.peak);
    }
    worst_step_gap = std::max(worst_step_gap, sp.gap());
    CHECK(sp.gap() <= 1e-6);
    // The loop's samples are the brute-force samples: the ZOH plant and the loop algebra.
    VectorXd zeta = VectorXd::Zero(H.n_states());
    for (std::size_t k = 0; k < std::min<std::size_t>(b.z_samples.size(), 200); ++k) {
      const VectorXd z = H.C * zeta + H.D * w;
      REQUIRE(b.z_samples[k].allFinite());
      CHECK((z - b.z_samples[k]).norm() <= 1e-9 * (b.z_samples[k].norm() + b.max_norm));
      zeta = (H.A * zeta + H.B * w).eval();
    }
  }
  INFO("unstable sampled loops skipped: " << skipped_unstable << ", dynamic controllers: "
                                          << dynamic << ", rho > 0.999: " << lightly_damped
                                          << ", worst step gap: " << worst_step_gap);
  CHECK(checked == 150);
  CHECK(dynamic >= 30);
}

TEST_CASE(
    "the sampled step peak does not depend on the input's unit: with B_u times 1e2..1e7 and the "
    "controller's output divided by it, the interval is as narrow and holds the brute-force "
    "simulation's peak",
    "[sampled]") {
  // The loop is the same; only ||B|| grows, which a bound through e^{||[A B; 0 0]|| T} counted
  // as a growth rate (a stress spec's 954 Hz LQG loop with ||B|| = 2.5e4: e^27, an upper end
  // 300 times the attained peak).
  std::mt19937 g(4242);
  int checked = 0, refined = 0;
  for (int trial = 0; checked < 60 && trial < 1000; ++trial) {
    Case c = random_case(g);
    const SampledLoop L0 = ccs::sampled_closed_loop(c.P, c.Kd, c.T);
    if (!L0.stable) continue;
    ++checked;
    const Case c0 = c;  // the reference runs on the inputs' original unit
    const double s = std::pow(10.0, 2.0 + 5.0 * std::uniform_real_distribution<double>(0, 1)(g));
    c.P.B_u *= s;
    c.P.D_zu *= s;
    c.P_unscaled.B_u *= s;
    c.P_unscaled.D_zu *= s;
    c.Kd.C /= s;
    c.Kd.D /= s;
    const SampledLoop L = ccs::sampled_closed_loop(c.P, c.Kd, c.T);
    REQUIRE(L.stable);
    INFO("trial " << trial << ", n = " << c.P.n_x() << ", rho = " << L.spectral_radius
                  << ", input scale " << s);
    const std::vector<int> in = all(c.P.n_w()), out = all(c.P.n_z());
    VectorXd w(c.P.n_w());
    for (Eigen::Index i = 0; i < w.size(); ++i) w(i) = 0.5 + 0.25 * static_cast<double>(i);
    const ccs::StepPeak sp0 = ccs::step_peak_sampled(L0, in, out, w);
    const ccs::StepPeak sp = ccs::step_peak_sampled(L, in, out, w);
    const long periods =
        std::min<long>(200'000, static_cast<long>(40.0 / (1.0 - L.spectral_radius)) + 50);
    const ccs_test::BruteStep b = brute_step(c0, w, periods, 64);
    REQUIRE(std::isfinite(b.max_norm));
    CHECK(sp.upper >= b.max_norm * (1.0 - 1e-12));
    CHECK(sp.gap() <= 1e-6);
    CHECK(std::abs(sp.peak - sp0.peak) <= 1e-8 * sp0.peak);
    if (sp0.gap() > 1e-12) ++refined;
  }
  CHECK(checked == 60);
  INFO("loops with a gap left after the march: " << refined);
}

TEST_CASE(
    "the sampled step peak's march closes within 4 % of ln(2 / rel_tol) / (1 - rho) periods on "
    "an overdamped PD loop, its envelope starting at the response it bounds",
    "[sampled]") {
  // A double integrator x'' = u + w under u = -kp x - kd x' (the paper's axis loop, at 50 kHz):
  // poles near -kp / kd (slow) and -kd (fast), an overdamped step response that rises
  // monotonically to w / kp, so the march runs until the envelope of the remaining response is
  // below rel_tol / 2 of it. The loop matrix is not normal: with the Lyapunov metric of A /
  // sqrt(rho) alone the march takes 3-14 % more periods than ln(2 / rel_tol) / (1 - rho)
  // (measured; the 4 % check fails on four of the six cases: its envelope kappa ||e||_P starts
  // far above the response), with the eigenbasis metric 0.2-2 % more.
  const double T = 2e-5;
  for (const auto& [kp, kd] : {std::pair{1e5, 2e3}, std::pair{2e6, 1e4}, std::pair{1e4, 1.5e3}}) {
    const GeneralizedPlant P = double_integrator(1.0);
    const StateSpace K{MatrixXd::Zero(0, 0), MatrixXd::Zero(0, 2), MatrixXd::Zero(1, 0),
                       (MatrixXd(1, 2) << -kp, -kd).finished()};
    const SampledLoop L = ccs::sampled_closed_loop(P, K, T);
    REQUIRE(L.stable);
    for (const double tol : {1e-6, 1e-9}) {
      const ccs::StepPeak sp = ccs::step_peak_sampled(L, {0}, {0}, VectorXd(), tol);
      const ccs::StepPeak every =
          ccs::specs_detail::step_peak_sampled_march(L, {0}, {0}, VectorXd(), tol, false);
      CHECK(sp.peak == every.peak);
      CHECK(sp.upper == every.upper);
      CHECK(sp.time == every.time);
      CHECK(sp.periods == every.periods);
      const double needed = std::log(2.0 / tol) / (1.0 - L.spectral_radius);
      INFO("kp = " << kp << ", kd = " << kd << ", rho = " << L.spectral_radius << ", rel_tol = "
                   << tol << ": " << sp.periods << " periods, " << needed << " needed");
      CHECK(std::abs(sp.final_value - 1.0 / kp) <= 1e-9 / kp);
      // Overdamped: the response rises monotonically, so nothing the march attains may exceed
      // the final value (which the march starts from).
      CHECK(sp.peak <= sp.final_value * (1.0 + 1e-12));
      CHECK(sp.gap() <= tol);
      CHECK(sp.periods >= static_cast<long>(0.5 * needed));
      CHECK(sp.periods <= static_cast<long>(1.04 * needed));
    }
  }
}

TEST_CASE("a sampled loop that is not stable has no sampled measure", "[sampled]") {
  // A double integrator under PD with K_d T = 2.5 (> 2): the hold makes the loop unstable.
  const GeneralizedPlant P = double_integrator(-1.0);
  const double Kd = 5e4, Kp = 1e8;
  const StateSpace K = StateSpace::gain((MatrixXd(1, 2) << Kp, Kd).finished());
  const SampledLoop slow = ccs::sampled_closed_loop(P, K, 2.5 / Kd);
  CHECK_FALSE(slow.stable);
  CHECK(slow.spectral_radius >= 1.0);
  CHECK_THROWS_AS(ccs::hinf_norm_sampled(slow, {0}, {0}), ccs::InputError);
  CHECK_THROWS_AS(ccs::step_peak_sampled(slow, {0}, {0}), ccs::InputError);
  const SampledLoop fast = ccs::sampled_closed_loop(P, K, 0.5 / Kd);
  CHECK(fast.stable);
  // As T -> 0 the sampled values tend to the continuous ones (w and u held).
  const SampledLoop fine = ccs::sampled_closed_loop(P, K, 1e-3 / Kd);
  const double h2_fine = ccs::h2_norm_sampled(fine, {0}, {0});
  // Continuous: e'' = -Kd e' - Kp e + d, ||.||_2^2 = 1 / (2 Kp Kd).
  CHECK(std::abs(h2_fine / std::sqrt(1.0 / (2.0 * Kp * Kd)) - 1.0) < 2e-3);
}
