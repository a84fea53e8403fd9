#pragma once
// sin and cos of an angle near one whose sin and cos libm computed: by the angle sum, with
// cos d - 1 and sin d from their Taylor series. Along a trajectory the servo tick's angles move
// by about 1e-5 rad a tick, and a libm sincos was the largest single cost of a campaign draw
// (perf); an anchor kept along the trajectory replaces nearly all of them. Each value is one
// angle-sum step from libm's, so the errors do not add up from one tick to the next.

#include <cmath>

namespace ccs {

/// Within this of the anchor's angle (rad) the angle sum is used: at |d| <= 1e-3 the first
/// series terms left out (d^6 / 720, d^7 / 5040) are at most 1.4e-21 relative, so the result is
/// within about an ulp of 1 of libm's in absolute terms (not relative where the sine or cosine
/// is near 0: from an anchor at 5e-4 rad, sin(1e-9) is eps off, 1.6e-11 relative).
inline constexpr double kNearAngle = 1e-3;

/// (cos(a + d), sin(a + d)) from (c, s) = (cos a, sin a), |d| <= kNearAngle.
inline void rotate_near(double c, double s, double d, double& c_out, double& s_out) noexcept {
  const double d2 = d * d;
  const double cm1 = d2 * (-0.5 + d2 * (1.0 / 24.0));                    // cos d - 1
  const double sd = d * (1.0 + d2 * (-1.0 / 6.0 + d2 * (1.0 / 120.0)));  // sin d
  c_out = c + (c * cm1 - s * sd);
  s_out = s + (s * cm1 + c * sd);
}

/// An angle whose cos and sin libm computed.
struct AngleAnchor {
  double angle = 0.0, c = 1.0, s = 0.0;
  bool valid = false;
};

/// sin and cos of a: from the anchor where it is valid and a is within kNearAngle of it (true),
/// else by libm (false). The anchor is not changed.
inline bool sincos_near(double a, const AngleAnchor& anchor, double& s, double& c) noexcept {
  const double d = a - anchor.angle;
  if (anchor.valid && std::abs(d) <= kNearAngle) {
    rotate_near(anchor.c, anchor.s, d, c, s);
    return true;
  }
  s = std::sin(a);
  c = std::cos(a);
  return false;
}

/// sincos_near(), and where libm computed, a becomes the anchor (tests/support/test_near_trig.cpp).
inline void sincos_anchored(double a, AngleAnchor& anchor, double& s, double& c) noexcept {
  if (!sincos_near(a, anchor, s, c)) anchor = {a, c, s, std::isfinite(a)};
}

}  // namespace ccs
