// Number fields fed integers that a double cannot hold exactly (above 2^53), integers at and
// beyond the int64 range, and out-of-range floats. A mutation fuzzer found that toml++'s
// node.value<double>() returns an empty optional for integers above 2^53, which `synthesize`
// dereferenced ("internal error: bad optional access", exit 3). The contract checked here: a
// spec either parses or throws ccs::InputError whose message starts with "file:line:col: ";
// never another exception type.
#include <catch2/catch.hpp>

#include <cctype>
#include <exception>
#include <fstream>
#include <regex>
#include <sstream>
#include <string>
#include <vector>

#include "plant_models/errors.h"
#include "specs/spec_file.h"

using namespace ccs;

namespace {

// The smallest spec that reaches every table with number fields: design, plant, controllers
// (gain and lqr), specs (with input_scale), machine, verification and its sub-tables.
const std::string kBase = R"(
[design]
name = "n"
servo_rate_hz = 10000
[plant]
kind = "frenet_error"
m_eff = 2.0
noise_eps = 0
[[controllers]]
name = "K1"
gain = [[2e6, 0, 0, 1e4, 0, 0], [0, 10e6, 0, 0, 5e4, 0], [0, 0, 10e6, 0, 0, 5e4]]
[[controllers]]
name = "L1"
lqr = { q = [4e12, 1e14, 1e14, 9.6e7, 2.5e9, 2.5e9], r = [1, 1, 1] }
[[specs]]
name = "c"
measure = "step_peak"
inputs = ["d_n"]
outputs = ["eps_n"]
max = 1e-7
input_scale = [1]
[machine]
m_link = 0.3
l_link = 0.15
gravity = 9.81
beta_min = 0.02
[verification]
path = "hemisphere"
substeps = 1
seed = 1
spindle_rpm = 0
orientation_kp = [400, 400, 400]
[verification.hemisphere]
radius = 0.03
sigma_centre_deg = 45
[verification.limits]
max_saturated_ticks = 0
max_contour_error_m = 1e-5
[verification.studies]
spindle_sweep_rpm = [0, 100000]
)";

std::string replace(std::string text, const std::string& from, const std::string& to) {
  const auto pos = text.find(from);
  REQUIRE(pos != std::string::npos);
  return text.replace(pos, from.size(), to);
}

// Literals that sit just past what a double holds exactly (2^53 + 1), at the int64 limits, past
// them (toml++ refuses those as syntax errors), in other bases, and non-finite or huge floats.
const std::vector<std::string> kLiterals = {"9007199254740993",
                                            "-9007199254740993",
                                            "9007199254740992",
                                            "9007199254740994",
                                            "9223372036854775807",
                                            "-9223372036854775808",
                                            "18446744073709551615",
                                            "99999999999999999999999",
                                            "0x7FFFFFFFFFFFFFFF",
                                            "0x20000000000001",
                                            "0o1000000000000000001",
                                            "1e400",
                                            "-1e400",
                                            "inf",
                                            "nan",
                                            "1.7e308",
                                            "4.9e-324",
                                            "-0",
                                            "1_000_000_000_000_000_001"};

// The outcome of parsing `text`: "" when it parsed, "input error" for a located InputError, or
// a description of what went wrong (an unlocated InputError or another exception type).
std::string outcome(const std::string& text, const std::string& file) {
  std::string pattern = std::regex_replace(file, std::regex("\\."), "\\.");
  pattern.insert(pattern.begin(), '^');  // (operator+ on a temporary trips GCC 12's -Wrestrict)
  pattern += ":[0-9]+:[0-9]+: ";
  const std::regex located(pattern);
  try {
    (void)parse_spec(text, file);
    return "";
  } catch (const InputError& e) {
    if (std::regex_search(e.what(), located)) return "input error";
    return std::string("InputError without file:line:col: ") + e.what();
  } catch (const std::exception& e) {
    return std::string("not an InputError: ") + e.what();
  } catch (...) {
    return "not a std::exception";
  }
}

bool acceptable(const std::string& result) { return result.empty() || result == "input error"; }

// Offsets of the number literals of a TOML text that follow '=', '[' or ',' (values, array
// entries); a hit inside a comment or a string is harmless: the text then still parses.
std::vector<std::pair<std::size_t, std::size_t>> number_tokens(const std::string& text) {
  std::vector<std::pair<std::size_t, std::size_t>> out;
  for (std::size_t i = 0; i < text.size(); ++i) {
    const bool sign = (text[i] == '-' || text[i] == '+') && i + 1 < text.size() &&
                      std::isdigit(static_cast<unsigned char>(text[i + 1]));
    if (!sign && !std::isdigit(static_cast<unsigned char>(text[i]))) continue;
    std::size_t p = i;
    while (p > 0 && text[p - 1] == ' ') --p;
    if (p == 0 || (text[p - 1] != '=' && text[p - 1] != '[' && text[p - 1] != ',')) continue;
    std::size_t j = i + 1;
    while (j < text.size() &&
           (std::isalnum(static_cast<unsigned char>(text[j])) || text[j] == '.' || text[j] == '_' ||
            ((text[j] == '-' || text[j] == '+') && (text[j - 1] == 'e' || text[j - 1] == 'E'))))
      ++j;
    out.emplace_back(i, j - i);
    i = j;
  }
  return out;
}

}  // namespace

