#pragma once
// Stiff loops whose modes are coupled, exactly in double: A = V D V^-1 with D = blockdiag(
// [a w; -w a], -r_1, ..., -r_k) (a slow overshooting pair, fast rates 1e5..1e7), V a
// unimodular integer matrix, and every value with a short mantissa, so that A, B and C are
// the products' exact values (checked in quad precision by exact_in_double). The modal form's
// closed-form responses are then the references of the very system a measure sees. Shared by
// the step peak's and the peak-to-peak norm's tests.
#include <quadmath.h>

#include <Eigen/Dense>
#include <cmath>
#include <random>
#include <utility>
#include <vector>

#include "plant_models/state_space.h"

namespace ccs_test {

struct CoupledStiff {
  double a = 0.0, w = 0.0;    // the slow pair, a < 0
  std::vector<double> rates;  // the fast modes' rates, 1/s
  Eigen::VectorXd Bm, Cm;     // modal input and output (fast inputs scaled by their rates)
  Eigen::MatrixXd V, Vinv;    // z = V z_modal
  ccs::StateSpace H;          // A = V D V^-1, B = V Bm, C = Cm' V^-1, D = 0
};

// x rounded to `bits` significant bits: a value whose products with small integers and sums
// with other such values stay exact in double.
inline double short_mantissa(double x, int bits) {
  int e = 0;
  std::frexp(x, &e);
  return std::ldexp(std::round(std::ldexp(x, bits - e)), e - bits);
}

// A unimodular integer matrix V = L U (L unit lower, U unit upper triangular, entries in
// {-1, 0, 1}) and its integer inverse.
inline std::pair<Eigen::MatrixXd, Eigen::MatrixXd> unimodular(int n, std::mt19937& rng) {
  std::uniform_int_distribution<int> pick(-1, 1);
  Eigen::MatrixXd L = Eigen::MatrixXd::Identity(n, n), U = Eigen::MatrixXd::Identity(n, n);
  for (int i = 0; i < n; ++i)
    for (int j = 0; j < i; ++j) L(i, j) = pick(rng), U(j, i) = pick(rng);
  const Eigen::MatrixXd V = L * U;
  const Eigen::MatrixXd Vinv = (U.inverse() * L.inverse()).array().round().matrix();
  return {V, Vinv};
}

// One such loop with `fast` fast modes (damping ratio of the pair 13/64 .. 44/64, |a + jw| ~ 1).
inline CoupledStiff coupled_stiff(int fast, std::mt19937& rng) {
  std::uniform_real_distribution<double> uni(0.0, 1.0);
  std::normal_distribution<double> nd;
  const int n = 2 + fast;
  CoupledStiff c;
  const double zeta = (13.0 + std::floor(32.0 * uni(rng))) / 64.0;
  c.a = -zeta;
  c.w = short_mantissa(std::sqrt(1.0 - zeta * zeta), 10);
  for (int i = 0; i < fast; ++i)
    c.rates.push_back(short_mantissa(std::pow(10.0, 5.0 + 2.0 * uni(rng)), 8));
  c.Bm = Eigen::VectorXd::NullaryExpr(n, [&] { return short_mantissa(nd(rng), 12); });
  c.Cm = Eigen::VectorXd::NullaryExpr(n, [&] { return short_mantissa(nd(rng), 12); });
  for (int i = 0; i < fast; ++i) c.Bm(2 + i) *= c.rates[static_cast<std::size_t>(i)];
  Eigen::MatrixXd Dm = Eigen::MatrixXd::Zero(n, n);
  Dm.block(0, 0, 2, 2) << c.a, c.w, -c.w, c.a;
  for (int i = 0; i < fast; ++i) Dm(2 + i, 2 + i) = -c.rates[static_cast<std::size_t>(i)];
  std::tie(c.V, c.Vinv) = unimodular(n, rng);
  c.H.A = c.V * Dm * c.Vinv;
  c.H.B = c.V * c.Bm;
  c.H.C = c.Cm.transpose() * c.Vinv;
  c.H.D = Eigen::MatrixXd::Zero(1, 1);
  return c;
}

// True if V Vinv = I and H's A, B and C equal their defining products in quad precision.
inline bool exact_in_double(const CoupledStiff& c) {
  using Q = __float128;
  const auto n = static_cast<int>(c.Bm.size());
  if ((c.V * c.Vinv - Eigen::MatrixXd::Identity(n, n)).cwiseAbs().maxCoeff() != 0.0) return false;
  Eigen::MatrixXd Dm = Eigen::MatrixXd::Zero(n, n);
  Dm.block(0, 0, 2, 2) << c.a, c.w, -c.w, c.a;
  for (int i = 2; i < n; ++i) Dm(i, i) = -c.rates[static_cast<std::size_t>(i - 2)];
  for (int i = 0; i < n; ++i) {
    Q b = 0, cc = 0;
    for (int k = 0; k < n; ++k) b += Q(c.V(i, k)) * Q(c.Bm(k)), cc += Q(c.Cm(k)) * Q(c.Vinv(k, i));
    if (Q(c.H.B(i)) != b || Q(c.H.C(0, i)) != cc) return false;
    for (int j = 0; j < n; ++j) {
      Q s = 0;
      for (int k = 0; k < n; ++k)
        for (int l = 0; l < n; ++l) s += Q(c.V(i, k)) * Q(Dm(k, l)) * Q(c.Vinv(l, j));
      if (Q(c.H.A(i, j)) != s) return false;
    }
  }
  return true;
}

}  // namespace ccs_test
