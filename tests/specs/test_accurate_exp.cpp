// specs_detail::accurate_exp (specs/detail/accurate_exp.h), the step peak's matrix exponential,
// against scaling and squaring in quadruple precision (__float128: a Taylor series of M / 2^s,
// ||M / 2^s||_1 <= 1/64, to 40 terms, then s squarings; ~1e-25 relative at s = 30) on stiff
// matrices whose fast and slow modes are coupled by a general similarity, where a relative
// error stays relative to the whole matrix and not to each block.
#include <quadmath.h>

#include <catch2/catch.hpp>

#include <Eigen/Dense>
#include <cmath>
#include <random>
#include <unsupported/Eigen/MatrixFunctions>

#include "plant_models/errors.h"
#include "specs/detail/accurate_exp.h"

using Eigen::MatrixXd;

namespace {

using Q = __float128;
using MatrixQ = Eigen::Matrix<Q, Eigen::Dynamic, Eigen::Dynamic>;

// e^{M t} with M t formed in quad (t = 1: e^M).
MatrixQ quad_exp(const MatrixXd& M, double t = 1.0) {
  const Eigen::Index n = M.rows();
  const double l1 = M.cwiseAbs().colwise().sum().maxCoeff() * std::abs(t);
  const int s = std::max(0, static_cast<int>(std::ceil(std::log2(l1 * 64.0))));
  MatrixQ X(n, n);
  for (Eigen::Index i = 0; i < n; ++i)
    for (Eigen::Index j = 0; j < n; ++j) X(i, j) = ldexpq(Q(M(i, j)) * Q(t), -s);
  MatrixQ sum = MatrixQ::Identity(n, n), term = MatrixQ::Identity(n, n);
  const auto product = [n](const MatrixQ& a, const MatrixQ& b) {
    MatrixQ c = MatrixQ::Zero(n, n);
    for (Eigen::Index i = 0; i < n; ++i)
      for (Eigen::Index j = 0; j < n; ++j)
        for (Eigen::Index l = 0; l < n; ++l) c(i, j) += a(i, l) * b(l, j);
    return c;
  };
  for (int k = 1; k <= 40; ++k) {
    term = product(term, X) / Q(k);
    sum += term;
  }
  for (int i = 0; i < s; ++i) sum = product(sum, sum);
  return sum;
}

// V D V^-1: D a slow decaying pair and faster real modes (rates up to 1e7), V a random
// well-conditioned similarity.
MatrixXd coupled_stiff_matrix(int n, std::mt19937& rng, std::uniform_real_distribution<double>& uni,
                              std::normal_distribution<double>& nd) {
  MatrixXd D = MatrixXd::Zero(n, n);
  const double zeta = 0.1 + 0.8 * uni(rng), w = 0.5 + uni(rng);
  D.block(0, 0, 2, 2) << -zeta * w, w, -w, -zeta * w;
  for (int i = 2; i < n; ++i) D(i, i) = -std::pow(10.0, 7.0 * uni(rng));
  MatrixXd V(n, n);
  for (int i = 0; i < n; ++i)
    for (int j = 0; j < n; ++j) V(i, j) = nd(rng) + (i == j ? 3.0 : 0.0);
  return V * D * V.inverse();
}

}  // namespace

TEST_CASE(
    "accurate_exp is within 1e-27 ||M||_1 of a quad-precision exponential on 60 coupled stiff "
    "matrices (norms up to 3e10), where Eigen's double scaling and squaring is off by ~eps ||M||") {
  std::mt19937 rng(25);
  std::uniform_real_distribution<double> uni(0.0, 1.0);
  std::normal_distribution<double> nd;
  double worst = 0.0, worst_eigen = 0.0;
  for (int trial = 0; trial < 60; ++trial) {
    const int n = 2 + trial % 5;
    // M = t V D V^-1, t from 1e-2 .. 10 (so ||M|| spans 1 .. 1e8).
    const MatrixXd VDVi = coupled_stiff_matrix(n, rng, uni, nd);
    const MatrixXd M = std::pow(10.0, -2.0 + 3.0 * uni(rng)) * VDVi;
    const ccs::specs_detail::DD E = ccs::specs_detail::accurate_exp(M);
    const MatrixQ R = quad_exp(M);
    Q err = 0, err_eigen = 0, scale = 0;
    const MatrixXd Ee = M.exp();
    for (int i = 0; i < n; ++i)
      for (int j = 0; j < n; ++j) {
        scale = std::max(scale, fabsq(R(i, j)));
        err = std::max(err, fabsq(Q(E.hi(i, j)) + Q(E.lo(i, j)) - R(i, j)));
        err_eigen = std::max(err_eigen, fabsq(Q(Ee(i, j)) - R(i, j)));
      }
    const double rel = static_cast<double>(err / scale),
                 rel_eigen = static_cast<double>(err_eigen / scale);
    INFO("trial " << trial << ", n = " << n
                  << ", ||M||_1 = " << M.cwiseAbs().colwise().sum().maxCoeff() << ": accurate_exp "
                  << rel << ", Eigen " << rel_eigen << " of max |e^M|");
    const double l1 = M.cwiseAbs().colwise().sum().maxCoeff();
    // With squarings the double-double rounding (~(n eps)^2) is doubled by each of the
    // ~log2(8 ||M||_1) squarings: measured up to 4.3e-31 ||M||_1 of max |e^M|, and 7.7e-29
    // ||M||_1 where every mode has decayed (max |e^M| far below the squarings' intermediates).
    // Without squarings the result is Eigen's, to an ulp or so (the check of hi below).
    if (l1 > 0.125) CHECK(rel <= 1e-27 * l1);
    // hi alone is the value the march uses: within an ulp or so of the largest entry.
    for (int i = 0; i < n; ++i)
      for (int j = 0; j < n; ++j)
        CHECK(static_cast<double>(fabsq(Q(E.hi(i, j)) - R(i, j)) / scale) <= 2.3e-16);
    worst = std::max(worst, rel);
    worst_eigen = std::max(worst_eigen, rel_eigen);
  }
  INFO("worst: accurate_exp " << worst << ", Eigen " << worst_eigen);
  CHECK(worst_eigen > 1e-12);  // the cases are hard: a double exponential fails them
}

