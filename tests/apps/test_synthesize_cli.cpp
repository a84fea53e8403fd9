// End-to-end runs of the `synthesize` executable: exit codes, messages, and that bad input
// writes nothing.
#include <catch2/catch.hpp>

#include "synthesis/exact_lambda.h"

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

// This process's scratch folder, removed with everything in it when the process exits: ctest
// runs each test case in a process of its own, and a folder left per case piles up in /tmp.
class ScratchRoot {
 public:
  ScratchRoot() : path_(fs::temp_directory_path() / ("ccs_cli_" + std::to_string(::getpid()))) {}
  ScratchRoot(const ScratchRoot&) = delete;
  ScratchRoot& operator=(const ScratchRoot&) = delete;
  ~ScratchRoot() {
    std::error_code ignored;  // a destructor at exit has nobody to report to
    fs::remove_all(path_, ignored);
  }
  const fs::path& path() const { return path_; }

 private:
  fs::path path_;
};

fs::path scratch(const std::string& name) {
  static const ScratchRoot root;
  const fs::path p = root.path() / name;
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
  const std::string cmd =
      std::string(CCS_SYNTHESIZE_EXE) + " " + args + " >" + out.string() + " 2>" + err.string();
  const int status = std::system(cmd.c_str());
  Run r{WIFEXITED(status) ? WEXITSTATUS(status) : -1, slurp(err), slurp(out)};
  fs::remove(out);
  fs::remove(err);
  return r;
}

std::string example(const std::string& name) {
  return std::string(CCS_SOURCE_DIR) + "/examples/" + name;
}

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

TEST_CASE(
    "synthesize on the default spec writes the four outputs and a design.json with the required "
    "keys") {
  const fs::path d = scratch("default");
  const Run r =
      run(example("mmt_3pprs.toml") + " -o " + (d / "out").string() + " --quiet --no-verify", d);
  INFO(r.err);
  REQUIRE((r.code == 0 || r.code == 1));
  for (const char* f : {"report.md", "design.json", "gains.json", "gains.h"})
    CHECK(fs::exists(d / "out" / f));
  const auto j = nlohmann::json::parse(slurp(d / "out" / "design.json"));
  for (const char* k : {"spec_file", "plant", "specs", "samples", "lp", "combined", "tool_version"})
    CHECK(j.contains(k));
  CHECK(j["samples"].size() == 5);
  CHECK(j["combined"].contains("exact"));
  CHECK(j["combined"]["controller"].contains("order"));
  CHECK((r.code == 0) == j["combined"]["meets_all"].get<bool>());
}

TEST_CASE(
    "the default spec (the paper's case taken further) sets its three answers side by side, "
    "each with margin and verdict") {
  const fs::path d = scratch("default_answers");
  const Run r = run(
      example("mmt_3pprs_generated.toml") + " -o " + (d / "out").string() + " --quiet --no-verify",
      d);
  INFO(r.err);
  REQUIRE(r.code == 0);
  const auto j = nlohmann::json::parse(slurp(d / "out" / "design.json"));
  REQUIRE(j["answers"].size() == 3);
  // The Table II samples: K1 alone, no margin, and nothing better among their mixes.
  CHECK(j["answers"][0]["answer"] == "given samples");
  CHECK(j["answers"][0]["weights"] == "K1 = 1");
  CHECK(j["answers"][0]["worst_normalized"].get<double>() == Approx(1.0).epsilon(1e-6));
  CHECK(j["given_samples"]["exact_lower_bound"].get<double>() >= 1.0 - 1e-6);
  // K* from the generated samples meets every spec with margin; the diagonal PD gain (a local
  // search from K*'s DC gain) has its margin and the verdict that margin gives.
  CHECK(j["answers"][1]["answer"] == "K*");
  CHECK(j["answers"][1]["meets_all"] == true);
  CHECK(j["answers"][1]["margin"].get<double>() > 0.005);
  CHECK(j["answers"][2]["answer"] == "structured gain (diagonal_pd)");
  CHECK(j["answers"][2]["meets_all"] == (j["answers"][2]["margin"].get<double>() >= 0.0));
  const std::string md = slurp(d / "out" / "report.md");
  CHECK_THAT(md, Catch::Contains("## The answers side by side") &&
                     Catch::Contains("On the given samples alone no mix does better than K1 = 1") &&
                     Catch::Contains("The target margin of 5 % ([samples] target_margin) is not "
                                     "reached"));
}

