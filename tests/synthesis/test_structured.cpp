// The structured gain (synthesis/structured.h): it recovers a known static optimum (a scalar
// plant built to have one, closed form), a diagonal PD gain meets every spec of the paper's
// case with closed-form checks of its values, every reported value is what an independent
// evaluation gives, its starts' searches side by side give the serial answer, and bad keys
// are refused.
#include <catch2/catch.hpp>

#include <fmt/format.h>

#include <cmath>
#include <fstream>
#include <sstream>
#include <string>

#include "plant_models/errors.h"
#include "specs/spec_file.h"
#include "synthesis/design.h"
#include "synthesis/detail/parallel.h"
#include "synthesis/structured.h"

using namespace ccs;

namespace {

// x' = u + d, y = x, z = (x, u), u = K y = -k x: ||d -> x||_2 = 1 / sqrt(2k) and
// ||d -> u||_2 = sqrt(k / 2). With thresholds a1, a2 the worst normalized value
// max(1 / (a1 sqrt(2k)), sqrt(k / 2) / a2) is smallest at k = a2 / a1, where it is
// 1 / sqrt(2 a1 a2): the static optimum is known.
std::string scalar_spec(double k0, const std::string& form) {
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
gain = [[{}]]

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

[structured]
form = "{}"
evaluations = 300

[outputs]
figures = false
)",
                     -k0, form);
}

std::string slurp(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  std::ostringstream ss;
  ss << in.rdbuf();
  return ss.str();
}

// Each spec of K on the continuous loop, evaluated here independently of the search.
std::vector<double> independent_values(const SpecFile& spec, const GeneralizedPlant& P,
                                       const Eigen::MatrixXd& K) {
  const ClosedLoop cl = closed_loop(P, StateSpace::gain(K));
  REQUIRE(cl.internally_stable);
  std::vector<double> v;
  for (const auto& m : spec.specs) v.push_back(evaluate_spec(m, cl.H).value);
  return v;
}

}  // namespace

TEST_CASE("the structured search recovers the known static optimum of a scalar plant",
          "[synthesis][structured]") {
  const SpecFile spec = parse_spec(scalar_spec(1.0, "static"), "scalar.toml");
  const DesignResult r = run_design(spec);
  REQUIRE(r.structured);
  const StructuredResult& st = *r.structured;
  REQUIRE(st.K.rows() == 1);
  REQUIRE(st.K.cols() == 1);
  // From k = 1 (worst normalized sqrt(2) = 1.414) to k = 4, F = 1 / sqrt(2) = 0.70711.
  CHECK(-st.K(0, 0) == Approx(4.0).epsilon(2e-3));
  CHECK(st.worst_normalized == Approx(1.0 / std::sqrt(2.0)).epsilon(1e-5));
  CHECK(st.worst_normalized >= (1.0 / std::sqrt(2.0)) * (1.0 - 1e-9));  // never below
  CHECK(st.meets_all);
  // What it claims is what an independent evaluation gives.
  const std::vector<double> v = independent_values(spec, r.plant, st.K);
  for (std::size_t k = 0; k < v.size(); ++k) CHECK(st.continuous[k] == Approx(v[k]).epsilon(1e-9));
}

TEST_CASE(
    "the paper's case's diagonal PD gain keeps its structure, improves on its start, and has "
    "the values of its closed form",
    "[synthesis][structured]") {
  const std::string path = std::string(CCS_SOURCE_DIR) + "/examples/mmt_3pprs_generated.toml";
  SpecFile spec = parse_spec(slurp(path), path);  // has [structured] form = "diagonal_pd"
  REQUIRE(spec.structured.enabled);
  REQUIRE(spec.structured.diagonal_pd);
  spec.verification.reset();
  const DesignResult r = run_design(spec);
  REQUIRE(r.structured);
  const StructuredResult& st = *r.structured;
  REQUIRE(st.K.rows() == 3);
  REQUIRE(st.K.cols() == 6);
  // The structure: only the diagonals of the K_p and K_d blocks.
  for (int i = 0; i < 3; ++i)
    for (int j = 0; j < 6; ++j)
      if (j != i && j != i + 3) CHECK(st.K(i, j) == 0.0);
  CHECK(st.stable);
  CHECK(st.sampled_stable);
  // A local search of a nonconvex problem from K*'s DC gain and the best sample: where it
  // starts and ends moves with K*, which moves with the generation (0.993 from K*'s DC gain
  // until the step peaks' steps became powers of two, then 1.0028, lag_position 0.3 % over, from
  // a start at 2.01; since the step peak's restarts tightened the samples' effort values by
  // 3e-9, 0.9944 from sample gen2 at 1.011). It improves on the better start; its verdict is its
  // values'; that a PD gain meets every spec is the next test's, from a fixed start.
  CHECK(st.worst_normalized < st.start_value);
  CHECK(st.meets_all == (st.worst_normalized <= 1.0));
  // eps_ddot + k_d eps_dot + k_p eps = d per axis: with damping ratio >= 1/sqrt(2) the
  // position map peaks at DC (1/k_p) and the velocity map at sqrt(k_p) (1/k_d).
  auto spec_index = [&](const std::string& n) {
    for (std::size_t k = 0; k < spec.specs.size(); ++k)
      if (spec.specs[k].name == n) return k;
    FAIL("no spec " << n);
    return std::size_t{0};
  };
  for (int i = 0; i < 3; ++i) REQUIRE(st.K(i, i + 3) / (2.0 * std::sqrt(st.K(i, i))) > 0.71);
  CHECK(st.continuous[spec_index("lag_position")] == Approx(1.0 / st.K(0, 0)).epsilon(1e-9));
  CHECK(st.continuous[spec_index("lag_velocity")] == Approx(1.0 / st.K(0, 3)).epsilon(1e-9));
  CHECK(st.continuous[spec_index("contour_position")] ==
        Approx(1.0 / std::min(st.K(1, 1), st.K(2, 2))).epsilon(1e-9));
  CHECK(st.continuous[spec_index("contour_velocity")] ==
        Approx(1.0 / std::min(st.K(1, 4), st.K(2, 5))).epsilon(1e-9));
  const std::vector<double> v = independent_values(spec, r.plant, st.K);
  for (std::size_t k = 0; k < v.size(); ++k) CHECK(st.continuous[k] == Approx(v[k]).epsilon(1e-9));
}

