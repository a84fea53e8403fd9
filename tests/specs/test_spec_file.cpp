#include <catch2/catch.hpp>

#include <algorithm>
#include <string>

#include "plant_models/errors.h"
#include "specs/spec_file.h"

using namespace ccs;

namespace {

// A small valid spec; the bad-input cases below each change one thing in it.
const std::string kValid = R"(
[design]
name = "t"
servo_rate_hz = 10000

[plant]
kind = "frenet_error"
m_eff = 2.0

[[controllers]]
name = "K1"
gain = [[2e6, 0, 0, 1e4, 0, 0],
        [0, 10e6, 0, 0, 5e4, 0],
        [0, 0, 10e6, 0, 0, 5e4]]

[[controllers]]
name = "L1"
lqr = { q = [4e12, 1e14, 1e14, 9.6e7, 2.5e9, 2.5e9], r = [1, 1, 1] }

[[specs]]
name = "contour"
measure = "hinf"
inputs = ["d_n", "d_b"]
outputs = ["eps_n", "eps_b"]
max = 1e-7
unit = "m"
)";

std::string replace(std::string text, const std::string& from, const std::string& to) {
  const auto pos = text.find(from);
  REQUIRE(pos != std::string::npos);
  return text.replace(pos, from.size(), to);
}

}  // namespace

TEST_CASE("a valid spec loads with channel indices resolved") {
  const SpecFile s = parse_spec(kValid, "valid.toml");
  CHECK(s.design_name == "t");
  CHECK(s.servo_rate_hz == 10000.0);
  REQUIRE(s.controllers.size() == 2);
  CHECK(s.controllers[0].kind == ControllerKind::kGain);
  CHECK(s.controllers[1].kind == ControllerKind::kLqr);
  CHECK(s.controllers[1].q(0, 0) == 4e12);
  CHECK(s.controllers[1].q(0, 1) == 0.0);
  REQUIRE(s.specs.size() == 1);
  CHECK(s.specs[0].inputs == std::vector<int>{1, 2});
  CHECK(s.specs[0].outputs == std::vector<int>{1, 2});
  CHECK(s.objective == LpObjectiveName::kMaxMargin);
}

TEST_CASE("every class of bad input is an InputError naming file, line:column and key path") {
  struct Case {
    const char* what;
    std::string text;
    std::vector<std::string> expected;  // fragments of the message
  };
  const std::vector<Case> cases = {
      {"syntax error",
       replace(kValid, "m_eff = 2.0", "m_eff = = 2.0"),
       {"bad.toml:8:", "TOML syntax error"}},
      {"unknown key with suggestion",
       replace(kValid, "unit = \"m\"", "maxx = 3"),
       {"bad.toml:", "specs[0].maxx", "did you mean 'max'"}},
      {"unknown top-level section", kValid + "\n[plnat]\nkind = 1\n", {"plnat", "unknown key"}},
      {"wrong type",
       replace(kValid, "servo_rate_hz = 10000", "servo_rate_hz = \"fast\""),
       {"bad.toml:4:", "design.servo_rate_hz", "expected a number, found a string"}},
      {"missing key",
       replace(kValid, "m_eff = 2.0", ""),
       {"plant.m_eff", "required key is missing"}},
      {"NaN", replace(kValid, "max = 1e-7", "max = nan"), {"specs[0].max", "finite"}},
      {"inf", replace(kValid, "m_eff = 2.0", "m_eff = inf"), {"plant.m_eff", "finite"}},
      {"wrong matrix size",
       replace(kValid, "[0, 0, 10e6, 0, 0, 5e4]]", "[0, 0, 10e6, 0, 0]]"),
       {"controllers[0].gain", "row has 5 entries but row 0 has 6"}},
      {"wrong matrix rows",
       replace(kValid, ",\n        [0, 0, 10e6, 0, 0, 5e4]]", "]"),
       {"controllers[0].gain", "expected a 3 x 6 matrix but found 2 x 6"}},
      {"unknown channel",
       replace(kValid, "outputs = [\"eps_n\", \"eps_b\"]", "outputs = [\"eps_n\", \"eps_x\"]"),
       {"bad.toml:", "specs[0].outputs[1]", "unknown z channel 'eps_x'", "eps_dot_t"}},
      {"negative threshold",
       replace(kValid, "max = 1e-7", "max = -1e-7"),
       {"specs[0].max", "must be >= 0"}},
      {"R not positive definite",
       replace(kValid, "r = [1, 1, 1]", "r = [1, 0, 1]"),
       {"controllers[1].lqr.r", "positive definite"}},
      {"Q not PSD",
       replace(kValid, "q = [4e12,", "q = [-4e12,"),
       {"controllers[1].lqr.q", "positive semidefinite"}},
      {"LQR weight size",
       replace(kValid, "r = [1, 1, 1]", "r = [1, 1]"),
       {"controllers[1].lqr.r", "expected 3 diagonal entries"}},
      {"two controller kinds",
       replace(kValid, "name = \"L1\"", "name = \"L1\"\ngain = [[1]]"),
       {"controllers[1]", "exactly one of"}},
      {"duplicate name",
       replace(kValid, "name = \"L1\"", "name = \"K1\""),
       {"controllers[1].name", "used twice"}},
      {"unknown measure",
       replace(kValid, "measure = \"hinf\"", "measure = \"h3\""),
       {"specs[0].measure", "unknown measure 'h3'"}},
      {"unknown plant kind",
       replace(kValid, "kind = \"frenet_error\"", "kind = \"frenet\""),
       {"plant.kind", "unknown plant kind"}},
      {"non-positive mass",
       replace(kValid, "m_eff = 2.0", "m_eff = 0"),
       {"plant.m_eff", "must be > 0"}},
      {"unknown objective",
       kValid + "\n[lp]\nobjective = \"fastest\"\n",
       {"lp.objective", "unknown objective"}},
  };
  for (const auto& c : cases) {
    INFO(c.what);
    try {
      (void)parse_spec(c.text, "bad.toml");
      FAIL("no error for: " << c.what);
    } catch (const InputError& e) {
      const std::string msg = e.what();
      for (const auto& frag : c.expected) {
        INFO("message: " << msg);
        CHECK_THAT(msg, Catch::Contains(frag));
      }
    }
  }
}

