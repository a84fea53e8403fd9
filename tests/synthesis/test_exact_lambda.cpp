// Exact-lambda optimization (synthesis/exact_lambda.h): against a brute-force grid on 2- and
// 3-sample problems (value and certificate), never worse than the LP on random cases, and a
// design that meets every spec where the LP bound cannot prove any mix does.
#include <catch2/catch.hpp>

#include <fmt/format.h>

#include <array>
#include <cmath>
#include <random>
#include <string>

#include "specs/spec_file.h"
#include "synthesis/design.h"
#include "synthesis/exact_lambda.h"

using namespace ccs;

namespace {

std::string pd_gain(double kp_t, double kp_n, double kd_t, double kd_n) {
  return fmt::format(
      "gain = [[{0}, 0, 0, {2}, 0, 0], [0, {1}, 0, 0, {3}, 0], [0, 0, {1}, 0, 0, "
      "{3}]]\n",
      kp_t, kp_n, kd_t, kd_n);
}

// A frenet design with the given PD samples (kp_t, kp_n, kd_t, kd_n) and specs text.
std::string design_text(const std::vector<std::array<double, 4>>& samples, const std::string& specs,
                        bool exact, double rate_hz = 1e5) {
  std::string s = fmt::format(
      "[design]\nname = \"exact\"\nservo_rate_hz = {}\n\n[plant]\nkind = "
      "\"frenet_error\"\nm_eff = 1.94\n\n",
      rate_hz);
  for (std::size_t j = 0; j < samples.size(); ++j) {
    s += fmt::format("[[controllers]]\nname = \"K{}\"\n", j + 1);
    s += pd_gain(samples[j][0], samples[j][1], samples[j][2], samples[j][3]) + "\n";
  }
  s += specs;
  s += fmt::format("\n[lp]\nexact_lambda = {}\n\n[outputs]\nfigures = false\n", exact);
  return s;
}

const char* kTwoSpecs = R"(
[[specs]]
name = "contour_velocity"
measure = "hinf"
inputs = ["d_n"]
outputs = ["eps_dot_n"]
max = MAXV

[[specs]]
name = "lag_position"
measure = "hinf"
inputs = ["d_t"]
outputs = ["eps_t"]
max = MAXP

[[specs]]
name = "effort"
measure = "step_peak"
inputs = ["d_t", "d_n", "d_b"]
outputs = ["f_t", "f_n", "f_b"]
max = 3.6

[[specs]]
name = "contour_rms"
measure = "h2"
inputs = ["d_n"]
outputs = ["eps_n"]
max = MAXH
)";

std::string specs_with(double maxv, double maxp, double maxh) {
  std::string s = kTwoSpecs;
  s.replace(s.find("MAXV"), 4, fmt::format("{}", maxv));
  s.replace(s.find("MAXP"), 4, fmt::format("{}", maxp));
  s.replace(s.find("MAXH"), 4, fmt::format("{}", maxh));
  return s;
}

// F(lambda) by direct exact evaluation of every spec on the mixed loop (independent of the
// cutting-plane code: the pipeline's own evaluate_spec on mixed_loop).
double worst_exact(const SpecFile& spec, const std::vector<const StateSpace*>& loops,
                   const Eigen::VectorXd& lambda) {
  const StateSpace mix = mixed_loop(loops, lambda);
  double w = 0.0;
  for (const auto& m : spec.specs) w = std::max(w, evaluate_spec(m, mix).value / m.max);
  return w;
}

}  // namespace

