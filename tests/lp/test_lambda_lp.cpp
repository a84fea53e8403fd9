// Tests of the lambda LP (paper Eqs. 49-51): known optima, certificates, the paper's Table III,
// degenerate and bad input, and a random "the LP mix meets every bound" property.

#include <Eigen/Dense>
#include <algorithm>
#include <catch2/catch.hpp>
#include <cmath>
#include <limits>
#include <random>
#include <string>
#include <vector>

#include "lp/lambda_lp.h"
#include "plant_models/errors.h"

namespace {

using ccs::LambdaProblem;
using ccs::LambdaResult;
using ccs::LpObjective;
using ccs::LpStatus;
using ccs::LpTieBreak;

constexpr double kTol = 1e-9;  // The LP's own feasibility / optimality tolerance.

Eigen::MatrixXd mat(int rows, int cols, std::initializer_list<double> row_major) {
  Eigen::MatrixXd m(rows, cols);
  auto it = row_major.begin();
  for (int i = 0; i < rows; ++i)
    for (int j = 0; j < cols; ++j) m(i, j) = *it++;
  return m;
}

Eigen::VectorXd vec(std::initializer_list<double> v) {
  Eigen::VectorXd out(static_cast<Eigen::Index>(v.size()));
  Eigen::Index i = 0;
  for (double x : v) out(i++) = x;
  return out;
}

LambdaProblem make(Eigen::MatrixXd phi, Eigen::VectorXd alpha,
                   LpObjective objective = LpObjective::kMaxMargin,
                   LpTieBreak tie_break = LpTieBreak::kLeximin) {
  LambdaProblem p;
  p.phi = std::move(phi);
  p.alpha = std::move(alpha);
  p.objective = objective;
  p.tie_break = tie_break;
  return p;
}

// Invariants every result must satisfy, recomputed here independently of the solver.
void check_invariants(const LambdaProblem& p, const LambdaResult& r) {
  const Eigen::Index n = p.phi.cols();
  REQUIRE(r.lambda.size() == n);
  CHECK(r.lambda.minCoeff() >= 0.0);
  CHECK(r.lambda.sum() == Approx(1.0).margin(1e-12));
  Eigen::VectorXd bound = Eigen::VectorXd::Zero(p.phi.rows());
  for (Eigen::Index j = 0; j < n; ++j) {
    if (!p.usable.empty() && !p.usable[j]) {
      CHECK(r.lambda(j) == 0.0);
      continue;
    }
    bound += r.lambda(j) * p.phi.col(j);
  }
  REQUIRE(r.bound.size() == p.phi.rows());
  for (Eigen::Index k = 0; k < bound.size(); ++k) {
    CHECK(r.bound(k) == Approx(bound(k)).epsilon(1e-12).margin(0.0));
  }
  const double worst = bound.cwiseQuotient(p.alpha).maxCoeff();
  CHECK(r.worst_normalized == Approx(worst).epsilon(1e-12));
  CHECK(r.is_feasible() == (r.worst_normalized <= 1.0 + kTol));
  if (r.is_feasible()) {
    for (Eigen::Index k = 0; k < bound.size(); ++k) CHECK(bound(k) <= p.alpha(k) * (1.0 + kTol));
    CHECK(r.shortfalls.empty());
  }
  if (r.spec_weights.size() > 0) {
    REQUIRE(r.spec_weights.size() == p.phi.rows());
    CHECK(r.spec_weights.minCoeff() >= 0.0);
    CHECK(r.spec_weights.sum() == Approx(1.0).margin(1e-12));
    // Weak duality, recomputed: every usable sample scores >= certificate_bound under y.
    double certificate = std::numeric_limits<double>::infinity();
    for (Eigen::Index j = 0; j < n; ++j) {
      if (!p.usable.empty() && !p.usable[j]) continue;
      certificate = std::min(certificate, r.spec_weights.dot(p.phi.col(j).cwiseQuotient(p.alpha)));
    }
    CHECK(r.certificate_bound == Approx(certificate).epsilon(1e-12));
    CHECK(r.certificate_bound <= r.worst_normalized + 1e-12);
    CHECK(r.worst_normalized - r.certificate_bound <=
          kTol * std::max(1.0, std::abs(r.worst_normalized)));
    for (int k : r.binding_specs) {
      CHECK(r.spec_weights(k) > 0.0);
      CHECK(bound(k) / p.alpha(k) == Approx(r.worst_normalized).epsilon(1e-9));
    }
  }
}

// Replaces phi(spec, sample) and reports the worst normalized bound of the new problem.
double worst_with(LambdaProblem p, int spec, int sample, double value) {
  p.phi(spec, sample) = value;
  p.objective = LpObjective::kMaxMargin;
  return ccs::solve_lambda_lp(p).worst_normalized;
}

}  // namespace

