// sincos_anchored against libm's sin and cos along random trajectories of angles.
#include <catch2/catch.hpp>

#include <cmath>
#include <limits>
#include <random>

#include "support/near_trig.h"

TEST_CASE("sincos_anchored is within 2 eps (absolute) of libm along trajectories and re-anchors") {
  std::mt19937_64 rng(20261228);
  std::uniform_real_distribution<double> start(-10.0, 10.0), step(-1.0, 1.0), scale(-9.0, -2.0);
  const double eps = std::numeric_limits<double>::epsilon();
  double worst = 0.0;
  int anchors = 0, calls = 0;
  for (int run = 0; run < 200; ++run) {
    ccs::AngleAnchor anchor;
    double a = start(rng);
    const double h = std::pow(10.0, scale(rng));  // rad per step: 1e-9 to 1e-2
    for (int k = 0; k < 5000; ++k, ++calls) {
      a += h * step(rng);
      const double before = anchor.angle;
      const bool was_valid = anchor.valid;
      double s, c;
      ccs::sincos_anchored(a, anchor, s, c);
      if (!was_valid || anchor.angle != before) ++anchors;
      worst = std::max({worst, std::abs(s - std::sin(a)), std::abs(c - std::cos(a))});
      // The anchor is never farther than kNearAngle from an angle it served.
      REQUIRE(std::abs(a - anchor.angle) <= ccs::kNearAngle);
    }
  }
  INFO(calls << " calls, " << anchors << " anchors; worst " << worst / eps << " eps");
  CHECK(worst <= 2.0 * eps);
  CHECK(anchors < calls / 10);
  // An angle just past kNearAngle re-anchors; NaN gives NaN and leaves no valid anchor.
  ccs::AngleAnchor anchor;
  double s, c;
  ccs::sincos_anchored(0.5, anchor, s, c);
  ccs::sincos_anchored(0.5 + 1.5 * ccs::kNearAngle, anchor, s, c);
  CHECK(anchor.angle == 0.5 + 1.5 * ccs::kNearAngle);
  CHECK(s == std::sin(0.5 + 1.5 * ccs::kNearAngle));
  ccs::sincos_anchored(std::nan(""), anchor, s, c);
  CHECK(std::isnan(s));
  CHECK(!anchor.valid);
}