// The default spec with a short verification (0.5 s of machine time, two sweep points): the
// full default takes ~20 s and runs once in CI's smoke check.
std::string short_verification_spec() {
  std::string t = slurp(example("mmt_3pprs.toml"));
  t = replace(t, "duration_s = 4.0", "duration_s = 0.5");
  t = replace(t, "spindle_sweep_rpm = [0.0, 50000.0, 100000.0, 150000.0, 200000.0, 250000.0]",
              "spindle_sweep_rpm = [0.0, 250000.0]\ntable_v = false");
  return t;
}

TEST_CASE("the same spec, verification included, gives a byte-identical design.json twice") {
  const fs::path d = scratch("determinism");
  { std::ofstream(d / "spec.toml") << short_verification_spec(); }
  const std::string spec = (d / "spec.toml").string();
  REQUIRE(run(spec + " -o " + (d / "a").string() + " --quiet", d).code == 0);
  REQUIRE(run(spec + " -o " + (d / "b").string() + " --quiet", d).code == 0);
  const std::string a = slurp(d / "a" / "design.json");
  CHECK(a == slurp(d / "b" / "design.json"));
  const auto j = nlohmann::json::parse(a);
  REQUIRE(j.contains("verification"));
  const auto& v = j["verification"];
  for (const char* k :
       {"max_contour_error_true", "rms_contour_error_true", "max_contour_error_estimated",
        "max_lag_error", "peak_task_force", "peak_task_torque", "peak_actuator", "saturated_ticks",
        "gyro_to_control_torque_ratio", "servo_rate_hz", "duration_s"})
    CHECK(v.contains(k));
  CHECK(v["status"] == "passed");
  CHECK(v["peak_actuator"].size() == 6);
  CHECK(v["duration_s"].get<double>() == Approx(0.5));
  CHECK(v["servo_rate_hz"].get<double>() == 50000.0);
  CHECK(v["max_contour_error_true"].get<double>() < 1e-6);
  // The default's [verification.plant]: a machine and its mirror image, both simulated.
  REQUIRE(v["plants"].size() == 2);
  CHECK(v["kstar_other_plants"].size() == 1);
  CHECK(v["sampled_loop"]["stable"].get<bool>());
  CHECK(v["sampled_loop"]["spectral_radius"].get<double>() < 1.0);
  CHECK(v["max_lag_error_true"].get<double>() > 0.0);
  CHECK(v["step_halving"]["relative_change_of_max_contour_error"].get<double>() < 0.01);
  CHECK(v["studies"]["spindle_sweep"].size() == 2);
  for (const char* f : {"path.svg", "contour_error.svg", "gyro_torque.svg", "spindle_sweep.svg",
                        "contour_vs_axial.svg"})
    CHECK(fs::exists(d / "a" / f));
  CHECK_FALSE(fs::exists(d / "a" / "table_v.svg"));  // that study was switched off
  CHECK_THAT(slurp(d / "a" / "report.md"), Catch::Contains("## Nonlinear verification"));
}

TEST_CASE(
    "a K* that misses the exact recovery check gives exit 1 and a report that says so, not exit "
    "3 with nothing written") {
  const fs::path d = scratch("kstar_inexact");
  const Run r =
      run(std::string(CCS_SOURCE_DIR) +
              "/tests/synthesis/data/kstar_recovery_inexact_sampled.toml --no-verify -o " +
              (d / "out").string(),
          d);
  CHECK(r.code == 1);
  const auto j = nlohmann::json::parse(slurp(d / "out" / "design.json"));
  CHECK_FALSE(j["meets_all"].get<bool>());
  CHECK_FALSE(j["combined"]["recovered_exactly"].get<bool>());
  CHECK_THAT(j["combined"]["recovery_message"].get<std::string>(),
             Catch::Contains("above the tolerance 1e-09"));
  CHECK_THAT(slurp(d / "out" / "report.md"), Catch::Contains("K* could not be recovered exactly"));
  CHECK(fs::exists(d / "out" / "gains.json"));
}