TEST_CASE("max-margin LP reaches the hand-solved optimum lambda and t", "[lp]") {
  struct Case {
    const char* name;
    Eigen::MatrixXd phi;
    Eigen::VectorXd alpha;
    Eigen::VectorXd lambda;
    double t;
  };
  // diag(a): t = 1 / sum(1 / a_i), lambda_i proportional to 1 / a_i.
  const Case c = GENERATE(values<Case>({
      {"2x2 diag(2, 1)", mat(2, 2, {2, 0, 0, 1}), vec({1, 1}), vec({1.0 / 3, 2.0 / 3}), 2.0 / 3},
      {"2x2 diag(2, 1) in N and m", mat(2, 2, {2 * 3.46, 0, 0, 1e-7}), vec({3.46, 1e-7}),
       vec({1.0 / 3, 2.0 / 3}), 2.0 / 3},
      {"2x2 symmetric, infeasible", mat(2, 2, {1, 3, 3, 1}), vec({1, 1}), vec({0.5, 0.5}), 2.0},
      {"3x3 diag(1, 2, 4) with mixed units", mat(3, 3, {3.46, 0, 0, 0, 2e-7, 0, 0, 0, 4e-4}),
       vec({3.46, 1e-7, 1e-4}), vec({4.0 / 7, 2.0 / 7, 1.0 / 7}), 4.0 / 7},
      {"3x3 with a dominated sample, optimum on the boundary t = 1",
       mat(3, 3, {0.5, 1.5, 2, 1.5, 0.5, 2, 0.9, 0.9, 2}), vec({1, 1, 1}), vec({0.5, 0.5, 0}), 1.0},
      {"3 specs x 2 samples, a single sample is optimal", mat(3, 2, {0.5, 0.9, 0.4, 0.95, 0.3, 2}),
       vec({1, 1, 1}), vec({1, 0}), 0.5},
  }));
  const auto tie_break = GENERATE(LpTieBreak::kNone, LpTieBreak::kLeximin);
  INFO(c.name);
  const LambdaProblem p = make(c.phi, c.alpha, LpObjective::kMaxMargin, tie_break);
  const LambdaResult r = ccs::solve_lambda_lp(p);
  check_invariants(p, r);
  CHECK(r.worst_normalized == Approx(c.t).epsilon(1e-12));
  for (Eigen::Index j = 0; j < c.lambda.size(); ++j) {
    CHECK(r.lambda(j) == Approx(c.lambda(j)).margin(1e-12));
  }
  CHECK(r.is_feasible() == (c.t <= 1.0));
}

TEST_CASE("when only a mix is feasible the LP finds it and no single sample does", "[lp]") {
  // Each sample alone misses one spec by 50 %; the 50/50 mix meets both with 10 % margin.
  const Eigen::MatrixXd phi = mat(2, 2, {1.5 * 3.46, 0.3 * 3.46, 0.3e-7, 1.5e-7});
  const Eigen::VectorXd alpha = vec({3.46, 1e-7});
  for (int alone = 0; alone < 2; ++alone) {
    LambdaProblem p = make(phi, alpha);
    p.usable = {alone == 0, alone == 1};
    const LambdaResult r = ccs::solve_lambda_lp(p);
    check_invariants(p, r);
    CHECK_FALSE(r.is_feasible());
    CHECK(r.worst_normalized == Approx(1.5));
  }
  const auto objective = GENERATE(LpObjective::kFeasibility, LpObjective::kMaxMargin);
  const LambdaProblem p = make(phi, alpha, objective);
  const LambdaResult r = ccs::solve_lambda_lp(p);
  check_invariants(p, r);
  CHECK(r.is_feasible());
  CHECK(r.status == LpStatus::kFeasible);
  CHECK(r.lambda.minCoeff() > 0.0);
  if (objective == LpObjective::kMaxMargin) {
    CHECK(r.worst_normalized == Approx(0.9).epsilon(1e-12));
    CHECK(r.lambda(0) == Approx(0.5).epsilon(1e-12));
    CHECK(r.binding_specs == std::vector<int>{0, 1});
  } else {
    CHECK(r.spec_weights.size() == 0);  // Feasibility mode solves no max-margin problem.
    CHECK(r.binding_specs.empty());
    CHECK(std::isnan(r.certificate_bound));
  }
}

