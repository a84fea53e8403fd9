// The plant integrator with the model evaluated once per step (issue 11, performance):
// against classical RK4 on the default spec's machine, plant mismatch and path.
#include <catch2/catch.hpp>

#include <cmath>
#include <fstream>
#include <sstream>

#include "specs/spec_file.h"
#include "synthesis/campaign.h"
#include "synthesis/verify.h"
#include "tests/common/example_text.h"

using namespace ccs;

TEST_CASE("frozen-model RK4 gives classical RK4's errors on the default machine and path",
          "[synthesis][integrator]") {
  const std::string base = ccs_test::example_text("mmt_3pprs_generated.toml");
  // The shipped default runs the frozen model; the same spec with classical RK4 is the reference.
  const std::string key = "integrator = \"rk4_frozen_model\"";
  const auto with = [&](const std::string& integrator) {
    std::string t = base;
    const auto pos = t.find(key);
    REQUIRE(pos != std::string::npos);
    t.replace(pos, key.size(), "integrator = \"" + integrator + "\"");
    return parse_spec(t, "integrator.toml");
  };
  const SpecFile rk4 = with("rk4"), frozen = with("rk4_frozen_model");
  REQUIRE(!rk4.verification->frozen_model);
  REQUIRE(frozen.verification->frozen_model);
  const DiscreteController k = DiscreteController::static_gain(table_v_controllers()[0].second);
  for (std::size_t variant : {0u, 1u}) {
    const SimulationResult a = simulate_design_path(rk4, k, 0.5, variant);
    const SimulationResult b = simulate_design_path(frozen, k, 0.5, variant);
    REQUIRE(a.status == SimulationStatus::completed);
    REQUIRE(b.status == SimulationStatus::completed);
    const double dc =
        std::abs(a.max_contour_error_true - b.max_contour_error_true) / a.max_contour_error_true;
    const double dl = std::abs(a.max_lag_error_true - b.max_lag_error_true) / a.max_lag_error_true;
    WARN("machine " << variant << ": max true contour error " << a.max_contour_error_true
                    << " (rk4) vs " << b.max_contour_error_true << " (frozen), relative " << dc
                    << "; lag " << dl);
    CHECK(dc < 1e-3);
    CHECK(dl < 1e-3);
  }
}
