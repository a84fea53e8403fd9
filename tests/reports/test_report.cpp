#include <fmt/format.h>
#include <catch2/catch.hpp>

#include <algorithm>
#include <sstream>
#include <string>
#include <vector>

#include "reports/reports.h"

namespace reports_test {
const ccs::SpecFile& spec_of(const std::string& which);
const ccs::DesignResult& result_of(const std::string& which);
}  // namespace reports_test

using namespace ccs;
using namespace reports_test;

namespace {

OutputOptions opts() {
  OutputOptions o;
  o.directory = "out/x";
  o.tool_version = "1.2.3";
  o.command_line = "synthesize spec.toml -o out/x";
  return o;
}

// The table row that starts with "| <label> |", or "" if none.
std::string row(const std::string& md, const std::string& label) {
  std::stringstream s(md);
  std::string line;
  while (std::getline(s, line))
    if (line.rfind("| " + label + " |", 0) == 0) return line;
  return "";
}

// The cells of a table row, trimmed, without the outer pipes.
std::vector<std::string> cells(const std::string& line) {
  std::vector<std::string> out;
  std::stringstream s(line);
  std::string c;
  std::getline(s, c, '|');  // before the first pipe
  while (std::getline(s, c, '|')) {
    const auto b = c.find_first_not_of(' '), e = c.find_last_not_of(' ');
    out.push_back(b == std::string::npos ? "" : c.substr(b, e - b + 1));
  }
  if (!out.empty() && out.back().empty()) out.pop_back();
  return out;
}

bool ends_with(const std::string& s, const std::string& tail) {
  return s.size() >= tail.size() && s.compare(s.size() - tail.size(), tail.size(), tail) == 0;
}

}  // namespace

TEST_CASE("report.md has the verdict, the Table III-style spec rows and a mark per cell") {
  const SpecFile& spec = spec_of("mix");
  const DesignResult& r = result_of("mix");
  const std::string md = report_markdown(spec, r, opts(), {});
  CHECK(md.rfind("# Design report: mix\n", 0) == 0);
  CHECK(md.find(r.verdict) != std::string::npos);
  CHECK(md.find("## Verdict") != std::string::npos);
  const std::string header = row(md, "controller");
  for (const auto& m : spec.specs) CHECK(header.find(m.name) != std::string::npos);
  CHECK(row(md, "threshold").find("<= 1e-07") != std::string::npos);
  for (std::size_t j = 0; j < r.samples.size(); ++j) {
    const std::vector<std::string> c = cells(row(md, r.samples[j].name));
    REQUIRE(c.size() == spec.specs.size() + 1);
    for (std::size_t k = 0; k < spec.specs.size(); ++k) {
      INFO(r.samples[j].name << " / " << spec.specs[k].name << ": " << c[k + 1]);
      // A mark is ✓ exactly when the pipeline says the value meets the threshold.
      CHECK(ends_with(c[k + 1], r.samples[j].meets[k] ? "✓" : "✗"));
      CHECK(std::stod(c[k + 1]) == Approx(r.samples[j].values[k]).epsilon(1e-3));
    }
  }
  const std::vector<std::string> exact = cells(row(md, "K* exact"));
  const std::vector<std::string> bound = cells(row(md, "K* bound (LP)"));
  REQUIRE(exact.size() == spec.specs.size() + 1);
  REQUIRE(bound.size() == spec.specs.size() + 1);
  for (std::size_t k = 0; k < spec.specs.size(); ++k) {
    CHECK(ends_with(exact[k + 1], r.combined.meets[k] ? "✓" : "✗"));
    CHECK(ends_with(bound[k + 1],
                    r.combined.bound[k] <= spec.specs[k].max * (1 + kSpecTolerance) ? "✓" : "✗"));
    CHECK(std::stod(exact[k + 1]) == Approx(r.combined.exact[k]).epsilon(1e-3));
  }
}

TEST_CASE("a value that fails its threshold by a hair is printed with enough digits to show it") {
  const SpecFile& spec = spec_of("mix");
  DesignResult r = result_of("mix");
  r.samples[0].values[0] = spec.specs[0].max * (1.0 + 3e-8);
  r.samples[0].meets[0] = false;
  r.samples[1].values[0] = spec.specs[0].max;
  r.samples[1].meets[0] = true;
  const std::string md = report_markdown(spec, r, opts(), {});
  CHECK(cells(row(md, "Ka"))[1] == "1.00000003e-07 ✗");
  CHECK(cells(row(md, "Kb"))[1] == "1e-07 ✓");
}