TEST_CASE("infeasible problems return the binding specs and a dual certificate > 1", "[lp]") {
  struct Case {
    const char* name;
    Eigen::MatrixXd phi;
    Eigen::VectorXd alpha;
    double t;
    std::vector<int> binding;
    Eigen::VectorXd y;  // Expected spec weights.
  };
  const Case c = GENERATE(values<Case>({
      {"symmetric 2x2", mat(2, 2, {2, 0.5, 0.5, 2}), vec({1, 1}), 1.25, {0, 1}, vec({0.5, 0.5})},
      {"a third spec that is not binding",
       mat(3, 2, {2, 0.5, 0.5, 2, 0.1, 0.1}),
       vec({1, 1, 1}),
       1.25,
       {0, 1},
       vec({0.5, 0.5, 0})},
      // Spec 2 is missed by every sample (1.2 and 1.5 x threshold); sample 0 is best on it and
      // meets the other specs, so the optimum is sample 0 alone.
      {"a spec met by no sample",
       mat(3, 2, {0.5, 0.2, 0.3, 0.2, 1.2e-7, 1.5e-7}),
       vec({1, 1, 1e-7}),
       1.2,
       {2},
       vec({0, 0, 1})},
      // t = 1 + 1e-6: only just infeasible, above the 1e-9 tolerance.
      {"a hair over the threshold",
       mat(2, 2, {2, 0.5, 0.5, 2}),
       vec({1.25 / (1 + 1e-6), 1.25 / (1 + 1e-6)}),
       1 + 1e-6,
       {0, 1},
       vec({})},
  }));
  const auto objective = GENERATE(LpObjective::kFeasibility, LpObjective::kMaxMargin);
  INFO(c.name);
  const LambdaProblem p = make(c.phi, c.alpha, objective);
  const LambdaResult r = ccs::solve_lambda_lp(p);
  check_invariants(p, r);
  CHECK(r.status == LpStatus::kInfeasible);
  CHECK(r.worst_normalized == Approx(c.t).epsilon(1e-12));
  CHECK(r.certificate_bound > 1.0);
  CHECK(r.binding_specs == c.binding);
  for (Eigen::Index k = 0; k < c.y.size(); ++k) {
    CHECK(r.spec_weights(k) == Approx(c.y(k)).margin(1e-12));
  }
  CHECK(r.message.find("infeasible") == 0);
  CHECK(r.message.find("spec " + std::to_string(c.binding.front())) != std::string::npos);
}

TEST_CASE("shortfall values are the exact thresholds that make the LP feasible", "[lp]") {
  // Symmetric 2x2 by hand: with phi(0, 0) = x the optimum needs lambda_0 >= 2/3 for spec 1,
  // then spec 0 needs 2x/3 + 1/6 <= 1, i.e. x <= 1.25.
  const LambdaProblem p = make(mat(2, 2, {2, 0.5, 0.5, 2}), vec({1, 1}));
  const LambdaResult r = ccs::solve_lambda_lp(p);
  REQUIRE(r.shortfalls.size() == 2);
  CHECK(r.shortfalls[0].sample == 0);
  CHECK(r.shortfalls[0].spec == 0);
  CHECK(r.shortfalls[0].value == 2.0);
  CHECK(r.shortfalls[0].needed == Approx(1.25).epsilon(1e-12));
  CHECK(r.shortfalls[1].sample == 1);
  CHECK(r.shortfalls[1].spec == 1);
  CHECK(r.shortfalls[1].needed == Approx(1.25).epsilon(1e-12));
  for (const auto& f : r.shortfalls) {
    CHECK(worst_with(p, f.spec, f.sample, f.needed) <= 1.0 + kTol);
    CHECK(worst_with(p, f.spec, f.sample, f.needed * (1 + 1e-6)) > 1.0 + kTol);
  }

  // Blocked case: both samples miss spec 2, and specs 0 and 1 cannot both be met by any mix,
  // so no single entry can rescue anything: every shortfall is -inf.
  const LambdaProblem q = make(mat(3, 2, {2, 0.5, 0.5, 2, 1.2, 3}), vec({1, 1, 1}));
  const LambdaResult s = ccs::solve_lambda_lp(q);
  check_invariants(q, s);
  CHECK(s.binding_specs == std::vector<int>{0, 2});
  REQUIRE(s.shortfalls.size() == 3);
  for (const auto& f : s.shortfalls) {
    INFO("sample " << f.sample << " spec " << f.spec);
    CHECK(q.phi(f.spec, f.sample) > q.alpha(f.spec));
    CHECK(std::isinf(f.needed));
    CHECK(f.needed < 0.0);
    CHECK(worst_with(q, f.spec, f.sample, 0.0) > 1.0 + kTol);
  }
}

