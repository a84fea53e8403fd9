// The verification's verdict inputs (issue 12): the sampled loop as simulated, the plant
// mismatch table and its mirror image, the limits naming the lag error they bound, and default
// paths that stay clear of the machine's singularity.
#include <catch2/catch.hpp>

#include <Eigen/Eigenvalues>
#include <algorithm>
#include <cmath>
#include <fstream>
#include <memory>
#include <random>
#include <sstream>
#include <string>

#include "plant_models/errors.h"
#include "specs/spec_file.h"
#include "synthesis/verify.h"
#include "verification/simulation.h"

using namespace ccs;

namespace {

std::string slurp(const std::string& p) {
  std::ifstream in(p);
  std::ostringstream s;
  s << in.rdbuf();
  return s.str();
}

std::string default_spec_text() {
  return slurp(std::string(CCS_SOURCE_DIR) + "/examples/mmt_3pprs.toml");
}

std::string replace(std::string text, const std::string& from, const std::string& to) {
  const auto pos = text.find(from);
  REQUIRE(pos != std::string::npos);
  return text.replace(pos, from.size(), to);
}

// Largest |root| of z^3 - 2 z^2 + z + c2 (z + 1) + c1 (z - 1) = 0 with c2 = K_p T^2 / 2 and
// c1 = K_d T: the characteristic polynomial, derived by hand, of one axis of
// eps_ddot = -u under a zero-order hold with u = K_p eps + K_d eps_dot applied one tick late.
double delayed_pd_radius(double kp, double kd, double T) {
  const double c2 = 0.5 * kp * T * T, c1 = kd * T;
  // z^3 + a2 z^2 + a1 z + a0
  const double a2 = -2.0, a1 = 1.0 + c2 + c1, a0 = c2 - c1;
  Eigen::Matrix3d C = Eigen::Matrix3d::Zero();
  C(0, 0) = -a2, C(0, 1) = -a1, C(0, 2) = -a0;
  C(1, 0) = 1.0, C(2, 1) = 1.0;
  return Eigen::EigenSolver<Eigen::Matrix3d>(C).eigenvalues().cwiseAbs().maxCoeff();
}

// Without delay: z^2 + (c2 + c1 - 2) z + (1 + c2 - c1).
double pd_radius(double kp, double kd, double T) {
  const double c2 = 0.5 * kp * T * T, c1 = kd * T;
  Eigen::Matrix2d C;
  C << -(c2 + c1 - 2.0), -(1.0 + c2 - c1), 1.0, 0.0;
  return Eigen::EigenSolver<Eigen::Matrix2d>(C).eigenvalues().cwiseAbs().maxCoeff();
}

}  // namespace

TEST_CASE(
    "the sampled PD loop's spectral radius matches its closed-form characteristic polynomial, "
    "with and without the one-tick delay") {
  std::mt19937_64 rng(7);
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  const double T = 2e-5;
  for (int trial = 0; trial < 200; ++trial) {
    // K_d T in (0.01, 2), K_p T^2 / 2 in (1e-4, 1) x K_d T: stable, marginal and unstable cases.
    Eigen::Vector3d kp, kd;
    for (int i = 0; i < 3; ++i) {
      kd(i) = std::pow(10.0, -2.0 + 2.3 * (0.5 + 0.5 * u(rng))) / T;
      kp(i) = 2.0 * kd(i) * T * std::pow(10.0, -4.0 + 4.0 * (0.5 + 0.5 * u(rng))) / (T * T);
    }
    ControlLawConfig cfg;
    cfg.mode = ControlMode::contour_lag;
    cfg.linear = DiscreteController::static_gain(diagonal_pd_gain(kp, kd));
    for (const bool delay : {false, true}) {
      INFO("trial " << trial << (delay ? " delayed" : ""));
      const SampledLoopCheck c = sampled_loop_check(cfg, T, delay);
      double expected = 0.0;
      for (int i = 0; i < 3; ++i)
        expected = std::max(
            expected, delay ? delayed_pd_radius(kp(i), kd(i), T) : pd_radius(kp(i), kd(i), T));
      CHECK(c.spectral_radius_position == Approx(expected).epsilon(1e-9));
      if (expected > 1.0 + 1e-6) CHECK_FALSE(c.stable);
    }
  }
}

