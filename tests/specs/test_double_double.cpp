// The certificate's double-double product (specs/detail/double_double.h): both kernels give the
// bits of the textbook loop (for each element, k ascending), and hi + lo is the exact sum of
// products within the Dot2 bound, checked in quadruple precision, on random badly scaled
// matrices of the certificate's shapes.
#include <catch2/catch.hpp>

#include <quadmath.h>

#include <Eigen/Core>
#include <cmath>
#include <cstring>
#include <limits>
#include <random>

#include "specs/detail/double_double.h"

using Eigen::Index;
using Eigen::MatrixXd;

namespace {

void two_sum(double a, double b, double& s, double& e) {
  s = a + b;
  const double bb = s - a;
  e = (a - (s - bb)) + (b - bb);
}

// The loop as the certificate first had it: element by element, k innermost.
void textbook(MatrixXd& hi, MatrixXd& lo, const MatrixXd& A, const MatrixXd& B, double sign) {
  for (Index j = 0; j < B.cols(); ++j)
    for (Index i = 0; i < A.rows(); ++i) {
      double sum = hi(i, j), c = lo(i, j);
      for (Index k = 0; k < A.cols(); ++k) {
        const double a = sign * A(i, k);
        const double p = a * B(k, j);
        const double ep = std::fma(a, B(k, j), -p);
        double e;
        two_sum(sum, p, sum, e);
        c += e + ep;
      }
      two_sum(sum, c, hi(i, j), lo(i, j));
    }
}

bool same_bits(const MatrixXd& x, const MatrixXd& y) {
  if (x.rows() != y.rows() || x.cols() != y.cols()) return false;
  // memcmp must not see the null pointer of an empty matrix, even with length 0.
  return x.size() == 0 ||
         std::memcmp(x.data(), y.data(), sizeof(double) * static_cast<std::size_t>(x.size())) == 0;
}

// Entries with random signs and magnitudes over `decades` decades (row and column scalings
// too, as in an unbalanced realization), and some exact zeros.
MatrixXd random_matrix(Index r, Index c, double decades, std::mt19937_64& rng) {
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  std::uniform_int_distribution<int> zero(0, 9);
  MatrixXd M(r, c);
  for (Index j = 0; j < c; ++j)
    for (Index i = 0; i < r; ++i)
      M(i, j) = zero(rng) == 0 ? 0.0 : u(rng) * std::pow(10.0, decades * u(rng));
  return M;
}

}  // namespace

TEST_CASE("the double-double product's kernels give the textbook loop's bits",
          "[hinf][double_double]") {
  std::mt19937_64 rng(20261223);
  // Sizes from 0 (empty operands: the certificate has systems without inputs or states).
  std::uniform_int_distribution<int> dim(0, 14);
  const bool fma = ccs::specs_detail::dd_gemm_fma_available();
  INFO("FMA kernel available: " << fma);
  for (int trial = 0; trial < 3000; ++trial) {
    const Index r = dim(rng), k = dim(rng), c = dim(rng);
    const double decades = trial % 3 == 0 ? 0.5 : trial % 3 == 1 ? 4.0 : 8.0;
    const MatrixXd A = random_matrix(r, k, decades, rng), B = random_matrix(k, c, decades, rng);
    // A prior content of C as the certificate has it: a double-double with lo ~ eps hi.
    const MatrixXd hi0 = random_matrix(r, c, decades, rng);
    const MatrixXd lo0 = 1e-17 * random_matrix(r, c, 0.5, rng).cwiseProduct(hi0);
    const double sign = trial % 2 == 0 ? 1.0 : -1.0;
    MatrixXd ref_hi = hi0, ref_lo = lo0;
    textbook(ref_hi, ref_lo, A, B, sign);
    MatrixXd p_hi = hi0, p_lo = lo0;
    ccs::specs_detail::dd_gemm_portable(p_hi, p_lo, A, B, sign);
    INFO("trial " << trial << ": " << r << " x " << k << " times " << k << " x " << c);
    REQUIRE(same_bits(p_hi, ref_hi));
    REQUIRE(same_bits(p_lo, ref_lo));
    if (fma) {
      MatrixXd f_hi = hi0, f_lo = lo0;
      ccs::specs_detail::dd_gemm_fma(f_hi, f_lo, A, B, sign);
      REQUIRE(same_bits(f_hi, ref_hi));
      REQUIRE(same_bits(f_lo, ref_lo));
    }
    MatrixXd d_hi = hi0, d_lo = lo0;
    ccs::specs_detail::dd_gemm(d_hi, d_lo, A, B, sign);
    REQUIRE(same_bits(d_hi, ref_hi));
    REQUIRE(same_bits(d_lo, ref_lo));
  }
}

TEST_CASE("the double-double product is the exact sum of products within the Dot2 bound",
          "[hinf][double_double]") {
  std::mt19937_64 rng(7);
  std::uniform_int_distribution<int> dim(1, 14);
  const double eps = std::numeric_limits<double>::epsilon();
  // 2^-112, quadruple precision's epsilon (FLT128_EPSILON needs GNU literals in C++).
  const __float128 q_eps = static_cast<__float128>(1.0) / (static_cast<__float128>(1ULL << 56) *
                                                           static_cast<__float128>(1ULL << 56));
  double worst = 0.0;  // error / bound
  for (int trial = 0; trial < 1000; ++trial) {
    const Index r = dim(rng), k = dim(rng), c = dim(rng);
    const double decades = trial % 2 == 0 ? 1.0 : 6.0;
    const MatrixXd A = random_matrix(r, k, decades, rng), B = random_matrix(k, c, decades, rng);
    MatrixXd hi = MatrixXd::Zero(r, c), lo = MatrixXd::Zero(r, c);
    ccs::specs_detail::dd_gemm(hi, lo, A, B, 1.0);
    for (Index j = 0; j < c; ++j)
      for (Index i = 0; i < r; ++i) {
        __float128 exact = 0, abs_sum = 0;
        for (Index q = 0; q < k; ++q) {
          const __float128 p = static_cast<__float128>(A(i, q)) * B(q, j);  // exact: 106 bits
          exact += p;
          abs_sum += p < 0 ? -p : p;
        }
        const __float128 got = static_cast<__float128>(hi(i, j)) + lo(i, j);
        const __float128 err = got > exact ? got - exact : exact - got;
        // Dot2's bound with K = k terms, plus the renormalization's eps^2 |result| and the
        // quadruple reference's own rounding (k + 1 roundings of 2^-113 relative).
        const double K = static_cast<double>(k);
        const __float128 bound = (K * eps) * (K * eps) * abs_sum +
                                 2 * eps * eps * (exact < 0 ? -exact : exact) +
                                 (K + 1) * q_eps * abs_sum;
        if (bound > 0) {
          const double ratio = static_cast<double>(err / bound);
          worst = std::max(worst, ratio);
        } else {
          REQUIRE(static_cast<double>(err) == 0.0);
        }
      }
  }
  INFO("worst error / bound: " << worst);
  CHECK(worst <= 1.0);
}