namespace {

// Paper Table III: columns phi_u [N], phi_ROBUST [-], contour [m], contour velocity [m/s],
// lag [m], lag velocity [m/s]; rows K1..K5 (here transposed: one column per sample).
LambdaProblem table_iii() {
  LambdaProblem p;
  p.phi = mat(6, 5, {3.461,   3.468,    3.456,   3.522,    3.408,    //
                     0.9489,  0.9827,   0.8391,  0.9654,   0.9575,   //
                     1.00e-7, 0.907e-7, 1.11e-7, 0.70e-7,  1.25e-7,  //
                     2.00e-5, 1.82e-5,  2.51e-5, 1.82e-5,  2.00e-5,  //
                     5.00e-7, 6.68e-7,  8.31e-7, 0.997e-7, 2.00e-7,  //
                     1.00e-4, 1.26e-4,  1.99e-4, 5.01e-4,  0.83e-4});
  p.alpha = vec({3.46, 1.00, 1e-7, 2e-5, 8e-7, 1e-4});
  p.spec_names = {"phi_u", "phi_ROBUST", "contour", "contour velocity", "lag", "lag velocity"};
  return p;
}

}  // namespace

TEST_CASE("paper Table III: the LP bound is infeasible by a hair, best worst case 1.0003",
          "[lp][paper]") {
  LambdaProblem p = table_iii();
  p.objective = GENERATE(LpObjective::kFeasibility, LpObjective::kMaxMargin);
  p.tie_break = GENERATE(LpTieBreak::kNone, LpTieBreak::kLeximin);
  const LambdaResult r = ccs::solve_lambda_lp(p);
  check_invariants(p, r);
  CHECK(r.status == LpStatus::kInfeasible);
  // The table has 4 significant digits, so 1.0003 is what it supports; README value.
  CHECK(std::round(r.worst_normalized * 1e4) / 1e4 == 1.0003);
  CHECK(r.binding_specs == std::vector<int>{0, 2, 5});  // phi_u, contour, lag velocity
  CHECK(r.certificate_bound > 1.0);

  // Independent check by KKT: support {K1, K2, K5}, binding rows {0, 2, 5} all equal t, and
  // sum lambda = 1: four linear equations in (lambda_1, lambda_2, lambda_5, t).
  const Eigen::MatrixXd a = p.phi.array().colwise() / p.alpha.array();
  const int rows[3] = {0, 2, 5}, cols[3] = {0, 1, 4};
  Eigen::Matrix4d kkt = Eigen::Matrix4d::Zero();
  Eigen::Vector4d rhs(0, 0, 0, 1);
  for (int i = 0; i < 3; ++i) {
    for (int j = 0; j < 3; ++j) kkt(i, j) = a(rows[i], cols[j]);
    kkt(i, 3) = -1.0;
    kkt(3, i) = 1.0;
  }
  const Eigen::Vector4d x = kkt.fullPivLu().solve(rhs);
  CHECK(r.worst_normalized == Approx(x(3)).epsilon(1e-12));
  for (int j = 0; j < 3; ++j) CHECK(r.lambda(cols[j]) == Approx(x(j)).epsilon(1e-9));
  CHECK(r.lambda(2) == 0.0);
  CHECK(r.lambda(3) == 0.0);
  // Dual side: y on the binding rows makes K1, K2, K5 score exactly t and K3, K4 score more.
  Eigen::Matrix4d dual = Eigen::Matrix4d::Zero();
  for (int j = 0; j < 3; ++j) {
    for (int i = 0; i < 3; ++i) dual(j, i) = a(rows[i], cols[j]);
    dual(j, 3) = -1.0;
    dual(3, j) = 1.0;
  }
  const Eigen::Vector4d yd = dual.fullPivLu().solve(rhs);
  for (int i = 0; i < 3; ++i) CHECK(r.spec_weights(rows[i]) == Approx(yd(i)).epsilon(1e-9));
  CHECK(yd(3) == Approx(x(3)).epsilon(1e-12));  // Strong duality of the hand solution.
  CHECK(r.message.find("phi_u") != std::string::npos);
  CHECK(r.message.find("lag velocity") != std::string::npos);
}