TEST_CASE(
    "a drive lag lowers the sampled loop's margin, and a lag that is too slow destabilizes it") {
  ControlLawConfig cfg;
  cfg.mode = ControlMode::contour_lag;
  cfg.linear = DiscreteController::static_gain(
      diagonal_pd_gain(Eigen::Vector3d::Constant(2e6), Eigen::Vector3d::Constant(1e4)));
  const double T = 2e-5;
  LoopModel ideal, lagged, slow;
  lagged.actuator_lag_s = 5e-5;
  // Continuous-time Routh bound of tau s^3 + s^2 + K_d s + K_p: stable iff tau < K_d / K_p = 5 ms.
  slow.actuator_lag_s = 1e-2;
  const SampledLoopCheck a = sampled_loop_check(cfg, T, false, ideal);
  const SampledLoopCheck b = sampled_loop_check(cfg, T, false, lagged);
  const SampledLoopCheck c = sampled_loop_check(cfg, T, false, slow);
  CHECK(a.stable);
  CHECK(b.spectral_radius_position > a.spectral_radius_position);
  CHECK_FALSE(c.stable);
  CHECK_THAT(c.message, Catch::Contains("actuator lag"));
}

TEST_CASE(
    "the issue's case: K* = K1 at 50 kHz with one tick of delay fails the loop verdict "
    "(radius 1.00101), without the delay it passes") {
  // Without [verification.plant]: the plain loop of the issue.
  std::string plain = default_spec_text();
  const auto from = plain.find("[verification.plant]"),
             to = plain.find("[verification.hemisphere]");
  REQUIRE((from != std::string::npos && to != std::string::npos));
  // One machine, 5 % heavier (plant_mass_scale), as in the issue; its mirror image is checked
  // below.
  plain.replace(from, to - from, "[verification.plant]\nboth_directions = false\n\n");
  const std::string delay = "singularity = \"refuse\"\ndelay_ticks = 1";
  const SpecFile base = parse_spec(plain, "plain.toml");
  const SpecFile delayed = parse_spec(replace(plain, "singularity = \"refuse\"", delay), "d.toml");
  const SpecFile realistic =
      parse_spec(replace(default_spec_text(), "singularity = \"refuse\"", delay), "r.toml");
  const Matrix36d K1 = base.controllers[0].gain;
  ControlLawConfig cfg;
  cfg.mode = ControlMode::contour_lag;
  cfg.linear = DiscreteController::static_gain(K1);
  cfg.kp_orientation = base.verification->orientation_kp;
  cfg.kd_orientation = base.verification->orientation_kd;
  const LoopVerdict ok = sampled_loop_verdict(base, cfg, plant_variants(base));
  CHECK(ok.worst.stable);
  CHECK(ok.poses == 41);
  const LoopVerdict bad = sampled_loop_verdict(delayed, cfg, plant_variants(delayed));
  CHECK_FALSE(bad.worst.stable);
  CHECK(bad.worst.spectral_radius == Approx(1.00101).epsilon(1e-5));
  CHECK_THAT(bad.worst.message, Catch::Contains("one-tick computation delay") &&
                                    !Catch::Contains("needs 0 < K_p T^2 / 2 < K_d T < 2"));
  // The lighter mirror image (masses / 1.05) has more loop gain: worse still.
  const SpecFile mirrored =
      parse_spec(replace(replace(plain, "both_directions = false", "both_directions = true"),
                         "singularity = \"refuse\"", delay),
                 "m.toml");
  const LoopVerdict lighter = sampled_loop_verdict(mirrored, cfg, plant_variants(mirrored));
  CHECK(lighter.poses == 82);
  CHECK(lighter.variant == "mirrored plant");
  CHECK(lighter.worst.spectral_radius > bad.worst.spectral_radius);
  // The default's drive lag and mismatch make the delayed loop worse still.
  const LoopVerdict worse = sampled_loop_verdict(realistic, cfg, plant_variants(realistic));
  CHECK_FALSE(worse.worst.stable);
  CHECK(worse.worst.spectral_radius > bad.worst.spectral_radius);
}

