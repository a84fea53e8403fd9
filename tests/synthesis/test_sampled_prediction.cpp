// The nonlinear verification agrees with the sampled prediction, not the continuous one, on a
// small-amplitude case where the linearization holds. The case: the nominal machine (no
// mismatch, no spindle), a slow circle (2 mm/s, r = 10 mm), K* = one static, critically damped
// PD gain with K_d T = 1.5 (K_d = 5e4 1/s, K_p = K_d^2 / 4, at 33.3 kHz: both continuous poles at
// 2.5e4 rad/s, so the whole error response lives near the servo rate), and white position noise
// of 1 nm per tick on the measured pose as the only excitation. Linear prediction of the true
// contour error's RMS over the ticks: sqrt(2) sigma sqrt(T) ||v_n -> eps_n||_2 (the n and b axes
// alike), with the H2 norm of the sampled loop (specs/measures_sampled.h: noise held per tick, as
// the simulation applies it) or of the continuous loop (the same noise read as white with density
// sigma^2 T). Measured (seed 3, 20,000 ticks): simulated 6.749e-10 m, sampled prediction 6.794e-10
// m
// (-0.65 %), continuous prediction 6.124e-10 m (+10.2 %).
#include <catch2/catch.hpp>

#include <cmath>
#include <string>

#include "plant_models/generalized_plant.h"
#include "specs/measures.h"
#include "specs/measures_sampled.h"
#include "specs/spec_file.h"
#include "synthesis/design.h"
#include "synthesis/verify.h"

using namespace ccs;

namespace {

const char* kNoiseCase = R"(
[design]
name = "sampled_prediction"
servo_rate_hz = 33333.333333333333
domain = "continuous"

[plant]
kind = "frenet_error"
m_eff = 1.94

[[controllers]]
name = "pd"
gain = [[6.25e8, 0, 0, 5e4, 0, 0], [0, 6.25e8, 0, 0, 5e4, 0], [0, 0, 6.25e8, 0, 0, 5e4]]

[[specs]]
name = "contour_position"
measure = "hinf"
inputs = ["d_n", "d_b"]
outputs = ["eps_n", "eps_b"]
max = 1.0

[outputs]
figures = false

[verification]
path = "circle"
duration_s = 0.6
noise_m = 1e-9
seed = 3
compare_samples = false
singularity = "warn"

[verification.circle]
radius = 0.01
speed = 0.002

[verification.studies]
path = false
gyro = false
circular_vs_true = false
contour_vs_axial = false
table_v = false
)";

}  // namespace

TEST_CASE(
    "the nonlinear machine's contour error under sampled noise matches the sampled-loop "
    "prediction (within 3 %) and not the continuous one",
    "[sampled][verification]") {
  const SpecFile spec = parse_spec(kNoiseCase, "sampled_prediction.toml");
  const DesignResult design = run_design(spec);
  REQUIRE(design.combined.is_static);
  const VerificationReport rep = verify_design(spec, design);
  REQUIRE(rep.kstar.status == SimulationStatus::completed);
  const double rms_sim = rep.kstar.rms_contour_error_true;

  // The linear predictions, on the Frenet plant with a unit position-noise channel.
  FrenetErrorParams fp;
  fp.m_eff = 1.94;
  fp.noise_eps = 1.0;
  const GeneralizedPlant P = frenet_error_plant(fp);
  const int vn = channel_index(P.w_names, "v_eps_n"), en = channel_index(P.z_names, "eps_n");
  REQUIRE(vn >= 0);
  REQUIRE(en >= 0);
  const StateSpace K = design.samples.front().K;
  const double T = 1.0 / spec.servo_rate_hz;
  const SampledLoop sl = sampled_closed_loop(P, K, T);
  REQUIRE(sl.stable);
  const double h2_sampled = h2_norm_sampled(sl, {vn}, {en});
  const double h2_cont = h2_norm(select_channels(closed_loop(P, K).H, {vn}, {en}));
  const double sigma = 1e-9;
  const double pred_sampled = std::sqrt(2.0) * sigma * std::sqrt(T) * h2_sampled;
  const double pred_cont = std::sqrt(2.0) * sigma * std::sqrt(T) * h2_cont;
  INFO("simulated RMS " << rms_sim << " m, sampled prediction " << pred_sampled
                        << " m, continuous prediction " << pred_cont << " m");
  // The two predictions differ clearly here, so the comparison means something.
  CHECK(std::abs(pred_sampled / pred_cont - 1.0) > 0.1);
  CHECK(std::abs(rms_sim / pred_sampled - 1.0) < 0.03);
  CHECK(std::abs(rms_sim - pred_sampled) < std::abs(rms_sim - pred_cont));
}
