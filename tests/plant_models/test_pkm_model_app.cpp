// End-to-end test of the pkm-model tool (built when apps/pkm_model.cpp exists).
#include <catch2/catch.hpp>

#ifdef CCS_PKM_MODEL_EXE

#include <sys/wait.h>

#include <array>
#include <cmath>
#include <cstdio>
#include <fstream>
#include <nlohmann/json.hpp>
#include <numbers>
#include <string>

#include "plant_models/pkm_dynamics.h"

namespace {

struct Run {
  int code = -1;
  std::string out;
};

Run run(const std::string& args, bool with_stderr = false) {
  const std::string cmd =
      std::string(CCS_PKM_MODEL_EXE) + " " + args + (with_stderr ? " 2>&1" : " 2>/dev/null");
  Run r;
  FILE* p = popen(cmd.c_str(), "r");
  REQUIRE(p != nullptr);
  std::array<char, 4096> buf{};
  std::size_t n = 0;
  while ((n = fread(buf.data(), 1, buf.size(), p)) > 0) r.out.append(buf.data(), n);
  const int status = pclose(p);
  r.code = WIFEXITED(status) ? WEXITSTATUS(status) : -1;  // -1: killed by a signal (SIGABRT)
  return r;
}

// A --machine file holding `text`, removed at the end of the test.
struct MachineFile {
  std::string path;
  explicit MachineFile(const std::string& name, const std::string& text)
      : path("test_pkm_model_app_" + name + ".toml") {
    std::ofstream(path) << text;
  }
  ~MachineFile() { std::remove(path.c_str()); }
};

// Every number in the JSON output is finite: pkm-model prints null for NaN and inf, which must
// only ever happen for J at a singular pose.
bool has_null_outside_J(const nlohmann::json& j, const std::string& key = "") {
  if (j.is_null()) return key != "J";
  if (j.is_structured()) {
    for (auto it = j.begin(); it != j.end(); ++it) {
      if (has_null_outside_J(*it, j.is_object() ? it.key() : key)) return true;
    }
  }
  return false;
}

}  // namespace

TEST_CASE("pkm-model prints the model at a state as JSON, matching the library") {
  const Run r =
      run("--x=0.0212,0.001,-0.0588,0.1,0.785,0.05 --xdot=0.01,0,0,0.2,0.1,0 "
          "--spindle-rpm 60000");
  REQUIRE(r.code == 0);
  const auto j = nlohmann::json::parse(r.out);
  for (const char* key : {"q_a", "phi", "M", "C", "h", "g", "tau_gyro", "Jinv", "J",
                          "kinetic_energy", "potential_energy", "warnings"}) {
    INFO(key);
    CHECK(j.contains(key));
  }
  ccs::Vector6d x, xd;
  x << 0.0212, 0.001, -0.0588, 0.1, 0.785, 0.05;
  xd << 0.01, 0, 0, 0.2, 0.1, 0;
  ccs::PkmData d;
  ccs::evaluate(ccs::Machine{}, x, xd, {60000 * 2 * std::numbers::pi / 60, 0.0}, d);
  for (int i = 0; i < 6; ++i) {
    CHECK(j["q_a"][i].get<double>() == Approx(d.kin.q_a[i]).epsilon(1e-12));
    CHECK(j["tau_gyro"][i].get<double>() == Approx(d.tau_gyro[i]).epsilon(1e-12).margin(1e-300));
    for (int k = 0; k < 6; ++k)
      CHECK(j["M"][i][k].get<double>() == Approx(d.M(i, k)).epsilon(1e-12));
  }
  CHECK(j["kinetic_energy"].get<double>() == Approx(d.kinetic_energy).epsilon(1e-12));
  CHECK(j["warnings"].empty());
  CHECK(j["singularity"]["status"] == "ok");
}

TEST_CASE("pkm-model warns clearly at the hemisphere path's near-singular pose") {
  // sigma = 35.25 deg on Eqs. 56-57 at omega = 0.
  const double s = 35.25 * std::numbers::pi / 180;
  const std::string x = std::to_string(0.03 * std::cos(s)) + ",0," +
                        std::to_string(-0.08 + 0.03 * std::sin(s)) + ",0," +
                        std::to_string(std::numbers::pi / 2 - s) + ",0";
  const Run r = run("--x=" + x);
  REQUIRE(r.code == 0);
  const auto j = nlohmann::json::parse(r.out);
  REQUIRE(j["warnings"].size() == 1);
  CHECK(j["warnings"][0].get<std::string>().find("parallel singularity") != std::string::npos);
  CHECK(j["singularity"]["status"] != "ok");
  const Run r2 = run("--x=" + x, true);
  CHECK(r2.out.find("pkm-model: warning: pose is near a parallel singularity") !=
        std::string::npos);
}

TEST_CASE("pkm-model exits with code 2 and a message for bad arguments and unreachable poses") {
  Run r = run("--x=0.4,0,-0.06,0,0.8,0", true);
  CHECK(r.code == 2);
  CHECK(r.out.find("outside the workspace") != std::string::npos);
  r = run("--x=0,0,-0.06,0,0.8", true);
  CHECK(r.code == 2);
  CHECK(r.out.find("expected 6 comma-separated numbers") != std::string::npos);
  r = run("--x=0,0,-0.06,0,abc,0", true);
  CHECK(r.code == 2);
  r = run("", true);
  CHECK(r.code == 2);
  r = run("--x=0.02,0,-0.06,0,0.8,0 --machine /nonexistent.toml", true);
  CHECK(r.code == 2);
}