TEST_CASE("a state_space plant needs every block in the right shape") {
  const std::string ss = R"(
[design]
name = "mass"
servo_rate_hz = 1000
[plant]
kind = "state_space"
A = [[0, 1], [0, 0]]
B_w = [[0], [1]]
B_u = [[0], [1]]
C_z = [[1, 0], [0, 0]]
D_zu = [[0], [1]]
C_y = [[1, 0], [0, 1]]
w = ["d"]
u = ["u"]
z = ["x", "u"]
y = ["x", "v"]
[[controllers]]
name = "pd"
gain = [[-1, -2]]
[[specs]]
name = "x"
measure = "h2"
inputs = ["d"]
outputs = ["x"]
max = 1
)";
  const SpecFile s = parse_spec(ss, "ss.toml");
  CHECK(s.plant.n_x() == 2);
  CHECK(s.plant.D_yu.isZero());
  CHECK_THROWS_WITH(
      parse_spec(replace(ss, "B_u = [[0], [1]]", "B_u = [[0, 1], [1, 0]]"), "ss.toml"),
      Catch::Contains("plant.B_u") && Catch::Contains("expected a 2 x 1 matrix but found 2 x 2"));
  CHECK_THROWS_WITH(parse_spec(replace(ss, "y = [\"x\", \"v\"]", "y = [\"x\", \"x\"]"), "ss.toml"),
                    Catch::Contains("appears twice"));
}

TEST_CASE("a missing spec file is an InputError naming it") {
  CHECK_THROWS_WITH(load_spec_file("/nonexistent/spec.toml"),
                    Catch::Contains("/nonexistent/spec.toml") && Catch::Contains("cannot open"));
}

namespace {

// "LINE:COL" (1-based) of the first occurrence of `what` after the first occurrence of `after`.
std::string line_col_of(const std::string& text, const std::string& what,
                        const std::string& after = "") {
  const std::size_t from = after.empty() ? 0 : text.find(after);
  REQUIRE(from != std::string::npos);
  const std::size_t at = text.find(what, from);
  REQUIRE(at != std::string::npos);
  const std::size_t line =
      1 + static_cast<std::size_t>(std::count(text.begin(), text.begin() + at, '\n'));
  const std::size_t line_start = text.rfind('\n', at == 0 ? 0 : at - 1);
  const std::size_t col = line_start == std::string::npos ? at + 1 : at - line_start;
  return std::to_string(line) + ":" + std::to_string(col);
}

}  // namespace

TEST_CASE("where() names the line and column of a key path, else of its nearest parent") {
  const SpecFile s = parse_spec(kValid, "t.toml");
  // A value, an element of a matrix and one of an inline table's arrays: where the value starts.
  CHECK(s.where("design.servo_rate_hz") ==
        "t.toml:" + line_col_of(kValid, "10000") + ": design.servo_rate_hz");
  CHECK(s.where("controllers[0].gain[1][1]") ==
        "t.toml:" + line_col_of(kValid, "10e6") + ": controllers[0].gain[1][1]");
  CHECK(s.where("controllers[1].lqr.r[2]") ==
        "t.toml:" + line_col_of(kValid, "1]", "r = [1, 1, ") + ": controllers[1].lqr.r[2]");
  CHECK(s.where("specs[0].max") == "t.toml:" + line_col_of(kValid, "1e-7") + ": specs[0].max");
  // Not in the file (a default, an index past the end, a malformed path): the nearest parent
  // that is, with the path as asked.
  CHECK(s.where("controllers[1].lqr.missing") ==
        "t.toml:" + line_col_of(kValid, "{ q") + ": controllers[1].lqr.missing");
  CHECK(s.where("controllers[0].gain[7][0]") ==
        "t.toml:" + line_col_of(kValid, "[[2e6") + ": controllers[0].gain[7][0]");
  CHECK(s.where("controllers[0].gain[x]") ==
        "t.toml:" + line_col_of(kValid, "[[2e6") + ": controllers[0].gain[x]");
  // Nothing of it in the file, or no parsed file at all: the file and the path only.
  CHECK(s.where("campaign.draws") == "t.toml: campaign.draws");
  SpecFile built;
  built.path = "built-in";
  CHECK(built.where("specs[0].max") == "built-in: specs[0].max");
}