TEST_CASE("the fuzz base spec parses") { CHECK_NOTHROW(parse_spec(kBase, "n.toml")); }

TEST_CASE("integers above 2^53 in number fields are read as the nearest double") {
  // 2^53 + 1 is not a double; toml++ then returns an empty optional from value<double>(). The
  // integer is rounded to nearest (ties to even) exactly as a float literal with the same
  // digits would be: 2^53 + 1 -> 2^53.
  SpecFile s = parse_spec(replace(kBase, "max = 1e-7", "max = 9007199254740993"), "n.toml");
  CHECK(s.specs[0].max == 9007199254740992.0);
  s = parse_spec(replace(kBase, "max = 1e-7", "max = 9223372036854775807"), "n.toml");
  CHECK(s.specs[0].max == 9223372036854775808.0);
  // A range-checked field reads the rounded value and refuses it with its range, located.
  CHECK_THROWS_WITH(
      parse_spec(replace(kBase, "servo_rate_hz = 10000", "servo_rate_hz = 9007199254740995"),
                 "n.toml"),
      Catch::StartsWith("n.toml:4:") && Catch::Contains("9007199254740996"));
  s = parse_spec(replace(kBase, "[[2e6, 0,", "[[9007199254740993, 0,"), "n.toml");
  CHECK(s.controllers[0].gain(0, 0) == 9007199254740992.0);
  s = parse_spec(
      replace(kBase, "spindle_sweep_rpm = [0,", "spindle_sweep_rpm = [9007199254740993,"),
      "n.toml");
  CHECK(s.verification->spindle_sweep_rpm[0] == 9007199254740992.0);
}

TEST_CASE("integers beyond int64 are TOML syntax errors with line:col") {
  CHECK_THROWS_AS(
      parse_spec(replace(kBase, "servo_rate_hz = 10000", "servo_rate_hz = 18446744073709551615"),
                 "n.toml"),
      InputError);
  CHECK_THROWS_WITH(
      parse_spec(replace(kBase, "servo_rate_hz = 10000", "servo_rate_hz = 18446744073709551615"),
                 "n.toml"),
      Catch::StartsWith("n.toml:4:"));
}

TEST_CASE("huge integers in range-checked fields are located range errors") {
  CHECK_THROWS_WITH(
      parse_spec(replace(kBase, "l_link = 0.15", "l_link = 9007199254740993"), "n.toml"),
      Catch::StartsWith("n.toml:") && Catch::Contains("machine.l_link"));
  CHECK_THROWS_WITH(parse_spec(replace(kBase, "seed = 1", "seed = 9223372036854775807"), "n.toml"),
                    Catch::StartsWith("n.toml:") && Catch::Contains("verification.seed"));
  CHECK_THROWS_WITH(
      parse_spec(replace(kBase, "substeps = 1", "substeps = -9223372036854775808"), "n.toml"),
      Catch::StartsWith("n.toml:") && Catch::Contains("verification.substeps"));
  CHECK_THROWS_WITH(parse_spec(replace(kBase, "substeps = 1", "substeps = 1e300"), "n.toml"),
                    Catch::StartsWith("n.toml:") && Catch::Contains("expected an integer"));
}

TEST_CASE("every number of the fuzz base spec, mutated, parses or is a located InputError") {
  const auto tokens = number_tokens(kBase);
  REQUIRE(tokens.size() > 40);
  for (const auto& [pos, len] : tokens) {
    for (const std::string& lit : kLiterals) {
      const std::string text = std::string(kBase).replace(pos, len, lit);
      const std::string result = outcome(text, "f.toml");
      INFO("'" << kBase.substr(pos, len) << "' at offset " << pos << " -> " << lit << ": "
               << result);
      CHECK(acceptable(result));
    }
  }
}

TEST_CASE("every number of the shipped examples, mutated, parses or is a located InputError") {
  for (const char* name :
       {"mmt_3pprs.toml", "mmt_3pprs_generated.toml", "lqr_contour_mix.toml", "two_mass_servo.toml",
        "mmt_3pprs_linearized.toml", "mmt_3pprs_paper_path.toml"}) {
    const std::string path = std::string(CCS_SOURCE_DIR) + "/examples/" + name;
    std::ifstream f(path);
    REQUIRE(f);
    std::stringstream ss;
    ss << f.rdbuf();
    const std::string base = ss.str();
    // The literals most likely to break: just past 2^53, at and past the int64 limits.
    for (const auto& [pos, len] : number_tokens(base)) {
      for (const char* lit :
           {"9007199254740993", "-9223372036854775808", "18446744073709551615", "1e400"}) {
        const std::string text = std::string(base).replace(pos, len, lit);
        const std::string result = outcome(text, "f.toml");
        INFO(name << ": '" << base.substr(pos, len) << "' at offset " << pos << " -> " << lit
                  << ": " << result);
        CHECK(acceptable(result));
      }
    }
  }
}
