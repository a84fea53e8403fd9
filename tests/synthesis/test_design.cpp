#include <catch2/catch.hpp>

#include <Eigen/LU>
#include <algorithm>
#include <cmath>
#include <fstream>
#include <random>
#include <sstream>
#include <string>

#include "../specs/random_systems.h"
#include "lqr/lqr.h"
#include "plant_models/errors.h"
#include "plant_models/generalized_plant.h"
#include "specs/spec_file.h"
#include "synthesis/design.h"

using namespace ccs;

namespace {

Eigen::MatrixXd paper_gain(double kp_t, double kd_t, double kp_n, double kd_n) {
  Eigen::MatrixXd K = Eigen::MatrixXd::Zero(3, 6);
  K(0, 0) = kp_t, K(1, 1) = kp_n, K(2, 2) = kp_n;
  K(0, 3) = kd_t, K(1, 4) = kd_n, K(2, 5) = kd_n;
  return K;
}

double rel_freq_diff(const StateSpace& a, const StateSpace& b) {
  double worst = 0.0;
  // (prints nothing; returns the worst relative difference over the grid)
  for (double w : {1.0, 100.0, 1e3, 3e3, 1e4, 1e5, 1e6}) {  // not 0: P_yu has poles there
    const Eigen::MatrixXcd fa = freq_response(a, w), fb = freq_response(b, w);
    worst = std::max(worst, (fa - fb).norm() / std::max(fb.norm(), 1e-300));
  }
  return worst;
}

// Two samples that each fail one spec: K_a is stiff on contour (good position, poor lag
// velocity), K_b is damped on lag (good lag velocity, poor contour position).
const std::string kMixSpec = R"(
[design]
name = "mix"
servo_rate_hz = 50000  # K_d = 5e4 needs K_d T < 2 in the sampled loop
[plant]
kind = "frenet_error"
m_eff = 2.0
[[controllers]]
name = "Ka"
gain = [[2e6, 0, 0, 0.9e4, 0, 0], [0, 12e6, 0, 0, 5e4, 0], [0, 0, 12e6, 0, 0, 5e4]]
[[controllers]]
name = "Kb"
gain = [[2e6, 0, 0, 1.6e4, 0, 0], [0, 8e6, 0, 0, 5e4, 0], [0, 0, 8e6, 0, 0, 5e4]]
[[specs]]
name = "contour_position"
measure = "hinf"
inputs = ["d_n", "d_b"]
outputs = ["eps_n", "eps_b"]
max = 1e-7
[[specs]]
name = "lag_velocity"
measure = "hinf"
inputs = ["d_t"]
outputs = ["eps_dot_t"]
max = 1e-4
)";

}  // namespace

TEST_CASE("R parameterization round trip (Eqs. 48, 53) returns the controller") {
  const GeneralizedPlant P = frenet_error_plant({1.0, 0.0, 0.0});
  SECTION("static gain") {
    const StateSpace K = StateSpace::gain(paper_gain(2e6, 1e4, 10e6, 5e4));
    const StateSpace back = minimal_realization(controller_from_r(P, r_parameterization(P, K)));
    CHECK(back.n_states() == 0);
    CHECK((back.D - K.D).norm() <= 1e-9 * K.D.norm());
  }
  SECTION("dynamic controller") {
    StateSpace K{Eigen::MatrixXd::Constant(1, 1, -2e3), Eigen::MatrixXd::Constant(1, 6, 1e3),
                 Eigen::MatrixXd::Constant(3, 1, 1e2), paper_gain(2e6, 1e4, 10e6, 5e4)};
    // The literal loop carries P_yu's double-integrator poles, which cancel only numerically
    // against gains of 1e7: the round trip loses about cond ~ K/w^2 digits at low frequency.
    const StateSpace back = controller_from_r(P, r_parameterization(P, K));
    double worst = 0.0;
    for (double w : {1e2, 1e3, 1e4, 1e5}) {
      const Eigen::MatrixXcd a = freq_response(back, w), b = freq_response(K, w);
      worst = std::max(worst, (a - b).norm() / b.norm());
    }
    CHECK(worst < 1e-9);
  }
}

