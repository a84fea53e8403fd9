// The sampled step peak (specs/measures_sampled.h) on three loops of the random-spec stress run
// whose upper end was far above the attained value, a false "fails": a 73 Hz static-gain loop
// (6 states, spectral radius 0.99995; upper 2.86e13 against 1.2124e5) and a 954 Hz LQG loop
// (8 states, 0.99992, ||B_u|| = 3.4e6; upper 4.679 against 0.01574, a spec <= 1 called failed),
// and a 111 Hz LQG loop whose plant is far from normal (upper 2.8 times the peak).
// All from the spec files in data/, the sample designed as the pipeline designs it, and
// checked against a brute-force simulation of the sampled-data loop (tests/common/
// sampled_reference.h) in the spec's own units.
#include <catch2/catch.hpp>

#include <Eigen/Dense>
#include <cmath>
#include <string>

#include "plant_models/generalized_plant.h"
#include "specs/measures_sampled.h"
#include "specs/spec_file.h"
#include "synthesis/design.h"
#include "tests/common/sampled_reference.h"

using namespace ccs;

namespace {

void check_stress_spec(const std::string& file, double max_attained, int sub = 16) {
  const SpecFile s = load_spec_file(std::string(CCS_SOURCE_DIR) + "/tests/synthesis/data/" + file);
  REQUIRE(s.controllers.size() == 1);
  REQUIRE(s.specs.size() == 1);
  const double T = 1.0 / s.servo_rate_hz;
  const StateSpace K = sample_controller(s, s.plant, s.controllers[0]);
  const StateSpace Kd = sample_controller_discrete(s, s.plant, s.controllers[0], K);
  const SampledLoop L = sampled_closed_loop(s.plant, Kd, T);
  REQUIRE(L.stable);
  const MeasureSpec& m = s.specs[0];
  const StepPeak sp = step_peak_sampled(L, m.inputs, m.outputs, m.input_scale);
  Eigen::VectorXd w = Eigen::VectorXd::Zero(s.plant.n_w());
  for (std::size_t i = 0; i < m.inputs.size(); ++i)
    w(m.inputs[i]) = m.input_scale.size() > 0 ? m.input_scale(static_cast<Eigen::Index>(i)) : 1.0;
  const long periods = static_cast<long>(30.0 / (1.0 - L.spectral_radius));
  const ccs_test::BruteStep b = ccs_test::brute_step(s.plant, Kd, T, w, periods, sub, m.outputs);
  INFO(file << ": spectral radius " << L.spectral_radius << ", peak " << sp.peak
            << " at t = " << sp.time << " s, upper " << sp.upper << ", brute force " << b.max_norm);
  REQUIRE(std::isfinite(b.max_norm));
  // What the stress run measured, to 5 digits: the case is the one it was.
  CHECK(std::abs(b.max_norm / max_attained - 1.0) <= 1e-4);
  // Certified and narrow: the brute force's sub-steps are below the upper end (to its own
  // rounding), and the upper end is within 1e-6 of the attained peak.
  CHECK(sp.upper >= b.max_norm * (1.0 - 1e-9));
  CHECK(sp.gap() <= 1e-6);
  // Attained: the simulation at the reported time gives the reported peak.
  REQUIRE(std::isfinite(sp.time));
  const double at = ccs_test::brute_value_at(s.plant, Kd, T, w, sp.time, false, m.outputs);
  const double near = std::round(sp.time / T);
  const bool instant = near >= 1.0 && std::abs(sp.time / T - near) <= 1e-9;
  const double at_left =
      instant ? ccs_test::brute_value_at(s.plant, Kd, T, w, near * T, true, m.outputs) : at;
  CHECK(std::min(std::abs(at - sp.peak), std::abs(at_left - sp.peak)) <= 1e-7 * sp.peak);
}

}  // namespace

TEST_CASE(
    "the sampled step peak of a slow 73 Hz stress loop is within 1e-6 of a brute-force "
    "simulation's peak (was 2.4e8 times above it)",
    "[sampled]") {
  check_stress_spec("sampled_step_peak_73hz.toml", 1.2124e5);
}

TEST_CASE(
    "the sampled step peak of a 954 Hz LQG stress loop with ||B_u|| = 3.4e6 is within 1e-6 of "
    "a brute-force simulation's peak (was 300 times above it, a met spec called failed)",
    "[sampled]") {
  check_stress_spec("sampled_step_peak_954hz_lqg.toml", 0.01574);
}

TEST_CASE(
    "the sampled step peak of a 111 Hz stress loop whose plant is far from normal is within 1e-6 "
    "of a brute-force simulation's peak (was 2.8 times above it)",
    "[sampled]") {
  // mu(A) T = 23.3 while the plant's modes decay: e^{mu(A) T} bounded ||e^{A s}|| by 1e10 and
  // every curvature term with it; sup ||e^{A s}|| over the period is now taken on a grid.
  // The reference's sub-steps: 0.76 rad of the fastest mode, enough to find the peak to 1e-4.
  check_stress_spec("sampled_step_peak_111hz_nonnormal.toml", 0.0014739, 64);
}
