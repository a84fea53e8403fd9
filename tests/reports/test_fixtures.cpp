// Shared fixtures of the reports tests: small inline specs run through the real pipeline
// (ccs::run_design), cached per process, and temporary folders.

#include <stdlib.h>
#include <unistd.h>

#include <fstream>
#include <map>
#include <sstream>
#include <stdexcept>
#include <string>

#include "specs/spec_file.h"
#include "synthesis/design.h"

namespace reports_test {

namespace {

// Two samples that each fail a spec the other meets (the lead's "mix" case), plus an effort
// spec in N and a lag spec, so that K* is a dynamic combination.
const char* const kMix = R"(# mix: two complementary samples
[design]
name = "mix"
servo_rate_hz = 10000
description = "two samples, each failing one spec"
[plant]
kind = "frenet_error"
m_eff = 2.0
[[controllers]]
name = "Ka"
gain = [[2e6, 0, 0, 0.6e4, 0, 0], [0, 12e6, 0, 0, 5e4, 0], [0, 0, 12e6, 0, 0, 5e4]]
[[controllers]]
name = "Kb"
gain = [[2e6, 0, 0, 1.6e4, 0, 0], [0, 8e6, 0, 0, 5e4, 0], [0, 0, 8e6, 0, 0, 5e4]]
[[specs]]
name = "contour_position"
measure = "hinf"
inputs = ["d_n", "d_b"]
outputs = ["eps_n", "eps_b"]
max = 1e-7
unit = "m"
[[specs]]
name = "lag_velocity"
measure = "hinf"
inputs = ["d_t"]
outputs = ["eps_dot_t"]
max = 1e-4
unit = "m/s"
[[specs]]
name = "effort"
measure = "step_peak"
inputs = ["d_t", "d_n", "d_b"]
outputs = ["f_t", "f_n", "f_b"]
max = 10.0
unit = "N"
)";

// One sample: lambda = 1 and K* = K1, a static gain after the minimal realization.
const char* const kSingle = R"(
[design]
name = "single"
servo_rate_hz = 5000
[plant]
kind = "frenet_error"
m_eff = 1.0
[[controllers]]
name = "K1"
gain = [[2e6, 0, 0, 1e4, 0, 0], [0, 10e6, 0, 0, 5e4, 0], [0, 0, 10e6, 0, 0, 5e4]]
[[specs]]
name = "contour_position"
measure = "hinf"
inputs = ["d_n"]
outputs = ["eps_n"]
max = 2e-7
unit = "m"
)";

// Both samples fail the contour spec on their own and no mix can meet it: an infeasible LP.
const char* const kInfeasible = R"(
[design]
name = "infeasible"
servo_rate_hz = 10000
[plant]
kind = "frenet_error"
m_eff = 2.0
[[controllers]]
name = "Ka"
gain = [[2e6, 0, 0, 0.6e4, 0, 0], [0, 12e6, 0, 0, 5e4, 0], [0, 0, 12e6, 0, 0, 5e4]]
[[controllers]]
name = "Kb"
gain = [[2e6, 0, 0, 1.6e4, 0, 0], [0, 8e6, 0, 0, 5e4, 0], [0, 0, 8e6, 0, 0, 5e4]]
[[specs]]
name = "contour_position"
measure = "hinf"
inputs = ["d_n", "d_b"]
outputs = ["eps_n", "eps_b"]
max = 5e-8
unit = "m"
[[specs]]
name = "lag_velocity"
measure = "hinf"
inputs = ["d_t"]
outputs = ["eps_dot_t"]
max = 1e-4
unit = "m/s"
)";

// A destabilizing gain (negative stiffness): no usable sample, the pipeline stops before the LP.
const char* const kUnstable = R"(
[design]
name = "unstable"
servo_rate_hz = 1000
[plant]
kind = "frenet_error"
m_eff = 1.0
[[controllers]]
name = "Kbad"
gain = [[-1e6, 0, 0, 1e3, 0, 0], [0, -1e6, 0, 0, 1e3, 0], [0, 0, -1e6, 0, 0, 1e3]]
[[specs]]
name = "contour_position"
measure = "hinf"
inputs = ["d_n"]
outputs = ["eps_n"]
max = 1e-6
unit = "m"
)";

// A generic one-state plant x_dot = -x + w + u, z = [x; u], y = x (no paper comparison).
const char* const kGeneric = R"(
[design]
name = "generic"
servo_rate_hz = 100
[plant]
kind = "state_space"
A = [[-1.0]]
B_w = [[1.0]]
B_u = [[1.0]]
C_z = [[1.0], [0.0]]
D_zu = [[0.0], [1.0]]
C_y = [[1.0]]
w = ["w1"]
u = ["u1"]
z = ["x1", "u1"]
y = ["y1"]
z_units = ["m", "N"]
[[controllers]]
name = "Slow"
gain = [[-1.0]]
[[controllers]]
name = "Fast"
gain = [[-9.0]]
[[specs]]
name = "position"
measure = "h2"
inputs = ["w1"]
outputs = ["x1"]
max = 0.6
unit = "m"
[[specs]]
name = "effort"
measure = "peak_to_peak"
inputs = ["w1"]
outputs = ["u1"]
max = 0.8
unit = "N"
)";

std::string read_all(const std::string& path) {
  std::ifstream f(path, std::ios::binary);
  if (!f) throw std::runtime_error("cannot read " + path);
  std::ostringstream s;
  s << f.rdbuf();
  return s.str();
}

}  // namespace

const ccs::SpecFile& spec_of(const std::string& which) {
  static std::map<std::string, ccs::SpecFile> cache;
  if (auto it = cache.find(which); it != cache.end()) return it->second;
  ccs::SpecFile s;
  if (which == "mix")
    s = ccs::parse_spec(kMix, "mix.toml");
  else if (which == "single")
    s = ccs::parse_spec(kSingle, "single.toml");
  else if (which == "infeasible")
    s = ccs::parse_spec(kInfeasible, "infeasible.toml");
  else if (which == "unstable")
    s = ccs::parse_spec(kUnstable, "unstable.toml");
  else if (which == "generic")
    s = ccs::parse_spec(kGeneric, "generic.toml");
  else if (which == "paper")
    s = ccs::load_spec_file(std::string(CCS_SOURCE_DIR) + "/examples/mmt_3pprs.toml");
  else
    throw std::runtime_error("unknown fixture " + which);
  return cache.emplace(which, std::move(s)).first->second;
}

const ccs::DesignResult& result_of(const std::string& which) {
  static std::map<std::string, ccs::DesignResult> cache;
  if (auto it = cache.find(which); it != cache.end()) return it->second;
  return cache.emplace(which, ccs::run_design(spec_of(which))).first->second;
}

std::string make_temp_dir() {
  std::string tmpl = "/tmp/ccs-reports-test-XXXXXX";
  if (::mkdtemp(tmpl.data()) == nullptr) throw std::runtime_error("mkdtemp failed");
  return tmpl;
}

std::string read_file(const std::string& path) { return read_all(path); }

void write_file(const std::string& path, const std::string& text) {
  std::ofstream f(path, std::ios::binary);
  f << text;
  if (!f) throw std::runtime_error("cannot write " + path);
}

}  // namespace reports_test
