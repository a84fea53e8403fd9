// peak_to_peak's certified interval on lightly damped loops with a badly conditioned Lyapunov
// metric, against an independent computation of ||h||_1: the impulse response marched on a
// fine grid, integrated exactly between its sign changes through the antiderivative
// c A^-1 e^{At} b, with each sign change located by Newton on c e^{A tau} x. A review found the
// march's "certified" bound at 1e29..1e106 on such loops (norms of 1e-3..1e3): the march kept
// going for its propagation error bound, which decays only at the metric's guaranteed rate,
// until the state underflowed and one step of h0 2^60 carried a slack of 1e40.
#include <catch2/catch.hpp>

#include <Eigen/Dense>
#include <algorithm>
#include <cmath>
#include <random>
#include <unsupported/Eigen/MatrixFunctions>
#include <vector>

#include "coupled_stiff.h"
#include "plant_models/state_space.h"
#include "specs/measures.h"

using Eigen::MatrixXd;
using Eigen::VectorXd;

namespace {

// The mode rates of a test system: ||h||_1 is marched with a step of dt_fast until t_switch,
// then with dt_slow, up to t_end (where every mode has decayed by e^-40).
struct Grid {
  double dt_fast, t_switch, dt_slow, t_end;
};

// int_0^t_end |c e^{At} b| dt: exact between sign changes (F = c A^-1 x is an antiderivative
// of c x along x' = A x), the sign changes found by Newton from the linear interpolation.
double l1_reference(const MatrixXd& A, const VectorXd& b, const Eigen::RowVectorXd& c,
                    const Grid& g) {
  const Eigen::RowVectorXd cAi = A.transpose().partialPivLu().solve(c.transpose()).transpose();
  const Eigen::RowVectorXd cA = c * A;
  double sum = 0.0, t = 0.0;
  VectorXd x = b;
  for (const auto& [dt, until] :
       {std::pair{g.dt_fast, g.t_switch}, std::pair{g.dt_slow, g.t_end}}) {
    const MatrixXd Phi = (A * dt).exp();
    for (; t < until; t += dt) {
      const VectorXd xn = Phi * x;
      const double ha = c.dot(x), hb = c.dot(xn);
      if ((ha > 0.0) == (hb > 0.0)) {
        sum += std::abs(cAi.dot(xn) - cAi.dot(x));
      } else {
        double tau = dt * ha / (ha - hb);
        for (int it = 0; it < 6; ++it) {
          const VectorXd xt = (A * tau).exp() * x;
          tau = std::clamp(tau - c.dot(xt) / cA.dot(xt), 0.0, dt);
        }
        const double Fm = cAi.dot((A * tau).exp() * x);
        sum += std::abs(Fm - cAi.dot(x)) + std::abs(cAi.dot(xn) - Fm);
      }
      x = xn;
    }
  }
  return sum;
}

void check_against_reference(const MatrixXd& A, const VectorXd& b, const Eigen::RowVectorXd& c,
                             const Grid& g, double max_gap) {
  const ccs::StateSpace H{A, b, c, MatrixXd::Zero(1, 1)};
  const ccs::PeakToPeak p = ccs::peak_to_peak(H);
  // On an exact diagonal similarity by powers of two (the same h), so that entries of 1e11
  // next to 1e-12 do not cost the reference's matrix exponentials their accuracy.
  const ccs::StateSpace Hb = ccs::balanced(H);
  const double ref = l1_reference(Hb.A, Hb.B.col(0), Hb.C.row(0), g);
  CAPTURE(p.norm, p.upper, ref, p.gap());
  CHECK(std::isfinite(p.upper));
  CHECK(p.norm <= ref * (1.0 + 1e-8));   // attained: a lower bound
  CHECK(p.upper >= ref * (1.0 - 1e-8));  // certified: an upper bound
  CHECK(p.gap() < max_gap);              // and a useful one (it was 1e29 and more)
}

}  // namespace

