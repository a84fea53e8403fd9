// End-to-end runs of the `synthesize` executable: exit codes, messages, and that bad input
// writes nothing.
#include <catch2/catch.hpp>

#include <sys/wait.h>
#include <unistd.h>

#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <string>

#include <nlohmann/json.hpp>

namespace fs = std::filesystem;

namespace {

struct Run {
  int code;
  std::string err;
  std::string out;
};

fs::path scratch(const std::string& name) {
  const fs::path p = fs::temp_directory_path() / ("ccs_cli_" + std::to_string(::getpid())) / name;
  fs::remove_all(p);
  fs::create_directories(p);
  return p;
}

std::string slurp(const fs::path& p) {
  std::ifstream in(p, std::ios::binary);
  std::ostringstream s;
  s << in.rdbuf();
  return s.str();
}

Run run(const std::string& args, const fs::path& dir) {
  const fs::path out = dir / "stdout.txt", err = dir / "stderr.txt";
  const std::string cmd = std::string(CCS_SYNTHESIZE_EXE) + " " + args + " >" + out.string() + " 2>" + err.string();
  const int status = std::system(cmd.c_str());
  Run r{WIFEXITED(status) ? WEXITSTATUS(status) : -1, slurp(err), slurp(out)};
  fs::remove(out);
  fs::remove(err);
  return r;
}

std::string example(const std::string& name) { return std::string(CCS_SOURCE_DIR) + "/examples/" + name; }

std::string replace(std::string text, const std::string& from, const std::string& to) {
  const auto pos = text.find(from);
  REQUIRE(pos != std::string::npos);
  return text.replace(pos, from.size(), to);
}

}  // namespace

TEST_CASE("synthesize --version and --help exit 0") {
  const fs::path d = scratch("version");
  CHECK(run("--version", d).code == 0);
  const Run h = run("--help", d);
  CHECK(h.code == 0);
  CHECK_THAT(h.out, Catch::Contains("Exit codes"));
}

TEST_CASE("synthesize on the default spec writes the four outputs and a design.json with the required keys") {
  const fs::path d = scratch("default");
  const Run r = run(example("mmt_3pprs.toml") + " -o " + (d / "out").string() + " --quiet", d);
  INFO(r.err);
  REQUIRE((r.code == 0 || r.code == 1));
  for (const char* f : {"report.md", "design.json", "gains.json", "gains.h"}) CHECK(fs::exists(d / "out" / f));
  const auto j = nlohmann::json::parse(slurp(d / "out" / "design.json"));
  for (const char* k : {"spec_file", "plant", "specs", "samples", "lp", "combined", "tool_version"}) CHECK(j.contains(k));
  CHECK(j["samples"].size() == 5);
  CHECK(j["combined"].contains("exact"));
  CHECK(j["combined"]["controller"].contains("order"));
  CHECK((r.code == 0) == j["combined"]["meets_all"].get<bool>());
}

TEST_CASE("the same spec gives a byte-identical design.json twice") {
  const fs::path d = scratch("determinism");
  REQUIRE(run(example("mmt_3pprs.toml") + " -o " + (d / "a").string() + " --quiet", d).code <= 1);
  REQUIRE(run(example("mmt_3pprs.toml") + " -o " + (d / "b").string() + " --quiet", d).code <= 1);
  CHECK(slurp(d / "a" / "design.json") == slurp(d / "b" / "design.json"));
}

TEST_CASE("an existing output folder keeps files the tool did not write") {
  const fs::path d = scratch("foreign");
  fs::create_directories(d / "out");
  { std::ofstream(d / "out" / "my_notes.txt") << "keep me"; }
  REQUIRE(run(example("mmt_3pprs.toml") + " -o " + (d / "out").string() + " --quiet", d).code <= 1);
  CHECK(slurp(d / "out" / "my_notes.txt") == "keep me");
  CHECK(fs::exists(d / "out" / "design.json"));
}