TEST_CASE(
    "[verification.plant] gives a machine and its mirror image: factors inverted, offsets "
    "and the spindle speed error negated, friction, lag and payload kept") {
  const SpecFile s = parse_spec(default_spec_text(), "mmt_3pprs.toml");
  const auto v = plant_variants(s);
  REQUIRE(v.size() == 2);
  const Machine& m = s.machine;
  CHECK(v[0].machine.m_platform == Approx(m.m_platform * 1.05 * 1.10));
  CHECK(v[1].machine.m_platform == Approx(m.m_platform / (1.05 * 1.10)));
  CHECK(v[0].machine.r_rotor == Approx(m.r_rotor * 1.05));
  CHECK(v[1].machine.r_rotor == Approx(m.r_rotor / 1.05));
  CHECK(v[0].imperfections.joint_offset == -v[1].imperfections.joint_offset);
  CHECK(v[0].imperfections.joint_offset.cwiseAbs().maxCoeff() > 0.0);
  CHECK(v[0].imperfections.spindle_speed_factor == Approx(1.02));
  CHECK(v[1].imperfections.spindle_speed_factor == Approx(0.98));
  for (const auto& pv : v) {
    CHECK(pv.imperfections.actuator_lag_s == 5e-5);
    CHECK(pv.imperfections.payload_kg == 0.005);
    CHECK(pv.imperfections.viscous_friction(3) == 20.0);
    CHECK(pv.imperfections.coulomb_friction(0) == 0.01);
    CHECK(pv.imperfections.sensor_model.has_value());  // geometry and offsets differ
  }
  CHECK_THAT(v[0].description, Catch::Contains("m_platform x 1.1") && Catch::Contains("payload"));
  // one direction only
  const SpecFile one = parse_spec(
      replace(default_spec_text(), "both_directions = true", "both_directions = false"), "o.toml");
  CHECK(plant_variants(one).size() == 1);
}

TEST_CASE("bad [verification.plant] entries and an unnamed lag limit are located errors") {
  const std::string base = default_spec_text();
  struct Case {
    std::string from, to, fragment;
  };
  const std::vector<Case> cases = {
      {"m_platform = 1.10", "m_platform = 3.0", "verification.plant.scale.m_platform: a factor"},
      {"m_platform = 1.10", "gravity = 1.1", "verification.plant.scale.gravity: not a [machine]"},
      {"actuator_lag_s = 5e-5", "actuator_lag_s = -1", "verification.plant.actuator_lag_s"},
      {"payload_kg = 0.005", "payload = 0.005", "verification.plant"},
      {"viscous_friction = [0.05, 0.05, 0.05, 20.0, 20.0, 20.0]", "viscous_friction = [1, 2]",
       "expected 6 numbers"},
      {"coulomb_friction = [0.01, 0.01, 0.01, 0.5, 0.5, 0.5]",
       "coulomb_friction = [0.01, 0.01, -0.01, 0.5, 0.5, 0.5]",
       "coulomb_friction[2]: must be >= 0"},
      {"spindle_speed_error = 0.02", "spindle_speed_error = 0.7", "spindle_speed_error"},
      {"max_saturated_ticks = 0", "max_saturated_ticks = 0\nmax_lag_error_m = 1e-6",
       "name the lag error this limit bounds"},
      {"singularity = \"refuse\"", "velocity = \"estimated\"", "known: measured, differentiated"},
  };
  for (const auto& c : cases) {
    INFO(c.to);
    CHECK_THROWS_WITH(parse_spec(replace(base, c.from, c.to), "p.toml"),
                      Catch::StartsWith("p.toml:") && Catch::Contains(c.fragment));
  }
  // The limits that name their lag error, and the sensing keys, are read.
  const SpecFile s =
      parse_spec(replace(replace(base, "max_saturated_ticks = 0",
                                 "max_saturated_ticks = 0\nmax_lag_error_true_m = 2e-6\n"
                                 "max_lag_error_estimated_m = 3e-6"),
                         "singularity = \"refuse\"",
                         "singularity = \"refuse\"\nvelocity = \"differentiated\"\nnoise_m = 1e-9\n"
                         "encoder_noise_m = 2e-9\nencoder_noise_rad = 3e-9"),
                 "p.toml");
  CHECK(*s.verification->max_lag_error_true_m == 2e-6);
  CHECK(*s.verification->max_lag_error_estimated_m == 3e-6);
  CHECK(s.verification->velocity_differentiated);
  CHECK(s.verification->noise_m == 1e-9);
  CHECK(s.verification->encoder_noise_m == 2e-9);
  CHECK(s.verification->encoder_noise_rad == 3e-9);
  CHECK_THROWS_WITH(
      parse_spec(replace(base, "singularity = \"refuse\"",
                         "singularity = \"refuse\"\nencoder_noise_rad = -1e-9"),
                 "p.toml"),
      Catch::StartsWith("p.toml:") && Catch::Contains("verification.encoder_noise_rad"));
  // Velocity noise with a differentiated velocity would be silently dropped: refused.
  CHECK_THROWS_WITH(
      parse_spec(
          replace(base, "singularity = \"refuse\"",
                  "singularity = \"refuse\"\nvelocity = \"differentiated\"\nnoise_velocity = 1e-6"),
          "p.toml"),
      Catch::StartsWith("p.toml:") &&
          Catch::Contains("verification.noise_velocity: has no effect"));
  CHECK_THROWS_WITH(
      parse_spec(replace(base, "actuator_lag_s = 5e-5", "actuator_lag_s = 1e-300"), "p.toml"),
      Catch::Contains("verification.plant.actuator_lag_s: must be 0"));
}

