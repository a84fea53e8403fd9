// The design's sampled-loop column and servo sweep (synthesis/design.h) on the shipped default
// (examples/mmt_3pprs.toml, 50 kHz, K* = K1): the numbers a review computed independently
// (ZOH on u and d, the discrete loop's H-infinity norm on the unit circle: contour velocity
// 2.008e-5 against 2e-5; K_d T = 2 marginal at 25 kHz), the hold's known stability limit, and
// convergence to the continuous values as the servo rate grows.
#include <catch2/catch.hpp>

#include <cmath>
#include <limits>
#include <string>

#include "specs/spec_file.h"
#include "synthesis/design.h"

using namespace ccs;

namespace {

std::size_t spec_index(const SpecFile& s, const std::string& name) {
  for (std::size_t k = 0; k < s.specs.size(); ++k)
    if (s.specs[k].name == name) return k;
  FAIL("no spec " << name);
  return 0;
}

}  // namespace

TEST_CASE(
    "the default design's sampled loop misses contour_velocity at 50 kHz, and the verdict "
    "says so",
    "[sampled]") {
  const SpecFile spec = load_spec_file(std::string(CCS_SOURCE_DIR) + "/examples/mmt_3pprs.toml");
  const DesignResult r = run_design(spec);
  const CombinedResult& c = r.combined;
  REQUIRE(c.sampled.size() == spec.specs.size());
  const std::size_t cv = spec_index(spec, "contour_velocity");
  CHECK(c.meets[cv]);  // continuous: on the threshold
  CHECK(c.sampled[cv] > spec.specs[cv].max * (1.0 + 1e-3));
  CHECK(std::abs(c.sampled[cv] / 2.008e-5 - 1.0) < 5e-4);  // the independent value
  CHECK_FALSE(c.sampled_meets[cv]);
  CHECK_FALSE(c.sampled_meets_all);
  CHECK(r.verdict.find("sampled loop") != std::string::npos);
  CHECK(r.verdict.find("contour_velocity") != std::string::npos);
  // Every sampled value is certified and within a few percent of the continuous one here
  // (the loop's bandwidth is far below the servo rate but K_d T = 1).
  for (std::size_t k = 0; k < spec.specs.size(); ++k) {
    INFO(spec.specs[k].name);
    CHECK(std::isfinite(c.sampled[k]));
    CHECK(c.sampled_lower[k] <= c.sampled[k]);
    CHECK(std::abs(c.sampled[k] / c.exact[k] - 1.0) < 0.05);
  }
}

TEST_CASE(
    "the servo sweep finds the hold's stability limit K_d T = 2 of the default design and "
    "converges to the continuous values as the rate grows",
    "[sampled]") {
  const SpecFile spec = load_spec_file(std::string(CCS_SOURCE_DIR) + "/examples/mmt_3pprs.toml");
  const DesignResult r = run_design(spec);
  const CombinedResult& c = r.combined;
  REQUIRE(c.servo_sweep.size() == std::size(kServoSweepFactors));
  // K* = K1 is a PD law with K_d = 5e4 1/s on each contour axis; under a zero-order hold the
  // PD double integrator needs K_d T < 2 (for K_p T^2 << K_d T), i.e. a rate above 25 kHz.
  CHECK(c.min_stable_rate_hz >= 25'000.0 * 0.999);
  CHECK(c.min_stable_rate_hz <= 25'000.0 * 1.01);
  for (const auto& pt : c.servo_sweep) {
    INFO(pt.rate_hz);
    CHECK(pt.stable == (pt.rate_hz > c.min_stable_rate_hz));
    if (pt.rate_hz < 24'000.0) CHECK(pt.spectral_radius > 1.0);
  }
  // Higher rate, closer to the continuous value (the hold's delay T/2 shrinks).
  const std::size_t cv = spec_index(spec, "contour_velocity");
  const auto& at50 = c.servo_sweep[3];
  const auto& at100 = c.servo_sweep[4];
  REQUIRE(at50.rate_hz == spec.servo_rate_hz);
  CHECK(at50.sampled[cv] == c.sampled[cv]);
  CHECK(std::abs(at100.sampled[cv] - c.exact[cv]) < std::abs(at50.sampled[cv] - c.exact[cv]));
}
