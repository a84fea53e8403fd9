// Generated samples (synthesis/sample_generation.h): the column generation reaches the known
// optimum of the LQR family on a scalar plant (closed form), lowers the LP bound on the
// paper's case to a K* that meets every spec by exact evaluation, a candidate's values are the
// same bits whether its evaluation shares the cores or not, and bad keys are refused.
#include <catch2/catch.hpp>

#include <fmt/format.h>

#include <algorithm>
#include <cmath>
#include <fstream>
#include <limits>
#include <sstream>
#include <string>

#include "lqr/lqg.h"
#include "plant_models/errors.h"
#include "specs/hinf_norm.h"
#include "specs/spec_file.h"
#include "synthesis/design.h"
#include "synthesis/detail/parallel.h"
#include "synthesis/sample_generation.h"

using namespace ccs;

namespace {

// x' = u + d, y = x, z = (x, u); u = -k x from LQR with Q = q, R = 1 (k = sqrt(q)). Then
// ||d -> x||_2 = 1 / sqrt(2k) and ||d -> u||_2 = sqrt(k / 2). With thresholds a1 (x) and a2
// (u) the worst normalized value of a single sample is smallest where both are equal, at
// k = a2 / a1, where it is t* = 1 / sqrt(2 a1 a2). Every spec value is convex along the
// family and the curve (1 / (a1 sqrt(2k)), sqrt(k/2) / a2) is the hyperbola x y = t*^2, so no
// mix of LQR samples has an LP bound below t*: column generation must end at t*.
std::string scalar_spec(double a1, double a2, double q0, double margin, int budget) {
  return fmt::format(R"(
[design]
name = "scalar"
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
lqr = {{ q = [{}], r = [1] }}

[[specs]]
name = "x_rms"
measure = "h2"
inputs = ["d"]
outputs = ["x"]
max = {}

[[specs]]
name = "u_rms"
measure = "h2"
inputs = ["d"]
outputs = ["u_out"]
max = {}

[samples]
generate = true
budget = {}
target_margin = {}
evaluations = 200

[outputs]
figures = false
)",
                     q0, a1, a2, budget, margin);
}

std::string slurp(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  std::ostringstream ss;
  ss << in.rdbuf();
  return ss.str();
}

}  // namespace

TEST_CASE("generated LQR samples reach the closed-form optimum of a scalar plant",
          "[synthesis][generation]") {
  const double a1 = 0.5, a2 = 2.0;
  const double t_star = 1.0 / std::sqrt(2.0 * a1 * a2);  // 0.7071, at k = 4 (q = 16)
  // Start far from it (k = 1: worst normalized 1.414) and ask for more than is possible, so the
  // generation stops because the family cannot improve the bound (or the budget).
  const SpecFile spec = parse_spec(scalar_spec(a1, a2, 1.0, 0.5, 8), "scalar.toml");
  const DesignResult r = run_design(spec);
  REQUIRE(r.generation);
  const SampleGenerationResult& g = *r.generation;
  CHECK(g.lp_start == Approx(std::sqrt(2.0)).epsilon(1e-6));
  REQUIRE_FALSE(g.samples.empty());
  for (const auto& gs : g.samples) CHECK(gs.lp_after < gs.lp_before);
  // Never below the family's optimum (the search values are certified upper bounds), and at it
  // to the search's accuracy.
  CHECK(g.lp_end >= t_star * (1.0 - 1e-6));
  CHECK(g.lp_end <= t_star * (1.0 + 2e-3));
  // The pipeline's own LP, on the values re-evaluated at 1e-10, agrees.
  CHECK(r.lp.worst_normalized >= t_star * (1.0 - 1e-9));
  CHECK(r.lp.worst_normalized <= t_star * (1.0 + 2e-3));
  CHECK_FALSE(g.stop_reason.empty());
  // Some generated gain is the optimal one, k = a2 / a1 = 4, to 2 %.
  double best_k_err = 1e300;
  for (const auto& s : r.samples)
    if (s.generated) best_k_err = std::min(best_k_err, std::abs(-s.K.D(0, 0) / 4.0 - 1.0));
  CHECK(best_k_err < 0.02);
}