TEST_CASE(
    "the default line, circle, helix and figure-eight paths stay clear of the machine's "
    "singularity") {
  const std::string base = default_spec_text();
  const auto from = base.find("[verification]"), to = base.find("[verification.limits]");
  REQUIRE((from != std::string::npos && to != std::string::npos));
  for (const char* kind : {"line", "circle", "helix", "figure_eight"}) {
    INFO(kind);
    const std::string text =
        base.substr(0, from) + "[verification]\npath = \"" + kind + "\"\n\n" + base.substr(to);
    const SpecFile s = parse_spec(text, "k.toml");
    const ReferencePath path = s.verification->make_path();
    const SingularityScan scan = scan_path_singularity(s.machine, path, 1e-3, path.duration());
    CHECK(scan.ok());
    CHECK(scan.min_sigma > s.machine.singular_sigma_warn);
  }
}

TEST_CASE(
    "the loop verdict sees what the simulation does: a differentiated velocity and a "
    "geometry mismatch change the sampled loop") {
  const std::string base = default_spec_text();
  const SpecFile s = parse_spec(base, "mmt_3pprs.toml");
  ControlLawConfig cfg;
  cfg.mode = ControlMode::contour_lag;
  cfg.linear = DiscreteController::static_gain(s.controllers[0].gain);
  cfg.kp_orientation = s.verification->orientation_kp;
  cfg.kd_orientation = s.verification->orientation_kd;
  const LoopVerdict measured = sampled_loop_verdict(s, cfg, plant_variants(s));
  const SpecFile d = parse_spec(replace(base, "singularity = \"refuse\"",
                                        "singularity = \"refuse\"\nvelocity = \"differentiated\""),
                                "d.toml");
  const LoopVerdict differentiated = sampled_loop_verdict(d, cfg, plant_variants(d));
  // Half a tick of phase lag in the rate at K_d T = 0.2 (the lag axis of K1 at 50 kHz).
  CHECK(differentiated.worst.spectral_radius != measured.worst.spectral_radius);
  CHECK(differentiated.poses == 82);  // 41 poses x 2 machines
  // A base radius 5 % off: the controller's J maps its forces wrongly; the loop gain changes.
  const SpecFile g = parse_spec(replace(base, "r_base = 0.9999992", "r_base = 1.05"), "g.toml");
  const LoopVerdict geometry = sampled_loop_verdict(g, cfg, plant_variants(g));
  CHECK(std::abs(geometry.worst.spectral_radius - measured.worst.spectral_radius) > 1e-6);
}