TEST_CASE("paper Table III: each shortfall is the exact value that makes the LP feasible",
          "[lp][paper]") {
  const LambdaProblem p = table_iii();
  const LambdaResult r = ccs::solve_lambda_lp(p);
  REQUIRE_FALSE(r.shortfalls.empty());
  bool some_finite = false;
  for (const auto& f : r.shortfalls) {
    INFO("sample " << f.sample << " spec " << f.spec << " needed " << f.needed);
    CHECK(f.value == p.phi(f.spec, f.sample));
    CHECK(f.value > p.alpha(f.spec));
    CHECK(std::find(r.binding_specs.begin(), r.binding_specs.end(), f.spec) !=
          r.binding_specs.end());
    if (std::isinf(f.needed)) {
      CHECK(worst_with(p, f.spec, f.sample, 0.0) > 1.0 + kTol);
      continue;
    }
    some_finite = true;
    CHECK(f.needed < f.value);
    CHECK(worst_with(p, f.spec, f.sample, f.needed) <= 1.0 + kTol);
    CHECK(worst_with(p, f.spec, f.sample, f.needed * (1 + 1e-6)) > 1.0 + kTol);
  }
  CHECK(some_finite);
  // K1 misses only phi_u (3.461 N vs 3.46 N): alone it would do at 3.46 N.
  CHECK(r.shortfalls.front().sample == 0);
  CHECK(r.shortfalls.front().spec == 0);
  CHECK(r.shortfalls.front().needed == Approx(3.46).epsilon(1e-9));
}

TEST_CASE("the leximin tie-break minimizes the next-worst spec at the optimal t", "[lp]") {
  // Spec 0 is 1 for every mix, so every lambda is max-margin optimal; leximin then balances
  // specs 1 and 2: 0.2 l + 0.8 (1 - l) = 0.9 l + 0.1 (1 - l) at l = 0.5, both 0.5.
  const Eigen::MatrixXd phi = mat(3, 2, {1, 1, 0.2, 0.8, 0.9, 0.1});
  const LambdaProblem lex = make(phi, vec({1, 1, 1}));
  const LambdaResult r = ccs::solve_lambda_lp(lex);
  check_invariants(lex, r);
  CHECK(r.lambda(0) == Approx(0.5).epsilon(1e-12));
  CHECK(r.bound(1) == Approx(0.5).epsilon(1e-12));
  CHECK(r.bound(2) == Approx(0.5).epsilon(1e-12));
  CHECK(r.binding_specs == std::vector<int>{0});

  const LambdaProblem plain = make(phi, vec({1, 1, 1}), LpObjective::kMaxMargin, LpTieBreak::kNone);
  const LambdaResult s = ccs::solve_lambda_lp(plain);
  check_invariants(plain, s);
  CHECK(s.worst_normalized == Approx(1.0).epsilon(1e-12));
  // Whatever vertex Clp picked, leximin's next-worst spec is no worse.
  CHECK(std::max(r.bound(1), r.bound(2)) <= std::max(s.bound(1), s.bound(2)) + 1e-12);
  // Deterministic: the same input gives the same lambda, bit for bit.
  CHECK(ccs::solve_lambda_lp(plain).lambda == s.lambda);
  CHECK(ccs::solve_lambda_lp(lex).lambda == r.lambda);
}