TEST_CASE("R of a stabilizing static gain is the closed-loop map v -> u, K (I - P_yu K)^-1") {
  const GeneralizedPlant P = frenet_error_plant({1.0, 0.0, 0.0});
  const Eigen::MatrixXd K = paper_gain(2e6, 1e4, 10e6, 5e4);
  const StateSpace R = r_parameterization(P, StateSpace::gain(K));
  const StateSpace Pyu = P.p_yu();
  // Frequencies where I - P_yu K is well conditioned, so that the reference itself is accurate.
  for (double w : {1e3, 3e3, 1e4, 1e5}) {
    const Eigen::MatrixXcd G = freq_response(Pyu, w);
    const Eigen::MatrixXcd Kc = K.cast<std::complex<double>>();
    const Eigen::MatrixXcd expected = Kc * (Eigen::MatrixXcd::Identity(6, 6) - G * Kc).inverse();
    CHECK((freq_response(R, w) - expected).norm() <= 1e-10 * expected.norm());
  }
}

TEST_CASE("LQR samples use the paper's sign convention and match the closed form") {
  const std::string spec = R"(
[design]
name = "l"
servo_rate_hz = 1000
[plant]
kind = "frenet_error"
m_eff = 1.0
[[controllers]]
name = "L"
lqr = { q = [4e12, 1e14, 1e14, 9.6e7, 2.5e9, 2.5e9], r = [1, 1, 1] }
[[specs]]
name = "c"
measure = "hinf"
inputs = ["d_n"]
outputs = ["eps_n"]
max = 1
)";
  const SpecFile s = parse_spec(spec, "l.toml");
  double residual = 1.0;
  const StateSpace K = sample_controller(s, s.plant, s.controllers[0], &residual);
  REQUIRE(K.is_static());
  const double kp_t = std::sqrt(4e12), kd_t = std::sqrt(9.6e7 + 2.0 * kp_t);
  const double kp_n = std::sqrt(1e14), kd_n = std::sqrt(2.5e9 + 2.0 * kp_n);
  CHECK(K.D(0, 0) == Approx(kp_t).epsilon(1e-12));
  CHECK(K.D(0, 3) == Approx(kd_t).epsilon(1e-12));
  CHECK(K.D(1, 1) == Approx(kp_n).epsilon(1e-12));
  CHECK(K.D(2, 5) == Approx(kd_n).epsilon(1e-12));
  CHECK(residual < 1e-10);
}

TEST_CASE(
    "the combined closed loop H(P, K*) equals sum lambda_j H_j and specs are exact at most the "
    "bound") {
  const SpecFile s = parse_spec(kMixSpec, "mix.toml");
  const DesignResult r = run_design(s);
  REQUIRE(r.samples.size() == 2);
  // each sample fails one spec on its own
  CHECK_FALSE(r.samples[0].meets[1]);
  CHECK_FALSE(r.samples[1].meets[0]);
  const CombinedResult& c = r.combined;
  REQUIRE(c.lambda.size() == 2);
  CHECK(c.lambda.sum() == Approx(1.0).epsilon(1e-12));
  CHECK(c.lambda.minCoeff() > 0.0);  // the mix is essential
  CHECK(c.loop.internally_stable);
  CHECK(c.combination_error <= kCombinationTol);
  // independent check on the frequency response
  StateSpace mix = r.samples[0].loop.H;
  mix.C *= c.lambda(0);
  mix.D *= c.lambda(0);
  mix = parallel(mix, r.samples[1].loop.H, 1.0, c.lambda(1));
  CHECK(rel_freq_diff(c.loop.H, mix) < 1e-8);
  // convexity (Eq. 44): exact value on H* never above the LP bound
  for (std::size_t k = 0; k < s.specs.size(); ++k) CHECK(c.exact[k] <= c.bound[k] * (1.0 + 1e-9));
  CHECK(r.meets_all);
  CHECK_FALSE(c.is_static);  // a mix of two second-order loops needs a dynamic K*
  CHECK(c.K_star.n_states() > 0);
  CHECK(c.K_star.n_states() <= c.order_before_reduction);
}

TEST_CASE("a single sample gives back its own static gain as K*") {
  std::string one = kMixSpec;
  const auto pos = one.find("[[controllers]]\nname = \"Kb\"");
  REQUIRE(pos != std::string::npos);
  one.erase(pos, one.find("[[specs]]") - pos);
  const SpecFile s = parse_spec(one, "one.toml");
  const DesignResult r = run_design(s);
  CHECK(r.combined.lambda(0) == Approx(1.0));
  CHECK(r.combined.is_static);
  CHECK((r.combined.K_star.D - r.samples[0].K.D).norm() <= 1e-8 * r.samples[0].K.D.norm());
  CHECK_FALSE(r.meets_all);  // Ka fails lag_velocity
}