TEST_CASE("generated samples stop at the target margin", "[synthesis][generation]") {
  // t* = 0.7071 is reachable below 1 - 0.2 = 0.8: the generation stops there.
  const SpecFile spec = parse_spec(scalar_spec(0.5, 2.0, 1.0, 0.2, 8), "scalar.toml");
  const DesignResult r = run_design(spec);
  REQUIRE(r.generation);
  CHECK(r.generation->lp_end <= 0.8);
  CHECK(r.generation->stop_reason.find("target margin") != std::string::npos);
  CHECK(r.meets_all);
}

TEST_CASE("generated samples lower the paper case's LP bound to a K* that meets every spec",
          "[synthesis][generation]") {
  const std::string path = std::string(CCS_SOURCE_DIR) + "/examples/mmt_3pprs.toml";
  std::string text = slurp(path);
  const auto at = text.find("[outputs]");
  REQUIRE(at != std::string::npos);
  text.insert(at, "[samples]\ngenerate = true\n\n");
  SpecFile spec = parse_spec(text, path);
  spec.verification.reset();
  const DesignResult r = run_design(spec);
  REQUIRE(r.generation);
  const SampleGenerationResult& g = *r.generation;
  // On the five Table II samples the LP bound is 1 (K1 alone, three specs on their thresholds).
  CHECK(g.lp_start == Approx(1.0).epsilon(1e-6));
  // The given samples' own answer, kept for the report: K1 alone, and no mix of the five does
  // better, by the LP's dual certificate and by the exact optimum's certified lower bound.
  // Its exact value is K1's own worst normalized value (a mix of one sample is that sample).
  REQUIRE(r.given);
  CHECK(r.given->n_samples == 5);
  CHECK(r.given->lp.certificate_bound == Approx(1.0).epsilon(1e-6));
  REQUIRE(r.given->exact_lambda);
  CHECK(r.given->exact_lambda->lower_bound >= 1.0 - 1e-6);
  REQUIRE(r.given->lambda.size() == 5);
  CHECK(r.given->lambda(0) == Approx(1.0).epsilon(1e-9));
  double k1_worst = 0.0;
  for (std::size_t k = 0; k < spec.specs.size(); ++k)
    k1_worst = std::max(k1_worst, r.samples[0].values[k] / spec.specs[k].max);
  CHECK(r.given->worst_normalized == Approx(k1_worst).epsilon(1e-9));
  REQUIRE_FALSE(g.samples.empty());
  CHECK(g.lp_end < 0.995);
  CHECK(r.lp.worst_normalized < 0.995);
  // Every generated sample is a usable sample of the design, with certified values in both
  // columns, and the exact K* meets every spec with margin.
  std::size_t n_generated = 0;
  for (const auto& s : r.samples)
    if (s.generated) {
      ++n_generated;
      CHECK(s.usable);
      CHECK(s.sampled_stable);
      for (std::size_t k = 0; k < spec.specs.size(); ++k) CHECK(s.values[k] == s.continuous[k]);
    }
  CHECK(n_generated == g.samples.size());
  REQUIRE(r.meets_all);
  for (std::size_t k = 0; k < spec.specs.size(); ++k)
    CHECK(r.combined.exact[k] < spec.specs[k].max * 0.995);
  // Why no design has 5 % margin on this spec: a loop that rejects a step of d settles at
  // u = -d, so the effort's step peak is at least its final value m_eff ||(1, 1, 1)|| =
  // 1.94 sqrt(3) = 3.360 N, 2.9 % below the threshold 3.46 N. Every sample and K* obey it.
  std::size_t effort = spec.specs.size();
  for (std::size_t k = 0; k < spec.specs.size(); ++k)
    if (spec.specs[k].name == "effort") effort = k;
  REQUIRE(effort < spec.specs.size());
  const double floor = 1.94 * std::sqrt(3.0);
  for (const auto& s : r.samples) CHECK(s.continuous[effort] >= floor * (1.0 - 1e-9));
  CHECK(r.combined.exact[effort] >= floor * (1.0 - 1e-9));
  CHECK(1.0 - floor / spec.specs[effort].max < 0.05);
}