TEST_CASE("degenerate inputs: one sample, identical samples, unusable samples", "[lp]") {
  SECTION("one sample gets lambda = 1") {
    const LambdaProblem p = make(mat(3, 1, {3.0, 0.5e-7, 1e-5}), vec({3.46, 1e-7, 2e-5}));
    const LambdaResult r = ccs::solve_lambda_lp(p);
    check_invariants(p, r);
    CHECK(r.lambda(0) == 1.0);
    CHECK(r.worst_normalized == Approx(3.0 / 3.46).epsilon(1e-14));
    CHECK(r.is_feasible());
    CHECK(r.binding_specs == std::vector<int>{0});
  }
  SECTION("identical samples give the shared value, deterministically") {
    const auto tie_break = GENERATE(LpTieBreak::kNone, LpTieBreak::kLeximin);
    const Eigen::MatrixXd phi = mat(2, 3, {0.8, 0.8, 0.8, 1.1, 1.1, 1.1});
    const LambdaProblem p = make(phi, vec({1, 1}), LpObjective::kMaxMargin, tie_break);
    const LambdaResult r = ccs::solve_lambda_lp(p);
    check_invariants(p, r);
    CHECK(r.worst_normalized == Approx(1.1).epsilon(1e-14));
    CHECK_FALSE(r.is_feasible());
    CHECK(r.binding_specs == std::vector<int>{1});
    CHECK(ccs::solve_lambda_lp(p).lambda == r.lambda);
    // Every sample fails the binding spec and nothing else would help it.
    CHECK(r.shortfalls.size() == 3);
    for (const auto& f : r.shortfalls) CHECK(f.needed == Approx(1.0).epsilon(1e-12));
  }
  SECTION("unusable samples get lambda = 0 and may hold inf or NaN") {
    const double inf = std::numeric_limits<double>::infinity();
    const double nan = std::numeric_limits<double>::quiet_NaN();
    // Sample 1 would be perfect, but its closed loop is unstable.
    LambdaProblem p = make(mat(2, 4, {2, 0, inf, 0, 0, 0, nan, 1}), vec({1, 1}));
    p.usable = {true, false, false, true};
    const LambdaResult r = ccs::solve_lambda_lp(p);
    check_invariants(p, r);
    CHECK(r.lambda(1) == 0.0);
    CHECK(r.lambda(2) == 0.0);
    CHECK(r.lambda(0) == Approx(1.0 / 3).epsilon(1e-12));
    CHECK(r.lambda(3) == Approx(2.0 / 3).epsilon(1e-12));
    CHECK(r.worst_normalized == Approx(2.0 / 3).epsilon(1e-12));
    CHECK(r.bound.allFinite());
  }
  SECTION("an unusable sample is excluded from the infeasibility certificate") {
    LambdaProblem p = make(mat(2, 3, {2, 0.5, 0.1, 0.5, 2, 0.1}), vec({1, 1}));
    p.usable = {true, true, false};
    const LambdaResult r = ccs::solve_lambda_lp(p);
    check_invariants(p, r);
    CHECK_FALSE(r.is_feasible());
    CHECK(r.certificate_bound == Approx(1.25).epsilon(1e-12));
    for (const auto& f : r.shortfalls) CHECK(f.sample != 2);
  }
}

TEST_CASE("bad input throws InputError naming the shapes", "[lp]") {
  const double nan = std::numeric_limits<double>::quiet_NaN();
  struct Case {
    const char* name;
    LambdaProblem problem;
    const char* expected;  // Substring of the message.
  };
  auto with_usable = [](LambdaProblem p, std::vector<bool> u) {
    p.usable = std::move(u);
    return p;
  };
  auto with_names = [](LambdaProblem p, std::vector<std::string> n) {
    p.spec_names = std::move(n);
    return p;
  };
  const Eigen::MatrixXd phi = mat(2, 3, {1, 2, 3, 4, 5, 6});
  const Case c = GENERATE_COPY(values<Case>({
      {"alpha size", make(phi, vec({1, 1, 1})),
       "expected (2,) to match phi of shape (2, 3) but found (3,)"},
      {"usable size", with_usable(make(phi, vec({1, 1})), {true}),
       "expected (3,) to match phi of shape (2, 3) but found (1,)"},
      {"spec_names size", with_names(make(phi, vec({1, 1})), {"a", "b", "c"}),
       "spec_names; expected (2,)"},
      {"empty phi", make(Eigen::MatrixXd(0, 0), Eigen::VectorXd(0)), "found (0, 0)"},
      {"alpha = 0", make(phi, vec({1, 0})), "alpha(1) = 0"},
      {"alpha < 0", make(phi, vec({-1, 1})), "alpha(0) = -1"},
      {"alpha NaN", make(phi, vec({1, nan})), "alpha(1) = nan"},
      {"phi NaN", make(mat(2, 2, {1, nan, 1, 1}), vec({1, 1})), "phi(0, 1) = nan"},
      {"phi negative", make(mat(2, 2, {1, 1, -1, 1}), vec({1, 1})), "phi(1, 0) = -1"},
      {"no usable sample", with_usable(make(phi, vec({1, 1})), {false, false, false}),
       "none of the 3 samples is usable"},
  }));
  INFO(c.name);
  CHECK_THROWS_AS(ccs::solve_lambda_lp(c.problem), ccs::InputError);
  CHECK_THROWS_WITH(ccs::solve_lambda_lp(c.problem), Catch::Contains(c.expected));
}