TEST_CASE(
    "the structured gain is simulated with K*'s control law on every machine: given K1 it "
    "reproduces K1's sample run, and a gain the servo cannot hold fails its loop check") {
  // A short run without the studies; the samples are simulated for comparison.
  std::string text = replace(default_spec_text(), "duration_s = 4.0", "duration_s = 0.3");
  text = replace(text, "spindle_sweep_rpm = [0.0, 50000.0, 100000.0, 150000.0, 200000.0, 250000.0]",
                 "spindle_sweep_rpm = []\ncontour_vs_axial = false\ntable_v = false");
  const SpecFile spec = parse_spec(text, "short.toml");
  DesignResult design = run_design(spec);
  REQUIRE(design.samples.size() == 5);
  StructuredResult st;
  st.form = "diagonal_pd";
  st.K = Eigen::MatrixXd(spec.controllers[0].gain);  // K1, a diagonal PD gain
  design.structured = st;
  const VerificationReport rep = verify_design(spec, design);
  REQUIRE(rep.structured);
  const StructuredVerification& sv = *rep.structured;
  REQUIRE(sv.simulated);
  REQUIRE(sv.runs.size() == 2);  // the plant and its mirror image
  const NamedRun* k1 = nullptr;
  for (const auto& r : rep.samples)
    if (r.name == "K1") k1 = &r;
  REQUIRE(k1);
  // The samples run on the first machine, as the structured gain's first run: the same law,
  // the same machine, the same path, so the same numbers to the last bit.
  CHECK(sv.runs[0].result.max_contour_error_true == k1->result.max_contour_error_true);
  CHECK(sv.runs[0].result.max_lag_error_true == k1->result.max_lag_error_true);
  CHECK(sv.runs[0].result.peak_task_force == k1->result.peak_task_force);
  CHECK(sv.max_contour_error_true == std::max(sv.runs[0].result.max_contour_error_true,
                                              sv.runs[1].result.max_contour_error_true));
  // Its loop check is the one K1 gets from sampled_loop_verdict directly.
  ControlLawConfig cfg;
  cfg.mode = ControlMode::contour_lag;
  cfg.gyro_compensation = spec.verification->gyro_compensation;
  cfg.linear = DiscreteController::static_gain(spec.controllers[0].gain);
  cfg.kp_orientation = spec.verification->orientation_kp;
  cfg.kd_orientation = spec.verification->orientation_kd;
  const LoopVerdict direct = sampled_loop_verdict(spec, cfg, plant_variants(spec));
  CHECK(sv.loop.worst.spectral_radius == direct.worst.spectral_radius);
  CHECK(sv.loop.worst.stable);
  REQUIRE(sv.limits.size() == 2);  // max_contour_error_m, max_saturated_ticks
  CHECK(sv.passed == (sv.limits[0].ok && sv.limits[1].ok));
  CHECK(rep.passed ==
        (rep.loop.worst.stable && std::all_of(rep.limits.begin(), rep.limits.end(),
                                              [](const LimitCheck& l) { return l.ok; })));

  // K_d T = 2.5 on every axis at 50 kHz: the sampled PD loop is unstable (needs K_d T < 2).
  const Matrix36d fast =
      diagonal_pd_gain(Eigen::Vector3d::Constant(1e7), Eigen::Vector3d::Constant(1.25e5));
  const StructuredVerification bad =
      verify_structured_gain(spec, Eigen::MatrixXd(fast), plant_variants(spec));
  CHECK_FALSE(bad.loop.worst.stable);
  CHECK_FALSE(bad.passed);
  CHECK_THAT(bad.message, Catch::Contains("fails"));
  // A gain of another shape is not simulated, and says why.
  const StructuredVerification wrong =
      verify_structured_gain(spec, Eigen::MatrixXd::Ones(2, 4), plant_variants(spec));
  CHECK_FALSE(wrong.simulated);
  CHECK_THAT(wrong.message, Catch::Contains("3 x 6"));
}