TEST_CASE("sample generation keys are checked", "[synthesis][generation][spec]") {
  const std::string ok = scalar_spec(0.5, 2.0, 1.0, 0.2, 4);
  auto with = [&](const std::string& from, const std::string& to) {
    std::string t = ok;
    const auto at = t.find(from);
    REQUIRE(at != std::string::npos);
    t.replace(at, from.size(), to);
    return t;
  };
  CHECK_THROWS_WITH(parse_spec(with("budget = 4", "budget = 0"), "s.toml"),
                    Catch::Contains("samples.budget"));
  CHECK_THROWS_WITH(parse_spec(with("target_margin = 0.2", "target_margin = 1.0"), "s.toml"),
                    Catch::Contains("samples.target_margin"));
  CHECK_THROWS_WITH(parse_spec(with("evaluations = 200", "evaluations = 2"), "s.toml"),
                    Catch::Contains("samples.evaluations"));
  CHECK_THROWS_WITH(parse_spec(with("budget = 4", "budgett = 4"), "s.toml"),
                    Catch::Contains("budgett"));
  // An output-feedback plant (y = x + u: D_yu != 0) is given LQG samples instead of LQR ones.
  std::string of = with("y = [\"x\"]", "y = [\"x\"]\nD_yu = [[0.5]]");
  const std::string lqr = "lqr = { q = [1], r = [1] }";
  of.replace(of.find(lqr), lqr.size(), "gain = [[-1]]");
  CHECK_NOTHROW(parse_spec(of, "s.toml"));
  // An LQG sample's measurement noise must be positive definite, and named keys are checked.
  std::string bad = ok;
  bad.replace(bad.find(lqr), lqr.size(), "lqg = { q = [1], r = [1], v = [0] }");
  CHECK_THROWS_WITH(parse_spec(bad, "s.toml"), Catch::Contains("controllers[0].lqg.v") &&
                                                   Catch::Contains("positive definite"));
  bad = ok;
  bad.replace(bad.find(lqr), lqr.size(), "lqg = { q = [1], r = [1], v = [1], vv = [1] }");
  CHECK_THROWS_WITH(parse_spec(bad, "s.toml"), Catch::Contains("vv"));
}

TEST_CASE(
    "generated LQG samples of an output-feedback plant reach its H2-optimal controller, never "
    "below",
    "[synthesis][generation]") {
  // A double integrator measured in position only, with measurement noise of intensity v on
  // the w channel n and the H2 spec on z = [sqrt(q1) p; sqrt(q2) v; u]: the H2-optimal
  // controller is the LQG one of Q = diag(q1, q2), R = 1, W = I, V = v (separation principle;
  // tests/lqr/test_lqg.cpp checks its cost and optimality independently), which the LQG family
  // the generation searches contains. It starts from Q = I, V = 1.
  const double q1 = 100.0, q2 = 1.0, v = 1e-2;
  const std::string text = fmt::format(R"(
[design]
name = "lqg_generation"
servo_rate_hz = 1e6

[plant]
kind = "state_space"
A = [[0, 1], [0, 0]]
B_w = [[0, 0], [1, 0]]
B_u = [[0], [1]]
C_z = [[{}, 0], [0, {}], [0, 0]]
D_zu = [[0], [0], [1]]
C_y = [[1, 0]]
D_yw = [[0, {}]]
w = ["d", "n"]
u = ["u"]
z = ["p_w", "v_w", "u_w"]
y = ["p"]

[[controllers]]
name = "start"
lqg = {{ q = [1, 1], r = [1], v = [1] }}

[[specs]]
name = "h2_cost"
measure = "h2"
inputs = ["d", "n"]
outputs = ["p_w", "v_w", "u_w"]
max = 10.0

[samples]
generate = true
budget = 4
target_margin = 0.9
evaluations = 300

[outputs]
figures = false
)",
                                       std::sqrt(q1), std::sqrt(q2), std::sqrt(v));
  const SpecFile spec = parse_spec(text, "lqg_generation.toml");
  const Eigen::MatrixXd A = spec.plant.A, Bw = spec.plant.B_w, Bu = spec.plant.B_u;
  const LqgSolution opt = lqg(A, Bw, Bu, spec.plant.C_y, spec.plant.D_yu,
                              Eigen::Vector2d(q1, q2).asDiagonal(), Eigen::MatrixXd::Identity(1, 1),
                              Eigen::MatrixXd::Identity(2, 2), Eigen::MatrixXd::Constant(1, 1, v));
  const double t_star = std::sqrt(opt.h2_cost_squared) / 10.0;
  const DesignResult r = run_design(spec);
  REQUIRE(r.generation);
  const SampleGenerationResult& g = *r.generation;
  REQUIRE_FALSE(g.samples.empty());
  CHECK(g.lp_start > t_star * 1.05);  // the start is well off the optimum
  for (const auto& gs : g.samples) {
    CHECK(gs.controller.kind == ControllerKind::kLqg);
    CHECK(gs.lp_after < gs.lp_before);
  }
  CHECK(g.lp_end >= t_star * (1.0 - 1e-6));
  CHECK(g.lp_end <= t_star * (1.0 + 2e-3));
  // The pipeline's own values, certified at 1e-10: never below the optimum, and at it.
  double best = 1e300;
  for (const auto& s : r.samples) {
    CHECK(s.usable);
    best = std::min(best, s.values[0] / 10.0);
  }
  CHECK(best >= t_star * (1.0 - 1e-9));
  CHECK(best <= t_star * (1.0 + 2e-3));
  CHECK(r.combined.exact[0] / 10.0 >= t_star * (1.0 - 1e-9));
}