TEST_CASE("objective and tie-break strings round-trip and unknown ones throw", "[lp]") {
  for (auto o : {LpObjective::kFeasibility, LpObjective::kMaxMargin}) {
    CHECK(ccs::parse_lp_objective(ccs::to_string(o)) == o);
  }
  for (auto t : {LpTieBreak::kNone, LpTieBreak::kLeximin}) {
    CHECK(ccs::parse_lp_tie_break(ccs::to_string(t)) == t);
  }
  CHECK(ccs::to_string(LpObjective::kMaxMargin) == "max_margin");
  CHECK(ccs::to_string(LpStatus::kInfeasible) == "infeasible");
  CHECK_THROWS_AS(ccs::parse_lp_objective("maxmargin"), ccs::InputError);
  CHECK_THROWS_WITH(ccs::parse_lp_objective("maxmargin"), Catch::Contains("\"max_margin\""));
  CHECK_THROWS_AS(ccs::parse_lp_tie_break("sparse"), ccs::InputError);
  CHECK(LambdaProblem{}.objective == LpObjective::kMaxMargin);
}

TEST_CASE("lambda from the LP meets every spec bound on random feasible problems", "[lp][random]") {
  std::mt19937 rng(20240611u);
  std::uniform_int_distribution<int> size(1, 8);
  std::uniform_real_distribution<double> unit(0.0, 1.0);
  int n_problems = 0;
  for (int trial = 0; trial < 200; ++trial) {
    const int m = size(rng), n = size(rng);
    LambdaProblem p;
    // Rows in units from 1e-8 (m) to 1e2 (N), spread like the paper's specs.
    p.phi.resize(m, n);
    Eigen::VectorXd scale(m);
    for (int k = 0; k < m; ++k) {
      scale(k) = std::pow(10.0, -8.0 + 10.0 * unit(rng));
      for (int j = 0; j < n; ++j) p.phi(k, j) = scale(k) * (0.1 + 2.0 * unit(rng));
    }
    // Feasible by construction: alpha >= phi * lambda0 for a random lambda0 on the simplex.
    Eigen::VectorXd lambda0(n);
    for (int j = 0; j < n; ++j) lambda0(j) = -std::log(1.0 - unit(rng));
    lambda0 /= lambda0.sum();
    p.alpha = p.phi * lambda0;
    for (int k = 0; k < m; ++k) p.alpha(k) *= 1.0 + 0.3 * unit(rng);
    p.objective = trial % 2 ? LpObjective::kFeasibility : LpObjective::kMaxMargin;
    p.tie_break = trial % 3 ? LpTieBreak::kLeximin : LpTieBreak::kNone;
    INFO("trial " << trial << " (" << m << " x " << n << ")");
    const LambdaResult r = ccs::solve_lambda_lp(p);
    check_invariants(p, r);
    REQUIRE(r.is_feasible());
    const Eigen::VectorXd bound = p.phi * r.lambda;
    for (int k = 0; k < m; ++k) CHECK(bound(k) <= p.alpha(k) * (1.0 + kTol));
    if (p.objective == LpObjective::kMaxMargin) {
      // Optimal: no worse than the constructing mix or any single sample.
      const Eigen::VectorXd a0 = (p.phi * lambda0).cwiseQuotient(p.alpha);
      CHECK(r.worst_normalized <= a0.maxCoeff() + 1e-12);
      for (int j = 0; j < n; ++j) {
        CHECK(r.worst_normalized <= p.phi.col(j).cwiseQuotient(p.alpha).maxCoeff() + 1e-12);
      }
    }
    ++n_problems;
  }
  CHECK(n_problems == 200);
}