TEST_CASE(
    "peak_to_peak on the review's lightly damped non-normal loops: the certified bound holds "
    "and is within 1e-4 of the norm",
    "[measures][peak_to_peak]") {
  SECTION("4 states: 15.3 rad/s at zeta 8.5e-3 and 0.887 rad/s at zeta 3.1e-4") {
    MatrixXd A(4, 4);
    VectorXd b(4);
    Eigen::RowVectorXd c(4);
    A << -19.755034667436295, -60.310501155517976, 139.81800407058216, 65.784935548463224,
        15.627575999450713, 39.827681189093333, -90.532210893190552, -40.257294669374886,
        6.0619169828526918, 15.430679430241359, -33.019327150759004, -14.414658626930349,
        -8.0577441556161844, -15.709409928768499, 31.880375493927122, 12.684530083072231;
    b << 0.23879825148033734, 0.60680527422613861, 0.63663079725532767, -0.55361611875680428;
    c << -1.6525829539806851, -5.2074545117108695, 14.606026888368563, 6.7629926820897159;
    check_against_reference(A, b, c, Grid{1e-3, 400.0, 0.02, 40.0 / 2.70694672e-4}, 1e-4);
  }
  SECTION("5 states scaled over 1e-12..1e11: 11 rad/s at zeta 1e-3, 0.40 rad/s at 1.7e-2") {
    MatrixXd A(5, 5);
    VectorXd b(5);
    Eigen::RowVectorXd c(5);
    A << -0.055206259606684072, 421278621007.53052, 4943.7597629933571, 123462278.57445586,
        15025303.726414466, -4.454093233253289e-12, -0.71279241183779862, -1.2939360424096044e-08,
        -0.00014491273509342341, -6.0947986798647825e-05, -0.0036035977697226377,
        370856264.77116477, -0.64326866704423358, 309742.08102805424, -15474.053386886513,
        -2.7234090786170225e-08, -424.21548844371728, -6.1623680506966657e-05, 0.52201831104297736,
        -0.25176849931644513, -6.7866007361377835e-07, 204513.39016381477, 0.0013874227354357801,
        119.63425731987765, 0.11738678754205484;
    b << -2912.1488053113726, -2.4913394391777027e-07, 48.40445703834434, 0.00064182593684805524,
        0.0076739587409262507;
    c << -5.2196837446025835e-10, 139.80610948780105, -4.7576785466587873e-07, 0.10620560827032838,
        -0.0008449522982197996;
    check_against_reference(A, b, c, Grid{2e-3, 40.0 / 0.0112450356, 0.05, 40.0 / 0.00687467104},
                            1e-4);
  }
}

TEST_CASE(
    "peak_to_peak on random lightly damped loops in non-normal realizations: the certified "
    "bound holds against the exact integration between sign changes",
    "[measures][peak_to_peak]") {
  // A fast, well damped pair and a slow pair at damping 1e-4..3e-3, in a realization T diag T^-1
  // whose T has a condition number up to ~1e3, so the metric's guaranteed decay lies far below
  // the slow mode's.
  std::mt19937 gen(20261224);
  std::uniform_real_distribution<double> U(0.0, 1.0);
  for (int trial = 0; trial < 12; ++trial) {
    CAPTURE(trial);
    const double wf = 5.0 * std::pow(10.0, U(gen)), zf = 0.01 * std::pow(10.0, U(gen));
    const double ws = 0.3 * std::pow(10.0, U(gen));
    const double sigma_s = std::max(3e-4, ws * 1e-4 * std::pow(30.0, U(gen)));
    const double sf = zf * wf;
    MatrixXd J = MatrixXd::Zero(4, 4);
    J.block<2, 2>(0, 0) << -sf, wf, -wf, -sf;
    J.block<2, 2>(2, 2) << -sigma_s, ws, -ws, -sigma_s;
    const auto rnd = [&](Eigen::Index r, Eigen::Index cols) {
      MatrixXd M(r, cols);
      for (Eigen::Index k = 0; k < M.size(); ++k) M.data()[k] = 2.0 * U(gen) - 1.0;
      return M;
    };
    MatrixXd T = rnd(4, 4);
    T.col(0) *= std::pow(10.0, 3.0 * U(gen) - 1.5);
    T.col(2) *= std::pow(10.0, 3.0 * U(gen) - 1.5);
    const MatrixXd A = T * J * T.inverse();
    const VectorXd b = rnd(4, 1);
    const Eigen::RowVectorXd c = rnd(1, 4);
    // The gap is set by the propagation error's first-order bound, which grows with the
    // number of pieces (one every twelfth of an oscillation, over 40 / sigma_s) and the
    // metric's condition: 2e-5 .. 8e-2 on these twelve.
    check_against_reference(A, b, c, Grid{0.02 / wf, 40.0 / sf, 0.02 / ws, 40.0 / sigma_s}, 0.1);
  }
}