TEST_CASE("a verification that fails its own limit makes the exit code 1 and the report says so") {
  const fs::path d = scratch("verification_limit");
  {
    std::ofstream(d / "spec.toml") << replace(
        short_verification_spec(), "max_contour_error_m = 1e-6", "max_contour_error_m = 1e-12");
  }
  const Run r = run((d / "spec.toml").string() + " -o " + (d / "out").string(), d);
  CHECK(r.code == 1);
  CHECK_THAT(r.out, Catch::Contains("fails its limits"));
  const auto j = nlohmann::json::parse(slurp(d / "out" / "design.json"));
  CHECK(j["verification"]["status"] == "failed_limits");
  CHECK_FALSE(j["verification"]["limits"][0]["ok"].get<bool>());
  CHECK_THAT(slurp(d / "out" / "report.md"), Catch::Contains("The exit code is 1"));
}

TEST_CASE(
    "the paper's exact path is refused before simulating, naming the times and poses near the "
    "singularity") {
  const fs::path d = scratch("paper_path");
  const Run r = run(example("mmt_3pprs_paper_path.toml") + " -o " + (d / "out").string(), d);
  CHECK(r.code == 1);
  CHECK_THAT(r.out, Catch::Contains("not simulated") && Catch::Contains("t = 0.880") &&
                        Catch::Contains("54.7"));
  const auto j = nlohmann::json::parse(slurp(d / "out" / "design.json"));
  CHECK(j["verification"]["status"] == "refused_singular");
  CHECK(j["verification"]["path"]["min_singularity_margin"].get<double>() < 1e-3);
  CHECK_FALSE(j["verification"].contains("max_contour_error_true"));
}

TEST_CASE("bad verification settings exit 2 and write nothing") {
  const fs::path d = scratch("bad_verification");
  {
    std::ofstream(d / "spec.toml") << replace(slurp(example("mmt_3pprs.toml")),
                                              "sigma_centre_deg = 46.0", "sigma_centre_deg = 88.0");
  }
  const Run r = run((d / "spec.toml").string() + " -o " + (d / "out").string(), d);
  CHECK(r.code == 2);
  CHECK_THAT(r.err, Catch::Contains("verification.hemisphere") && Catch::Contains("spec.toml:"));
  CHECK_FALSE(fs::exists(d / "out"));
}