TEST_CASE("search values are the serial ones when shared across the cores, abandoned or not",
          "[synthesis][generation][parallel]") {
  // search_values evaluates a candidate's frequency-domain values side by side on the worker
  // pool; nested in a pool task (the pool busy) it runs them one after the other on that
  // thread. Both must give the bits of the header's semantics, evaluated here one value at a
  // time: the frequency-domain specs first, in the continuous domain the worse of the two
  // loops' values, +inf after the spec at which the priced sum passes the level; the same
  // partial sum; in either domain, at every level that abandons the candidate.
  const std::string path = std::string(CCS_SOURCE_DIR) + "/examples/mmt_3pprs.toml";
  for (const bool sampled : {false, true}) {
    SpecFile spec = parse_spec(slurp(path), path);
    if (sampled) spec.domain = DesignDomain::kSampled;
    const auto n = static_cast<Eigen::Index>(spec.specs.size());
    Eigen::VectorXd prices(n);
    for (Eigen::Index k = 0; k < n; ++k) prices(k) = 1.0 + static_cast<double>(k);
    const auto frequency_domain = [&](std::size_t k) {
      const MeasureKind m = spec.specs[k].measure;
      return m == MeasureKind::kHinf || m == MeasureKind::kRobust || m == MeasureKind::kH2;
    };
    std::vector<std::size_t> order;  // the evaluation's order
    for (const bool pass : {true, false})
      for (std::size_t k = 0; k < spec.specs.size(); ++k)
        if (frequency_domain(k) == pass) order.push_back(k);
    REQUIRE(order.front() != 0);  // the paper's effort spec (a step peak) is evaluated last
    for (const auto& c : spec.controllers) {
      INFO((sampled ? "sampled, " : "continuous, ") << c.name);
      const StateSpace K = StateSpace::gain(c.gain);
      clear_hinf_memo();
      const SampledLoop sl = sampled_closed_loop(spec.plant, K, 1.0 / spec.servo_rate_hz);
      const ClosedLoop cl = closed_loop(spec.plant, K);
      std::vector<double> reference(spec.specs.size());
      for (const std::size_t k : order) {
        const MeasureSpec& m = spec.specs[k];
        reference[k] = sampled               ? evaluate_spec_sampled(m, sl, 1e-6).value
                       : frequency_domain(k) ? std::max(evaluate_spec(m, cl.H, 1e-6).value,
                                                        evaluate_spec_sampled(m, sl, 1e-6).value)
                                             : evaluate_spec(m, cl.H, 1e-6).value;
      }
      // Levels that abandon the candidate after each spec of the evaluation's order (between
      // two consecutive priced sums), and none.
      std::vector<double> levels = {1e300};
      double sum = 0.0;
      for (const std::size_t k : order) {
        const double before = sum;
        sum += prices(static_cast<Eigen::Index>(k)) * reference[k] / spec.specs[k].max;
        REQUIRE(sum > before);
        levels.push_back(0.5 * (before + sum));
      }
      for (std::size_t l = 0; l < levels.size(); ++l) {
        const double level = levels[l];
        // What the header says: after the l-th spec of the order (none for l = 0), +inf.
        std::vector<double> expected(spec.specs.size(), std::numeric_limits<double>::infinity());
        double expected_sum = 0.0;
        for (const std::size_t k : order) {
          expected[k] = reference[k];
          expected_sum += prices(static_cast<Eigen::Index>(k)) * reference[k] / spec.specs[k].max;
          if (expected_sum > level) break;
        }
        // Without the memo of certified norms, so that each evaluation computes every value.
        double partial_here = -1.0, partial_nested = -2.0;
        clear_hinf_memo();
        const std::vector<double> here =
            search_values(spec, spec.plant, K, K, 1e-6, &prices, level, &partial_here);
        std::vector<double> nested;
        clear_hinf_memo();
        synthesis_detail::for_each_index_parallel(2, [&](std::size_t i) {
          if (i == 0)
            nested = search_values(spec, spec.plant, K, K, 1e-6, &prices, level, &partial_nested);
        });
        CHECK(here == expected);
        CHECK(nested == expected);
        CHECK(partial_here == expected_sum);
        CHECK(partial_nested == expected_sum);
        const auto evaluated =
            std::count_if(here.begin(), here.end(), [](double x) { return std::isfinite(x); });
        CHECK(static_cast<std::size_t>(evaluated) == (l == 0 ? order.size() : l));
      }
      clear_hinf_memo();
      CHECK(search_values(spec, spec.plant, K, K, 1e-6) == reference);
    }
  }
}

