#include <catch2/catch.hpp>

#include <cmath>
#include <numbers>
#include <string>

#include "plant_models/errors.h"
#include "specs/spec_file.h"

using namespace ccs;

namespace {

const std::string kBase = R"(
[design]
name = "v"
servo_rate_hz = 10000
[plant]
kind = "frenet_error"
m_eff = 2.0
[[controllers]]
name = "K1"
gain = [[2e6, 0, 0, 1e4, 0, 0], [0, 10e6, 0, 0, 5e4, 0], [0, 0, 10e6, 0, 0, 5e4]]
[[specs]]
name = "c"
measure = "hinf"
inputs = ["d_n"]
outputs = ["eps_n"]
max = 1e-7
)";

SpecFile with(const std::string& verification) {
  return parse_spec(kBase + verification, "v.toml");
}

}  // namespace

TEST_CASE("a [verification] table is read with the paper's hemisphere as the default path") {
  const SpecFile s = with("[verification]\npath = \"hemisphere\"\n");
  REQUIRE(s.verification.has_value());
  const VerificationSpec& v = *s.verification;
  CHECK(v.path_kind == PathKind::hemisphere);
  CHECK(v.hemisphere.radius == 0.030);
  CHECK(v.hemisphere.sigma_centre == Approx(std::numbers::pi / 4));
  CHECK(v.refuse_singular);
  CHECK(v.substeps == 1);
  CHECK(v.make_path().duration() == Approx(20.0));
}

TEST_CASE("hemisphere angles are given in degrees and the limits and studies are read") {
  const SpecFile s = with(R"(
[verification]
path = "hemisphere"
spindle_rpm = 200000
singularity = "warn"
[verification.hemisphere]
sigma_centre_deg = 46
sigma_amplitude_deg = 7
[verification.limits]
max_contour_error_m = 1e-6
max_saturated_ticks = 0
[verification.studies]
spindle_sweep_rpm = [0, 100000, 250000]
table_v = false
)");
  const VerificationSpec& v = *s.verification;
  CHECK(v.hemisphere.sigma_centre == Approx(46.0 * std::numbers::pi / 180.0));
  CHECK(v.hemisphere.sigma_amplitude == Approx(7.0 * std::numbers::pi / 180.0));
  CHECK_FALSE(v.refuse_singular);
  CHECK(v.spindle_rpm == 200000.0);
  CHECK(*v.max_contour_error_m == 1e-6);
  CHECK(*v.max_saturated_ticks == 0);
  CHECK(v.spindle_sweep_rpm == std::vector<double>{0.0, 100000.0, 250000.0});
  CHECK_FALSE(v.study_table_v);
  CHECK(v.study_gyro);
}

TEST_CASE("bad verification settings are InputErrors naming the key") {
  struct Case {
    std::string text;
    std::vector<std::string> fragments;
  };
  const std::vector<Case> cases = {
      {"[verification]\npath = \"spiral\"\n", {"verification.path", "unknown path 'spiral'"}},
      {"[verification]\npath = \"hemisphere\"\nsubsteps = 0\n",
       {"verification.substeps", "between 1 and 64"}},
      {"[verification]\npath = \"hemisphere\"\nspindle_rmp = 1\n",
       {"verification.spindle_rmp", "did you mean 'spindle_rpm'"}},
      {"[verification]\npath = \"hemisphere\"\nspindle_rpm = -5\n",
       {"verification.spindle_rpm", ">= 0"}},
      {"[verification]\npath = \"hemisphere\"\n[verification.hemisphere]\nsigma_centre_deg = "
       "85\nsigma_amplitude_deg = 10\n",
       {"v.toml:", "verification.hemisphere", "(0, 90)"}},
      {"[verification]\npath = \"line\"\n[verification.hemisphere]\nradius = 0.01\n",
       {"verification.hemisphere", "path = \"line\""}},
      {"[verification]\npath = \"hemisphere\"\nsingularity = \"ignore\"\n",
       {"verification.singularity", "refuse, warn"}},
      {"[verification]\npath = \"hemisphere\"\n[verification.limits]\nmax_contour_error_m = 0\n",
       {"verification.limits.max_contour_error_m", "> 0"}},
      {"[verification]\npath = \"hemisphere\"\norientation_kp = [1, 2]\n",
       {"verification.orientation_kp", "3 numbers"}},
      {"[verification]\nspindle_rpm = 1\n", {"verification.path", "required key is missing"}},
      {"[verification]\npath = \"line\"\nduration_s = 0.05\n",
       {"verification.duration_s", "length / speed"}},
      {"[verification]\npath = \"hemisphere\"\nsubsteps = 4294967297\n",
       {"verification.substeps", "between 1 and 64"}},
      {"[verification]\npath = \"hemisphere\"\nseed = -1\n",
       {"verification.seed", "between 0 and"}},
  };
  for (const auto& c : cases) {
    INFO(c.text);
    try {
      (void)with(c.text);
      FAIL("no error");
    } catch (const InputError& e) {
      for (const auto& f : c.fragments) CHECK_THAT(std::string(e.what()), Catch::Contains(f));
    }
  }
}

TEST_CASE("verification needs the PKM error plant") {
  const std::string ss = R"(
[design]
name = "m"
servo_rate_hz = 1000
[plant]
kind = "state_space"
A = [[-1]]
B_w = [[1]]
B_u = [[1]]
C_z = [[1]]
C_y = [[1]]
w = ["d"]
u = ["u"]
z = ["x"]
y = ["x"]
[[controllers]]
name = "k"
gain = [[-1]]
[[specs]]
name = "x"
measure = "hinf"
inputs = ["d"]
outputs = ["x"]
max = 1
[verification]
path = "hemisphere"
)";
  CHECK_THROWS_WITH(parse_spec(ss, "m.toml"),
                    Catch::Contains("verification") && Catch::Contains("frenet_error"));
}

TEST_CASE("a [machine] table in a spec is validated by the machine loader") {
  CHECK(parse_spec(kBase + "[machine]\nm_link = 0.25\n", "m.toml").machine.m_link == 0.25);
  CHECK_THROWS_WITH(parse_spec(kBase + "[machine]\nm_lnk = 0.25\n", "m.toml"),
                    Catch::Contains("machine.m_lnk") && Catch::Contains("m.toml:"));
}
