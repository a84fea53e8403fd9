// specs_detail::product_columns, the sampled step peak's per-period product (fixed sizes up to 8
// columns), against the textbook loop it replaced, bit for bit: each row summed in column order.
#include <catch2/catch.hpp>

#include <Eigen/Dense>
#include <cstring>
#include <random>
#include <vector>

#include "specs/detail/step_peak_sampled_march.h"

TEST_CASE(
    "product_columns sums each row in column order, bit for bit the textbook loop, for 1 .. 12 "
    "columns") {
  std::mt19937 rng(26);
  std::normal_distribution<double> nd;
  std::uniform_int_distribution<int> ex(-40, 40);
  int compared = 0;
  for (Eigen::Index n = 1; n <= 12; ++n)
    for (Eigen::Index rows : {1, 2, 3, 7, 24, 40}) {
      // Entries over 80 binades, so that a different order of the sums rounds differently.
      Eigen::MatrixXd M(rows, n);
      for (Eigen::Index i = 0; i < M.size(); ++i) M(i) = std::ldexp(nd(rng), ex(rng));
      Eigen::VectorXd e(n);
      for (Eigen::Index i = 0; i < n; ++i) e(i) = std::ldexp(nd(rng), ex(rng));
      std::vector<double> out(static_cast<std::size_t>(rows)), ref(out.size());
      ccs::specs_detail::product_columns(M.data(), rows, n, e.data(), out.data());
      for (Eigen::Index r = 0; r < rows; ++r) {
        double sum = M(r, 0) * e(0);
        for (Eigen::Index j = 1; j < n; ++j) sum += M(r, j) * e(j);
        ref[static_cast<std::size_t>(r)] = sum;
      }
      INFO(rows << " x " << n);
      CHECK(std::memcmp(out.data(), ref.data(), out.size() * sizeof(double)) == 0);
      ++compared;
    }
  CHECK(compared == 72);
}
