// balanced() and balancing_scaling() (plant_models/state_space.h): the header says the
// similarity is applied exactly (powers of two), so that the transfer function is unchanged to
// the last bit. K*'s recovered-realization fallback, the measures and the exact lambda rely on
// it. Checked entry by entry, bit for bit, on the project's random hard systems, on the same
// systems with their states scaled by up to 1e+-12, and on extreme magnitudes near the ends of
// the double range (where the balancing must either hold exactly or leave the system as it is).
#include <catch2/catch.hpp>

#include <Eigen/Dense>
#include <cmath>
#include <random>

#include "../specs/random_systems.h"
#include "plant_models/state_space.h"

using Eigen::Index;
using Eigen::MatrixXd;

namespace {

bool is_power_of_two(double d) {
  int e = 0;
  return d > 0.0 && std::isfinite(d) && std::frexp(d, &e) == 0.5;
}

bool bitwise_equal(const MatrixXd& a, const MatrixXd& b) {
  if (a.rows() != b.rows() || a.cols() != b.cols()) return false;
  for (Index k = 0; k < a.size(); ++k)
    if (std::signbit(a.data()[k]) != std::signbit(b.data()[k]) || !(a.data()[k] == b.data()[k]))
      return false;
  return true;
}

// Every nonzero entry of `in` lands on a normal double in `out` (so no bit was lost to
// underflow or overflow), and `out` scaled back by the inverse powers of two is `in` bit for bit.
// row/col are the base-2 exponents applied to rows (-) and columns (+): out = in 2^(col - row).
bool exact_scaling(const MatrixXd& in, const MatrixXd& out, const Eigen::VectorXi& row_exp,
                   const Eigen::VectorXi& col_exp) {
  for (Index j = 0; j < in.cols(); ++j)
    for (Index i = 0; i < in.rows(); ++i) {
      const double x = in(i, j), y = out(i, j);
      const int shift = col_exp(j) - row_exp(i);
      if (x == 0.0) {
        if (y != 0.0) return false;
        continue;
      }
      if (std::fpclassify(y) != FP_NORMAL) return false;
      // Both ways: from a subnormal x the way back alone would round away wrong low bits of y.
      if (y != std::ldexp(x, shift) || std::ldexp(y, -shift) != x) return false;
    }
  return true;
}

Eigen::VectorXi exponents_of(const Eigen::VectorXd& s) {
  Eigen::VectorXi e(s.size());
  for (Index i = 0; i < s.size(); ++i) e(i) = std::ilogb(s(i));
  return e;
}

// The contract: either the balanced system is the input, bit for bit, or it is
// S^-1 A S, S^-1 B, C S with S = balancing_scaling(sys) (powers of two), exactly, and D as it was.
void check_contract(const ccs::StateSpace& sys, bool* scaled = nullptr) {
  const ccs::StateSpace bal = ccs::balanced(sys);
  const Eigen::VectorXd S = ccs::balancing_scaling(sys);
  REQUIRE(S.size() == sys.n_states());
  for (Index i = 0; i < S.size(); ++i) REQUIRE(is_power_of_two(S(i)));
  REQUIRE(bitwise_equal(bal.D, sys.D));
  const bool identity = (S.array() == 1.0).all();
  if (identity) {
    CHECK(bitwise_equal(bal.A, sys.A));
    CHECK(bitwise_equal(bal.B, sys.B));
    CHECK(bitwise_equal(bal.C, sys.C));
  } else {
    const Eigen::VectorXi e = exponents_of(S);
    const Eigen::VectorXi none_in = Eigen::VectorXi::Zero(sys.n_inputs());
    const Eigen::VectorXi none_out = Eigen::VectorXi::Zero(sys.n_outputs());
    CHECK(exact_scaling(sys.A, bal.A, e, e));
    CHECK(exact_scaling(sys.B, bal.B, e, none_in));
    CHECK(exact_scaling(sys.C, bal.C, none_out, e));
  }
  if (scaled) *scaled = !identity;
}

// The states of `sys` scaled by 10^k, k uniform in [-k_max, k_max] (not powers of two: the
// balancing has to undo them on its own).
ccs::StateSpace badly_scaled_states(const ccs::StateSpace& sys, std::mt19937& g, double k_max) {
  std::uniform_real_distribution<double> U(-k_max, k_max);
  const Index n = sys.n_states();
  Eigen::VectorXd t(n);
  for (Index i = 0; i < n; ++i) t(i) = std::pow(10.0, U(g));
  ccs::StateSpace s = sys;
  s.A = t.asDiagonal() * sys.A * t.cwiseInverse().asDiagonal();
  s.B = t.asDiagonal() * sys.B;
  s.C = sys.C * t.cwiseInverse().asDiagonal();
  return s;
}

// The spread of the state scaling that balancing removes: max over states of
// |log10(row norm / column norm)| of A's off-diagonal part with B's row and C's column.
double imbalance(const ccs::StateSpace& s) {
  double worst = 0.0;
  for (Index i = 0; i < s.n_states(); ++i) {
    double r = s.B.row(i).squaredNorm(), c = s.C.col(i).squaredNorm();
    for (Index j = 0; j < s.n_states(); ++j)
      if (j != i) {
        r += s.A(i, j) * s.A(i, j);
        c += s.A(j, i) * s.A(j, i);
      }
    if (r > 0.0 && c > 0.0) worst = std::max(worst, std::abs(0.5 * std::log10(r / c)));
  }
  return worst;
}

}  // namespace

