// [design] domain = "sampled": the whole pipeline at the servo period (synthesis/design.h). The
// LP uses the sampled values, K* is recovered in discrete time and reproduces sum_j lambda_j H_dj
// exactly on the unit circle (checked here by an independent dense evaluation), it is exported as
// designed (its continuous counterpart's ZOH is a different loop), LQR samples are sampled-cost
// DARE designs, and the verdict is the sampled loop's; on frenet_error, state_space and
// pkm_linearized plants.
#include <catch2/catch.hpp>

#include <Eigen/Dense>
#include <cmath>
#include <complex>
#include <fstream>
#include <sstream>
#include <string>

#include "plant_models/errors.h"
#include "specs/spec_file.h"
#include "synthesis/design.h"

using namespace ccs;

namespace {

std::string slurp(const std::string& path) {
  std::ifstream f(path);
  std::stringstream ss;
  ss << f.rdbuf();
  return ss.str();
}

// The example with its [design].domain line set to `domain`.
std::string with_domain(std::string text, const char* domain) {
  const auto at = text.find("\ndomain = \"");
  REQUIRE(at != std::string::npos);
  const auto end = text.find('\n', at + 1);
  text.replace(at + 1, end - at - 1, std::string("domain = \"") + domain + "\"");
  return text;
}

SpecFile example(const std::string& name, const char* domain) {
  const std::string path = std::string(CCS_SOURCE_DIR) + "/examples/" + name;
  return parse_spec(with_domain(slurp(path), domain), path);
}

// C (zI - A)^-1 B + D at z = e^{j theta}, by a dense complex solve (independent of the design).
Eigen::MatrixXcd response(const StateSpace& s, double theta) {
  using cd = std::complex<double>;
  const cd z = std::polar(1.0, theta);
  if (s.is_static()) return s.D.cast<cd>();
  Eigen::MatrixXcd M = z * Eigen::MatrixXcd::Identity(s.n_states(), s.n_states()) - s.A.cast<cd>();
  return s.C.cast<cd>() * M.fullPivLu().solve(s.B.cast<cd>()) + s.D.cast<cd>();
}

// max over a dense grid of angles of ||G(z) - sum l_j G_j(z)|| / max ||sum l_j G_j(z)||.
double unit_circle_mix_error(const StateSpace& G, const std::vector<double>& l,
                             const std::vector<StateSpace>& Gj) {
  double err = 0.0, ref = 0.0;
  for (int i = 0; i <= 2000; ++i) {
    const double theta = 3.141592653589793 * std::pow(10.0, -6.0 * (1.0 - i / 2000.0));
    Eigen::MatrixXcd mix = Eigen::MatrixXcd::Zero(G.n_outputs(), G.n_inputs());
    for (std::size_t j = 0; j < Gj.size(); ++j) mix += l[j] * response(Gj[j], theta);
    err = std::max(err, (response(G, theta) - mix).norm());
    ref = std::max(ref, mix.norm());
  }
  return err / ref;
}

// Two PD samples that trade the lag axis against the contour axes: each alone misses one
// position spec by 56 %, only a mix meets both. 10 kHz servo, K_d T up to 0.63.
const char* kTradeOff = R"(
[design]
name = "trade_off"
servo_rate_hz = 10000.0
domain = "sampled"

[plant]
kind = "frenet_error"
m_eff = 1.94

[[controllers]]
name = "contour_stiff"
gain = [[2e6, 0, 0, 2828, 0, 0], [0, 1e7, 0, 0, 6325, 0], [0, 0, 1e7, 0, 0, 6325]]

[[controllers]]
name = "lag_stiff"
gain = [[1e7, 0, 0, 6325, 0, 0], [0, 2e6, 0, 0, 2828, 0], [0, 0, 2e6, 0, 0, 2828]]

[[specs]]
name = "contour_position"
measure = "hinf"
inputs = ["d_n", "d_b"]
outputs = ["eps_n", "eps_b"]
max = 3.2e-7

[[specs]]
name = "lag_position"
measure = "hinf"
inputs = ["d_t"]
outputs = ["eps_t"]
max = 3.2e-7

[[specs]]
name = "contour_rms"
measure = "h2"
inputs = ["d_n"]
outputs = ["eps_n"]
max = 1e-4

[[specs]]
name = "effort"
measure = "step_peak"
inputs = ["d_t", "d_n", "d_b"]
outputs = ["f_t", "f_n", "f_b"]
max = 10.0

[[specs]]
name = "lag_peak_to_peak"
measure = "peak_to_peak"
inputs = ["d_t"]
outputs = ["eps_t"]
max = 1e-5
)";

}  // namespace

