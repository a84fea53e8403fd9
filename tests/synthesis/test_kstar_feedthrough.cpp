// K* of plants whose measurement has a feedthrough from u (D_yu != 0): recovered through the
// strictly proper measurement y' = y - D_yu u (synthesis/design.h combined_controller).
// A review found that the literal loop around R* (Eq. 53) kept an open-loop unstable or
// integrating plant's modes as hidden unstable modes of K*, so that legal designs threw
// "K* recovery: the closed loop is not internally stable" (exit 3).
#include <fmt/format.h>

#include <catch2/catch.hpp>

#include <Eigen/Dense>
#include <cmath>
#include <complex>
#include <random>
#include <string>

#include "plant_models/errors.h"
#include "plant_models/generalized_plant.h"
#include "plant_models/state_space.h"
#include "specs/spec_file.h"
#include "synthesis/design.h"

using namespace ccs;
using Eigen::MatrixXd;

namespace {

std::string row_text(const MatrixXd& M) {
  std::string s = "[";
  for (Eigen::Index i = 0; i < M.rows(); ++i) {
    s += i ? ", [" : "[";
    for (Eigen::Index j = 0; j < M.cols(); ++j)
      s += fmt::format("{}{:.17g}", j ? ", " : "", M(i, j));
    s += "]";
  }
  return s + "]";
}

// A random n-state plant with one input and one measurement y = C_y x + D_yu u + 0.01 n, two
// LQG samples (soft and hard), H2 specs on the error and the effort with thresholds e_max and
// f_max.
std::string spec_text(const MatrixXd& A, const MatrixXd& Bu, const MatrixXd& Cy, double dyu,
                      bool sampled, double e_max, double f_max) {
  const Eigen::Index n = A.rows();
  MatrixXd Bw = MatrixXd::Zero(n, 2);
  Bw.col(0) = Bu;
  Bw(0, 0) += 0.5;
  MatrixXd Cz = MatrixXd::Zero(2, n);
  Cz(0, 0) = 1.0;
  std::string q_soft, q_hard;
  for (Eigen::Index i = 0; i < n; ++i) {
    q_soft += fmt::format("{}{}", i ? ", " : "", 1.0);
    q_hard += fmt::format("{}{}", i ? ", " : "", 100.0);
  }
  return fmt::format(R"([design]
name = "feedthrough"
servo_rate_hz = 1e5
domain = "{}"

[plant]
kind = "state_space"
A = {}
B_w = {}
B_u = {}
C_z = {}
D_zu = [[0], [1]]
C_y = {}
D_yw = [[0, 0.01]]
D_yu = [[{:.17g}]]
w = ["d", "n"]
u = ["f"]
z = ["e", "f"]
y = ["m"]

[[controllers]]
name = "soft"
lqg = {{ q = [{}], r = [1], v = [1e-4] }}

[[controllers]]
name = "hard"
lqg = {{ q = [{}], r = [0.1], v = [1e-4] }}

[[specs]]
name = "e_h2"
measure = "h2"
inputs = ["d"]
outputs = ["e"]
max = {:.17g}

[[specs]]
name = "f_h2"
measure = "h2"
inputs = ["d"]
outputs = ["f"]
max = {:.17g}
)",
                     sampled ? "sampled" : "continuous", row_text(A), row_text(Bw), row_text(Bu),
                     row_text(Cz), row_text(Cy), dyu, q_soft, q_hard, e_max, f_max);
}

}  // namespace

