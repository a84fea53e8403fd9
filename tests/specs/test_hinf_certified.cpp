// The H-infinity norm is what it says: on 2000 random hard systems (tests/specs/
// random_systems.h), continuous and discrete, the certified upper bound is never below
// sigma_max at the witness or on a dense grid across every lightly damped resonance, and the
// interval [lower, upper] is as narrow as reported. Close calls are decided by sigma_max in
// quadruple precision on the (exactly) balanced realization (tests/specs/quad_sigma.h).
#include <catch2/catch.hpp>

#include <Eigen/Dense>
#include <cmath>
#include <complex>
#include <random>

#include "plant_models/errors.h"
#include "plant_models/stability.h"
#include "plant_models/state_space.h"
#include "quad_sigma.h"
#include "random_systems.h"
#include "specs/hinf_norm.h"

using Eigen::MatrixXd;

namespace {

struct Tally {
  int systems = 0, lightly_damped = 0, unstable_plant = 0, mimo = 0, wide_gap = 0;
  int uncertified = 0;
  double worst_gap = 0.0;
};

// Checks one system; returns false (with INFO) on a violation.
void check_system(const ccs::StateSpace& h, double T, Tally& tally) {
  const bool discrete = T > 0.0;
  const ccs::Stability st =
      discrete ? ccs::discrete_stability(h.A) : ccs::continuous_stability(h.A);
  if (!st.stable()) return;  // the generator's rare marginal draw: not a norm question
  ++tally.systems;
  ccs::HinfNorm r;
  try {
    r = discrete ? ccs::hinf_norm_discrete(h, T) : ccs::hinf_norm(h);
  } catch (const ccs::NumericalError&) {
    ++tally.uncertified;  // refused, never a false value: counted and bounded below
    return;
  }
  if (h.n_inputs() > 1 || h.n_outputs() > 1) ++tally.mimo;
  tally.worst_gap = std::max(tally.worst_gap, r.gap());
  if (r.gap() > 1e-9) ++tally.wide_gap;
  REQUIRE(r.upper >= r.lower);
  REQUIRE(r.gap() <= 1.0001e-3);  // the widest gap the search accepts
  const ccs::StateSpace hb = ccs::balanced(h);
  // The witness: sigma_max there is the reported lower value (to the extended evaluation).
  if (std::isfinite(r.peak_frequency)) {
    const double at = ccs_test::sigma_max_quad(hb, r.peak_frequency, T);
    CHECK(at <= r.upper * (1 + 1e-15));
    CHECK(std::abs(at - r.lower) <= 1e-6 * r.lower);
  }
  // Dense grids: across each lightly damped resonance (0.02 half-bandwidths apart over +-4
  // half-bandwidths) and log-spaced over two decades around every pole.
  bool light = false;
  auto probe = [&](double w) {
    if (!(w >= 0.0) || (discrete && w > M_PI / T)) return;
    const double v = ccs::sigma_max_at(hb, w, T);
    if (v <= r.upper * (1 + 1e-13)) return;
    const double q = ccs_test::sigma_max_quad(hb, w, T);  // close call: decide in quad precision
    INFO("w = " << w << " rad/s: sigma " << q << " (double " << v << ") above the certified "
                << r.upper << "; lower " << r.lower << ", n = " << h.n_states());
    CHECK(q <= r.upper * (1 + 1e-15));
  };
  for (Eigen::Index i = 0; i < st.poles.size(); ++i) {
    std::complex<double> q = st.poles(i);
    if (q.imag() < 0.0) continue;
    if (discrete) q = std::log(q) / T;
    const double a = std::abs(q), half_bw = -q.real();
    if (half_bw < 0.05 * a) {
      light = true;
      for (int j = -200; j <= 200; ++j) probe(q.imag() + 0.02 * j * half_bw);
    }
    for (int j = -25; j <= 25; ++j) probe(a * std::pow(10.0, j / 25.0));
  }
  if (light) ++tally.lightly_damped;
}

}  // namespace