TEST_CASE(
    "exact lambda matches a brute-force grid on 2- and 3-sample problems, and its lower "
    "bound is below every grid value",
    "[exact_lambda]") {
  // Lightly damped samples whose resonances sit at different frequencies: the exact mix is far
  // better than the LP bound says.
  const std::vector<std::array<double, 4>> samples = {
      {4e6, 1e6, 4e3, 200.0}, {1e6, 1e8, 2e3, 300.0}, {2e6, 1e7, 3e3, 250.0}};
  for (const std::size_t n : {std::size_t{2}, std::size_t{3}}) {
    INFO(n << " samples");
    const std::vector<std::array<double, 4>> use(samples.begin(), samples.begin() + n);
    const SpecFile spec =
        parse_spec(design_text(use, specs_with(4e-3, 5e-7, 1e-3), true), "exact.toml");
    const DesignResult r = run_design(spec);
    REQUIRE(r.exact_lambda.has_value());
    const ExactLambdaResult& ex = *r.exact_lambda;
    CHECK(ex.converged);
    std::vector<const StateSpace*> loops;
    for (const auto& s : r.samples) loops.push_back(s.usable ? &s.loop.H : nullptr);
    double grid_min = 1e300;
    const int N = n == 2 ? 100 : 30;
    for (int a = 0; a <= N; ++a)
      for (int b = 0; b <= (n == 3 ? N - a : 0); ++b) {
        Eigen::VectorXd l(static_cast<Eigen::Index>(n));
        if (n == 2)
          l << double(a) / N, 1.0 - double(a) / N;
        else
          l << double(a) / N, double(b) / N, 1.0 - double(a + b) / N;
        const double f = worst_exact(spec, loops, l);
        grid_min = std::min(grid_min, f);
        CHECK(ex.lower_bound <= f * (1.0 + 1e-9));  // the certificate holds everywhere
      }
    INFO("best " << ex.best << ", lower " << ex.lower_bound << ", grid " << grid_min);
    CHECK(ex.best <= grid_min * (1.0 + 1e-9));  // at least as good as the whole grid
    CHECK(ex.best - ex.lower_bound <= kExactLambdaTol * std::max(1.0, ex.best));
    // The value reported is the exact value at the reported lambda.
    CHECK(worst_exact(spec, loops, ex.lambda) == Approx(ex.best).epsilon(1e-9));
    // K* uses it, and its own exact evaluation agrees (to the step peak's certificate floor on
    // a differently realized loop, ~1e-6; specs/measures.h).
    double kstar = 0.0;
    for (std::size_t k = 0; k < spec.specs.size(); ++k)
      kstar = std::max(kstar, r.combined.exact[k] / spec.specs[k].max);
    CHECK(kstar == Approx(ex.best).epsilon(2e-6));
  }
}

TEST_CASE("exact lambda is never worse than the LP's lambda on random sample sets",
          "[exact_lambda]") {
  std::mt19937 rng(99);
  std::uniform_real_distribution<double> u(0.0, 1.0);
  for (int trial = 0; trial < 12; ++trial) {
    std::vector<std::array<double, 4>> samples;
    const int n = 2 + trial % 3;
    for (int j = 0; j < n; ++j) {
      const double kpt = std::pow(10.0, 6.0 + 1.5 * u(rng)),
                   kpn = std::pow(10.0, 6.0 + 1.5 * u(rng));
      const double zt = 0.05 + 0.9 * u(rng), zn = 0.05 + 0.9 * u(rng);
      samples.push_back({kpt, kpn, 2.0 * zt * std::sqrt(kpt), 2.0 * zn * std::sqrt(kpn)});
    }
    const SpecFile spec = parse_spec(
        design_text(samples, specs_with(1e-3 * (0.5 + u(rng)), 5e-7 * (0.5 + u(rng)), 1e-3), true),
        "random.toml");
    const DesignResult r = run_design(spec);
    INFO("trial " << trial);
    REQUIRE(r.exact_lambda.has_value());
    const ExactLambdaResult& ex = *r.exact_lambda;
    CHECK(ex.best <= ex.start);
    CHECK(ex.lower_bound <= ex.best * (1.0 + 1e-9));
    std::vector<const StateSpace*> loops;
    for (const auto& s : r.samples) loops.push_back(s.usable ? &s.loop.H : nullptr);
    CHECK(worst_exact(spec, loops, r.lp.lambda) == Approx(ex.start).epsilon(1e-9));
  }
}

