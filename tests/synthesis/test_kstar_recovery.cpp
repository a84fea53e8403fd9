// K* whose recovery through the R parameterization (Eqs. 48-53) misses the exact check
// H(P, K*) = sum lambda_j H_j (kCombinationTol = 1e-9): a result, not an abort. Two random
// stress specs (data/), one per design domain, on which the round trip loses 6e-9 and 6e-8:
// the design ends with K* reported as not recovered exactly, its own values exactly evaluated,
// and nothing claimed (meets_all false, which the CLI turns into exit 1). Both ended in exit 3
// with nothing written before.
#include <catch2/catch.hpp>

#include <cmath>
#include <string>

#include "specs/spec_file.h"
#include "synthesis/design.h"

using namespace ccs;

namespace {

DesignResult design_of(const std::string& file) {
  return run_design(load_spec_file(std::string(CCS_SOURCE_DIR) + "/tests/synthesis/data/" + file));
}

// What every unrecovered K* reports: the flag, the check's message, and no claim.
void check_nothing_claimed(const DesignResult& r, const std::string& message_part) {
  CHECK_FALSE(r.combined.recovered_exactly);
  CHECK_THAT(r.combined.recovery_message, Catch::Contains(message_part));
  CHECK_FALSE(r.meets_all);
  CHECK_THAT(r.verdict, Catch::StartsWith("No design is claimed: K* could not be recovered"));
}

}  // namespace

TEST_CASE(
    "a continuous-domain K* that misses the exact check by 6e-9 is reported as not recovered, "
    "with its own values, and the design claims nothing",
    "[kstar]") {
  const DesignResult r = design_of("kstar_recovery_inexact_continuous.toml");
  const CombinedResult& c = r.combined;
  // The premise: the identity fails (if a better recovery meets it, this case needs another).
  REQUIRE(c.combination_error > kCombinationTol);
  check_nothing_claimed(r, "differs from sum lambda_j H_j");
  // K* is there, stable, and evaluated as any controller is (its H-infinity norm does not
  // certify on this loop: not certified, not met; its H2 norm does).
  REQUIRE(c.loop.internally_stable);
  REQUIRE(c.exact.size() == c.bound.size());
  int evaluated = 0;
  for (std::size_t k = 0; k < c.exact.size(); ++k) {
    evaluated += std::isfinite(c.exact[k]) ? 1 : 0;
    if (!std::isfinite(c.exact[k])) CHECK_FALSE(c.meets[k]);
  }
  CHECK(evaluated >= 1);
}

TEST_CASE(
    "a sampled-domain K* that misses the exact check on the unit circle is reported as not "
    "recovered, with its own values, and the design claims nothing",
    "[kstar][sampled]") {
  const DesignResult r = design_of("kstar_recovery_inexact_sampled.toml");
  const CombinedResult& c = r.combined;
  REQUIRE(c.sampled_combination_error > kCombinationTol);
  check_nothing_claimed(r, "(sampled domain)");
  REQUIRE(c.sampled_stable);
  for (std::size_t k = 0; k < c.sampled.size(); ++k) CHECK(std::isfinite(c.sampled[k]));
}

TEST_CASE("a K* that meets the exact check is recovered exactly (the examples' case)", "[kstar]") {
  const DesignResult r =
      run_design(load_spec_file(std::string(CCS_SOURCE_DIR) + "/examples/two_mass_servo.toml"));
  CHECK(r.combined.recovered_exactly);
  CHECK(r.combined.recovery_message.empty());
  CHECK(r.combined.sampled_combination_error <= kCombinationTol);
}