TEST_CASE("a search's values with H-infinity estimates are the certified ones on the paper's case",
          "[synthesis][generation][estimate]") {
  // What lets the searches score candidates by estimates (HinfMode::kEstimate): where every
  // certificate holds at its first try, the searches see the certified numbers to the bit, so
  // they walk as they would with certified values (where no candidate is uncertifiable:
  // tests/synthesis/test_search_random.cpp counts the exceptions). Checked on the paper's samples and on the
  // gains a search around them visits (each gain scaled by 0.5 .. 2), at both searches' gaps,
  // in both domains.
  const std::string path = std::string(CCS_SOURCE_DIR) + "/examples/mmt_3pprs.toml";
  int compared = 0;
  for (const bool sampled : {false, true}) {
    SpecFile spec = parse_spec(slurp(path), path);
    if (sampled) spec.domain = DesignDomain::kSampled;
    for (const auto& c : spec.controllers)
      for (const double scale : {0.5, 0.8, 1.0, 1.25, 2.0})
        for (const double rel_tol : {1e-3, 1e-6}) {
          INFO((sampled ? "sampled, " : "continuous, ")
               << c.name << " x " << scale << ", gap " << rel_tol);
          const StateSpace K = StateSpace::gain(scale * c.gain);
          clear_hinf_memo();
          std::vector<double> certified;
          try {
            certified = search_values(spec, spec.plant, K, K, rel_tol);
          } catch (const NumericalError&) {
            continue;  // a gain whose values cannot be certified: no number to compare
          }
          clear_hinf_memo();
          const std::vector<double> estimated = search_values(
              spec, spec.plant, K, K, rel_tol, nullptr, 1e300, nullptr, HinfMode::kEstimate);
          CHECK(estimated == certified);
          if (certified.empty()) continue;
          ++compared;
          // And the estimates are what the mode gives: uncertified H-infinity values.
          const ClosedLoop cl = closed_loop(spec.plant, K);
          for (const MeasureSpec& m : spec.specs)
            if (m.measure == MeasureKind::kHinf) {
              CHECK_FALSE(evaluate_spec(m, cl.H, rel_tol, false, HinfMode::kEstimate).certified);
              CHECK(evaluate_spec(m, cl.H, rel_tol, false).certified);
            }
        }
  }
  CHECK(compared >= 60);  // of 100: the rest unstable at the servo rate
}