TEST_CASE("pkm-model refuses a non-physical --machine file with a located message") {
  // Regression: l_link = 1e300 gave exit 0 with null matrices and energies.
  MachineFile huge("huge", "[machine]\nm_link = 0.3\nl_link = 1e300\n");
  Run r = run("--x=0.0212,0,-0.0588,0,0.785,0 --machine " + huge.path, true);
  CHECK(r.code == 2);
  CHECK(r.out.find(huge.path + ":3:") != std::string::npos);
  CHECK(r.out.find("machine.l_link") != std::string::npos);
  CHECK(r.out.find("[1e-6, 10] m") != std::string::npos);
  CHECK(r.out.find("null") == std::string::npos);
  // Regression: an integer above 2^53 made toml++ return an empty optional, which escaped main
  // as std::bad_optional_access and aborted the process (SIGABRT). It is a number like any
  // other, and this one is far out of range.
  MachineFile big_int("big_int", "[machine]\nm_link = 9007199254740993\n");
  r = run("--x=0.0212,0,-0.0588,0,0.785,0 --machine " + big_int.path, true);
  CHECK(r.code == 2);
  CHECK(r.out.find(big_int.path + ":2:") != std::string::npos);
  CHECK(r.out.find("machine.m_link") != std::string::npos);
  // Beyond int64 toml++ itself refuses the integer, with its line:col.
  MachineFile overflow("overflow", "[machine]\n\nr_base = 18446744073709551615\n");
  r = run("--x=0.0212,0,-0.0588,0,0.785,0 --machine " + overflow.path, true);
  CHECK(r.code == 2);
  CHECK(r.out.find(overflow.path + ":3:") != std::string::npos);
  // In range, an integer is read exactly.
  MachineFile ok("ok", "[machine]\nm_rotor = 1\n");
  r = run("--x=0.0212,0,-0.0588,0,0.785,0 --machine " + ok.path);
  CHECK(r.code == 0);
}

TEST_CASE("pkm-model refuses state arguments outside their bounds (exit 2, never null output)") {
  // Regression: z = 1.7e308 is a finite number and within reach of the sliders, so the model
  // was evaluated, overflowed to inf and printed null matrices and energies with exit 0.
  struct Case {
    const char* args;
    const char* expected;
  };
  for (const Case& c : {
           Case{"--x=0.0212,0,1.7e308,0,0.785,0", "--x: z = 1.7e+308 is outside [-100, 100] m"},
           Case{"--x=-101,0,-0.0588,0,0.785,0", "--x: x = -101 is outside [-100, 100] m"},
           Case{"--x=0.0212,0,-0.0588,7,0.785,0", "--x: alpha = 7 is outside [-2 pi, 2 pi] rad"},
           Case{"--x=0.0212,0,-0.0588,0,0.785,0 --xdot=0,0,1e300,0,0,0",
                "--xdot: z_dot = 1e+300 is outside [-100, 100] m/s"},
           Case{"--x=0.0212,0,-0.0588,0,0.785,0 --xdot=0,0,0,0,0,-1001",
                "--xdot: gamma_dot = -1001 is outside [-1000, 1000] rad/s"},
           Case{"--x=0.0212,0,-0.0588,0,0.785,0 --spindle-rpm 1e300", "--spindle-rpm"},
           Case{"--x=0.0212,0,-0.0588,0,0.785,0 --spindle-rpm=-2e6", "--spindle-rpm"},
           Case{"--x=0.0212,0,-0.0588,0,0.785,0 --spindle-accel 1e8", "--spindle-accel"},
       }) {
    INFO(c.args);
    const Run r = run(c.args, true);
    CHECK(r.code == 2);
    CHECK(r.out.find(c.expected) != std::string::npos);
    CHECK(r.out.find("null") == std::string::npos);
  }
}

TEST_CASE("pkm-model at the bounds of every argument prints finite numbers only") {
  // The largest admissible rates and spindle state at a good pose, a pose near the edge of the
  // reach, and the heaviest, largest admissible machine: exit 0 and no null anywhere (J is
  // finite away from a singularity).
  MachineFile heavy("heavy",
                    "[machine]\nm_carriage = 1e4\nm_rail = 1e4\nm_slider = 1e4\nm_link = 1e4\n"
                    "m_platform = 1e4\nm_rotor = 1e4\nr_link = 10\nt_platform = 10\n"
                    "r_rotor = 10\ngravity = 100\n");
  for (const std::string& args : {
           std::string("--x=0.0212,0,-0.0588,0,0.785,0 --xdot=100,-100,100,1000,-1000,1000 "
                       "--spindle-rpm 1e6 --spindle-accel=-1e7"),
           std::string("--x=0.0212,0,-0.0588,0,0.785,0 --xdot=100,-100,100,1000,-1000,1000 "
                       "--spindle-rpm=-1e6 --spindle-accel 1e7 --machine ") +
               heavy.path,
           std::string("--x=0.0212,0,-100,6.283185307179586,0.785,-6.283185307179586 "
                       "--xdot=1,1,1,1,1,1 --spindle-rpm 250000"),
       }) {
    INFO(args);
    const Run r = run(args);
    REQUIRE(r.code == 0);
    const auto j = nlohmann::json::parse(r.out);
    CHECK_FALSE(has_null_outside_J(j));
    CHECK(j["singularity"]["status"] == "ok");
    for (const auto& row : j["J"])
      for (const auto& e : row) CHECK(e.is_number());
  }
}

TEST_CASE("pkm-model --help states the argument bounds and the exit codes") {
  const Run r = run("--help");
  CHECK(r.code == 0);
  CHECK(r.out.find("|x|, |y|, |z| <= 100 m") != std::string::npos);
  CHECK(r.out.find("<= 2 pi rad") != std::string::npos);
  CHECK(r.out.find("3 numerical failure") != std::string::npos);
}

#endif
