// The continuous step peak's certificate (specs/measures.h: step_peak) on randomized hard loops:
// lightly damped MIMO modes, states scaled over 1e-5..1e5, feedthrough, against a dense
// brute-force march of the exact transition matrix with a golden-section search at the best
// grid points. The upper bound must never be below the true peak, and must stay close to it.
#include <catch2/catch.hpp>

#include <Eigen/Dense>
#include <cmath>
#include <random>
#include <unsupported/Eigen/MatrixFunctions>

#include "plant_models/state_space.h"
#include "random_systems.h"
#include "specs/measures.h"

using Eigen::MatrixXd;
using Eigen::VectorXd;

namespace {

// Peak over t >= 0 of ||D u + C A^-1 (e^{At} - I) B u|| by a dense march (dt = 1/40 of the
// fastest period) and golden sections around the 8 best grid maxima.
double brute_step_peak(const ccs::StateSpace& h, const VectorXd& u, double t_end, double dt) {
  const VectorXd z0 = h.A.partialPivLu().solve(h.B * u);
  const VectorXd yinf = h.D * u - h.C * z0;
  auto exact = [&](double t) { return (yinf + h.C * ((h.A * t).exp() * z0)).norm(); };
  const MatrixXd Phi = (h.A * dt).exp();
  VectorXd z = z0;
  std::vector<std::pair<double, double>> top;  // (value, t)
  double prev2 = -1.0, prev = (h.D * u).norm();
  for (long k = 1; k * dt <= t_end; ++k) {
    z = Phi * z;
    const double y = (yinf + h.C * z).norm();
    if (prev >= y && prev >= prev2) top.emplace_back(prev, (k - 1) * dt);
    prev2 = prev;
    prev = y;
  }
  double best = std::max(yinf.norm(), (h.D * u).norm());
  std::sort(top.rbegin(), top.rend());
  for (std::size_t i = 0; i < top.size() && i < 8; ++i) {
    double a = std::max(0.0, top[i].second - dt), b = top[i].second + dt;
    const double g = 0.5 * (std::sqrt(5.0) - 1.0);
    double x1 = b - g * (b - a), x2 = a + g * (b - a), f1 = exact(x1), f2 = exact(x2);
    for (int it = 0; it < 100; ++it) {
      if (f1 > f2)
        b = x2, x2 = x1, f2 = f1, x1 = b - g * (b - a), f1 = exact(x1);
      else
        a = x1, x1 = x2, f1 = f2, x2 = a + g * (b - a), f2 = exact(x2);
    }
    best = std::max({best, f1, f2, exact(top[i].second)});
  }
  return best;
}

}  // namespace