TEST_CASE("bad input exits 2 with a located message and writes nothing") {
  const std::string base = slurp(example("mmt_3pprs.toml"));
  struct Case {
    const char* what;
    std::string text;
    const char* fragment;
  };
  const std::vector<Case> cases = {
      {"typo in a key", replace(base, "servo_rate_hz", "servo_rate_Hz"), "did you mean 'servo_rate_hz'"},
      {"wrong type", replace(base, "m_eff = 1.94   #", "m_eff = \"heavy\"   #"), "plant.m_eff: expected a number"},
      {"negative threshold", replace(base, "max = 3.46", "max = -3.46"), "specs[0].max: must be >= 0"},
      {"unknown channel", replace(base, "outputs = [\"f_t\", \"f_n\", \"f_b\"]", "outputs = [\"f_t\", \"f_n\", \"f_z\"]"),
       "unknown z channel 'f_z'"},
      {"wrong matrix size", replace(base, "[0, 0, 10e6, 0, 0, 5e4]]", "[0, 0, 10e6, 0, 5e4]]"), "controllers[0].gain"},
      {"syntax", replace(base, "[design]", "[design"), "TOML syntax error"},
  };
  for (const auto& c : cases) {
    INFO(c.what);
    const fs::path d = scratch(std::string("bad_") + std::to_string(&c - cases.data()));
    { std::ofstream(d / "spec.toml") << c.text; }
    const Run r = run((d / "spec.toml").string() + " -o " + (d / "out").string(), d);
    CHECK(r.code == 2);
    CHECK_THAT(r.err, Catch::Contains(c.fragment) && Catch::Contains((d / "spec.toml").string() + ":"));
    CHECK_FALSE(fs::exists(d / "out"));
    // nothing else appeared beside the spec either
    int entries = 0;
    for ([[maybe_unused]] auto& e : fs::directory_iterator(d)) ++entries;
    CHECK(entries == 1);
  }
}

TEST_CASE("synthesize --check validates without writing, and a missing file exits 2") {
  const fs::path d = scratch("check");
  CHECK(run(example("mmt_3pprs.toml") + " --check -o " + (d / "out").string(), d).code == 0);
  CHECK_FALSE(fs::exists(d / "out"));
  const Run r = run((d / "missing.toml").string(), d);
  CHECK(r.code == 2);
  CHECK_THAT(r.err, Catch::Contains("missing.toml") && Catch::Contains("cannot open"));
  CHECK(run("--no-such-flag", d).code == 2);
}

TEST_CASE("the LQR example needs the combination: no sample meets every spec, K* does (exit 0)") {
  const fs::path d = scratch("lqr_mix");
  const Run r = run(example("lqr_contour_mix.toml") + " -o " + (d / "out").string() + " --quiet", d);
  INFO(r.err);
  REQUIRE(r.code == 0);
  const auto j = nlohmann::json::parse(slurp(d / "out" / "design.json"));
  for (const auto& s : j["samples"]) {
    bool all = true;
    for (const auto& [k, v] : s["meets"].items()) all = all && v.get<bool>();
    CHECK_FALSE(all);
  }
  CHECK(j["combined"]["meets_all"].get<bool>());
  CHECK_FALSE(j["combined"]["controller"]["static"].get<bool>());
  CHECK(j["combined"]["controller"]["order"].get<int>() > 0);
  CHECK(j["combined"]["closed_loop_max_real_pole"].get<double>() < 0.0);
  CHECK(j["combined"]["combination_error"].get<double>() <= 1e-9);
  for (const auto& [k, v] : j["combined"]["exact"].items())
    CHECK(v.get<double>() <= j["combined"]["bound"][k].get<double>() * (1.0 + 1e-9));
}

TEST_CASE("the state_space example (a two-mass servo, not the PKM) synthesizes a verified K*") {
  const fs::path d = scratch("two_mass");
  const Run r = run(example("two_mass_servo.toml") + " -o " + (d / "out").string() + " --quiet", d);
  INFO(r.err);
  REQUIRE(r.code == 0);
  const auto j = nlohmann::json::parse(slurp(d / "out" / "design.json"));
  CHECK(j["plant"]["kind"] == "state_space");
  CHECK(j["samples"].size() == 3);
  CHECK(j["combined"]["meets_all"].get<bool>());
  CHECK(j["lp"]["status"] == "feasible");
}