namespace {

// ||h||_1 of a coupled stiff loop's h(t) = Cm' e^{Dt} Bm in quad precision from its modal
// closed form: the sign changes located on a log grid over the fast transients (1e-12 .. 1e-2
// s, 300 points a decade) and a grid of 200 points a slow period up to e^{a t} = e^-80, each
// refined by 200 bisections, and the pieces integrated exactly through the antiderivative
// F(t) = Cm' D^-1 e^{Dt} Bm (F(inf) = 0).
double l1_coupled_quad(const ccs_test::CoupledStiff& c) {
  using Q = __float128;
  const Q a = c.a, w = c.w, det = a * a + w * w;
  auto slow = [&](Q t, Q& x0, Q& x1) {
    const Q e = expq(a * t), co = cosq(w * t), si = sinq(w * t);
    x0 = e * (co * Q(c.Bm(0)) + si * Q(c.Bm(1)));
    x1 = e * (-si * Q(c.Bm(0)) + co * Q(c.Bm(1)));
  };
  auto h = [&](Q t) {
    Q x0, x1;
    slow(t, x0, x1);
    Q out = Q(c.Cm(0)) * x0 + Q(c.Cm(1)) * x1;
    for (std::size_t i = 0; i < c.rates.size(); ++i) {
      const auto k = static_cast<Eigen::Index>(2 + i);
      out += Q(c.Cm(k)) * Q(c.Bm(k)) * expq(-Q(c.rates[i]) * t);
    }
    return out;
  };
  auto F = [&](Q t) {
    Q x0, x1;
    slow(t, x0, x1);  // [a w; -w a]^-1 = [a -w; w a] / det
    Q out = Q(c.Cm(0)) * (a * x0 - w * x1) / det + Q(c.Cm(1)) * (w * x0 + a * x1) / det;
    for (std::size_t i = 0; i < c.rates.size(); ++i) {
      const auto k = static_cast<Eigen::Index>(2 + i);
      const Q r = c.rates[i];
      out -= Q(c.Cm(k)) * Q(c.Bm(k)) * expq(-r * t) / r;
    }
    return out;
  };
  std::vector<Q> grid{0};
  for (int j = 0; j <= 3000; ++j) grid.push_back(1e-12 * std::pow(10.0, j / 300.0));
  const double period = 2.0 * M_PI / c.w, t_end = 80.0 / -c.a;
  for (double t = 1e-2 + period / 200.0; t <= t_end; t += period / 200.0) grid.push_back(t);
  std::vector<Q> cuts{0};
  for (std::size_t i = 1; i < grid.size(); ++i) {
    Q lo = grid[i - 1], hi = grid[i];
    const Q hl = h(lo), hh = h(hi);
    if ((hl > 0) == (hh > 0) || hh == 0) continue;
    for (int it = 0; it < 200; ++it) {
      const Q mid = 0.5 * (lo + hi);
      if ((h(mid) > 0) == (hl > 0))
        lo = mid;
      else
        hi = mid;
    }
    cuts.push_back(0.5 * (lo + hi));
  }
  Q sum = 0;
  for (std::size_t i = 1; i < cuts.size(); ++i) sum += fabsq(F(cuts[i]) - F(cuts[i - 1]));
  sum += fabsq(F(cuts.back()));  // to t = inf
  return static_cast<double>(sum);
}

}  // namespace

TEST_CASE(
    "peak_to_peak on 24 coupled stiff loops (an overshooting pair and fast modes mixed by an "
    "integer similarity): the certified interval holds the quad-precision ||h||_1 to within "
    "the backward error of the pair's minimal realization",
    "[measures][peak_to_peak]") {
  std::mt19937 rng(28);
  double worst_gap = 0.0;
  for (int trial = 0; trial < 24; ++trial) {
    const ccs_test::CoupledStiff cs = ccs_test::coupled_stiff(1 + trial % 3, rng);
    REQUIRE(ccs_test::exact_in_double(cs));
    const ccs::PeakToPeak p = ccs::peak_to_peak(cs.H);
    const double truth = l1_coupled_quad(cs);
    INFO("trial " << trial << ": norm " << p.norm << ", upper " << p.upper << ", quad " << truth
                  << ", gap " << p.gap());
    // peak_to_peak measures each pair on TB01PD's staircase realization, a rounded orthogonal
    // similarity: its ||h||_1 differs from this system's by up to 2.3e-6 here (a helper's
    // review, from a long-double eigendecomposition of the staircase pairs), so the interval is
    // checked to that, not to the quad reference's own accuracy. Measured: the attained value
    // up to 5.7e-4 below the norm.
    CHECK(p.norm <= truth * (1.0 + 5e-6));
    CHECK(p.upper >= truth * (1.0 - 5e-6));
    worst_gap = std::max(worst_gap, p.upper / truth - 1.0);
  }
  // Valid but loose: the upper bound is up to 1.2e4 times the norm here, its propagation error
  // term, counted once per run of exact pieces, dominating (left as it is; see measures.h).
  INFO("widest gap above the quad-precision norm: " << worst_gap);
  CHECK(worst_gap > 0.0);
}