TEST_CASE("Hinf on 1000 random hard continuous systems: certified upper bound, narrow interval",
          "[hinf][randomized]") {
  std::mt19937 g(20261215);
  Tally t;
  for (int k = 0; k < 1000; ++k) {
    const ccs_test::RandomSystem rs = ccs_test::random_system(g);
    INFO("system " << k);
    if (rs.unstable_plant_loop) ++t.unstable_plant;
    check_system(rs.H, 0.0, t);
  }
  // The sample covers what it claims to (counts from the generator with this seed).
  CHECK(t.systems >= 990);
  CHECK(t.lightly_damped >= 200);
  CHECK(t.unstable_plant >= 150);
  CHECK(t.mimo >= 600);
  // Measured with this seed: 1 of 1000 refused (a norm of 3e12 with the Riccati equation too
  // ill-conditioned for Newton's method), 93 % within a gap of 1e-9, the worst 1e-5.
  CHECK(t.uncertified <= 3);
  CHECK(t.wide_gap <= 80);
  WARN("continuous: " << t.systems << " systems, " << t.lightly_damped << " lightly damped, "
                      << t.unstable_plant << " unstable-plant loops, worst gap " << t.worst_gap
                      << ", " << t.wide_gap << " wider than 1e-9, " << t.uncertified << " refused");
}

TEST_CASE("Hinf on 1000 random hard discrete systems: certified upper bound, narrow interval",
          "[hinf][randomized]") {
  std::mt19937 g(4711);
  const double T = 1e-3;
  Tally t;
  for (int k = 0; k < 1000; ++k) {
    const ccs_test::RandomSystem rs = ccs_test::random_system(g, T);
    INFO("system " << k);
    if (rs.unstable_plant_loop) ++t.unstable_plant;
    check_system(rs.H, T, t);
  }
  CHECK(t.systems >= 990);
  CHECK(t.lightly_damped >= 200);
  CHECK(t.unstable_plant >= 150);
  // Measured with this seed: none refused, 99 % within a gap of 1e-9, the worst 1e-4.
  CHECK(t.uncertified <= 3);
  CHECK(t.wide_gap <= 40);
  WARN("discrete: " << t.systems << " systems, " << t.lightly_damped << " lightly damped, "
                    << t.unstable_plant << " unstable-plant loops, worst gap " << t.worst_gap
                    << ", " << t.wide_gap << " wider than 1e-9, " << t.uncertified << " refused");
}

TEST_CASE("The bounded-real-lemma certificate refuses a bound below the norm", "[hinf]") {
  // 1/(s^2 + 2 zeta s + 1), zeta = 0.01: norm 1/(2 zeta sqrt(1 - zeta^2)) = 50.0025...
  MatrixXd A(2, 2), B(2, 1), C(1, 2);
  A << 0, 1, -1, -0.02;
  B << 0, 1;
  C << 1, 0;
  const ccs::StateSpace h{A, B, C, MatrixXd::Zero(1, 1)};
  const double norm = 1.0 / (2 * 0.01 * std::sqrt(1 - 1e-4));
  for (double f : {0.5, 0.9, 0.999, 1.0 - 1e-6, 1.0 - 1e-9}) {
    INFO("gamma = " << f << " x norm");
    CHECK_FALSE(ccs::certify_hinf_bound(h, f * norm).holds);
  }
  CHECK(ccs::certify_hinf_bound(h, norm * (1 + 1e-8)).holds);
  // Discrete: the same loop sampled at 0.1 s; its norm from a fine sweep of the unit circle.
  const ccs::StateSpace hd = ccs::discretize_zoh(h, 0.1);
  double best = 0.0;
  for (int i = 0; i <= 200000; ++i)
    best = std::max(best, ccs::sigma_max_at(hd, 1.2 * i / 200000.0, 0.1));
  CHECK_FALSE(ccs::certify_hinf_bound(hd, 0.999 * best, true).holds);
  const ccs::HinfNorm r = ccs::hinf_norm_discrete(hd, 0.1);
  CHECK(r.upper >= best);
  CHECK(r.lower <= best * (1 + 1e-6));
}