TEST_CASE(
    "K* of random plants with a measurement feedthrough (D_yu != 0), open-loop unstable or "
    "integrating: the design runs and H(P, K*) is the mix at every frequency",
    "[synthesis][design][feedthrough]") {
  std::mt19937 gen(20261224);
  std::uniform_real_distribution<double> U(0.0, 1.0);
  int mixed = 0;
  for (int trial = 0; trial < 24; ++trial) {
    const bool sampled = trial % 2 == 1;
    const int n = 2 + trial % 3;
    MatrixXd A = MatrixXd::Zero(n, n), Bu = MatrixXd::Zero(n, 1), Cy = MatrixXd::Zero(1, n);
    // A chain x_1' = x_2, ..., x_n' = a . x + u, measured in x_1: controllable and observable.
    for (int i = 0; i + 1 < n; ++i) A(i, i + 1) = 1.0;
    for (int j = 0; j < n; ++j) A(n - 1, j) = 2.0 * U(gen) - 1.0;
    if (trial % 3 == 0) A(n - 1, 0) = 0.0;           // a pole at s = 0
    if (trial % 3 == 1) A(n - 1, 0) = 1.0 + U(gen);  // open-loop unstable
    Bu(n - 1, 0) = 1.0;
    Cy(0, 0) = 1.0;
    const double dyu = std::pow(10.0, -2.0 + 2.0 * U(gen)) * (U(gen) < 0.5 ? -1.0 : 1.0);
    CAPTURE(trial, sampled, n, dyu);
    // Pass 1: the samples' own values; pass 2: thresholds at their means, met by a mix only.
    const SpecFile probe = parse_spec(spec_text(A, Bu, Cy, dyu, sampled, 1e9, 1e9), "p.toml");
    const DesignResult r1 = run_design(probe);
    REQUIRE(r1.samples.size() == 2);
    if (!r1.samples[0].usable || !r1.samples[1].usable) continue;
    const double e_max = 0.5 * (r1.samples[0].values[0] + r1.samples[1].values[0]);
    const double f_max = 0.5 * (r1.samples[0].values[1] + r1.samples[1].values[1]);
    const SpecFile spec = parse_spec(spec_text(A, Bu, Cy, dyu, sampled, e_max, f_max), "f.toml");
    DesignResult r;
    REQUIRE_NOTHROW(r = run_design(spec));
    const CombinedResult& c = r.combined;
    if (!(c.lambda.size() == 2 && c.lambda(0) > 0.0 && c.lambda(1) > 0.0)) continue;
    ++mixed;
    CHECK(c.combination_error <= kCombinationTol);
    // (In the sampled domain at 1e5 Hz the staircase's realization of the discrete K* often
    // fails the exact check, 5.9e-9, and the recovered one is kept: the fallback at work.)
    // Independently of the design's quadrature: the closed loop of the exported K* against
    // the mix of the samples' loops at 25 frequencies (on the unit circle when sampled).
    const double T = 1.0 / spec.servo_rate_hz;
    const StateSpace H = sampled ? sampled_closed_loop(spec.plant, c.K_star_discrete, T).H
                                 : closed_loop(spec.plant, c.K_star).H;
    for (int k = 0; k < 25; ++k) {
      const double w = std::pow(10.0, -3.0 + 7.0 * k / 24.0);
      if (sampled && w * T > 3.1) break;
      const auto at = [&](const StateSpace& G) {
        if (!sampled) return freq_response(G, w);
        // G(e^{jwT}) = C (z I - A)^-1 B + D
        const std::complex<double> z = std::polar(1.0, w * T);
        const Eigen::MatrixXcd M = z * Eigen::MatrixXcd::Identity(G.n_states(), G.n_states()) -
                                   G.A.cast<std::complex<double>>();
        return Eigen::MatrixXcd(G.C.cast<std::complex<double>>() *
                                    M.partialPivLu().solve(G.B.cast<std::complex<double>>()) +
                                G.D.cast<std::complex<double>>());
      };
      Eigen::MatrixXcd mix = Eigen::MatrixXcd::Zero(H.n_outputs(), H.n_inputs());
      for (int j = 0; j < 2; ++j) {
        const StateSpace Hj =
            sampled ? sampled_closed_loop(spec.plant,
                                          r.samples[static_cast<std::size_t>(j)].K_discrete, T)
                          .H
                    : r.samples[static_cast<std::size_t>(j)].loop.H;
        mix += c.lambda(j) * at(Hj);
      }
      CAPTURE(w);
      CHECK((at(H) - mix).norm() <= 1e-8 * mix.norm());
    }
  }
  CHECK(mixed >= 12);
}

namespace {

// x' = -x + w - u, z = [x; u], y = x + w_n - u (D_yu = -1): static samples u = K y with
// K = 1 and K = -3 close stable loops (x' = -(1 + D'_j) x + ..., D'_j = K_j / (1 + K_j) = 0.5
// and 1.5), and at lambda = (1/2, 1/2) R*'s feedthrough D_R* = 1 makes I + D_R* D_yu = 0
// exactly (every number here is a dyadic rational, so the rounding cannot move it).
GeneralizedPlant improper_mix_plant() {
  GeneralizedPlant P;
  P.kind = "state_space";
  P.A = MatrixXd::Constant(1, 1, -1.0);
  P.B_w = (MatrixXd(1, 2) << 1.0, 0.0).finished();
  P.B_u = MatrixXd::Constant(1, 1, -1.0);
  P.C_z = (MatrixXd(2, 1) << 1.0, 0.0).finished();
  P.D_zw = MatrixXd::Zero(2, 2);
  P.D_zu = (MatrixXd(2, 1) << 0.0, 1.0).finished();
  P.C_y = MatrixXd::Constant(1, 1, 1.0);
  P.D_yw = (MatrixXd(1, 2) << 0.0, 1.0).finished();
  P.D_yu = MatrixXd::Constant(1, 1, -1.0);
  P.w_names = {"d", "n"};
  P.u_names = {"f"};
  P.z_names = {"e", "f"};
  P.y_names = {"m"};
  P.z_units = {"", ""};
  P.validate();
  return P;
}

}  // namespace

