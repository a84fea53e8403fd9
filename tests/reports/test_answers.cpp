// The answers side by side (reports/report_util.h design_answers, report.md, design.json): on a
// scalar plant whose three answers are known in closed form, each row carries that answer's
// own certified value, and report.md and design.json print the same numbers.
#include <catch2/catch.hpp>

#include <fmt/format.h>

#include <cmath>
#include <nlohmann/json.hpp>
#include <string>

#include "reports/report_util.h"
#include "reports/reports.h"
#include "specs/spec_file.h"
#include "synthesis/design.h"

using namespace ccs;
using json = nlohmann::json;

namespace {

// x' = u + d, y = x, z = (x, u), u = -k x. ||d -> x||_2 = 1 / sqrt(2k), ||d -> u||_2 =
// sqrt(k / 2). With thresholds a1 = 0.5 and a2 = 2 the given LQR sample (q = 1, so k = 1) has
// the worst normalized value max(sqrt(1/2) / 0.5, sqrt(1/2) / 2) = sqrt(2); the best gain of
// any structure, static or a mix of LQR samples, is k = a2 / a1 = 4 with the value
// t* = 1 / sqrt(2 a1 a2) = 1 / sqrt(2).
const char* const kSpec = R"(
[design]
name = "scalar_answers"
servo_rate_hz = 1e6

[plant]
kind = "state_space"
A = [[0]]
B_w = [[1]]
B_u = [[1]]
C_z = [[1], [0]]
D_zu = [[0], [1]]
C_y = [[1]]
w = ["d"]
u = ["u"]
z = ["x", "u_out"]
y = ["x"]

[[controllers]]
name = "start"
lqr = { q = [1], r = [1] }

[[specs]]
name = "x_rms"
measure = "h2"
inputs = ["d"]
outputs = ["x"]
max = 0.5

[[specs]]
name = "u_rms"
measure = "h2"
inputs = ["d"]
outputs = ["u_out"]
max = 2.0

[lp]
exact_lambda = true

[samples]
generate = true
budget = 8
target_margin = 0.5
evaluations = 200

[structured]
form = "static"

[outputs]
figures = false
)";

}  // namespace

TEST_CASE("the answers side by side carry each answer's closed-form value in report and JSON",
          "[reports][answers]") {
  const SpecFile spec = parse_spec(kSpec, "scalar_answers.toml");
  const DesignResult r = run_design(spec);
  const double t_star = 1.0 / std::sqrt(2.0);

  // The given sample alone, before generation: its own value, sqrt(2), exactly evaluated.
  REQUIRE(r.given);
  CHECK(r.given->n_samples == 1);
  CHECK(r.given->exact);
  CHECK(r.given->worst_normalized == Approx(std::sqrt(2.0)).epsilon(1e-9));
  REQUIRE(r.given->exact_lambda);
  // The certified lower bound: below the value, by at most the H2 cuts' stated accuracy (1e-8,
  // synthesis/exact_lambda.cpp kH2CutAccuracy).
  CHECK(r.given->exact_lambda->lower_bound <= std::sqrt(2.0) * (1.0 + 1e-12));
  CHECK(r.given->exact_lambda->lower_bound >= std::sqrt(2.0) * (1.0 - 2e-8));

  const auto answers = reports_detail::design_answers(spec, r, nullptr);
  REQUIRE(answers.size() == 3);
  CHECK(answers[0].name == "given samples");
  CHECK(answers[0].mix == "start = 1");
  CHECK(answers[0].worst == Approx(std::sqrt(2.0)).epsilon(1e-9));
  // At 1 MHz the sampled loop of k = 1 is the continuous one to ~1e-6.
  CHECK(answers[0].worst_other == Approx(std::sqrt(2.0)).epsilon(1e-4));
  CHECK(answers[0].certificate.find("exact lower bound 1.41421") != std::string::npos);

  // K* and the static gain both reach t*, never below it (certified values).
  CHECK(answers[1].name == "K*");
  CHECK(answers[1].worst >= t_star * (1.0 - 1e-9));
  CHECK(answers[1].worst <= t_star * (1.0 + 2e-3));
  double kstar_worst = 0.0;
  for (std::size_t k = 0; k < spec.specs.size(); ++k)
    kstar_worst = std::max(kstar_worst, r.combined.exact[k] / spec.specs[k].max);
  CHECK(answers[1].worst == kstar_worst);
  CHECK(answers[2].name == "structured gain (static)");
  REQUIRE(r.structured);
  CHECK(answers[2].worst == r.structured->worst_normalized);
  CHECK(answers[2].worst >= t_star * (1.0 - 1e-9));
  CHECK(answers[2].worst <= t_star * (1.0 + 2e-3));
  for (const auto& a : answers) CHECK(a.verification.empty());  // no [verification]
  // Each answer's "meets every spec" is the design's own verdict for it (synthesis/design.h
  // spec_met, and in the continuous domain a stable sampled loop too), not re-derived here.
  CHECK(answers[1].meets == r.meets_all);
  CHECK(answers[2].meets == r.structured->meets_all);

  // report.md sets them side by side; design.json holds the same numbers, exactly.
  const std::string md = report_markdown(spec, r, OutputOptions{}, {}, nullptr);
  const auto at = md.find("## The answers side by side");
  REQUIRE(at != std::string::npos);
  CHECK(md.find("| given samples |", at) != std::string::npos);
  CHECK(md.find("| K* |", at) != std::string::npos);
  CHECK(md.find("| structured gain (static) |", at) != std::string::npos);
  CHECK(md.find("On the given samples alone no mix does better than start = 1", at) !=
        std::string::npos);
  const json j = json::parse(design_json(spec, r, "test"));
  REQUIRE(j["answers"].size() == 3);
  for (std::size_t i = 0; i < 3; ++i) {
    CHECK(j["answers"][i]["answer"] == answers[i].name);
    CHECK(j["answers"][i]["worst_normalized"].get<double>() == answers[i].worst);
    CHECK(j["answers"][i]["meets_all"] == (answers[i].worst <= 1.0));
    CHECK(j["answers"][i]["verification"].is_null());
  }
  CHECK(j["given_samples"]["worst_normalized"].get<double>() == r.given->worst_normalized);
  CHECK(j["given_samples"]["exact_lower_bound"].get<double>() ==
        r.given->exact_lambda->lower_bound);
}

TEST_CASE("a design without generation or a structured gain has no answers table",
          "[reports][answers]") {
  std::string text = kSpec;  // without [samples] and [structured]
  const auto s0 = text.find("[samples]");
  const auto s1 = text.find("[outputs]");
  REQUIRE(s0 != std::string::npos);
  REQUIRE(s1 != std::string::npos);
  text.erase(s0, s1 - s0);
  const SpecFile spec = parse_spec(text, "scalar_plain.toml");
  const DesignResult r = run_design(spec);
  CHECK_FALSE(r.given);
  CHECK(reports_detail::design_answers(spec, r, nullptr).empty());
  const std::string md = report_markdown(spec, r, OutputOptions{}, {}, nullptr);
  CHECK(md.find("## The answers side by side") == std::string::npos);
  CHECK(json::parse(design_json(spec, r, "test"))["answers"].empty());
}