TEST_CASE("max-margin optimum is certified by duality on random problems of either status",
          "[lp][random]") {
  std::mt19937 rng(7u);
  std::uniform_int_distribution<int> size(1, 7);
  std::uniform_real_distribution<double> unit(0.0, 1.0);
  int n_infeasible = 0;
  for (int trial = 0; trial < 200; ++trial) {
    const int m = size(rng), n = size(rng);
    LambdaProblem p;
    p.phi.resize(m, n);
    p.alpha.resize(m);
    for (int k = 0; k < m; ++k) {
      p.alpha(k) = std::pow(10.0, -7.0 + 8.0 * unit(rng));
      for (int j = 0; j < n; ++j) p.phi(k, j) = p.alpha(k) * 2.0 * unit(rng);
    }
    INFO("trial " << trial << " (" << m << " x " << n << ")");
    const LambdaResult r = ccs::solve_lambda_lp(p);
    check_invariants(p, r);  // Includes the recomputed duality gap.
    // No random mix does better than the LP's optimum.
    for (int s = 0; s < 20; ++s) {
      Eigen::VectorXd l(n);
      for (int j = 0; j < n; ++j) l(j) = -std::log(1.0 - unit(rng));
      l /= l.sum();
      CHECK(r.worst_normalized <= (p.phi * l).cwiseQuotient(p.alpha).maxCoeff() + 1e-12);
    }
    if (!r.is_feasible()) {
      ++n_infeasible;
      CHECK(r.certificate_bound > 1.0);
      CHECK_FALSE(r.binding_specs.empty());
    }
  }
  CHECK(n_infeasible > 20);  // Both outcomes are exercised.
  CHECK(n_infeasible < 180);
}

TEST_CASE("badly scaled LPs solve: thresholds 1e-12..1e12, spec values 1e-14..1e3", "[lp]") {
  // The normalized entries phi / alpha span 1e-26..1e15. Every problem must give an answer on
  // the simplex whose recomputed worst bound decides the status, and (proven or not) a dual
  // bound no larger than it.
  std::mt19937 g(20261215);
  std::uniform_real_distribution<double> U(0.0, 1.0);
  int unproven = 0;
  for (int k = 0; k < 5000; ++k) {
    const int ns = 1 + static_cast<int>(g() % 8), nj = 1 + static_cast<int>(g() % 8);
    ccs::LambdaProblem p;
    p.phi.resize(ns, nj);
    p.alpha.resize(ns);
    for (int i = 0; i < ns; ++i) {
      p.alpha(i) = std::pow(10.0, -12.0 + 24.0 * U(g));
      for (int j = 0; j < nj; ++j) p.phi(i, j) = std::pow(10.0, -14.0 + 17.0 * U(g));
    }
    if (k % 3 == 0)  // thresholds near the values: feasibility decided near 1
      for (int i = 0; i < ns; ++i)
        p.alpha(i) = p.phi.row(i).mean() * std::pow(10.0, -1.0 + 2.0 * U(g));
    p.objective = k % 2 ? ccs::LpObjective::kMaxMargin : ccs::LpObjective::kFeasibility;
    INFO("problem " << k << " (" << ns << " x " << nj << ")");
    ccs::LambdaResult r;
    REQUIRE_NOTHROW(r = ccs::solve_lambda_lp(p));
    REQUIRE(r.lambda.minCoeff() >= 0.0);
    REQUIRE(std::abs(r.lambda.sum() - 1.0) < 1e-12);
    const double worst = (p.phi * r.lambda).cwiseQuotient(p.alpha).maxCoeff();
    CHECK(std::abs(worst - r.worst_normalized) <= 1e-12 * worst);
    CHECK(r.is_feasible() == (worst <= 1.0 + ccs::kLpFeasibilityTolerance));
    if (!std::isnan(r.certificate_bound)) {
      CHECK(r.certificate_bound <= worst * (1 + 1e-12));
      if (r.optimality_proven)
        CHECK(worst - r.certificate_bound <= ccs::kLpOptimalityTolerance * std::max(1.0, worst));
    }
    if (!r.optimality_proven) ++unproven;
  }
  CHECK(unproven <= 5);  // measured: 0 of 5000 (and 0 of 20000 with another seed)
}