TEST_CASE(
    "a diagonal PD gain meets every spec of the paper's case: the search from Table II's K1 "
    "alone finds one",
    "[synthesis][structured]") {
  const std::string path = std::string(CCS_SOURCE_DIR) + "/examples/mmt_3pprs_generated.toml";
  SpecFile spec = parse_spec(slurp(path), path);
  REQUIRE(spec.structured.diagonal_pd);
  const StructuredResult st = structured_gain(spec, spec.plant, {{"K1", spec.controllers[0].gain}});
  INFO("worst normalized " << st.worst_normalized << " from " << st.start_value);
  CHECK(st.meets_all);
  CHECK(st.worst_normalized < 1.0);
  for (int i = 0; i < 3; ++i)
    for (int j = 0; j < 6; ++j)
      if (j != i && j != i + 3) CHECK(st.K(i, j) == 0.0);
  const std::vector<double> v = independent_values(spec, spec.plant, st.K);
  for (std::size_t k = 0; k < v.size(); ++k) CHECK(st.continuous[k] == Approx(v[k]).epsilon(1e-9));
}

TEST_CASE("structured keys are checked", "[synthesis][structured][spec]") {
  CHECK_THROWS_WITH(parse_spec(scalar_spec(1.0, "pid"), "s.toml"),
                    Catch::Contains("structured.form"));
  // diagonal_pd needs y = [e; e_dot]: this plant measures one output for one input.
  CHECK_THROWS_WITH(parse_spec(scalar_spec(1.0, "diagonal_pd"), "s.toml"),
                    Catch::Contains("diagonal_pd needs"));
}

TEST_CASE("the structured search gives the serial answer when its starts share the cores",
          "[synthesis][structured][parallel]") {
  // structured_gain runs its starts' searches side by side. The reference is each start
  // searched alone (a search of one start runs on the calling thread) with the same budget:
  // the answer is the better one's, the earlier start's on a tie, with the evaluations summed.
  const std::string path = std::string(CCS_SOURCE_DIR) + "/examples/mmt_3pprs_generated.toml";
  SpecFile spec = parse_spec(slurp(path), path);
  const std::vector<std::pair<std::string, Eigen::MatrixXd>> starts = {
      {"K1", spec.controllers[0].gain}, {"K5", spec.controllers[4].gain}};
  spec.structured.evaluations = 30;  // per start when searched alone
  std::vector<StructuredResult> alone;
  for (const auto& start : starts) alone.push_back(structured_gain(spec, spec.plant, {start}));
  spec.structured.evaluations = 60;  // 30 per start
  const StructuredResult both = structured_gain(spec, spec.plant, starts);
  const std::size_t winner = alone[1].search_value < alone[0].search_value ? 1 : 0;
  CHECK(alone[0].evaluations == 30);
  CHECK(alone[1].evaluations == 30);
  CHECK(both.evaluations == alone[0].evaluations + alone[1].evaluations);
  CHECK(both.start == starts[winner].first);
  CHECK(both.K == alone[winner].K);
  CHECK(both.start_value == alone[winner].start_value);
  CHECK(both.search_value == alone[winner].search_value);
  CHECK(both.continuous == alone[winner].continuous);
  CHECK(both.sampled == alone[winner].sampled);
  CHECK(both.worst_normalized == alone[winner].worst_normalized);
  // And the same when the pool is busy (nested in a pool task: the starts on threads of their
  // own).
  StructuredResult nested;
  synthesis_detail::for_each_index_parallel(2, [&](std::size_t i) {
    if (i == 0) nested = structured_gain(spec, spec.plant, starts);
  });
  CHECK(nested.K == both.K);
  CHECK(nested.start == both.start);
  CHECK(nested.search_value == both.search_value);
  CHECK(nested.evaluations == both.evaluations);
}