TEST_CASE(
    "a K* run that stops gives a simulation_failed report with nothing half-filled, though "
    "the other runs of the batch ran") {
  // K1's lag axis has K_d T = 1 at 50 kHz; at 10 kHz (K_d T = 5) the sampled loop is unstable
  // and the K* run leaves the workspace within milliseconds.
  std::string text =
      replace(default_spec_text(), "servo_rate_hz = 50000.0", "servo_rate_hz = 10000.0");
  text = replace(text, "duration_s = 4.0", "duration_s = 0.3");
  const SpecFile spec = parse_spec(text, "slow_servo.toml");
  REQUIRE(!spec.verification->spindle_sweep_rpm.empty());
  const DesignResult design = run_design(spec);
  REQUIRE(design.combined.lambda.size() > 0);
  const VerificationReport rep = verify_design(spec, design);
  CHECK(rep.status == VerificationStatus::kSimulationFailed);
  CHECK(rep.kstar.status != SimulationStatus::completed);
  INFO(rep.message);
  CHECK_THAT(rep.message, Catch::Contains("stopped"));
  // The studies ran in the batch but are not reported: every table is empty, not partial.
  CHECK(rep.sweep_rpm.empty());
  CHECK(rep.sweep_max_contour.empty());
  CHECK(rep.sweep_max_lag.empty());
  CHECK(rep.samples.empty());
  CHECK(rep.table_v.empty());
  CHECK(rep.contour_vs_axial.empty());
  CHECK(rep.contour_vs_axial_kp_norm == 0.0);
}

TEST_CASE(
    "a study run that repeats another run is read from it, with the numbers a run of its own "
    "gives: the sweep at the studies' speed is the disturbed run, Table V-3 the contour side") {
  // A short path with compensation off in the studies at 200,000 rpm, the samples left out.
  const std::string base = replace(default_spec_text(), "duration_s = 4.0", "duration_s = 0.05");
  const std::string sweep =
      "spindle_sweep_rpm = [0.0, 50000.0, 100000.0, 150000.0, 200000.0, 250000.0]";
  const auto count_runs = [](const SpecFile& spec, const DesignResult& design,
                             VerificationReport& rep) {
    std::size_t total = 0;
    rep = verify_design(spec, design, [&](double, const std::string& what) {
      const auto of = what.find(" of ");
      if (what.rfind("run ", 0) == 0 && of != std::string::npos)
        total = std::stoul(what.substr(of + 4));
    });
    return total;
  };
  const SpecFile both =
      parse_spec(replace(base, sweep, "spindle_sweep_rpm = [100000.0, 200000.0]"), "both.toml");
  REQUIRE(both.verification->compare_samples);
  const DesignResult design = run_design(both);
  VerificationReport rep;
  const std::size_t runs = count_runs(both, design, rep);
  REQUIRE(rep.status == VerificationStatus::kPassed);
  // The runs: K* on 2 machines, the disturbed run and its step-halving twin, the 5 samples, the
  // sweep's 100,000 rpm, the axial side, Table V's 3 (the sweep's 200,000 rpm and the contour
  // side are read from the disturbed run and Table V-3). Without a structured gain in this spec.
  REQUIRE_FALSE(design.structured);
  CHECK(runs == 2 + 2 + design.samples.size() + 1 + 1 + 3);
  REQUIRE(rep.sweep_rpm.size() == 2);
  CHECK(rep.sweep_max_contour[1] == rep.gyro_uncompensated.max_contour_error_true);
  CHECK(rep.sweep_max_lag[1] == rep.gyro_uncompensated.max_lag_error);
  CHECK(rep.sweep_max_contour[0] != rep.sweep_max_contour[1]);
  REQUIRE(rep.table_v.size() == 3);
  REQUIRE(rep.contour_vs_axial.size() == 2);
  const SimulationResult& shared = rep.contour_vs_axial[0].result;
  CHECK(shared.max_contour_error_true == rep.table_v[2].result.max_contour_error_true);
  CHECK(shared.trace.contour_true.size() == rep.table_v[2].result.trace.contour_true.size());
  CHECK_FALSE(shared.trace.contour_true.empty());

  // Without the Table V study the contour side runs on its own: the same numbers to the last
  // bit.
  const SpecFile alone =
      parse_spec(replace(replace(base, sweep, "spindle_sweep_rpm = [100000.0]"),
                         "[verification.studies]", "[verification.studies]\ntable_v = false"),
                 "alone.toml");
  VerificationReport own;
  const std::size_t own_runs = count_runs(alone, design, own);
  CHECK(own_runs == 2 + 2 + design.samples.size() + 1 + 2);
  REQUIRE(own.contour_vs_axial.size() == 2);
  const SimulationResult& c = own.contour_vs_axial[0].result;
  CHECK(c.max_contour_error_true == shared.max_contour_error_true);
  CHECK(c.max_lag_error_true == shared.max_lag_error_true);
  CHECK(c.rms_contour_error_true == shared.rms_contour_error_true);
  CHECK(c.trace.contour_true == shared.trace.contour_true);
  CHECK(own.gyro_uncompensated.max_contour_error_true ==
        rep.gyro_uncompensated.max_contour_error_true);
  CHECK(own.sweep_max_contour[0] == rep.sweep_max_contour[0]);

  // With the verification's rotor at 100,000 rpm (the studies run at that speed) the sweep's
  // 200,000 rpm point is a run of its own: the numbers read from the disturbed run above.
  const SpecFile slower = parse_spec(replace(replace(base, sweep, "spindle_sweep_rpm = [200000.0]"),
                                             "spindle_rpm = 200000.0", "spindle_rpm = 100000.0"),
                                     "slower.toml");
  VerificationReport sep;
  (void)count_runs(slower, design, sep);
  REQUIRE(sep.sweep_rpm.size() == 1);
  CHECK(sep.gyro_uncompensated.max_contour_error_true !=
        rep.gyro_uncompensated.max_contour_error_true);  // another speed: another run
  CHECK(sep.sweep_max_contour[0] == rep.sweep_max_contour[1]);
  CHECK(sep.sweep_max_lag[0] == rep.sweep_max_lag[1]);
}