TEST_CASE("an unstable sample is left out of the combination with a note naming it") {
  std::string bad = kMixSpec;
  const auto pos = bad.find("[[2e6, 0, 0, 1.6e4");
  REQUIRE(pos != std::string::npos);
  bad.replace(pos, 5, "[[-2e6");
  const SpecFile s = parse_spec(bad, "bad.toml");
  const DesignResult r = run_design(s);
  CHECK_FALSE(r.samples[1].usable);
  CHECK(r.combined.lambda(1) == 0.0);
  REQUIRE_FALSE(r.notes.empty());
  CHECK_THAT(r.notes[0], Catch::Contains("Kb") && Catch::Contains("not internally stable"));
}

// A random 7-state plant (a stress run's case) with two LQR samples: k0's weights (Q up to 9e5,
// R = 2.3e-5) give a Riccati equation that the CARE solver cannot solve to its residual
// tolerance (1.8e-10 > 1e-10 after 3 Newton steps), k2's a well-posed one.
const std::string kIllConditionedLqrSpec = R"(
[design]
name = "ill_conditioned_lqr"
servo_rate_hz = 1000.0
domain = "continuous"

[plant]
kind = "state_space"
A = [[0.6061881239395819, 0.4030567131230623, -0.1388819672169443, -0.9933146318982665, -0.03799449419757442, -0.1975196936669476, -0.6487483958770685], [-1.2638548082504706, -0.641385287952832, 0.5987606917250685, 1.0306673134865891, -0.5477515653513862, 0.7034357121707475, -0.8664224689908686], [-0.7561811736902546, -0.3505898816230505, 0.48854860161291935, -0.3521881188825068, -0.1629548775473221, -0.22898387841697931, -0.12262332674107473], [4.898396812665586, 2.297530623448367, -1.497132962696862, -2.724199772583501, 0.39569950536233606, 0.6404706024422848, -4.076417179194474], [-5.718497704362728, -2.7279776785492533, 1.888576526445408, 2.851414992097933, -0.45315351368263024, -0.8315216272062549, 4.502170512045629], [2.3276081038941685, 0.6306653916742817, -0.948652967836592, -0.006111529390808834, 1.3449765586044056, -0.2985982185594284, 1.3929263526441689], [-0.7527244662713964, -0.21684884663377152, 0.10494679999293728, 0.33791251905051184, -0.1755425069790708, -0.14336624103724877, 0.6582874334135693]]
B_w = [[-0.029801632048980804], [0.01467714002656315], [0.0009035636655442522], [0.0184906750422538], [-0.00010966549830554478], [-0.009087331262466285], [0.005852010960513815]]
B_u = [[-0.49485968043432726], [0.24371567339995084], [0.015003783217254702], [0.30703988047988934], [-0.001821008774182524], [-0.15089622733258096], [0.09717334503890318]]
C_z = [[0.13028978203773714, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0], [-0.16526324606076873, 0.2823705395040184, -0.13196387678981122, 0.030323934718173635, -0.16532281366845292, -0.04392770792716092, 0.009370106543716299], [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]]
D_zu = [[0.0], [0.0], [1.0]]
C_y = [[1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0], [0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 0.0], [0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0], [0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0], [0.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0], [0.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0], [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0]]
w = ["w0"]
u = ["u0"]
z = ["e0", "e1", "u0_z"]
y = ["y0", "y1", "y2", "y3", "y4", "y5", "y6"]

[[controllers]]
name = "k0"
lqr = { q = [8002.102030884242, 140937.43456527896, 8.113539838909645, 43.040874985655236, 1842.4075945801974, 34451.611115326035, 881114.9031582183], r = [2.3266531645721588e-05] }

[[controllers]]
name = "k2"
lqr = { q = [15074265.336417582, 173118.45343451816, 1458526.8354775424, 1090.5613214327873, 149358.00165922806, 4147.131276803882, 327.312883110638], r = [11.408415280803297] }

[[specs]]
name = "s0_hinf"
measure = "hinf"
inputs = ["w0"]
outputs = ["e0", "e1", "u0_z"]
max = 1.0