TEST_CASE("an existing output folder keeps files the tool did not write") {
  const fs::path d = scratch("foreign");
  fs::create_directories(d / "out");
  { std::ofstream(d / "out" / "my_notes.txt") << "keep me"; }
  REQUIRE(run(example("mmt_3pprs.toml") + " -o " + (d / "out").string() + " --quiet --no-verify", d)
              .code <= 1);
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
      {"typo in a key", replace(base, "servo_rate_hz", "servo_rate_Hz"),
       "did you mean 'servo_rate_hz'"},
      {"wrong type", replace(base, "m_eff = 1.94   #", "m_eff = \"heavy\"   #"),
       "plant.m_eff: expected a number"},
      {"negative threshold", replace(base, "max = 3.46", "max = -3.46"),
       "specs[0].max: must be >= 0"},
      {"unknown channel",
       replace(base, "outputs = [\"f_t\", \"f_n\", \"f_b\"]",
               "outputs = [\"f_t\", \"f_n\", \"f_z\"]"),
       "unknown z channel 'f_z'"},
      {"wrong matrix size", replace(base, "[0, 0, 10e6, 0, 0, 5e4]]", "[0, 0, 10e6, 0, 5e4]]"),
       "controllers[0].gain"},
      {"syntax", replace(base, "[design]", "[design"), "TOML syntax error"},
  };
  for (const auto& c : cases) {
    INFO(c.what);
    const fs::path d = scratch(std::string("bad_") + std::to_string(&c - cases.data()));
    { std::ofstream(d / "spec.toml") << c.text; }
    const Run r = run((d / "spec.toml").string() + " -o " + (d / "out").string(), d);
    CHECK(r.code == 2);
    CHECK_THAT(r.err,
               Catch::Contains(c.fragment) && Catch::Contains((d / "spec.toml").string() + ":"));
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
  const Run r =
      run(example("lqr_contour_mix.toml") + " -o " + (d / "out").string() + " --quiet", d);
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

TEST_CASE(
    "the pkm_linearized example designs on the linearized machine and reports the mass mismatch") {
  const fs::path d = scratch("linearized");
  const Run r =
      run(example("mmt_3pprs_linearized.toml") + " -o " + (d / "out").string() + " --quiet", d);
  INFO(r.err);
  REQUIRE(r.code == 0);
  const auto j = nlohmann::json::parse(slurp(d / "out" / "design.json"));
  REQUIRE(j.contains("linearization"));
  // every mass x 1.08 scales M by 1.08: B_u = -I / 1.08, perturbation 1 - 1/1.08
  CHECK(j["linearization"]["max_input_perturbation"].get<double>() ==
        Approx(1.0 - 1.0 / 1.08).epsilon(1e-6));
  CHECK(j["linearization"]["points"].size() == 4);
  CHECK(j["plant"]["kind"] == "pkm_linearized");
  CHECK_THAT(slurp(d / "out" / "report.md"), Catch::Contains("### Linearization check"));
}

TEST_CASE(
    "no stabilizing sample with a [verification] table: exit 1, the report is written and says "
    "why") {
  const fs::path d = scratch("no_sample");
  std::string t = short_verification_spec();
  // keep only K1 and make it destabilizing (negative lag stiffness)
  t = replace(t, "gain = [[2e6, 0, 0, 1e4, 0, 0],", "gain = [[-2e6, 0, 0, 1e4, 0, 0],");
  t = replace(t, "paper_comparison = true", "paper_comparison = false");  // needs K1..K5
  for (const char* k : {"K2", "K3", "K4", "K5"}) {
    const auto pos = t.find(std::string("[[controllers]]\nname = \"") + k + "\"");
    REQUIRE(pos != std::string::npos);
    t.erase(pos, t.find("\n[[", pos + 2) + 1 - pos);  // up to the next table header
  }
  { std::ofstream(d / "spec.toml") << t; }
  const Run r = run((d / "spec.toml").string() + " -o " + (d / "out").string(), d);
  INFO(r.err);
  CHECK(r.code == 1);
  CHECK(fs::exists(d / "out" / "report.md"));
  CHECK_THAT(slurp(d / "out" / "report.md"),
             Catch::Contains("No sample controller gives a usable closed loop"));
  const auto j = nlohmann::json::parse(slurp(d / "out" / "design.json"));
  CHECK(j["verification"]["status"] == "not_simulated");  // was "?" (a switch missed the case)
}

// ---- Hard but legal inputs give a report; spec-only errors are found by --check, located ----

namespace {

// `base` with each (from, to) replaced once, written to DIR/spec.toml; returns its path.
std::string write_spec(const fs::path& d, std::string text,
                       const std::vector<std::pair<std::string, std::string>>& edits) {
  for (const auto& [from, to] : edits) text = replace(text, from, to);
  { std::ofstream(d / "spec.toml") << text; }
  return (d / "spec.toml").string();
}

}  // namespace

TEST_CASE(
    "a lightly damped sample (lag K_d = 0.1) no longer aborts the design: the report is written") {
  const fs::path d = scratch("light");
  const std::string spec = write_spec(d, slurp(example("mmt_3pprs.toml")),
                                      {{"[[2e6, 0, 0, 1e4, 0, 0],", "[[2e6, 0, 0, 0.1, 0, 0],"}});
  const Run r = run(spec + " -o " + (d / "out").string() + " --no-verify --quiet", d);
  INFO(r.err);
  CHECK((r.code == 0 || r.code == 1));
  const auto j = nlohmann::json::parse(slurp(d / "out" / "design.json"));
  // K1's lag step peak is certified, not skipped: about 1/sqrt(1 - zeta^2) (1 + exp(-pi zeta)).
  const auto& k1 = j["samples"][0];
  CHECK(k1["name"] == "K1");
  CHECK(k1["usable"].get<bool>());
  // The exact-lambda search ends by itself (converged, or stalled at the measures' own
  // certification gap), not by its evaluation cap: it used to propose the same point 80 times.
  const auto& ex = j["exact_lambda"];
  CHECK((ex["converged"].get<bool>() || ex["stalled"].get<bool>()));
  CHECK(ex["iterations"].get<int>() < ccs::kExactLambdaMaxIter);
}

TEST_CASE(
    "a marginal sample (poles -5e-10 +- 1414i) is left out with its reason, and the run goes on") {
  const fs::path d = scratch("marginal");
  const std::string spec = write_spec(d, slurp(example("mmt_3pprs.toml")),
                                      {{"[[2e6, 0, 0, 1e4, 0, 0],", "[[2e6, 0, 0, 1e-9, 0, 0],"}});
  const Run r = run(spec + " -o " + (d / "out").string() + " --no-verify --quiet", d);
  INFO(r.err);
  CHECK((r.code == 0 || r.code == 1));
  const std::string report = slurp(d / "out" / "report.md");
  CHECK_THAT(report, Catch::Contains("K1: the closed loop is not internally stable: marginally "
                                     "stable modes at s = -5e-10+1414.21j"));
  const auto j = nlohmann::json::parse(slurp(d / "out" / "design.json"));
  CHECK_FALSE(j["samples"][0]["usable"].get<bool>());
  CHECK(j["samples"][1]["usable"].get<bool>());
}

TEST_CASE("thresholds of 1e12 and 1e-50 on the default spec solve the LP (exit 0 or 1, not 3)") {
  for (const char* threshold : {"1e12", "1e-50", "1e8", "1e-12"}) {
    INFO(threshold);
    const fs::path d = scratch(std::string("threshold_") + threshold);
    const std::string spec = write_spec(d, slurp(example("mmt_3pprs.toml")),
                                        {{"max = 1e-7", std::string("max = ") + threshold}});
    const Run r = run(spec + " -o " + (d / "out").string() + " --no-verify --quiet", d);
    INFO(r.err);
    CHECK((r.code == 0 || r.code == 1));
    const auto j = nlohmann::json::parse(slurp(d / "out" / "design.json"));
    CHECK(j["lp"].contains("status"));
  }
}

TEST_CASE(
    "the check mode finds what the design would refuse, located: an H2 spec on a feedthrough map") {
  const fs::path d = scratch("check_h2_feedthrough");
  const std::string spec =
      write_spec(d, slurp(example("two_mass_servo.toml")),
                 {{"domain = \"sampled\"", "domain = \"continuous\""},
                  {"D_zu = [[0], [1]]", "D_zu = [[0], [1]]\nD_zw = [[0], [1]]"},
                  {"inputs = [\"f_load\"]\noutputs = [\"x_load\"]\nmax = 1e-2",
                   "inputs = [\"f_load\"]\noutputs = [\"f_motor\"]\nmax = 1e-2"}});
  for (const char* mode : {" --check", ""}) {
    INFO(mode);
    const Run r = run(spec + mode + " -o " + (d / "out").string(), d);
    CHECK(r.code == 2);
    CHECK_THAT(r.err, Catch::Contains(spec + ":") && Catch::Contains("specs[1].measure") &&
                          Catch::Contains("direct feedthrough") && Catch::Contains("gentle"));
    CHECK_FALSE(fs::exists(d / "out"));
  }
  // On the sampled loop the same H2 spec is finite (a held sequence has finite power): accepted.
  const fs::path ds = scratch("sampled_h2_feedthrough");
  const std::string sampled =
      write_spec(ds, slurp(example("two_mass_servo.toml")),
                 {{"D_zu = [[0], [1]]", "D_zu = [[0], [1]]\nD_zw = [[0], [1]]"},
                  {"inputs = [\"f_load\"]\noutputs = [\"x_load\"]\nmax = 1e-2",
                   "inputs = [\"f_load\"]\noutputs = [\"f_motor\"]\nmax = 1e-2"}});
  const Run rs = run(sampled + " -o " + (ds / "out").string() + " --quiet", ds);
  INFO(rs.err);
  CHECK((rs.code == 0 || rs.code == 1));
  const auto j = nlohmann::json::parse(slurp(ds / "out" / "design.json"));
  CHECK(j["samples"][0]["sampled"]["load_rms"].is_number());
}

TEST_CASE(
    "the paper comparison is switched on by its key only, and refuses a spec without the "
    "five Table II samples, located") {
  const fs::path d = scratch("paper_key");
  // Without the key, no comparison (whatever the sample names).
  const std::string off = write_spec(d, slurp(example("mmt_3pprs.toml")),
                                     {{"paper_comparison = true", "paper_comparison = false"}});
  const Run a = run(off + " -o " + (d / "off").string() + " --no-verify --quiet", d);
  INFO(a.err);
  CHECK((a.code == 0 || a.code == 1));
  CHECK(slurp(d / "off" / "report.md").find("Comparison with the paper") == std::string::npos);
  // With the key and four samples: a located error.
  const fs::path d2 = scratch("paper_key_four");
  std::string t = slurp(example("mmt_3pprs.toml"));
  const auto pos = t.find("[[controllers]]\nname = \"K5\"");
  REQUIRE(pos != std::string::npos);
  t.erase(pos, t.find("\n[[", pos + 2) + 1 - pos);
  { std::ofstream(d2 / "spec.toml") << t; }
  const Run b = run((d2 / "spec.toml").string() + " --check", d2);
  CHECK(b.code == 2);
  CHECK_THAT(b.err, Catch::Contains("outputs.paper_comparison") &&
                        Catch::Contains("five Table II samples"));
}

TEST_CASE("an LQR sample on a plant it cannot stabilize is a located error under --check") {
  const fs::path d = scratch("check_unstabilizable");
  const std::string spec =
      write_spec(d, slurp(example("two_mass_servo.toml")),
                 {{"B_u = [[0], [0], [1], [0]]", "B_u = [[0], [0], [0], [0]]"}});
  const Run r = run(spec + " --check", d);
  CHECK(r.code == 2);
  CHECK_THAT(r.err, Catch::Contains(spec + ":39:") && Catch::Contains("controllers[0].lqr") &&
                        Catch::Contains("not stabilizable"));
}

TEST_CASE("bad design names, servo rates and a directory as SPEC are located errors (exit 2)") {
  const std::string base = slurp(example("mmt_3pprs.toml"));
  struct Case {
    const char* what;
    std::pair<std::string, std::string> edit;
    const char* fragment;
  };
  const std::vector<Case> cases = {
      {"servo rate 5e-324",
       {"servo_rate_hz = 50000.0", "servo_rate_hz = 5e-324"},
       ":29:17: design.servo_rate_hz: must be between"},
      {"design name ..", {"name = \"mmt_3pprs\"", "name = \"..\""}, ":28:8: design.name"},
      {"design name with a slash",
       {"name = \"mmt_3pprs\"", "name = \"a/b\""},
       ":28:8: design.name"},
      {"duration 1e12 s", {"duration_s = 4.0", "duration_s = 1e12"}, "verification.duration_s"},
  };
  for (const auto& c : cases) {
    INFO(c.what);
    const fs::path d = scratch("located");
    const std::string spec = write_spec(d, base, {c.edit});
    for (const char* mode : {" --check", ""}) {
      const Run r = run(spec + mode, d);  // without -o: out/<name> next to the working directory
      CHECK(r.code == 2);
      CHECK_THAT(r.err, Catch::Contains(spec) && Catch::Contains(c.fragment));
    }
  }
  const fs::path d = scratch("directory_spec");
  const Run r = run(d.string(), d);
  CHECK(r.code == 2);
  CHECK_THAT(r.err, Catch::Contains("is a directory, not a spec file"));
}

TEST_CASE(
    "a negligible weight is pruned: the linearized example's K* is static in the continuous "
    "domain") {
  const fs::path d = scratch("pruned");
  const std::string spec = write_spec(d, slurp(example("mmt_3pprs_linearized.toml")),
                                      {{"domain = \"sampled\"", "domain = \"continuous\""}});
  const Run r = run(spec + " -o " + (d / "out").string() + " --quiet", d);
  INFO(r.err);
  REQUIRE(r.code == 0);
  const auto j = nlohmann::json::parse(slurp(d / "out" / "design.json"));
  CHECK(j["combined"]["controller"]["static"].get<bool>());
  for (const auto& [name, l] : j["lp"]["lambda"].items()) {
    INFO(name);
    const double v = l.get<double>();
    CHECK((v == 0.0 || v >= 1e-4));
  }
}

TEST_CASE("a [verification] without limits says 'simulated, no limits set', not 'verified'") {
  const fs::path d = scratch("no_limits");
  std::string t = short_verification_spec();
  const auto from = t.find("[verification.limits]"), to = t.find("[verification.studies]");
  REQUIRE((from != std::string::npos && to != std::string::npos && from < to));
  t.erase(from, to - from);
  const std::string spec = write_spec(d, t, {});
  const Run r = run(spec + " -o " + (d / "out").string(), d);
  INFO(r.err);
  CHECK_THAT(r.out, Catch::Contains("no limits set"));
  CHECK_THAT(r.out, !Catch::Contains("K* verified"));
}

TEST_CASE("the figure-eight example verifies K* through the path's inflections (exit 0)") {
  const fs::path d = scratch("figure_eight");
  const Run r =
      run(example("mmt_3pprs_figure_eight.toml") + " -o " + (d / "out").string() + " --quiet", d);
  INFO(r.err);
  REQUIRE(r.code == 0);
  const auto j = nlohmann::json::parse(slurp(d / "out" / "design.json"));
  CHECK(j["verification"]["path"]["kind"] == "figure_eight");
  CHECK(j["verification"]["status"] == "passed");
  CHECK(j["verification"]["contour_search_failures"].get<int>() == 0);
}

TEST_CASE(
    "a line at Euler angles (0, 0, 0) is refused with advice about the tool orientation, and the "
    "report is written (it used to exit 2 on an empty figure panel)") {
  const fs::path d = scratch("line_000");
  std::string t = slurp(example("mmt_3pprs.toml"));
  const auto from = t.find("[verification]"), to = t.find("[verification.limits]");
  REQUIRE((from != std::string::npos && to != std::string::npos));
  t = t.substr(0, from) +
      "[verification]\npath = \"line\"\n\n[verification.line]\neuler_deg = [0, 0, 0]\n\n" +
      t.substr(to);
  { std::ofstream(d / "spec.toml") << t; }
  const Run r = run((d / "spec.toml").string() + " -o " + (d / "out").string(), d);
  INFO(r.err);
  CHECK(r.code == 1);
  const auto j = nlohmann::json::parse(slurp(d / "out" / "design.json"));
  CHECK(j["verification"]["status"] == "refused_singular");
  CHECK_THAT(j["verification"]["message"].get<std::string>(),
             Catch::Contains("euler_deg") && !Catch::Contains("sigma centre"));
}

TEST_CASE(
    "synthesize --json prints the verdict summary a script reads, --progress writes plain "
    "progress lines to "
    "a log, and --quiet silences both") {
  const fs::path d = scratch("json_progress");
  { std::ofstream(d / "spec.toml") << short_verification_spec(); }
  const std::string spec = (d / "spec.toml").string();
  const Run r = run(spec + " -o " + (d / "out").string() + " --json --progress", d);
  INFO(r.err);
  REQUIRE((r.code == 0 || r.code == 1));
  const auto j = nlohmann::json::parse(r.out);  // stdout is the JSON and nothing else
  CHECK(j["exit_code"] == r.code);
  const auto design = nlohmann::json::parse(slurp(d / "out" / "design.json"));
  CHECK(j["meets_all"] == design["meets_all"]);
  CHECK(j["verdict"] == design["verdict"]);
  CHECK(j["verification"]["passed"] == design["verification"]["passed"]);
  CHECK(j["lambda"]["K1"].get<double>() == design["combined"]["lambda"]["K1"].get<double>());
  CHECK(j["files"].size() >= 4);
  // stderr is not a terminal here: --progress gives plain lines with percentages, ending at 100.
  CHECK_THAT(r.err, Catch::Contains("verification:   0 %") &&
                        Catch::Contains("verification: 100 % done") && !Catch::Contains("\r"));
  // --quiet: nothing on stderr, even with --progress; an error under --json is JSON too.
  const Run q = run(spec + " -o " + (d / "q").string() + " --quiet --progress --no-verify", d);
  CHECK(q.err.empty());
  CHECK(q.out.empty());
  const Run bad = run((d / "missing.toml").string() + " --json", d);
  CHECK(bad.code == 2);
  const auto e = nlohmann::json::parse(bad.out);
  CHECK(e["exit_code"] == 2);
  CHECK_THAT(e["error"].get<std::string>(), Catch::Contains("missing.toml"));
}

TEST_CASE(
    "synthesize --campaign refuses what it cannot run (no verification table, --no-verify, N < 1): "
    "exit 2 "
    "and nothing written") {
  const fs::path d = scratch("campaign_args");
  const std::string out = " -o " + (d / "out").string();
  // examples/two_mass_servo.toml is a state_space plant: no [verification] path to run.
  const Run a = run(example("two_mass_servo.toml") + " --campaign 3" + out, d);
  CHECK(a.code == 2);
  CHECK_THAT(a.err, Catch::Contains("--campaign") && Catch::Contains("[verification]"));
  const Run b = run(example("mmt_3pprs.toml") + " --campaign 3 --no-verify" + out, d);
  CHECK(b.code == 2);
  CHECK_THAT(b.err, Catch::Contains("--no-verify"));
  const Run c = run(example("mmt_3pprs.toml") + " --campaign 0" + out, d);
  CHECK(c.code == 2);
  CHECK_FALSE(fs::exists(d / "out"));
}
