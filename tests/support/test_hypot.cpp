// hypot2 against std::hypot (glibc's, correctly rounded) on random operands over the whole
// double range and on the special values.
#include <catch2/catch.hpp>

#include <cmath>
#include <cstdint>
#include <cstring>
#include <limits>
#include <random>

#include "support/hypot.h"

namespace {

// Distance in units in the last place between two finite positive doubles.
std::int64_t ulps_apart(double x, double y) {
  std::int64_t ix, iy;
  std::memcpy(&ix, &x, sizeof x);
  std::memcpy(&iy, &y, sizeof y);
  return ix > iy ? ix - iy : iy - ix;
}

}  // namespace

TEST_CASE("hypot2 is within 1 ulp of std::hypot over every exponent, subnormals included") {
  std::mt19937_64 rng(20261224);
  std::uniform_real_distribution<double> mant(1.0, 2.0), expo(-1074.0, 1023.0);
  std::bernoulli_distribution sign(0.5), near(0.5);
  std::int64_t worst = 0;
  for (int i = 0; i < 2000000; ++i) {
    const double ea = expo(rng);
    // Half of the pairs with exponents within 30 of each other, where both squares count.
    const double eb = near(rng) ? ea + 60.0 * (mant(rng) - 1.5) : expo(rng);
    double a = std::ldexp(mant(rng), static_cast<int>(ea));
    double b = std::ldexp(mant(rng), static_cast<int>(std::min(eb, 1023.0)));
    if (sign(rng)) a = -a;
    if (sign(rng)) b = -b;
    const double ref = std::hypot(a, b);
    const double got = ccs::hypot2(a, b);
    REQUIRE(std::isfinite(got) == std::isfinite(ref));
    if (std::isfinite(ref)) worst = std::max(worst, ulps_apart(got, ref));
  }
  INFO("worst distance from std::hypot: " << worst << " ulp");
  CHECK(worst <= 1);
}

TEST_CASE("hypot2 gives std::hypot's answer for zeros, infinities and NaN") {
  const double inf = std::numeric_limits<double>::infinity();
  const double nan = std::numeric_limits<double>::quiet_NaN();
  const double tiny = std::numeric_limits<double>::denorm_min();
  const double big = std::numeric_limits<double>::max();
  CHECK(ccs::hypot2(0.0, 0.0) == 0.0);
  CHECK(ccs::hypot2(-0.0, 3.0) == 3.0);
  CHECK(ccs::hypot2(3.0, 4.0) == 5.0);
  CHECK(ccs::hypot2(tiny, tiny) == std::hypot(tiny, tiny));
  CHECK(ccs::hypot2(big, big) == std::hypot(big, big));  // inf, as hypot
  CHECK(ccs::hypot2(big, 1.0) == big);
  CHECK(ccs::hypot2(inf, nan) == inf);  // hypot: an infinity wins over NaN
  CHECK(ccs::hypot2(nan, -inf) == inf);
  CHECK(std::isnan(ccs::hypot2(nan, 1.0)));
  CHECK(ccs::hypot2(-inf, 2.0) == inf);
}