TEST_CASE(
    "sampled domain: the LP mixes on sampled values and K* reproduces sum lambda_j H_dj on "
    "the unit circle to 1e-9 (dense independent check), inter-sample hold included",
    "[sampled][domain]") {
  const SpecFile spec = parse_spec(kTradeOff, "trade_off.toml");
  REQUIRE(spec.domain == DesignDomain::kSampled);
  const DesignResult r = run_design(spec);
  const CombinedResult& c = r.combined;
  REQUIRE(r.samples.size() == 2);
  for (const auto& s : r.samples) {
    INFO(s.name);
    REQUIRE(s.usable);
    for (std::size_t k = 0; k < spec.specs.size(); ++k) CHECK(s.values[k] == s.sampled[k]);
    CHECK_FALSE((s.meets[0] && s.meets[1]));  // each alone misses a position spec
  }
  CHECK(c.domain == DesignDomain::kSampled);
  CHECK(c.lambda(0) > 0.1);
  CHECK(c.lambda(1) > 0.1);
  CHECK(r.meets_all);
  CHECK(r.meets_all == c.sampled_meets_all);
  CHECK(r.verdict.find("sampled loop") != std::string::npos);
  CHECK_FALSE(c.is_static);  // a mix of two static gains is a dynamic K*

  const double T = 1.0 / spec.servo_rate_hz;
  const GeneralizedPlant& P = r.plant;
  const SampledLoop kstar = sampled_closed_loop(P, c.K_star_discrete, T);
  REQUIRE(kstar.stable);
  std::vector<StateSpace> H, hold;
  std::vector<double> l;
  for (std::size_t j = 0; j < r.samples.size(); ++j) {
    const SampledLoop sj = sampled_closed_loop(P, r.samples[j].K_discrete, T);
    H.push_back(sj.H);
    hold.push_back(sj.hold);
    l.push_back(c.lambda(static_cast<Eigen::Index>(j)));
  }
  const double eH = unit_circle_mix_error(kstar.H, l, H);
  const double eP = unit_circle_mix_error(kstar.hold, l, hold);
  INFO("w -> z error " << eH << ", hold error " << eP);
  CHECK(eH <= 1e-9);
  CHECK(eP <= 1e-9);
  CHECK(c.sampled_combination_error <= kCombinationTol);
  // Every measure is convex in the closed loop: the exact value never exceeds the LP bound.
  for (std::size_t k = 0; k < spec.specs.size(); ++k) {
    INFO(spec.specs[k].name);
    CHECK(c.sampled[k] <= c.bound[k] * (1.0 + 1e-9));
  }
  // Exported as designed: the ZOH of the continuous counterpart is a different loop.
  REQUIRE(c.has_continuous);
  const SampledLoop zoh = sampled_closed_loop(P, discretize_zoh(c.K_star, T), T);
  REQUIRE(zoh.stable);
  CHECK(unit_circle_mix_error(zoh.H, l, H) > 1e-4);
}

TEST_CASE(
    "sampled domain on a state_space plant: LQR samples are sampled-cost DARE designs, "
    "checked, and the verdict is the sampled loop's",
    "[sampled][domain]") {
  const SpecFile cont = example("two_mass_servo.toml", "continuous");
  const SpecFile smp = example("two_mass_servo.toml", "sampled");
  const DesignResult rc = run_design(cont);
  const DesignResult rs = run_design(smp);
  REQUIRE(rs.samples.size() == rc.samples.size());
  for (std::size_t j = 0; j < rs.samples.size(); ++j) {
    const SampleResult& s = rs.samples[j];
    INFO(s.name);
    REQUIRE(s.kind == ControllerKind::kLqr);
    CHECK(s.dare_residual > 0.0);
    CHECK(s.dare_residual <= 1e-10);
    // The continuous column is the continuous LQR, as in the continuous domain.
    CHECK((s.K.D - rc.samples[j].K.D).norm() == 0.0);
    // Continuous domain: the exported sample is the ZOH of K (a static gain stays static).
    CHECK((rc.samples[j].K_discrete.D - rc.samples[j].K.D).norm() == 0.0);
    // Sampled domain: a different gain, whose sampled loop is stable.
    CHECK((s.K_discrete.D - s.K.D).norm() > 1e-6 * s.K.D.norm());
    CHECK(s.sampled_spectral_radius < 1.0);
    for (std::size_t k = 0; k < smp.specs.size(); ++k) CHECK(s.values[k] == s.sampled[k]);
  }
  CHECK(rs.meets_all == rs.combined.sampled_meets_all);
  CHECK(rs.combined.combination_error <= kCombinationTol);
  // The continuous design's own sampled column is that of its exported K*, not the LP's.
  CHECK(rc.combined.domain == DesignDomain::kContinuous);
  CHECK(rc.meets_all == (rc.combined.meets_all && rc.combined.sampled_spectral_radius < 1.0));
}

TEST_CASE("sampled domain on the pkm_linearized plant: designed and verdict on the sampled loop",
          "[sampled][domain]") {
  const SpecFile spec = example("mmt_3pprs_linearized.toml", "sampled");
  const DesignResult r = run_design(spec);
  const CombinedResult& c = r.combined;
  REQUIRE(r.linearization.has_value());
  CHECK(c.domain == DesignDomain::kSampled);
  CHECK(c.combination_error <= kCombinationTol);
  CHECK(r.meets_all == c.sampled_meets_all);
  for (std::size_t k = 0; k < spec.specs.size(); ++k) {
    INFO(spec.specs[k].name);
    CHECK(std::isfinite(c.sampled[k]));
    CHECK(c.sampled_meets[k] == spec_met(c.sampled[k], c.sampled_lower[k], spec.specs[k].max));
  }
}

TEST_CASE("an unknown [design].domain is an InputError naming the file, line and key",
          "[sampled][domain][errors]") {
  std::string text = kTradeOff;
  text.replace(text.find("\"sampled\""), 9, "\"discrete\"");
  try {
    (void)parse_spec(text, "trade_off.toml");
    FAIL("no error");
  } catch (const InputError& e) {
    const std::string msg = e.what();
    CHECK(msg.find("trade_off.toml:5:") != std::string::npos);
    CHECK(msg.find("design.domain") != std::string::npos);
    CHECK(msg.find("continuous, sampled") != std::string::npos);
  }
}