TEST_CASE(
    "report.md describes the plant, the measures, lambda, K* and its exact check, and how to "
    "reproduce") {
  const SpecFile& spec = spec_of("mix");
  const DesignResult& r = result_of("mix");
  const std::string md = report_markdown(spec, r, opts(), {"step_response.svg"});
  CHECK(md.find("u = K y") != std::string::npos);
  CHECK(md.find("eps_ddot = -u + d") != std::string::npos);
  CHECK(md.find("- states: 6") != std::string::npos);
  CHECK(md.find("**hinf**") != std::string::npos);
  CHECK(md.find("**step_peak**") != std::string::npos);
  CHECK(md.find("**robust**") == std::string::npos);  // only the kinds the spec uses
  CHECK(row(md, "Ka").find("✓") != std::string::npos);
  CHECK(md.find(fmt::format("| Ka | {:.6g} |", r.lp.lambda(0))) != std::string::npos);
  CHECK(md.find(r.lp.message) != std::string::npos);
  CHECK(md.find(fmt::format("- order: {} (before reduction: {})", r.combined.K_star.n_states(),
                            r.combined.order_before_reduction)) != std::string::npos);
  CHECK(md.find("internally stable") != std::string::npos);
  CHECK(md.find("tolerance 1e-09: passed") != std::string::npos);
  CHECK(md.find("![Step responses of the samples and K*](step_response.svg)") != std::string::npos);
  CHECK(md.find("synthesize spec.toml -o out/x") != std::string::npos);
  CHECK(md.find("tool version: 1.2.3") != std::string::npos);
  CHECK(md.find("SHA-256") != std::string::npos);
  // The spec file itself, fenced as TOML, in the appendix.
  CHECK(md.find("```toml\n" + spec.text) != std::string::npos);
  CHECK(md == report_markdown(spec, r, opts(), {"step_response.svg"}));  // deterministic
}

TEST_CASE(
    "report.md of an infeasible LP gives the best worst-normalized value, binding specs and "
    "shortfalls") {
  const SpecFile& spec = spec_of("infeasible");
  const DesignResult& r = result_of("infeasible");
  REQUIRE_FALSE(r.lp.is_feasible());
  const std::string md = report_markdown(spec, r, opts(), {});
  CHECK(md.find("- status: **infeasible**") != std::string::npos);
  CHECK(md.find(fmt::format("worst normalized bound of {:.6g} (> 1)", r.lp.worst_normalized)) !=
        std::string::npos);
  CHECK(md.find("`contour_position`") != std::string::npos);
  if (!r.lp.shortfalls.empty())
    CHECK(md.find("| sample | spec | value | needed |") != std::string::npos);
  CHECK(md.find(r.verdict) != std::string::npos);
}

TEST_CASE("report.md of a plant without a stable sample says so and has no K* section") {
  const std::string md = report_markdown(spec_of("unstable"), result_of("unstable"), opts(), {});
  CHECK(md.find("The LP was not solved") != std::string::npos);
  CHECK(md.find("## The combined controller K*") == std::string::npos);
  CHECK(row(md, "Kbad").find("unstable") != std::string::npos);
}

TEST_CASE(
    "the paper's spec file gets the comparison with Table III, with the paper's published values") {
  const SpecFile& spec = spec_of("paper");
  const DesignResult& r = result_of("paper");
  const std::string md = report_markdown(spec, r, opts(), {});
  REQUIRE(md.find("## Comparison with the paper's Table III") != std::string::npos);
  // K1's published effort and robust values, next to ours.
  CHECK(md.find(fmt::format("| K1 (paper K1) | effort | phi_u (N) | 3.461 | {:.4g} |",
                            r.samples[0].values[0])) != std::string::npos);
  CHECK(md.find("| K4 (paper K4) | lag_position | phi_eps_lag (m) | 9.97e-08 |") !=
        std::string::npos);
  CHECK(md.find("| K* exact | robust | phi_ROBUST (-) | 0.975 |") != std::string::npos);
  CHECK(md.find("```toml\n# The paper's design case") != std::string::npos);
}

TEST_CASE("a generic state_space plant gets no paper comparison") {
  const std::string md = report_markdown(spec_of("generic"), result_of("generic"), opts(), {});
  CHECK(md.find("Comparison with the paper") == std::string::npos);
  CHECK(md.find("**h2**") != std::string::npos);
  CHECK(md.find("**peak_to_peak**") != std::string::npos);
}