[outputs]
figures = false
)";

TEST_CASE(
    "a sample whose design fails its solver's own check is left out with the solver's reason: "
    "the spec is valid and the design goes on with the rest") {
  const SpecFile s = parse_spec(kIllConditionedLqrSpec, "ill.toml");
  // The premise: k0's CARE fails its check (if a better solver passes it, this case needs
  // another sample that fails).
  REQUIRE_THROWS_AS(lqr(s.plant.A, s.plant.B_u, s.controllers[0].q, s.controllers[0].r),
                    NumericalError);
  CHECK_NOTHROW(validate_design_inputs(s));  // what --check runs: not bad input
  const DesignResult r = run_design(s);
  REQUIRE(r.samples.size() == 2);
  CHECK_FALSE(r.samples[0].designed);
  CHECK_FALSE(r.samples[0].usable);
  CHECK(r.samples[0].K.D.size() == 0);
  CHECK_THAT(r.samples[0].message,
             Catch::Contains("k0") && Catch::Contains("could not be designed") &&
                 Catch::Contains("residual check failed") && Catch::Contains("ill.toml:"));
  CHECK(r.samples[1].designed);
  CHECK(r.samples[1].usable);
  CHECK(r.combined.lambda(0) == 0.0);
  CHECK(r.combined.lambda(1) == 1.0);
  CHECK(std::any_of(r.notes.begin(), r.notes.end(), [](const std::string& n) {
    return n.find("could not be designed") != n.npos;
  }));
}

TEST_CASE("generic K* route (literal loop of Eq. 53) agrees with the structured realization") {
  const GeneralizedPlant P = frenet_error_plant({1.0, 0.0, 0.0});
  const std::vector<StateSpace> Ks = {StateSpace::gain(paper_gain(2e6, 1e4, 10e6, 5e4)),
                                      StateSpace::gain(paper_gain(5e6, 1.2e4, 8e6, 5e4))};
  const Eigen::VectorXd lambda = (Eigen::VectorXd(2) << 0.3, 0.7).finished();
  const StateSpace structured = combined_controller(P, Ks, lambda);
  CHECK(structured.n_states() == 6);  // (2 - 1) * n_x
  StateSpace R = r_parameterization(P, Ks[0]);
  R.C *= 0.3, R.D *= 0.3;
  R = parallel(R, r_parameterization(P, Ks[1]), 1.0, 0.7);
  const StateSpace generic = controller_from_r(P, R);
  CHECK(generic.n_states() == 6 + 12);
  // The generic realization carries P_yu's poles at s = 0 that only cancel numerically, so it is
  // compared where its frequency response is well conditioned.
  double worst = 0.0;
  for (double w : {1e2, 1e3, 1e4, 1e5}) {
    const Eigen::MatrixXcd a = freq_response(structured, w), b = freq_response(generic, w);
    worst = std::max(worst, (a - b).norm() / b.norm());
  }
  CHECK(worst < 1e-8);
}

TEST_CASE(
    "pkm_linearized: an exact model reproduces the ideal plant, and a heavier plant is reported "
    "against delta_D") {
  const std::string base = R"(
[design]
name = "lin"
servo_rate_hz = 50000
[plant]
kind = "pkm_linearized"
m_eff = 2.0
linearize_at_s = [0.2, 4.0]
MASS
[[controllers]]
name = "K1"
gain = [[2e6, 0, 0, 1e4, 0, 0], [0, 10e6, 0, 0, 5e4, 0], [0, 0, 10e6, 0, 0, 5e4]]
[[specs]]
name = "robust"
measure = "robust"
inputs = ["d_t", "d_n", "d_b"]
effort_outputs = ["u_t", "u_n", "u_b"]
error_outputs = ["eps_t", "eps_n", "eps_b"]
delta_D = 0.2
delta_x = 1e5
max = 1.0
[verification]
path = "hemisphere"
[verification.hemisphere]
sigma_centre_deg = 46
sigma_amplitude_deg = 7
)";
  auto with_mass = [&](const std::string& line) {
    std::string t = base;
    t.replace(t.find("MASS"), 4, line);
    return run_design(parse_spec(t, "lin.toml"));
  };
  const DesignResult exact = with_mass("mass_scale = 1.0");
  REQUIRE(exact.linearization.has_value());
  CHECK(exact.linearization->points.size() == 2);
  CHECK(exact.linearization->max_deviation <= 1e-9);
  CHECK(exact.plant.kind == "pkm_linearized");
  CHECK((exact.plant.B_u - frenet_error_plant({2.0, 0.0, 0.0}).B_u).cwiseAbs().maxCoeff() <= 1e-9);
  CHECK(exact.notes.empty());
  const DesignResult heavy = with_mass("mass_scale = 1.5");
  CHECK(heavy.linearization->max_input_perturbation == Approx(1.0 - 1.0 / 1.5).epsilon(1e-6));
  CHECK(heavy.linearization->delta_D == 0.2);
  REQUIRE_FALSE(heavy.notes.empty());
  CHECK_THAT(heavy.notes.front(), Catch::Contains("exceeds the delta_D"));
}