TEST_CASE(
    "combined_controller with D_yu != 0 refuses an improper K* (I + D_R* D_yu singular) and "
    "realizes the mix next to it",
    "[feedthrough]") {
  const GeneralizedPlant P = improper_mix_plant();
  const std::vector<StateSpace> Ks = {StateSpace::gain(MatrixXd::Constant(1, 1, 1.0)),
                                      StateSpace::gain(MatrixXd::Constant(1, 1, -3.0))};
  std::vector<ClosedLoop> loops;
  for (const StateSpace& K : Ks) {
    loops.push_back(closed_loop(P, K));
    REQUIRE(loops.back().internally_stable);
  }
  const Eigen::VectorXd half = (Eigen::VectorXd(2) << 0.5, 0.5).finished();
  REQUIRE_THROWS_AS(combined_controller(P, Ks, half), NumericalError);
  REQUIRE_THROWS_WITH(combined_controller(P, Ks, half), Catch::Contains("improper"));
  // The literal loop around R* (Eq. 53) is ill-posed at the same weights, as the header says.
  StateSpace R = r_parameterization(P, Ks[0]);
  R.C *= 0.5, R.D *= 0.5;
  R = parallel(R, r_parameterization(P, Ks[1]), 1.0, 0.5);
  CHECK_THROWS_AS(controller_from_r(P, R), NumericalError);
  // Off the singular weights K* exists (with a feedthrough of about 1/eps) and its loop is
  // the mix: the closed loop is affine in R, whatever K*'s gain.
  for (const double eps : {0x1p-4, 0x1p-12, 0x1p-20}) {
    const Eigen::VectorXd lambda = (Eigen::VectorXd(2) << 0.5 - eps, 0.5 + eps).finished();
    INFO("eps = " << eps);
    StateSpace K;
    REQUIRE_NOTHROW(K = combined_controller(P, Ks, lambda));
    const ClosedLoop L = closed_loop(P, K);
    REQUIRE(L.internally_stable);
    const CombinationError e =
        combination_error(L.H, {{lambda(0), &loops[0].H}, {lambda(1), &loops[1].H}});
    CHECK(e.h2_relative <= 1e-9);
    CHECK(e.d_relative <= 1e-9);
    CHECK(std::abs(K.D(0, 0)) > 0.1 / eps);
  }
}

namespace {

// Two copies of improper_mix_plant's channel, x_i' = -x_i + d_i - u_i, z = [x; u],
// y = x + n - u (D_yu = -I), so that the singular matrix is 2 x 2 and only rank deficient:
// samples K1 = diag(1, 1) and K2 = diag(-3, 1) give at lambda = (1/2, 1/2) I + D_R* D_yu =
// diag(0, 1/2) exactly (dyadic rationals throughout), singular in the first channel alone.
GeneralizedPlant improper_mix_plant_2x2() {
  GeneralizedPlant P;
  P.kind = "state_space";
  const MatrixXd I = MatrixXd::Identity(2, 2), O = MatrixXd::Zero(2, 2);
  P.A = -I;
  P.B_w = (MatrixXd(2, 4) << I, O).finished();
  P.B_u = -I;
  P.C_z = (MatrixXd(4, 2) << I, O).finished();
  P.D_zw = MatrixXd::Zero(4, 4);
  P.D_zu = (MatrixXd(4, 2) << O, I).finished();
  P.C_y = I;
  P.D_yw = (MatrixXd(2, 4) << O, I).finished();
  P.D_yu = -I;
  P.w_names = {"d1", "d2", "n1", "n2"};
  P.u_names = {"f1", "f2"};
  P.z_names = {"e1", "e2", "f1", "f2"};
  P.y_names = {"m1", "m2"};
  P.z_units = {"", "", "", ""};
  P.validate();
  return P;
}

}  // namespace

TEST_CASE(
    "combined_controller with two inputs refuses a K* whose I + D_R* D_yu is rank deficient and "
    "realizes the mix next to it",
    "[feedthrough]") {
  const GeneralizedPlant P = improper_mix_plant_2x2();
  const std::vector<StateSpace> Ks = {
      StateSpace::gain(Eigen::Vector2d(1.0, 1.0).asDiagonal().toDenseMatrix()),
      StateSpace::gain(Eigen::Vector2d(-3.0, 1.0).asDiagonal().toDenseMatrix())};
  std::vector<ClosedLoop> loops;
  for (const StateSpace& K : Ks) {
    loops.push_back(closed_loop(P, K));
    REQUIRE(loops.back().internally_stable);
  }
  const Eigen::VectorXd half = (Eigen::VectorXd(2) << 0.5, 0.5).finished();
  REQUIRE_THROWS_AS(combined_controller(P, Ks, half), NumericalError);
  REQUIRE_THROWS_WITH(combined_controller(P, Ks, half), Catch::Contains("improper"));
  for (const double eps : {0x1p-4, 0x1p-12, 0x1p-20}) {
    const Eigen::VectorXd lambda = (Eigen::VectorXd(2) << 0.5 - eps, 0.5 + eps).finished();
    INFO("eps = " << eps);
    StateSpace K;
    REQUIRE_NOTHROW(K = combined_controller(P, Ks, lambda));
    const ClosedLoop L = closed_loop(P, K);
    REQUIRE(L.internally_stable);
    const CombinationError e =
        combination_error(L.H, {{lambda(0), &loops[0].H}, {lambda(1), &loops[1].H}});
    CHECK(e.h2_relative <= 1e-9);
    CHECK(e.d_relative <= 1e-9);
    // The first channel's gain grows as 1/eps, the second stays the samples' common 1.
    CHECK(std::abs(K.D(0, 0)) > 0.1 / eps);
    CHECK(K.D(1, 1) == Approx(1.0).epsilon(1e-12));
  }
}