TEST_CASE(
    "step_peak's upper bound is never below the brute-force peak on 60 random lightly "
    "damped, badly scaled MIMO loops, and within 1e-5 of it",
    "[measures][step_peak]") {
  std::mt19937 rng(8);
  std::uniform_real_distribution<double> uni(0.0, 1.0);
  std::normal_distribution<double> nd;
  for (int trial = 0; trial < 60; ++trial) {
    const int blocks = 1 + trial % 4, p = 1 + trial % 3, m = 1 + (trial / 3) % 2;
    const int n = 2 * blocks + (trial % 2);
    MatrixXd A = MatrixXd::Zero(n, n);
    double w_max = 0.0, decay_min = 1e300;
    for (int b = 0; b < blocks; ++b) {
      const double w = std::pow(10.0, 3.0 * uni(rng)), zeta = std::pow(10.0, -2.0 * uni(rng));
      const double s = -zeta * w, d = w * std::sqrt(1.0 - zeta * zeta);
      A.block(2 * b, 2 * b, 2, 2) << s, d, -d, s;
      w_max = std::max(w_max, w);
      decay_min = std::min(decay_min, zeta * w);
    }
    if (n % 2) {
      const double r = std::pow(10.0, 3.0 * uni(rng));
      A(n - 1, n - 1) = -r;
      w_max = std::max(w_max, r);
      decay_min = std::min(decay_min, r);
    }
    // A moderate random similarity V for the reference h0, then states scaled by exact powers of
    // two over ~1e-5..1e5 for the system under test: the same transfer function to the last
    // bit, so the brute force runs on the well-conditioned h0.
    MatrixXd V(n, n);
    for (int i = 0; i < n; ++i)
      for (int j = 0; j < n; ++j) V(i, j) = nd(rng) + (i == j ? 3.0 : 0.0);
    const MatrixXd Vi = V.inverse();
    ccs::StateSpace h0;
    h0.A = V * A * Vi;
    h0.B = MatrixXd::NullaryExpr(n, m, [&] { return nd(rng); });
    h0.C = MatrixXd::NullaryExpr(p, n, [&] { return nd(rng); });
    h0.D = trial % 5 == 0 ? MatrixXd(MatrixXd::NullaryExpr(p, m, [&] { return 0.3 * nd(rng); }))
                          : MatrixXd::Zero(p, m);
    VectorXd sc(n);
    for (int i = 0; i < n; ++i) sc(i) = std::ldexp(1.0, static_cast<int>(-17 + 34 * uni(rng)));
    ccs::StateSpace h = h0;
    h.A = sc.asDiagonal() * h0.A * sc.cwiseInverse().asDiagonal();
    h.B = sc.asDiagonal() * h0.B;
    h.C = h0.C * sc.cwiseInverse().asDiagonal();
    const VectorXd u = VectorXd::NullaryExpr(m, [&] { return 0.5 + uni(rng); });
    const double t_end = 40.0 / decay_min;
    const double dt = 2.0 * 3.141592653589793 / w_max / 40.0;
    if (t_end / dt > 4e6) continue;  // keep the brute force affordable
    const ccs::StepPeak sp = ccs::step_peak(h, u);
    const double brute = brute_step_peak(h0, u, t_end, dt);
    INFO("trial " << trial << " n = " << n << " upper = " << sp.upper << " peak = " << sp.peak
                  << " brute = " << brute);
    CHECK(sp.upper >= brute * (1.0 - 1e-12));
    CHECK(sp.peak <= sp.upper);
    // The attained value is one the response reaches (e^{At}'s, wherever the polish's Taylor
    // series looked), and the maximum the brute force finds. The two evaluate e^{At} on
    // differently scaled realizations (h and h0), which differ by up to 8.4e-12 here.
    CHECK(sp.peak <= brute * (1.0 + 2e-11));
    CHECK(sp.peak >= brute * (1.0 - 2e-11));
    // The floor of the march's rounding bound sets the gap here (measured up to 2.1e-6).
    CHECK(sp.upper <= brute * (1.0 + 1e-5));
  }
}

TEST_CASE(
    "step_peak without the polish of the attained value gives the same upper bound to the bit "
    "on 100 random loops (orders up to 6, damping ratios above 1e-3), at the search's gap and "
    "the reports' gap",
    "[measures][step_peak]") {
  std::mt19937 g(20261223);
  int loops = 0, compared = 0, polished_higher = 0;
  for (int trial = 0; loops < 100 && trial < 3000; ++trial) {
    const ccs_test::RandomSystem rs = ccs_test::random_system(g);
    // Small orders and damping ratios above 1e-3 keep the march short (the lightest damping
    // of the generator needs millions of samples, and this property does not depend on it).
    if (rs.H.A.rows() > 6) continue;
    const Eigen::VectorXcd poles = rs.H.A.eigenvalues();
    bool light = false;
    for (const auto& q : poles) light = light || -q.real() < 1e-3 * std::abs(q);
    if (light) continue;
    const VectorXd u = VectorXd::LinSpaced(rs.H.B.cols(), 0.5, 1.5);
    bool any = false;
    for (const double rel_tol : {1e-3, 1e-10}) {
      ccs::StepPeak polished, plain;
      try {
        polished = ccs::step_peak(rs.H, u, rel_tol);
      } catch (const std::exception&) {
        continue;  // a loop the measure declines (too many samples): not this property
      }
      plain = ccs::step_peak(rs.H, u, rel_tol, /*polish_peak=*/false);
      INFO("trial " << trial << " rel_tol " << rel_tol << " n = " << rs.H.A.rows());
      CHECK(plain.upper == polished.upper);
      CHECK(plain.final_value == polished.final_value);
      if (polished.peak > plain.peak) ++polished_higher;
      ++compared;
      any = true;
    }
    if (any) ++loops;
  }
  INFO(loops << " loops, " << compared << " comparisons, the polish raised the witness in "
             << polished_higher);
  CHECK(loops >= 100);
  CHECK(polished_higher > 0);  // the polish does something, so the comparison means something
}
