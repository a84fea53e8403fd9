// The continuous step peak's certificate (specs/measures.h: step_peak) on randomized hard loops:
// lightly damped MIMO modes, states scaled over 1e-5..1e5, feedthrough, against a dense
// brute-force march of the exact transition matrix with a golden-section search at the best
// grid points. The upper bound must never be below the true peak, and must stay close to it.
#include <quadmath.h>

#include <catch2/catch.hpp>

#include <Eigen/Dense>
#include <algorithm>
#include <cmath>
#include <fstream>
#include <random>
#include <string>
#include <unsupported/Eigen/MatrixFunctions>

#include "coupled_stiff.h"
#include "plant_models/errors.h"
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

namespace {

// The step response of a block-diagonal stiff loop, A = blockdiag([a w; -w a], -r_1, ..., -r_k)
// (a < 0), in quadruple precision from its closed form: z0 = A^-1 B u and e^{At} block by block,
// so the reference involves no matrix exponential. Its sup over t >= 0: a grid over the slow
// mode (400 points a period, to 40 time constants) and a log grid over the fast transients,
// then golden sections in quad around the 6 best grid points.
struct StiffReference {
  double a = 0.0, w = 0.0;
  std::vector<double> rates;
  VectorXd B, C;
  double D = 0.0;
  [[nodiscard]] __float128 y(__float128 t) const {
    using Q = __float128;
    const Q qa = a, qw = w, det = qa * qa + qw * qw;
    // [a w; -w a]^-1 = [a -w; w a] / det
    const Q z1 = (qa * Q(B(0)) - qw * Q(B(1))) / det, z2 = (qw * Q(B(0)) + qa * Q(B(1))) / det;
    const Q e = expq(qa * t), c = cosq(qw * t), s = sinq(qw * t);
    Q out = Q(D) - (Q(C(0)) * z1 + Q(C(1)) * z2);  // y_inf
    out += Q(C(0)) * e * (c * z1 + s * z2) + Q(C(1)) * e * (-s * z1 + c * z2);
    for (std::size_t i = 0; i < rates.size(); ++i) {
      const Q zi = Q(B(2 + static_cast<Eigen::Index>(i))) / Q(-rates[i]);
      out += Q(C(2 + static_cast<Eigen::Index>(i))) * zi * (expq(Q(-rates[i]) * t) - Q(1));
    }
    return out;
  }
  [[nodiscard]] double peak() const {
    using Q = __float128;
    // The 6 best points of each grid are refined: with a feedthrough |y| can stay within 1e-11
    // of the overshoot on many of the log grid's early points, which would crowd out the slow
    // grid's.
    std::vector<std::pair<double, double>> slow_grid, fast_grid;  // (|y|, t)
    const double period = 2.0 * M_PI / w, t_end = 40.0 / -a;
    for (double t = 0.0; t <= t_end; t += period / 400.0)
      slow_grid.emplace_back(static_cast<double>(fabsq(y(t))), t);
    for (int j = 0; j <= 400; ++j) {
      const double t = 1e-10 * std::pow(10.0, j / 50.0);  // 1e-10 .. 1e-2 s
      fast_grid.emplace_back(static_cast<double>(fabsq(y(t))), t);
    }
    Q best = fabsq(y(0));
    for (auto* grid : {&slow_grid, &fast_grid}) {
      std::sort(grid->rbegin(), grid->rend());
      for (std::size_t i = 0; i < 6 && i < grid->size(); ++i) {
        const double t0 = (*grid)[i].second, d = std::max(period / 400.0, 0.5 * t0);
        Q lo = std::max(0.0, t0 - d), hi = t0 + d;
        const Q g = (sqrtq(Q(5)) - 1) / 2;
        Q x1 = hi - g * (hi - lo), x2 = lo + g * (hi - lo), f1 = fabsq(y(x1)), f2 = fabsq(y(x2));
        for (int it = 0; it < 200; ++it) {
          if (f1 > f2)
            hi = x2, x2 = x1, f2 = f1, x1 = hi - g * (hi - lo), f1 = fabsq(y(x1));
          else
            lo = x1, x1 = x2, f1 = f2, x2 = lo + g * (hi - lo), f2 = fabsq(y(x2));
        }
        best = std::max({best, f1, f2, fabsq(y(t0))});
      }
    }
    return static_cast<double>(best);
  }
};

}  // namespace