TEST_CASE(
    "accurate_exp(A, t) is within 1e-27 ||A t||_1 of the quad-precision e^{At} on 60 coupled "
    "stiff matrices and arbitrary t, where e^{fl(A t)} is off by ~eps ||A t|| in the slow modes") {
  std::mt19937 rng(27);
  std::uniform_real_distribution<double> uni(0.0, 1.0);
  std::normal_distribution<double> nd;
  double worst = 0.0, worst_rounded = 0.0;
  for (int trial = 0; trial < 60; ++trial) {
    const int n = 2 + trial % 5;
    const MatrixXd A = coupled_stiff_matrix(n, rng, uni, nd);
    const double t = std::pow(10.0, -2.0 + 3.0 * uni(rng));  // not a power of two
    const ccs::specs_detail::DD E = ccs::specs_detail::accurate_exp(A, t);
    const ccs::specs_detail::DD Er = ccs::specs_detail::accurate_exp(MatrixXd(A * t));
    const MatrixQ R = quad_exp(A, t);
    Q err = 0, err_rounded = 0, scale = 0;
    for (int i = 0; i < n; ++i)
      for (int j = 0; j < n; ++j) {
        scale = std::max(scale, fabsq(R(i, j)));
        err = std::max(err, fabsq(Q(E.hi(i, j)) + Q(E.lo(i, j)) - R(i, j)));
        err_rounded = std::max(err_rounded, fabsq(Q(Er.hi(i, j)) + Q(Er.lo(i, j)) - R(i, j)));
      }
    const double l1 = A.cwiseAbs().colwise().sum().maxCoeff() * t;
    const double rel = static_cast<double>(err / scale);
    INFO("trial " << trial << ", n = " << n << ", ||A t||_1 = " << l1 << ": accurate_exp(A, t) "
                  << rel << ", of the rounded A t " << static_cast<double>(err_rounded / scale));
    if (l1 > 0.125) CHECK(rel <= 1e-27 * l1);
    worst = std::max(worst, rel);
    worst_rounded = std::max(worst_rounded, static_cast<double>(err_rounded / scale));
  }
  INFO("worst: accurate_exp(A, t) " << worst << ", accurate_exp(fl(A t)) " << worst_rounded);
  CHECK(worst_rounded > 1e-12);  // the rounding of A t is what this overload removes
}

TEST_CASE("accurate_exp refuses a matrix with NaN, inf or a norm above 1e300") {
  MatrixXd M = MatrixXd::Identity(2, 2);
  M(0, 1) = std::nan("");
  CHECK_THROWS_AS(ccs::specs_detail::accurate_exp(M), ccs::NumericalError);
  M(0, 1) = INFINITY;
  CHECK_THROWS_AS(ccs::specs_detail::accurate_exp(M), ccs::NumericalError);
  M(0, 1) = 1e301;
  CHECK_THROWS_AS(ccs::specs_detail::accurate_exp(M), ccs::NumericalError);
  // The (A, t) form: the same refusals, of t too.
  CHECK_THROWS_AS(ccs::specs_detail::accurate_exp(M, 1.0), ccs::NumericalError);
  M(0, 1) = 1e150;
  CHECK_THROWS_AS(ccs::specs_detail::accurate_exp(M, 1e151), ccs::NumericalError);
  M(0, 1) = -1.0;  // e^[[1, -1], [0, 1]] = e [[1, -1], [0, 1]]
  CHECK_THROWS_AS(ccs::specs_detail::accurate_exp(M, std::nan("")), ccs::NumericalError);
  CHECK_THROWS_AS(ccs::specs_detail::accurate_exp(M, INFINITY), ccs::NumericalError);
  const ccs::specs_detail::DD E = ccs::specs_detail::accurate_exp(M);
  CHECK(E.hi(0, 0) == Approx(std::exp(1.0)).epsilon(1e-15));
  CHECK(E.hi(0, 1) == Approx(-std::exp(1.0)).epsilon(1e-15));
  CHECK(E.hi(1, 0) == 0.0);
  const ccs::specs_detail::DD Et =
      ccs::specs_detail::accurate_exp(M, 3.0);  // e^3 [[1, -3], [0, 1]]
  CHECK(Et.hi(0, 0) == Approx(std::exp(3.0)).epsilon(1e-15));
  CHECK(Et.hi(0, 1) == Approx(-3.0 * std::exp(3.0)).epsilon(1e-15));
  CHECK(Et.hi(1, 0) == 0.0);
}