TEST_CASE("balanced applies its similarity exactly on random hard systems", "[balanced]") {
  std::mt19937 g(20261224);
  int scaled = 0;
  for (int trial = 0; trial < 400; ++trial) {
    const double T = trial % 2 ? 1e-4 : 0.0;
    const ccs::StateSpace sys = ccs_test::random_system(g, T).H;
    INFO("trial " << trial << ", n = " << sys.n_states());
    bool s = false;
    check_contract(sys, &s);
    scaled += s;
  }
  CHECK(scaled > 200);  // the property is exercised, not only the identity
}

TEST_CASE("balanced undoes a bad state scaling exactly and removes most of it", "[balanced]") {
  std::mt19937 g(7);
  int reduced = 0, trials = 0;
  for (int trial = 0; trial < 300; ++trial) {
    const ccs::StateSpace base = ccs_test::random_system(g, trial % 3 == 0 ? 2e-5 : 0.0).H;
    if (base.n_states() < 2) continue;
    const ccs::StateSpace sys = badly_scaled_states(base, g, 12.0);
    INFO("trial " << trial << ", n = " << sys.n_states());
    check_contract(sys);
    ++trials;
    // TB01ID equalizes row and column norms; the bad scaling of 1e+-12 per state shows up in
    // `imbalance` as up to 24 decades, and the balanced system keeps little of it.
    if (imbalance(ccs::balanced(sys)) < 0.25 * imbalance(sys)) ++reduced;
  }
  CHECK(reduced >= 0.9 * trials);
}

TEST_CASE("balanced at the ends of the double range is exact or the identity", "[balanced]") {
  std::mt19937 g(99);
  std::uniform_real_distribution<double> U(0.0, 1.0);
  int scaled = 0, kept = 0;
  for (int trial = 0; trial < 300; ++trial) {
    const int n = 2 + trial % 5, m = 1 + trial % 2, p = 1 + (trial / 2) % 2;
    // Entries of magnitude 10^x, x uniform in [-320, 300] (subnormals included) in one system,
    // a random sign, about a third of them zero.
    auto extreme = [&](Index r, Index c) {
      MatrixXd M(r, c);
      for (Index k = 0; k < M.size(); ++k) {
        const double u = U(g);
        M.data()[k] =
            u < 0.33 ? 0.0 : (U(g) < 0.5 ? -1.0 : 1.0) * std::pow(10.0, -320.0 + 620.0 * U(g));
      }
      return M;
    };
    ccs::StateSpace sys{extreme(n, n), extreme(n, m), extreme(p, n), MatrixXd::Zero(p, m)};
    sys.A.diagonal().setConstant(-1.0);
    INFO("trial " << trial);
    bool s = false;
    check_contract(sys, &s);
    (s ? scaled : kept) += 1;
  }
  // Both outcomes occur: the scaling where it can be exact, the identity where some entry would
  // leave the normal range.
  CHECK(scaled > 0);
  CHECK(kept > 0);
}