TEST_CASE(
    "step_peak on 30 stiff loops (an overshooting pair and modes 1e5 .. 1e7 times faster, "
    "states scaled by powers of two): the bound covers the quad-precision peak and is within "
    "1e-7 of it, the attained value is attained",
    "[measures][step_peak]") {
  // The peak comes at t ~ 3 s (or in the first microseconds) while ||A|| ~ 1e5 .. 1e7: the
  // march's long steps and the attained value's e^{At} need ~25 squarings, which in double
  // left e^{At}'s slow block ~1e-9 high, and A'P + PA = -I gave a metric whose bound was up to
  // 5800 times the peak.
  std::mt19937 rng(24);
  std::uniform_real_distribution<double> uni(0.0, 1.0);
  std::normal_distribution<double> nd;
  double worst_gap = 0.0;
  for (int trial = 0; trial < 30; ++trial) {
    const int fast = 1 + trial % 3, n = 2 + fast;
    StiffReference ref;
    const double zeta = 0.2 + 0.5 * uni(rng);
    ref.a = -zeta;
    ref.w = std::sqrt(1.0 - zeta * zeta);
    for (int i = 0; i < fast; ++i) ref.rates.push_back(std::pow(10.0, 5.0 + 2.0 * uni(rng)));
    ref.B = VectorXd::NullaryExpr(n, [&] { return nd(rng); });
    ref.C = VectorXd::NullaryExpr(n, [&] { return nd(rng); });
    for (int i = 0; i < fast; ++i) ref.B(2 + i) *= ref.rates[static_cast<std::size_t>(i)];
    MatrixXd A = MatrixXd::Zero(n, n);
    A.block(0, 0, 2, 2) << ref.a, ref.w, -ref.w, ref.a;
    for (int i = 0; i < fast; ++i) A(2 + i, 2 + i) = -ref.rates[static_cast<std::size_t>(i)];
    // States scaled by powers of two over 2^-10 .. 2^10: an exact similarity.
    VectorXd sc(n);
    for (int i = 0; i < n; ++i) sc(i) = std::ldexp(1.0, static_cast<int>(-10 + 20 * uni(rng)));
    ccs::StateSpace h;
    h.A = sc.asDiagonal() * A * sc.cwiseInverse().asDiagonal();
    h.B = sc.asDiagonal() * ref.B;
    h.C = ref.C.transpose() * sc.cwiseInverse().asDiagonal();
    h.D = MatrixXd::Zero(1, 1);
    const ccs::StepPeak sp = ccs::step_peak(h, VectorXd::Ones(1));
    const double truth = ref.peak();
    INFO("trial " << trial << " n = " << n << " peak = " << sp.peak << " upper = " << sp.upper
                  << " quad = " << truth << " at t = " << sp.time);
    CHECK(sp.upper >= truth * (1.0 - 1e-15));
    CHECK(sp.peak <= truth * (1.0 + 1e-15));
    CHECK(sp.peak >= truth * (1.0 - 1e-14));  // measured 7.8e-16 below at most
    // The march's rounding floor sets the gap (measured up to 5.7e-8; A'P + PA = -I: 5800).
    CHECK(sp.upper <= truth * (1.0 + 1e-7));
    worst_gap = std::max(worst_gap, sp.upper / truth - 1.0);
  }
  INFO("widest gap above the quad-precision peak: " << worst_gap);
  CHECK(worst_gap > 0.0);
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

TEST_CASE(
    "step_peak on 24 coupled stiff loops (the stiff pair and fast modes mixed by an integer "
    "similarity, cond(A) up to ~1e8): the attained value is the quad-precision peak, the bound "
    "covers it and is within 1e-4 of it, and no loop is declined",
    "[measures][step_peak]") {
  // A = V D V^-1 with D block-diagonal. Two roundings had moved step_peak's response by up to
  // 5e-10 relative, either way, here: z0 = A^-1 B u solved in double (off by ~cond(A) eps;
  // now refined with a double-double residual), and A t rounded to double before e^{At} (an
  // entry's eps of the fast rate is a large change of the slow mode; now A t is carried
  // exactly). Either alone fails the attained value's checks below. The system is exact in
  // double, so the closed-form reference of its modal form is the reference of the system
  // step_peak sees.
  std::mt19937 rng(26);
  double worst_gap = 0.0, worst_above = -1.0;
  int evaluated = 0, declined = 0;
  for (int trial = 0; trial < 24; ++trial) {
    const int fast = 1 + trial % 3, n = 2 + fast;
    const ccs_test::CoupledStiff cs = ccs_test::coupled_stiff(fast, rng);
    REQUIRE(ccs_test::exact_in_double(cs));
    StiffReference ref;
    ref.a = cs.a;
    ref.w = cs.w;
    ref.rates = cs.rates;
    ref.B = cs.Bm;
    ref.C = cs.Cm;
    const ccs::StateSpace& h = cs.H;
    const double cond =
        h.A.jacobiSvd().singularValues()(0) / h.A.jacobiSvd().singularValues()(n - 1);
    ccs::StepPeak sp;
    try {
      sp = ccs::step_peak(h, VectorXd::Ones(1));
    } catch (const ccs::NumericalError& e) {
      // A loop the march cannot bound within its sample budget is declined, not misreported.
      // With the Lyapunov metrics alone that was 13 of the 24 (sqrt(cond P) up to 1e7: the
      // envelope stayed above the peak and the steps short); the modal metric bounds them all.
      INFO("trial " << trial << " declined: " << e.what());
      ++declined;
      continue;
    }
    ++evaluated;
    const double truth = ref.peak();
    INFO("trial " << trial << " n = " << n << " cond(A) = " << cond << " peak = " << sp.peak
                  << " upper = " << sp.upper << " quad = " << truth << " at t = " << sp.time);
    CHECK(sp.upper >= truth * (1.0 - 1e-15));
    CHECK(sp.peak <= truth * (1.0 + 1e-15));
    CHECK(sp.peak >= truth * (1.0 - 1e-14));
    // The march's own bound, without the polished peak that `upper` also covers.
    const ccs::StepPeak plain = ccs::step_peak(h, VectorXd::Ones(1), 1e-10, false);
    CHECK(plain.upper >= truth * (1.0 - 1e-15));
    // A feedthrough that puts y(0) = D a hair below the shifted overshoot (|D| (1 + 2 e)), so
    // that the attained value is y(0) and only the march bounds the overshoot (a helper's
    // review: with the steps' A h rounded, upper came out 1e-11 below the quad peak on trials
    // 10 and 21 at e = 3e-11, rel_tol 1e-10, and 2e-11 below at e = 1e-11, rel_tol 1e-12).
    for (const auto& [e, rel_tol] : {std::pair{3e-11, 1e-10}, std::pair{1e-11, 1e-12}}) {
      const double sign = static_cast<double>(ref.y(sp.time)) > 0.0 ? 1.0 : -1.0;
      StiffReference ref_d = ref;
      ref_d.D = -sign * 0.5 * truth * (1.0 - e);
      ccs::StateSpace hd = h;
      hd.D(0, 0) = ref_d.D;
      const double truth_d = ref_d.peak();
      const ccs::StepPeak spd = ccs::step_peak(hd, VectorXd::Ones(1), rel_tol);
      INFO("D = " << ref_d.D << ", rel_tol " << rel_tol << ": upper " << spd.upper << ", quad "
                  << truth_d);
      CHECK(spd.upper >= truth_d * (1.0 - 1e-15));
      CHECK(spd.peak <= truth_d * (1.0 + 1e-15));
    }
    // Measured up to 3.9e-5 (the Lyapunov metrics alone: up to 0.67).
    CHECK(sp.upper <= truth * (1.0 + 1e-4));
    worst_gap = std::max(worst_gap, sp.upper / truth - 1.0);
    worst_above = std::max(worst_above, sp.peak / truth - 1.0);
  }
  INFO(evaluated << " evaluated, " << declined << " declined; widest gap " << worst_gap
                 << ", attained value at most " << worst_above << " above the quad peak");
  CHECK(declined == 0);  // 13 with the Lyapunov metrics alone
  CHECK(worst_gap > 0.0);
}

TEST_CASE(
    "step_peak on a slow loop whose propagation error floor sits at rel_tol: the upper end is "
    "within 1e-6 of the peak, above a dense evaluation") {
  // K*'s closed loop of a random stress spec (8 states, poles -1671 .. -1.29, the peak the final
  // value 24.19157, approached from below). At rel_tol = 1e-10 the march went on past its error
  // floor (to t = 5.7e5 s), the halvings spent their budget and the intervals left kept their
  // coarse bounds: upper came out 31.82 (+31 %), a false "fails" against a threshold of 25.
  const MatrixXd A{
      {-885.43129983537699, -2404.6408721280354, -9.0371112766549366, -106.52978074959198, 0, 0, 0,
       -1817.3200053476442},
      {-155.55236485397052, -566.77886745157525, -2.1304153415495768, -25.113409837844721, 0, 0, 0,
       -428.41637126887963},
      {169.74421512035369, 618.59049138989803, 2.3133838900669241, 27.511039201487907, 0, 0, 0,
       467.5030222395863},
      {-349.33542467492532, -1273.0659001035328, -291.78028298108711, -56.410438016119052, 0, 0, 0,
       -962.12625976727099},
      {-2.6355171180859194, -20.37031346398657, -1.875851025145935, 0.0014155123628435834,
       -67.148653389754529, -125.68310179692669, -106.76684232696687, -256.38188170792728},
      {19.134204449982796, 147.89118228654564, 13.618927680849163, -0.010276807828817293,
       35.037798781928757, -44.206403438942715, -670.0136067426065, 992.94870189681671},
      {4.3722896812011243, 33.794093292061582, 3.1120132077429901, -0.0023483171690299991, 0,
       64.442280946683923, -219.19052050092407, 368.74544251660757},
      {-19.001432130014155, -146.86496479072977, -13.524425888083325, 0.010205497018855442, 0, 0,
       827.69831856958524, -1120.7845409172178}};
  const MatrixXd B{{-0.13095262355249607},
                   {0.096575650040845049},
                   {-0.44436508854903989},
                   {-0.26672741173031883},
                   {0},
                   {0},
                   {0},
                   {0}};
  const MatrixXd C{{0.18043229882689218, -0.15986452871517606, -0.097445947784467107,
                    0.33191852526629001, 0, 0, 0, 0},
                   {0, 0, 0, 7.2093565448738213, 0, 0, 0, 0},
                   {0.1923109524565137, 0.70082934193301805, 0.0026338539040919656,
                    0.031047961050805095, 0, 0, 0, 0.52965546672354968}};
  const MatrixXd D = MatrixXd::Zero(3, 1);
  const ccs::StateSpace H{A, B, C, D};
  const ccs::StepPeak p = ccs::step_peak(H);
  CHECK(p.peak == Approx(24.19156941).epsilon(1e-9));
  CHECK(p.upper <= p.peak * (1.0 + 1e-6));
  // Independent: the dense march with golden sections (the final value included), never
  // above `upper`.
  const double dense = brute_step_peak(H, VectorXd::Ones(1), 40.0, 1e-4);
  CHECK(dense <= p.upper);
  CHECK(dense >= p.peak * (1.0 - 1e-9));
}

TEST_CASE(
    "step_peak stops its march where the state is below its own propagation error and reports "
    "the tail bound there, instead of running to its sample limit") {
  // A sample's closed loop of a random stress spec (7 states, entries up to 1e6): the march
  // reached a state of 0 at t = 78,164 s with (ii) still above the target by its propagation
  // error, and threw "more than 5e6 samples needed" (the sample was left out, nothing to
  // combine).
  const MatrixXd A{
      {167334.01393799827, 6466.639580259256, 294252.79476191587, -212722.16697059287,
       -168385.68634922215, -176687.99526133714, 261312.48283603945},
      {680809.87263614463, -22847.628277031254, 1200529.9741340773, -847852.36817209912,
       -732209.88696408388, -726141.79781053727, 1106881.8456165614},
      {-149041.73242639436, 18886.24136467907, -263784.87956043798, 180666.73150850122,
       173657.70762390865, 161004.14972853474, -254644.60431633861},
      {303139.77188880148, -6039.7099136583947, 534262.18653070915, -378986.14630967885,
       -322042.91333412152, -322718.75140571542, 489185.75251213642},
      {-279451.82549198228, 24074.813044031376, -493778.90090396244, 342747.76558318728,
       314634.99468006415, 300234.25549057813, -467410.97525067744},
      {-574364.91948351706, 63397.886851851174, -1015861.94601626, 699526.24724672979,
       660108.7127100965, 619112.06559546699, -973026.2526481353},
      {-270562.65194617328, 28072.458532018471, -478401.89433179097, 330146.73127150844,
       309207.32674058707, 291384.39464818081, -456773.58724501869}};
  const MatrixXd B{{-8.261482010899053e-05}, {-0.00012206338768682676}, {-7.7746692575567341e-05},
                   {0.00060511891791956379}, {-0.00014038043666179009}, {0.00013867772368811269},
                   {0.000276401835806206}};
  const MatrixXd C{{-0.077868160530588024, -0.12798058573719018, -0.11052654657285976,
                    -0.060946877110611836, -0.14749256286452067, -0.069829467729951356,
                    0.079278400270194518}};
  const ccs::StateSpace H{A, B, C, MatrixXd::Zero(1, 1)};
  const ccs::StepPeak p = ccs::step_peak(H);
  CHECK(p.peak == Approx(0.0120332).epsilon(1e-5));
  CHECK(p.upper <= p.peak * (1.0 + 1e-4));
  CHECK(brute_step_peak(H, VectorXd::Ones(1), 20.0, 1e-4) <= p.upper);
}

TEST_CASE(
    "step_peak on a stiff coupled 14-state loop restarts its march from e^{At} z0 and bounds "
    "the peak within 1e-6 (was 15.7 times above it)",
    "[measures]") {
  // A random stress spec's K* loop (poles -2.5e4 .. -0.06): the march's steps stay short on a
  // stiff loop, and the sum of their propagation errors reached the state at t = 52 s after
  // 3e6 steps. The march stopped at its error floor, (ii) there 0.185 against a peak of
  // 0.01174 (the final value: the response rises to it).
  std::ifstream in(std::string(CCS_SOURCE_DIR) +
                   "/tests/specs/data/stiff_coupled_step_peak_14_states.txt");
  REQUIRE(in);
  std::string comment;
  std::getline(in, comment);
  int n = 0, m = 0, p = 0;
  in >> n >> m >> p;
  REQUIRE((n == 14 && m == 1 && p == 1));
  ccs::StateSpace H{MatrixXd(n, n), MatrixXd(n, m), MatrixXd(p, n), MatrixXd(p, m)};
  for (MatrixXd* M : {&H.A, &H.B, &H.C, &H.D})
    for (Eigen::Index i = 0; i < M->rows(); ++i)
      for (Eigen::Index j = 0; j < M->cols(); ++j) in >> (*M)(i, j);
  REQUIRE(in);
  const ccs::StepPeak sp = ccs::step_peak(H);
  INFO("peak " << sp.peak << ", upper " << sp.upper << ", final " << sp.final_value);
  CHECK(sp.gap() <= 1e-6);
  const double dense = brute_step_peak(H, VectorXd::Ones(1), 400.0, 1e-3);
  CHECK(dense <= sp.upper);
  CHECK(sp.peak >= dense * (1.0 - 1e-6));
}
