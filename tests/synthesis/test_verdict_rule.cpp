// The verdict rule (synthesis/design.h spec_met): a spec is met when its certified upper bound
// is within kSpecTolerance of the threshold, unless its attained value (a witness) lies more
// than kWitnessTolerance above it. A review set two thresholds 6e-10 below the values K*
// attains and got "K* meets every spec ... by exact evaluation" with exit 0.
#include <fmt/format.h>
#include <catch2/catch.hpp>

#include <cmath>
#include <limits>
#include <string>

#include "specs/spec_file.h"
#include "synthesis/design.h"

using namespace ccs;

namespace {

// The two-mass servo with one LQR sample, in the sampled domain: K* is the sample.
std::string two_mass(double hinf_max, double step_max) {
  return fmt::format(R"([design]
name = "two_mass_witness"
servo_rate_hz = 5000.0
domain = "sampled"

[plant]
kind = "state_space"
A = [[0, 0, 1, 0], [0, 0, 0, 1], [-1e4, 1e4, -5, 5], [2e4, -2e4, 10, -10]]
B_w = [[0], [0], [0], [2]]
B_u = [[0], [0], [1], [0]]
C_z = [[0, 1, 0, 0], [0, 0, 0, 0]]
D_zu = [[0], [1]]
C_y = [[1, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1]]
w = ["f_load"]
u = ["f_motor"]
z = ["x_load", "f_motor"]
y = ["x1", "x2", "v1", "v2"]

[[controllers]]
name = "gentle"
lqr = {{ q = [1e4, 1e6, 1, 1], r = [1] }}

[[specs]]
name = "load_compliance"
measure = "hinf"
inputs = ["f_load"]
outputs = ["x_load"]
max = {:.17g}

[[specs]]
name = "motor_force_step"
measure = "step_peak"
inputs = ["f_load"]
outputs = ["f_motor"]
max = {:.17g}
)",
                     hinf_max, step_max);
}

}  // namespace

TEST_CASE("spec_met: the upper bound within the tolerance, and no witness above it", "[verdict]") {
  constexpr double nan = std::numeric_limits<double>::quiet_NaN();
  CHECK(spec_met(1.0, 1.0, 1.0));
  CHECK(spec_met(1.0 + 0.9e-9, 1.0, 1.0));        // within the measures' accuracy
  CHECK_FALSE(spec_met(1.0 + 1.1e-9, 1.0, 1.0));  // the upper bound above it
  CHECK(spec_met(1.0 + 0.5e-9, 1.0 + 0.5e-10, 1.0));
  CHECK_FALSE(spec_met(1.0 + 0.9e-9, 1.0 + 6e-10, 1.0));  // attained above: a witness
  CHECK_FALSE(spec_met(nan, 0.5, 1.0));                   // not certified: not met
  CHECK(spec_met(0.5, nan, 1.0));                         // no witness evaluated
}

TEST_CASE(
    "K* whose attained values lie 6e-10 above the thresholds does not meet them, and at its "
    "upper bounds it does",
    "[verdict]") {
  const DesignResult loose = run_design(parse_spec(two_mass(1.0, 1e3), "loose.toml"));
  const CombinedResult& c = loose.combined;
  REQUIRE(loose.meets_all);
  REQUIRE(c.sampled_lower.size() == 2);
  const double h_lo = c.sampled_lower[0], s_lo = c.sampled_lower[1];
  REQUIRE(std::isfinite(h_lo));
  REQUIRE(std::isfinite(s_lo));

  // Thresholds 6e-10 below the attained values: the upper bounds (within ~1e-10 of them) pass
  // the 1e-9 tolerance, the witnesses do not.
  const DesignResult tight =
      run_design(parse_spec(two_mass(h_lo * (1.0 - 6e-10), s_lo * (1.0 - 6e-10)), "tight.toml"));
  const CombinedResult& t = tight.combined;
  CHECK(t.sampled[0] <= h_lo * (1.0 - 6e-10) * (1.0 + kSpecTolerance));
  CHECK(t.sampled[1] <= s_lo * (1.0 - 6e-10) * (1.0 + kSpecTolerance));
  CHECK_FALSE(t.sampled_meets[0]);
  CHECK_FALSE(t.sampled_meets[1]);
  CHECK_FALSE(tight.meets_all);
  CHECK(tight.verdict.find("fails load_compliance") != std::string::npos);
  CHECK(tight.verdict.find("motor_force_step") != std::string::npos);

  // Thresholds at the certified upper bounds: met.
  const DesignResult edge =
      run_design(parse_spec(two_mass(c.sampled[0], c.sampled[1]), "edge.toml"));
  CHECK(edge.combined.sampled_meets[0]);
  CHECK(edge.combined.sampled_meets[1]);
  CHECK(edge.meets_all);
}

TEST_CASE(
    "a sample's other-domain column follows the same rule: a threshold 6e-10 below its attained "
    "value is not met there",
    "[verdict]") {
  // Sampled domain: the sample's continuous column is the other domain. Its flags marked the
  // report's rows by the upper bound alone, which a threshold 6e-10 below the attained value
  // passes (the upper bound is within ~1e-10 of it).
  const SpecFile loose_spec = parse_spec(two_mass(1.0, 1e3), "loose.toml");
  const DesignResult loose = run_design(loose_spec);
  REQUIRE(loose.samples.size() == 1);
  const SampleResult& s = loose.samples[0];
  REQUIRE(s.meets_other.size() == 2);
  CHECK(s.meets_other[0]);
  const SpecValue v = evaluate_spec(loose_spec.specs[0], s.loop.H);  // independently
  REQUIRE(std::isfinite(v.lower));
  CHECK(s.continuous[0] == v.value);

  const double max = v.lower * (1.0 - 6e-10);
  REQUIRE(v.value <= max * (1.0 + kSpecTolerance));  // the upper bound alone would pass it
  const DesignResult tight = run_design(parse_spec(two_mass(max, 1e3), "tight.toml"));
  CHECK_FALSE(tight.samples[0].meets_other[0]);
  const DesignResult edge = run_design(parse_spec(two_mass(v.value, 1e3), "edge.toml"));
  CHECK(edge.samples[0].meets_other[0]);
}
