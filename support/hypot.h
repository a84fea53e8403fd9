#pragma once
// sqrt(a^2 + b^2) for the servo tick's 2-vectors (the contour error's normal-plane components,
// Eq. 37, and the circular approximation's in-plane lengths). glibc's std::hypot is accurate to
// within an ulp (not correctly rounded: 18,084 of 2e7 results 1 ulp off against __float128, in a
// review) and guards against overflow and underflow at every call; it took about 4 % of a
// campaign draw's time at five calls a tick (perf). Here the plain formula is used where its
// squares can neither overflow nor lose the result to underflow, and std::hypot elsewhere.

#include <cmath>

namespace ccs {

/// sqrt(a^2 + b^2) (the unit of a and b). Within 1 ulp of std::hypot(a, b)
/// (tests/support/test_hypot.cpp, on random operands of every exponent, subnormals included);
/// the same as std::hypot for zeros, infinities and NaN. No heap allocation.
[[nodiscard]] inline double hypot2(double a, double b) noexcept {
  const double s = a * a + b * b;
  // With 1e-290 < s < 1e290 neither square overflows and the larger is a normal number >= s / 2,
  // so the smaller one's underflow costs at most 1e-18 of it: the plain formula's ~1 ulp.
  // Outside (and for NaN, where both comparisons fail) hypot decides.
  if (s > 1e-290 && s < 1e290) return std::sqrt(s);
  return std::hypot(a, b);
}

}  // namespace ccs
