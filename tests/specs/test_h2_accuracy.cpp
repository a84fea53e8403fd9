// h2_norm and h2_norm_sampled against the Lyapunov equation solved exactly enough: the
// Kronecker form (I kron A + A kron I) vec W = -vec(B B') (discrete: (A kron A - I) vec W =
// -vec(B B')) by Gaussian elimination in quadruple precision, on the balanced realization.
// A review found h2_norm up to 1.6e-9 low on random loops (3 of 146), beyond the 1e-9 the
// verdicts allow for the measures' accuracy (synthesis/design.h kSpecTolerance); the traces
// now carry the first-order correction through the dual Gramian.
#include <quadmath.h>

#include <catch2/catch.hpp>

#include <Eigen/Dense>
#include <cmath>
#include <random>
#include <vector>

#include "plant_models/errors.h"
#include "plant_models/state_space.h"
#include "random_systems.h"
#include "specs/measures.h"
#include "specs/measures_sampled.h"

using Eigen::MatrixXd;

namespace {

// trace(C W C') for the Gramian W of (A, B), solved in __float128.
double h2_squared_quad(const ccs::StateSpace& H, bool discrete) {
  using Q = __float128;
  const ccs::StateSpace b = ccs::balanced(H);
  const int n = static_cast<int>(b.A.rows()), N = n * n;
  std::vector<Q> M(static_cast<std::size_t>(N) * N, 0), r(static_cast<std::size_t>(N), 0);
  const auto at = [&](int i, int j) -> Q& {
    return M[static_cast<std::size_t>(i) + static_cast<std::size_t>(N) * j];
  };
  const MatrixXd BB = b.B * b.B.transpose();
  for (int j = 0; j < n; ++j)
    for (int i = 0; i < n; ++i) {
      const int row = i + n * j;
      for (int k = 0; k < n; ++k)
        for (int l = 0; l < n; ++l) {
          if (discrete) {
            at(row, k + n * l) += Q(b.A(i, k)) * Q(b.A(j, l));  // A W A'
          } else if (l == j) {
            at(row, k + n * l) += Q(b.A(i, k));  // A W
          }
          if (!discrete && k == i) at(row, k + n * l) += Q(b.A(j, l));  // W A'
        }
      if (discrete) at(row, row) -= 1;
      r[static_cast<std::size_t>(row)] = -Q(BB(i, j));
    }
  for (int k = 0; k < N; ++k) {
    int piv = k;
    for (int i = k + 1; i < N; ++i)
      if (fabsq(at(i, k)) > fabsq(at(piv, k))) piv = i;
    if (piv != k) {
      for (int j = 0; j < N; ++j) std::swap(at(k, j), at(piv, j));
      std::swap(r[static_cast<std::size_t>(k)], r[static_cast<std::size_t>(piv)]);
    }
    for (int i = k + 1; i < N; ++i) {
      const Q f = at(i, k) / at(k, k);
      if (f == 0) continue;
      for (int j = k; j < N; ++j) at(i, j) -= f * at(k, j);
      r[static_cast<std::size_t>(i)] -= f * r[static_cast<std::size_t>(k)];
    }
  }
  std::vector<Q> x(static_cast<std::size_t>(N));
  for (int i = N - 1; i >= 0; --i) {
    Q acc = r[static_cast<std::size_t>(i)];
    for (int k = i + 1; k < N; ++k) acc -= at(i, k) * x[static_cast<std::size_t>(k)];
    x[static_cast<std::size_t>(i)] = acc / at(i, i);
  }
  Q tr = 0;
  for (int o = 0; o < b.C.rows(); ++o)
    for (int i = 0; i < n; ++i)
      for (int j = 0; j < n; ++j)
        tr += Q(b.C(o, i)) * x[static_cast<std::size_t>(i + n * j)] * Q(b.C(o, j));
  return static_cast<double>(tr);
}

}  // namespace

TEST_CASE(
    "h2_norm and h2_norm_sampled on random hard loops agree with a quad-precision Kronecker "
    "solve to 1e-11",
    "[measures][h2]") {
  std::mt19937 gen(1224);
  std::uniform_int_distribution<int> order(1, 10);
  int compared = 0;
  double worst = 0.0;
  for (int trial = 0; trial < 200; ++trial) {
    const bool discrete = trial % 2 == 1;
    const double T = 1e-3;
    ccs_test::RandomSystem rs = ccs_test::random_system(gen, discrete ? T : 0.0);
    if (rs.H.n_states() > 10) continue;  // the Kronecker solve is (n^2)^3 quad operations
    ccs::StateSpace H = rs.H;
    H.D.setZero();
    CAPTURE(trial, discrete, H.n_states());
    double v = 0.0;
    try {
      if (discrete) {
        ccs::SampledLoop loop;
        loop.H = H;
        loop.T = T;
        loop.stable = true;
        loop.spectral_radius = 0.0;
        std::vector<int> in(static_cast<std::size_t>(H.n_inputs())),
            out(static_cast<std::size_t>(H.n_outputs()));
        for (std::size_t k = 0; k < in.size(); ++k) in[k] = static_cast<int>(k);
        for (std::size_t k = 0; k < out.size(); ++k) out[k] = static_cast<int>(k);
        v = ccs::h2_norm_sampled(loop, in, out) * std::sqrt(T);  // its 1/T: per second
      } else {
        v = ccs::h2_norm(H);
      }
    } catch (const ccs::NumericalError&) {
      continue;  // the two Gramians disagree by more than 1e-8: refused, not wrong
    }
    const double ref = std::sqrt(h2_squared_quad(H, discrete));
    const double err = std::abs(v - ref) / ref;
    worst = std::max(worst, err);
    CHECK(err < 1e-11);
    ++compared;
  }
  CHECK(compared >= 100);
  WARN("h2: " << compared << " compared, worst relative error " << worst);
}
