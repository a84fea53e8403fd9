// End-to-end test of the pkm-model tool (built when apps/pkm_model.cpp exists).
#include <catch2/catch.hpp>

#ifdef CCS_PKM_MODEL_EXE

#include <sys/wait.h>

#include <array>
#include <cmath>
#include <cstdio>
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
  r.code = WIFEXITED(status) ? WEXITSTATUS(status) : -1;
  return r;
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

#endif
