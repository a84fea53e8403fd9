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
#include <unsupported/Eigen/MatrixFunctions>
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
  // B B' in quad too: in double its rounding alone moves a cancelling trace (a mode B excites
  // strongly and C sees faintly) by 1e-8.
  const auto bb = [&](int i, int j) {
    Q acc = 0;
    for (int k = 0; k < b.B.cols(); ++k) acc += Q(b.B(i, k)) * Q(b.B(j, k));
    return acc;
  };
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
      r[static_cast<std::size_t>(row)] = -bb(i, j);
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

// h2_norm (continuous) or h2_norm_sampled at T (discrete) against the quad reference: the
// relative error, or NaN where the measure refuses (its two Gramians disagree by more than 1e-8:
// refused, not wrong) or the system is not stable.
double h2_error(const ccs::StateSpace& H, bool discrete, double T) {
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
    return std::nan("");
  } catch (const ccs::InputError&) {
    return std::nan("");  // not stable: a non-normal chain's similarity can move its poles
  }
  const double ref = std::sqrt(h2_squared_quad(H, discrete));
  return std::abs(v - ref) / ref;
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
    const double err = h2_error(H, discrete, T);
    if (std::isnan(err)) continue;
    worst = std::max(worst, err);
    CHECK(err < 1e-11);
    ++compared;
  }
  CHECK(compared >= 100);
  WARN("h2: " << compared << " compared, worst relative error " << worst);
}

TEST_CASE(
    "h2_norm and h2_norm_sampled agree with a quad-precision Kronecker solve to 1e-11 on "
    "cancelling, strongly non-normal and lightly damped loops",
    "[measures][h2]") {
  // A review's families (2026-12-24). Cancellation: a mode that B excites by up to 1e5 and C
  // does not see, in rotated coordinates; h2_norm was 4e-9 low there (the trace C W C' and
  // B B' were formed in double, and a threshold between the two gave "meets every spec").
  // Non-normal chains (coupling 10..1000 times the decay): 7.8e-11 left after the first-order
  // correction alone, so the Gramians are refined. Lightly damped clustered modes (damping
  // 1e-7..1e-4), continuous and held at T = 1e-3. Extreme non-normal chains (coupling 1e2..1e5
  // times the decay, in coordinates S = I + (1..4) x random): a second review found the value
  // 1.35e-9 off where a cap of three refinements was reached; refinement now goes on while it
  // converges and refuses the value where it stalls, so a returned value still meets 1e-11.
  std::mt19937 gen(20261224);
  std::uniform_real_distribution<double> U(0.0, 1.0);
  const auto rnd = [&](Eigen::Index r, Eigen::Index c) {
    MatrixXd M(r, c);
    for (Eigen::Index j = 0; j < c; ++j)
      for (Eigen::Index i = 0; i < r; ++i) M(i, j) = 2.0 * U(gen) - 1.0;
    return M;
  };
  const double T = 1e-3;
  int compared = 0;
  double worst = 0.0;
  for (int trial = 0; trial < 128; ++trial) {
    const int family = trial % 4;
    const bool discrete = (trial / 4) % 2 == 1;
    const int n = 2 + static_cast<int>(U(gen) * 7), m = 1 + static_cast<int>(U(gen) * 2),
              p = 1 + static_cast<int>(U(gen) * 2);
    MatrixXd A = MatrixXd::Zero(n, n), B, C;
    if (family == 0) {
      for (int i = 0; i < n; ++i) A(i, i) = -std::pow(10.0, -1.0 + 2.0 * U(gen));
      const MatrixXd Qr = Eigen::HouseholderQR<MatrixXd>(rnd(n, n)).householderQ();
      MatrixXd Bm = rnd(n, m), Cm = rnd(p, n);
      Bm.row(0) *= std::pow(10.0, 2.0 + 3.0 * U(gen));
      Cm.col(0).setZero();
      A = Qr * A * Qr.transpose();
      B = Qr * Bm;
      C = Cm * Qr.transpose();
    } else if (family == 3) {
      const double a = std::pow(10.0, -1.0 + 2.0 * U(gen)), c = std::pow(10.0, 2.0 + 3.0 * U(gen));
      for (int i = 0; i < n; ++i) {
        A(i, i) = -a * (1.0 + 0.01 * i);
        if (i + 1 < n) A(i, i + 1) = c;
      }
      const MatrixXd S = MatrixXd::Identity(n, n) + (1.0 + 3.0 * U(gen)) * rnd(n, n);
      A = S * A * S.inverse();
      B = rnd(n, m);
      C = rnd(p, n);
    } else {
      if (family == 1) {
        const double a = std::pow(10.0, -1.0 + 2.0 * U(gen)),
                     c = std::pow(10.0, 1.0 + 2.0 * U(gen));
        for (int i = 0; i < n; ++i) {
          A(i, i) = -a * (1.0 + 0.01 * i);
          if (i + 1 < n) A(i, i + 1) = c;
        }
      } else {
        const double w0 = std::pow(10.0, -1.0 + 3.0 * U(gen));
        for (int i = 0; i < n;) {
          const double w = w0 * (1.0 + 1e-3 * U(gen)), z = std::pow(10.0, -7.0 + 3.0 * U(gen));
          if (i + 1 < n) {
            A(i, i) = A(i + 1, i + 1) = -z * w;
            A(i, i + 1) = w * std::sqrt(1.0 - z * z);
            A(i + 1, i) = -A(i, i + 1);
            i += 2;
          } else {
            A(i, i) = -w;
            ++i;
          }
        }
      }
      const MatrixXd S = MatrixXd::Identity(n, n) + (family == 1 ? 0.3 : 0.5) * rnd(n, n);
      A = S * A * S.inverse();
      B = rnd(n, m) * std::pow(10.0, -3.0 + 6.0 * U(gen));
      C = rnd(p, n) * std::pow(10.0, -3.0 + 6.0 * U(gen));
    }
    if (discrete) ccs_test::zoh_hold(A, B, T);
    const ccs::StateSpace H{A, B, C, MatrixXd::Zero(p, m)};
    CAPTURE(trial, family, discrete, n);
    const double err = h2_error(H, discrete, T);
    if (std::isnan(err)) continue;
    worst = std::max(worst, err);
    CHECK(err < 1e-11);
    ++compared;
  }
  CHECK(compared >= 80);
  WARN("h2 (hard families): " << compared << " compared, worst relative error " << worst);
}