TEST_CASE(
    "where the LP bound proves nothing, the exact mix meets every spec: two resonances at "
    "different frequencies",
    "[exact_lambda]") {
  // Both samples peak at ||d_n -> eps_dot_n||_inf = 1/K_d = 1e-2 s, at 1e3 and 1e4 rad/s: every
  // LP bound is 1e-2 > 8e-3, but the half-half mix peaks near 5.5e-3.
  const std::vector<std::array<double, 4>> samples = {{1e6, 1e6, 2e3, 100.0},
                                                      {1e6, 1e8, 2e3, 100.0}};
  const std::string specs = R"(
[[specs]]
name = "contour_velocity"
measure = "hinf"
inputs = ["d_n"]
outputs = ["eps_dot_n"]
max = 8e-3
)";
  // 1 MHz: a lightly damped K_p = 1e8 axis needs K_d T > K_p T^2 / 2 to be stable when sampled.
  const SpecFile lp_only = parse_spec(design_text(samples, specs, false, 1e6), "lp.toml");
  const DesignResult a = run_design(lp_only);
  CHECK_FALSE(a.lp.is_feasible());
  CHECK_FALSE(a.meets_all);
  const SpecFile exact = parse_spec(design_text(samples, specs, true, 1e6), "exact.toml");
  const DesignResult b = run_design(exact);
  REQUIRE(b.exact_lambda.has_value());
  INFO(b.exact_lambda->message);
  CHECK(b.exact_lambda->converged);
  CHECK(b.exact_lambda->best < 0.8);
  CHECK(b.meets_all);
  CHECK(b.combined.meets_all);
  CHECK(b.combined.exact[0] <= 8e-3);
  CHECK(b.verdict.find("LP bound alone does not prove it") != std::string::npos);
}

TEST_CASE("on the paper's samples the exact optimum is K1 alone, proven by the lower bound",
          "[exact_lambda]") {
  // The shipped default runs it ([lp] exact_lambda = true).
  const SpecFile spec = load_spec_file(std::string(CCS_SOURCE_DIR) + "/examples/mmt_3pprs.toml");
  REQUIRE(spec.exact_lambda);
  const DesignResult r = run_design(spec);
  REQUIRE(r.exact_lambda.has_value());
  CHECK(r.exact_lambda->converged);
  CHECK(r.exact_lambda->lower_bound >= 1.0 - 1e-9);
  CHECK(r.exact_lambda->best == Approx(1.0).epsilon(1e-9));
  CHECK(r.combined.lambda(0) == 1.0);
}

TEST_CASE(
    "sampled domain: exact lambda matches a brute-force grid of the sampled H-infinity norm "
    "and meets the spec the LP bound cannot prove",
    "[exact_lambda][sampled]") {
  // Two resonances (1e3 and 3.16e3 rad/s, both peaking at 1/K_d = 1e-2 s) at 100 kHz.
  const std::vector<std::array<double, 4>> samples = {{1e6, 1e6, 2e3, 100.0},
                                                      {1e6, 1e7, 2e3, 100.0}};
  std::string text = design_text(samples, R"(
[[specs]]
name = "contour_velocity"
measure = "hinf"
inputs = ["d_n"]
outputs = ["eps_dot_n"]
max = 8e-3
)",
                                 true, 1e5);
  text.replace(text.find("[plant]"), 7, "domain = \"sampled\"\n\n[plant]");
  const SpecFile spec = parse_spec(text, "sampled_exact.toml");
  REQUIRE(spec.domain == DesignDomain::kSampled);
  const DesignResult r = run_design(spec);
  REQUIRE(r.exact_lambda.has_value());
  const ExactLambdaResult& ex = *r.exact_lambda;
  INFO(ex.message);
  CHECK(ex.converged);
  CHECK_FALSE(r.lp.is_feasible());
  // The grid, on mixed sampled loops evaluated by the pipeline's own sampled measure.
  const double T = 1.0 / spec.servo_rate_hz;
  std::vector<SampledLoop> sl;
  for (const auto& s : r.samples) sl.push_back(sampled_closed_loop(r.plant, s.K_discrete, T));
  const std::vector<const SampledLoop*> loops = {&sl[0], &sl[1]};
  double grid_min = 1e300;
  for (int a = 0; a <= 100; ++a) {
    Eigen::VectorXd l(2);
    l << a / 100.0, 1.0 - a / 100.0;
    const double f = evaluate_spec_sampled(spec.specs[0], mixed_sampled_loop(loops, l)).value /
                     spec.specs[0].max;
    grid_min = std::min(grid_min, f);
    CHECK(ex.lower_bound <= f * (1.0 + 1e-9));
  }
  CHECK(ex.best <= grid_min * (1.0 + 1e-9));
  CHECK(ex.best < 1.0);
  CHECK(r.meets_all);
  CHECK(r.combined.sampled[0] <= 8e-3 * (1.0 + 1e-9));
}
