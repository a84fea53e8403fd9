// The design's sampled-loop column and servo sweep (synthesis/design.h) on the shipped default
// (examples/mmt_3pprs.toml, 50 kHz, K* = K1): the numbers a review computed independently
// (ZOH on u and d, the discrete loop's H-infinity norm on the unit circle: contour velocity
// 2.008e-5 against 2e-5; K_d T = 2 marginal at 25 kHz), the hold's known stability limit, and
// convergence to the continuous values as the servo rate grows; and a legal plant whose ZOH model
// overflows at the boundary search's low rates.
#include <fmt/format.h>
#include <catch2/catch.hpp>

#include <cmath>
#include <limits>
#include <string>

#include "plant_models/errors.h"
#include "plant_models/generalized_plant.h"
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

TEST_CASE(
    "an open-loop unstable plant whose zero-order-hold model overflows at the stability "
    "boundary's lowest rates gives a design, not a numerical failure",
    "[sampled]") {
  // x' = a x + u + d with a = 400 rad/s (0.8 rad per period at 500 Hz, where both samples'
  // sampled loops are stable). The boundary search evaluates K*'s continuous counterpart down
  // to 1e-3 x the servo rate: at 0.5 Hz e^{a T} = e^800 has no double, so that loop cannot be
  // formed and counts as not stable (a review's reproducer: it ended the run with exit 3).
  for (const char* domain : {"sampled", "continuous"}) {
    const double a = std::string(domain) == "sampled" ? 400.0 : 4000.0;
    const double rate = std::string(domain) == "sampled" ? 500.0 : 5000.0;
    const std::string text = fmt::format(R"([design]
name = "unstable_pole"
servo_rate_hz = {}
domain = "{}"

[plant]
kind = "state_space"
A = [[{}]]
B_w = [[1.0]]
B_u = [[1.0]]
C_z = [[1.0], [0.0]]
D_zu = [[0.0], [1.0]]
C_y = [[1.0]]
w = ["d"]
u = ["u"]
z = ["x", "u"]
y = ["x"]

[[controllers]]
name = "lqr_a"
lqr = {{ q = [1.0], r = [1] }}

[[controllers]]
name = "lqr_b"
lqr = {{ q = [1e6], r = [1] }}

[[specs]]
name = "x_hinf"
measure = "hinf"
inputs = ["d"]
outputs = ["x"]
max = 1.0

[[specs]]
name = "u_step"
measure = "step_peak"
inputs = ["d"]
outputs = ["u"]
max = 1e5
)",
                                         rate, domain, a);
    CAPTURE(domain);
    const SpecFile spec = parse_spec(text, "unstable_pole.toml");
    DesignResult r;
    REQUIRE_NOTHROW(r = run_design(spec));
    const CombinedResult& c = r.combined;
    // The boundary lies between the overflowing low rates and the stable ones above it.
    REQUIRE(std::isfinite(c.min_stable_rate_hz));
    CHECK(c.min_stable_rate_hz > 1e-3 * rate);
    CHECK(c.min_stable_rate_hz < 4.0 * rate);
    // Stable at the boundary, and a rate 0.2 % below it is not (or cannot be formed).
    const auto sampled_stable = [&](double f) {
      try {
        return sampled_closed_loop(r.plant, discretize_zoh(c.K_star, 1.0 / f), 1.0 / f).stable;
      } catch (const NumericalError&) {
        return false;
      }
    };
    CHECK(sampled_stable(c.min_stable_rate_hz));
    CHECK_FALSE(sampled_stable(c.min_stable_rate_hz / 1.002));
    CHECK_FALSE(sampled_stable(1e-3 * rate));
    for (const ServoSweepPoint& pt : c.servo_sweep)
      if (!pt.stable) CHECK(std::isnan(pt.sampled[0]));
  }
}

TEST_CASE(
    "a sampled value that cannot be certified is named as such in the verdict, and the hold's "
    "delay is not offered as its cause",
    "[sampled]") {
  // A review's loop: 15.3 rad/s at damping 8.5e-3 and 0.887 rad/s at 3.1e-4 under the zero
  // controller. At 5 kHz its pulse response needs ~5e8 periods to decay, past the sampled
  // peak-to-peak march's 5e6: that value is not certified (NaN, not met). The verdict said
  // "does not meet e_peak_to_peak (nan > 1e+04)" with the advice to raise the servo rate.
  const std::string text = R"([design]
name = "l1_uncertified"
servo_rate_hz = 5000.0
domain = "continuous"

[plant]
kind = "state_space"
A = [[-19.755034667436295, -60.310501155517976, 139.81800407058216, 65.784935548463224],
     [15.627575999450713, 39.827681189093333, -90.532210893190552, -40.257294669374886],
     [6.0619169828526918, 15.430679430241359, -33.019327150759004, -14.414658626930349],
     [-8.0577441556161844, -15.709409928768499, 31.880375493927122, 12.684530083072231]]
B_w = [[0.23879825148033734], [0.60680527422613861], [0.63663079725532767], [-0.55361611875680428]]
B_u = [[0.23879825148033734], [0.60680527422613861], [0.63663079725532767], [-0.55361611875680428]]
C_z = [[-1.6525829539806851, -5.2074545117108695, 14.606026888368563, 6.7629926820897159]]
C_y = [[1, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1]]
w = ["d"]
u = ["u"]
z = ["e"]
y = ["x1", "x2", "x3", "x4"]

[[controllers]]
name = "open_loop"
gain = [[0.0, 0.0, 0.0, 0.0]]

[[specs]]
name = "e_peak_to_peak"
measure = "peak_to_peak"
inputs = ["d"]
outputs = ["e"]
max = 1e4
)";
  const SpecFile spec = parse_spec(text, "l1_uncertified.toml");
  const DesignResult r = run_design(spec);
  const CombinedResult& c = r.combined;
  REQUIRE(c.meets[0]);  // continuous: certified (2352 against 1e4)
  REQUIRE(std::isnan(c.sampled[0]));
  CHECK_FALSE(c.sampled_meets[0]);
  CHECK(r.verdict.find("e_peak_to_peak (not certified)") != std::string::npos);
  CHECK(r.verdict.find("nan") == std::string::npos);
  for (const std::string& note : r.notes) CHECK(note.find("The hold delays") == std::string::npos);
}