TEST_CASE(
    "a K* that is too fast for the servo rate fails the design with a note, even if every spec is "
    "met") {
  // Table II's K1 (K_d = 5e4 1/s) at 10 kHz: K_d T = 5 > 2, the sampled loop is unstable.
  const std::string spec = R"(
[design]
name = "fast"
servo_rate_hz = 10000
[plant]
kind = "frenet_error"
m_eff = 2.0
[[controllers]]
name = "K1"
gain = [[2e6, 0, 0, 1e4, 0, 0], [0, 10e6, 0, 0, 5e4, 0], [0, 0, 10e6, 0, 0, 5e4]]
[[specs]]
name = "contour"
measure = "hinf"
inputs = ["d_n"]
outputs = ["eps_n"]
max = 1e-6
)";
  const DesignResult slow = run_design(parse_spec(spec, "fast.toml"));
  CHECK(slow.combined.meets_all);
  CHECK(slow.combined.sampled_spectral_radius > 1.0);
  CHECK_FALSE(slow.meets_all);
  CHECK_THAT(slow.verdict, Catch::Contains("not at the servo rate"));
  std::string fast = spec;
  fast.replace(fast.find("servo_rate_hz = 10000"), 21, "servo_rate_hz = 50000");
  const DesignResult ok = run_design(parse_spec(fast, "fast.toml"));
  CHECK(ok.combined.sampled_spectral_radius < 1.0);
  CHECK(ok.meets_all);
}

TEST_CASE(
    "combination_error is exactly 0 for a system mixed with itself at weight 1, and measures "
    "any other realization or a perturbed copy by quadrature",
    "[design]") {
  std::mt19937 g(808);
  for (int trial = 0; trial < 40; ++trial) {
    const bool discrete = trial % 2 == 1;
    const StateSpace H = ccs_test::random_system(g, discrete ? 1e-3 : 0.0).H;
    INFO("trial " << trial << (discrete ? " (discrete)" : " (continuous)")
                  << ", n = " << H.n_states());
    const auto error = [&](const StateSpace& S, double weight) {
      return discrete ? combination_error_discrete(H, {{weight, &S}})
                      : combination_error(H, {{weight, &S}});
    };
    // The same realization: identically equal, exactly 0.
    const CombinationError same = error(H, 1.0);
    CHECK(same.h2_relative == 0.0);
    CHECK(same.d_relative == 0.0);
    if (H.is_static()) continue;
    // Another realization of the same transfer function (a diagonal similarity with entries
    // 2^k, exact in binary): the quadrature runs, and what it finds is the rounding of the two
    // frequency responses (up to 7e-8 on the hardest of these systems, measured), far below
    // the perturbation below.
    Eigen::VectorXd s(H.n_states());
    for (Eigen::Index i = 0; i < s.size(); ++i) s(i) = std::ldexp(1.0, static_cast<int>(i % 5) - 2);
    StateSpace T = H;
    T.A = s.asDiagonal().inverse() * H.A * s.asDiagonal();
    T.B = s.asDiagonal().inverse() * H.B;
    T.C = H.C * s.asDiagonal();
    CHECK(error(T, 1.0).h2_relative <= 1e-7);
    // A copy 1e-6 larger (C and D scaled), and H at weight 1 - 1e-6: both differ.
    StateSpace P = H;
    P.C *= 1.0 + 1e-6;
    P.D *= 1.0 + 1e-6;
    CHECK(error(P, 1.0).h2_relative == Approx(1e-6).epsilon(0.05));
    CHECK(error(H, 1.0 - 1e-6).h2_relative > 5e-7);
  }
}