TEST_CASE(
    "verify_design's runs read the reference from the table they are given, or from one of its "
    "own: the same bits, and a doctored tick in the given table moves every run") {
  const SpecFile spec =
      parse_spec(replace(default_spec_text(), "duration_s = 4.0", "duration_s = 0.05"), "t.toml");
  const DesignResult design = run_design(spec);
  const std::shared_ptr<const ReferenceTicks> table = verification_reference(spec);
  REQUIRE(table);
  CHECK(table->ticks.size() == static_cast<std::size_t>(std::llround(0.05 * spec.servo_rate_hz)));
  const VerificationReport own = verify_design(spec, design);
  const VerificationReport given = verify_design(spec, design, {}, table);
  REQUIRE(own.status == VerificationStatus::kPassed);
  REQUIRE(given.status == VerificationStatus::kPassed);
  CHECK(given.kstar.max_contour_error_true == own.kstar.max_contour_error_true);
  CHECK(given.kstar.max_lag_error_true == own.kstar.max_lag_error_true);
  CHECK(given.gyro_uncompensated.max_contour_error_true ==
        own.gyro_uncompensated.max_contour_error_true);
  ReferenceTicks doctored = *table;
  doctored.ticks[doctored.ticks.size() / 2].sample.p.x() += 1e-6;
  const VerificationReport moved =
      verify_design(spec, design, {}, std::make_shared<const ReferenceTicks>(doctored));
  CHECK(moved.kstar.max_lag_error_true != own.kstar.max_lag_error_true);
  CHECK(moved.gyro_uncompensated.max_lag_error_true != own.gyro_uncompensated.max_lag_error_true);
  REQUIRE(moved.table_v.size() == own.table_v.size());
  for (std::size_t i = 0; i < own.table_v.size(); ++i)
    CHECK(moved.table_v[i].result.max_lag_error_true != own.table_v[i].result.max_lag_error_true);
}
