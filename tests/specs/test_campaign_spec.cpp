// The [campaign] table: its keys read as documented, bad values refused with the file, line
// and key named.
#include <catch2/catch.hpp>

#include <fstream>
#include <sstream>
#include <string>

#include "plant_models/errors.h"
#include "specs/spec_file.h"
#include "tests/common/example_text.h"

using namespace ccs;

namespace {

std::string base() { return ccs_test::example_text("mmt_3pprs.toml"); }

std::string error_of(const std::string& text) {
  try {
    (void)parse_spec(text, "c.toml");
  } catch (const InputError& e) {
    return e.what();
  }
  return "";
}

}  // namespace

TEST_CASE("campaign spec: the keys read as documented", "[specs][campaign]") {
  const SpecFile s = parse_spec(base() +
                                    "\n[campaign]\ndraws = 12\nseed = 9\nduration_s = 0.5\n"
                                    "threads = 2\nconfidence = 0.9\nmin_pass_rate = 0.8\n"
                                    "mass_spread = 0.02\ninertia_spread = 0.03\n"
                                    "geometry_spread = 1e-6\nspindle_rpm = [1e5, 2e5]\n"
                                    "delay_probability = 0.5\nnoise_m = 1e-9\n"
                                    "encoder_noise_m = [0, 2e-9]\nencoder_noise_rad = 3e-9\n"
                                    "payload_kg = [0, 0.01]\n",
                                "c.toml");
  REQUIRE(s.campaign);
  const CampaignSpec& c = *s.campaign;
  CHECK(c.draws == 12);
  CHECK(c.seed == 9);
  CHECK(c.duration_s == 0.5);
  CHECK(c.threads == 2);
  CHECK(c.confidence == 0.9);
  CHECK(c.min_pass_rate == 0.8);
  CHECK(c.mass_spread == 0.02);
  CHECK(c.inertia_spread == 0.03);
  CHECK(c.geometry_spread == 1e-6);
  CHECK(c.spindle_rpm.lo == 1e5);
  CHECK(c.spindle_rpm.hi == 2e5);
  CHECK(c.spindle_rpm.varies());
  CHECK(c.delay_given);
  CHECK(c.noise_m.given);
  CHECK_FALSE(c.noise_m.varies());
  CHECK_FALSE(c.noise_rad.given);
  CHECK(c.encoder_noise_m.varies());
  CHECK(c.encoder_noise_m.hi == 2e-9);
  CHECK(c.encoder_noise_rad.given);
  CHECK_FALSE(c.encoder_noise_rad.varies());
  CHECK(c.encoder_noise_rad.lo == 3e-9);
}

TEST_CASE("campaign spec: bad values are refused with the file, line and key",
          "[specs][campaign]") {
  const std::string b = base() + "\n[campaign]\n";
  const int line = static_cast<int>(std::count(b.begin(), b.end(), '\n')) + 1;
  // Located at the value: its column is one past "key = ".
  const auto at = [&](const std::string& key) {
    return "c.toml:" + std::to_string(line) + ":" + std::to_string(key.size() + 4) + ": campaign." +
           key;
  };
  CHECK_THAT(error_of(b + "mass_spread = 0.7\n"),
             Catch::Contains(at("mass_spread")) && Catch::Contains("[0, 0.5]"));
  CHECK_THAT(error_of(b + "spindle_rpm = [2e5, 1e5]\n"),
             Catch::Contains("campaign.spindle_rpm") && Catch::Contains("lo <= hi"));
  CHECK_THAT(error_of(b + "payload_kg = [0, 1, 2]\n"), Catch::Contains("campaign.payload_kg"));
  CHECK_THAT(error_of(b + "encoder_noise_m = -1e-9\n"),
             Catch::Contains(at("encoder_noise_m")) && Catch::Contains(">= 0"));
  CHECK_THAT(error_of(b + "draws = 0\n"), Catch::Contains(at("draws")));
  CHECK_THAT(error_of(b + "draws = 1.5\n"), Catch::Contains("campaign.draws"));
  CHECK_THAT(error_of(b + "delay_probability = 2\n"),
             Catch::Contains("campaign.delay_probability"));
  CHECK_THAT(error_of(b + "confidence = 1.0\n"), Catch::Contains("campaign.confidence"));
  CHECK_THAT(error_of(b + "mass_sprad = 0.1\n"),
             Catch::Contains("campaign") && Catch::Contains("mass_spread"));
  // Without [verification] there is no path to run.
  std::string no_ver = base();
  no_ver = no_ver.substr(0, no_ver.find("[verification]"));
  CHECK_THAT(error_of(no_ver + "\n[campaign]\ndraws = 3\n"),
             Catch::Contains("campaign") && Catch::Contains("[verification]"));
}