TEST_CASE("K* of axis-decoupled LQR and Table II samples keeps the axes apart and its values tight",
          "[synthesis][design][parts]") {
  // The default spec: the Frenet-frame plant's three axes, diagonal Table II gains and LQR
  // samples from diagonal weights. The LQR solves part by part (exact zeros between the axes),
  // the combined K* keeps them, and its minimal realization too, so both loops of K* split into
  // the three axes and every H-infinity value is certified on a 6-state axis loop at the first
  // try, to the 1e-10 gap. (Reduced as a whole, K* closed one 18-state loop whose sampled
  // contour_position norm certified only to a gap of 3.2e-4 after 14 tries.)
  const std::string path = std::string(CCS_SOURCE_DIR) + "/examples/mmt_3pprs_generated.toml";
  std::ifstream in(path);
  std::stringstream text;
  text << in.rdbuf();
  SpecFile spec = parse_spec(text.str(), path);
  spec.verification.reset();
  spec.campaign.reset();
  const DesignResult r = run_design(spec);
  REQUIRE(r.combined.has_continuous);
  for (const SampleResult& s : r.samples) {
    INFO(s.name);
    CHECK(decoupled_blocks(s.loop.H).size() == 3);
  }
  CHECK(decoupled_blocks(r.combined.loop.H).size() == 3);
  const SampledLoop sl =
      sampled_closed_loop(spec.plant, r.combined.K_star_discrete, 1.0 / spec.servo_rate_hz);
  CHECK(decoupled_blocks(sl.H).size() == 3);
  // At the 1e-10 gap, except a norm that peaks at DC (the contour axes' position maps): there
  // the certificate's Riccati solution is nearly singular and may take retries, to at most
  // 3.2e-8 (tests/specs/test_hinf_dc_peak.cpp's bound; K*'s continuous contour_position since
  // 2026-12-25, whose generation took another way: 3.16e-8 after retries).
  for (std::size_t k = 0; k < spec.specs.size(); ++k) {
    if (spec.specs[k].measure != MeasureKind::kHinf) continue;
    INFO(spec.specs[k].name);
    const double gap = spec.specs[k].name == "contour_position" ? 3.2e-8 : 1.0001e-10;
    CHECK(r.combined.exact[k] <= r.combined.exact_lower[k] * (1.0 + gap));
    CHECK(r.combined.sampled[k] <= r.combined.sampled_lower[k] * (1.0 + gap));
  }
}

TEST_CASE(
    "K* at a vertex has the values of its own loops, not only of the sample's (the stage reuses "
    "the sample's evaluations where the loops are the same bit for bit)",
    "[vertex]") {
  SpecFile s = load_spec_file(std::string(CCS_SOURCE_DIR) + "/examples/mmt_3pprs.toml");
  // The paper's K1 (the vertex) moved to the end, so that a wrong sample index shows.
  std::rotate(s.controllers.begin(), s.controllers.begin() + 1, s.controllers.end());
  const DesignResult r = run_design(s);
  const CombinedResult& c = r.combined;
  Eigen::Index j = -1;
  for (Eigen::Index i = 0; i < c.lambda.size(); ++i)
    if (c.lambda(i) == 1.0) j = i;
  REQUIRE(j == c.lambda.size() - 1);
  REQUIRE(r.samples[static_cast<std::size_t>(j)].name == "K1");
  const StateSpace H = closed_loop(s.plant, c.K_star).H;
  const SampledLoop sl = sampled_closed_loop(s.plant, c.K_star_discrete, 1.0 / s.servo_rate_hz);
  for (std::size_t k = 0; k < s.specs.size(); ++k) {
    INFO("spec " << s.specs[k].name);
    const SpecValue ce = evaluate_spec(s.specs[k], H), se = evaluate_spec_sampled(s.specs[k], sl);
    CHECK(c.exact[k] == ce.value);
    CHECK(c.exact_lower[k] == ce.lower);
    CHECK(c.sampled[k] == se.value);
    CHECK(c.sampled_lower[k] == se.lower);
    // and every other sample's values differ from these, so a wrong index could not pass
    for (std::size_t i = 0; i + 1 < r.samples.size(); ++i)
      CHECK(r.samples[i].continuous[k] != ce.value);
  }
}
