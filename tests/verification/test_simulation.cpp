// Sampled-data simulation of the full machine under the deployable control law (issue 4,
// items 4 and 8). Paths: the paper's hemisphere (Eqs. 56-57) with the sigma centre raised by
// 3 deg and the amplitude cut to 7 deg (sigma in [41, 55] deg, clear of the parallel singularity
// at 35.25 deg).
#include <catch2/catch.hpp>

#include <array>
#include <cmath>
#include <limits>
#include <memory>
#include <numbers>
#include <random>

#include "plant_models/errors.h"
#include "verification/simulation.h"

using namespace ccs;

namespace {

constexpr double kDeg = std::numbers::pi / 180.0;

ReferencePath margin_path() {
  HemispherePathParams p;
  p.sigma_centre = std::numbers::pi / 4 + 3 * kDeg;
  p.sigma_amplitude = 7 * kDeg;
  return ReferencePath(p);
}

// The paper's Table V controller 3 (contour-weighted, stable at 10 kHz: K_d T <= 1.05).
Matrix36d table_v_k3() {
  return diagonal_pd_gain({0.3e6, 1.21e6, 1.21e6}, {4.5e3, 10.5e3, 10.5e3});
}

ControlLawConfig config_with(const Matrix36d& K) {
  ControlLawConfig c;
  c.linear = DiscreteController::static_gain(K);
  return c;
}

SimulationOptions short_run(double rate_hz, double duration) {
  SimulationOptions o;
  o.servo_rate_hz = rate_hz;
  o.duration = duration;
  return o;
}

SimulationResult run(const Machine& plant, const Machine& model, const ControlLawConfig& cfg,
                     const SimulationOptions& o) {
  ControlLaw law(model, cfg);
  return simulate(plant, law, margin_path(), o);
}

}  // namespace

TEST_CASE("Perfect model, no disturbance, no spin: the true contour error stays at the floor") {
  const Machine m;
  SECTION("paper's Table II K1 at 50 kHz (its sampled loop needs > 25 kHz)") {
    const SimulationResult r = run(m, m, ControlLawConfig{}, short_run(50000.0, 1.4));
    REQUIRE(r.status == SimulationStatus::completed);
    CHECK(r.loop_check.stable);
    CHECK(r.ticks == 70000);
    CHECK(r.max_contour_error_true <= 1e-9);
    CHECK(r.max_contour_error_true > 0.0);
    CHECK(r.max_lag_error <= 1e-9);
    CHECK(r.saturated_ticks == 0);
    CHECK(r.singularity.ok());
    CHECK(r.singularity.min_sigma > m.singular_sigma_warn);
  }
  SECTION("Table V controller 3 at the default 10 kHz, estimate against truth") {
    SimulationOptions o = short_run(10000.0, 2.0);
    const SimulationResult r = run(m, m, config_with(table_v_k3()), o);
    REQUIRE(r.status == SimulationStatus::completed);
    CHECK(r.max_contour_error_true <= 1e-9);
    // At errors of 1e-10 m the circular approximation equals the true contour error.
    CHECK(std::abs(r.max_contour_error_estimated - r.max_contour_error_true) <=
          1e-3 * r.max_contour_error_true);
    CHECK(r.trace.t.size() == 20000);
    CHECK(r.trace.t[1] == Approx(1e-4).epsilon(1e-12));
    // Recorded reference and plant poses agree to the same floor.
    double worst = 0.0;
    for (std::size_t i = 0; i < r.trace.t.size(); ++i) {
      worst = std::max(worst, (r.trace.x[i] - r.trace.x_ref[i]).head<3>().norm());
    }
    CHECK(worst <= 1e-8);
  }
}

TEST_CASE("Table II K1 at 10 kHz: the sampled-loop check predicts the divergence the run shows") {
  const Machine m;
  const SampledLoopCheck c = sampled_loop_check(ControlLawConfig{}, 1e-4, false);
  CHECK_FALSE(c.stable);
  CHECK(c.spectral_radius_position > 3.9);  // K_d T = 5 on the contour axes: 1 - 5 -> ~ -4
  CHECK(c.message.find("position") != std::string::npos);
  CHECK(sampled_loop_check(ControlLawConfig{}, 1.0 / 30000.0, false).stable);
  const SimulationResult r = run(m, m, ControlLawConfig{}, short_run(10000.0, 0.1));
  CHECK(r.status == SimulationStatus::diverged);
  CHECK(r.ticks < 100);
  CHECK(r.message.find("divergence limit") != std::string::npos);
}

TEST_CASE("The sampled-loop check matches the diagonal PD stability bound K_d T < 2") {
  const double T = 1e-4;
  for (const double kdT : {1.9, 2.1}) {
    ControlLawConfig c = config_with(
        diagonal_pd_gain(Eigen::Vector3d::Constant(1e5), Eigen::Vector3d::Constant(kdT / T)));
    const SampledLoopCheck s = sampled_loop_check(c, T, false);
    CHECK(s.stable == (kdT < 2.0));
  }
  // A one-tick delay shrinks the margin: stable without, unstable with.
  ControlLawConfig c = config_with(
      diagonal_pd_gain(Eigen::Vector3d::Constant(1e6), Eigen::Vector3d::Constant(1.5e4)));
  CHECK(sampled_loop_check(c, T, false).stable);
  CHECK_FALSE(sampled_loop_check(c, T, true).stable);
}

TEST_CASE("Gyroscopic compensation on reduces the contour error against off at 200,000 rpm") {
  const Machine m;
  SimulationOptions o = short_run(10000.0, 1.5);
  o.spindle.xi_dot0 = rpm_to_rad_per_s(200000.0);
  ControlLawConfig on = config_with(table_v_k3());
  ControlLawConfig off = on;
  off.gyro_compensation = false;
  const SimulationResult r_on = run(m, m, on, o);
  const SimulationResult r_off = run(m, m, off, o);
  REQUIRE(r_on.status == SimulationStatus::completed);
  REQUIRE(r_off.status == SimulationStatus::completed);
  CHECK(r_on.max_contour_error_true <= 1e-9);
  CHECK(r_off.max_contour_error_true > 100.0 * r_on.max_contour_error_true);
  CHECK(r_off.max_contour_error_true > 1e-8);
  // The gyroscopic torque is there in both runs and is a small fraction of the Euler torque.
  CHECK(r_on.peak_gyro_torque > 1e-4);
  CHECK(r_on.gyro_to_control_torque_ratio > 0.0);
  CHECK(r_on.gyro_to_control_torque_ratio < 0.2);
}

TEST_CASE("Contour/lag control beats axial control on contour error at equal gain norm") {
  // Plant masses 10 % above the controller's model: the feedback linearization leaves a
  // disturbance that each law rejects with its own gain distribution.
  const Machine model;
  const Machine plant = scaled_masses(model, 1.1);
  const Matrix36d K = table_v_k3();
  ControlLawConfig contour = config_with(K);
  ControlLawConfig axial = contour;
  axial.mode = ControlMode::axial;
  // Equal Frobenius norms of K_p and of K_d, spread evenly over the axes.
  axial.kp_axial.setConstant(K.leftCols<3>().norm() / std::sqrt(3.0));
  axial.kd_axial.setConstant(K.rightCols<3>().norm() / std::sqrt(3.0));
  REQUIRE(diagonal_pd_gain(axial.kp_axial, axial.kd_axial).leftCols<3>().norm() ==
          Approx(K.leftCols<3>().norm()).epsilon(1e-12));
  const SimulationOptions o = short_run(10000.0, 2.0);
  const SimulationResult rc = run(plant, model, contour, o);
  const SimulationResult ra = run(plant, model, axial, o);
  REQUIRE(rc.status == SimulationStatus::completed);
  REQUIRE(ra.status == SimulationStatus::completed);
  CHECK(rc.max_contour_error_true < ra.max_contour_error_true);
  CHECK(rc.rms_contour_error_true < ra.rms_contour_error_true);
  // ... and pays for it in lag, as the paper's Table V / Fig. 11 discussion expects.
  CHECK(rc.max_lag_error > ra.max_lag_error);
}

TEST_CASE("Halving the integration step changes the max contour error by less than 1 %") {
  // A run with a real error (uncompensated gyroscopics at 200,000 rpm, 5 % mass mismatch).
  const Machine model;
  const Machine plant = scaled_masses(model, 1.05);
  ControlLawConfig cfg = config_with(table_v_k3());
  cfg.gyro_compensation = false;
  SimulationOptions o = short_run(10000.0, 1.5);
  o.spindle.xi_dot0 = rpm_to_rad_per_s(200000.0);
  const SimulationResult r1 = run(plant, model, cfg, o);
  o.substeps = 2;
  const SimulationResult r2 = run(plant, model, cfg, o);
  REQUIRE(r1.status == SimulationStatus::completed);
  REQUIRE(r2.status == SimulationStatus::completed);
  REQUIRE(r1.max_contour_error_true > 1e-7);
  const double change =
      std::abs(r2.max_contour_error_true - r1.max_contour_error_true) / r2.max_contour_error_true;
  CHECK(change < 0.01);
  CHECK(change < 1e-5);  // in fact far below: RK4's local error at T = 1e-4 s is ~1e-20 m
}

TEST_CASE("Actuator saturation is counted per joint and the applied forces are clipped") {
  const Machine m;
  SimulationOptions o = short_run(10000.0, 0.2);
  const SimulationResult free_run = run(m, m, config_with(table_v_k3()), o);
  REQUIRE(free_run.status == SimulationStatus::completed);
  CHECK(free_run.saturated_ticks == 0);
  // The sliders carry the weight (~14 N on d_1): limit them to 80 % of their peak.
  o.actuator_limit.tail<3>() = 0.8 * free_run.peak_actuator.tail<3>();
  o.divergence_limit = 1.0;
  const SimulationResult r = run(m, m, config_with(table_v_k3()), o);
  CHECK(r.saturated_ticks > 0);
  CHECK(r.saturated_ticks_per_joint[3] > 0);
  CHECK(r.saturated_ticks_per_joint[0] == 0);  // carriage torques are not limited
  for (const Vector6d& tau : r.trace.tau_qa) {
    for (int i = 3; i < 6; ++i) CHECK(std::abs(tau[i]) <= o.actuator_limit[i]);
  }
  CHECK(r.max_contour_error_true > 1e3 * free_run.max_contour_error_true);
}

TEST_CASE("A dynamic K* realization of a static gain gives the same closed loop as the gain") {
  // Two identical controller states whose outputs cancel exactly: u = Dd y for any input, but
  // the state path of the law (Ad, Bd, Cd products) is exercised with non-zero states.
  const Matrix36d K = table_v_k3();
  DiscreteController dyn;
  dyn.Ad = Eigen::MatrixXd::Identity(2, 2) * 0.9;
  dyn.Bd = Eigen::MatrixXd::Zero(2, 6);
  dyn.Bd.row(0) << 1e3, 2e3, 3e3, 1.0, 2.0, 3.0;
  dyn.Bd.row(1) = dyn.Bd.row(0);
  dyn.Cd = Eigen::MatrixXd::Zero(3, 2);
  dyn.Cd.col(0) << 0.5, -1.0, 2.0;
  dyn.Cd.col(1) = -dyn.Cd.col(0);
  dyn.Dd = K;
  dyn.sample_time = 1e-4;
  const Machine model;
  const Machine plant = scaled_masses(model, 1.1);
  ControlLawConfig c_dyn;
  c_dyn.linear = dyn;
  const SimulationOptions o = short_run(10000.0, 0.5);
  ControlLaw law_dyn(model, c_dyn);
  const SimulationResult rd = simulate(plant, law_dyn, margin_path(), o);
  const SimulationResult rs = run(plant, model, config_with(K), o);
  REQUIRE(rd.status == SimulationStatus::completed);
  CHECK(law_dyn.controller_state().norm() > 0.0);
  CHECK(rd.timing_mismatch_ticks == 0);
  CHECK(rd.max_contour_error_true == rs.max_contour_error_true);
  CHECK(rd.max_lag_error == rs.max_lag_error);
  for (std::size_t i = 0; i < rs.trace.t.size(); i += 97) CHECK(rd.trace.x[i] == rs.trace.x[i]);
}

TEST_CASE("A one-tick computation delay: the predicted loop radius decides, the run agrees") {
  const Machine m;
  SimulationOptions o = short_run(10000.0, 0.5);
  o.computation_delay = true;
  SECTION("Table V controller 3 (K_d T = 1.05) loses stability with the delay") {
    const SimulationResult r = run(m, m, config_with(table_v_k3()), o);
    CHECK_FALSE(r.loop_check.stable);
    CHECK(r.loop_check.message.find("one-tick computation delay") != std::string::npos);
    CHECK(r.status == SimulationStatus::diverged);
  }
  SECTION("Table V controller 1 (K_d T = 0.9) keeps it; the delay is applied") {
    const ControlLawConfig c = config_with(
        diagonal_pd_gain(Eigen::Vector3d::Constant(1e6), Eigen::Vector3d::Constant(9e3)));
    const SimulationResult r1 = run(m, m, c, o);
    o.computation_delay = false;
    const SimulationResult r0 = run(m, m, c, o);
    REQUIRE(r1.status == SimulationStatus::completed);
    CHECK(r1.loop_check.stable);
    CHECK(r1.loop_check.spectral_radius_position > r0.loop_check.spectral_radius_position);
    // The feedforward M x_ddot_ref(t_k) acts one tick late (an acceleration error ~ jerk T).
    CHECK(r1.max_contour_error_true > 2.0 * r0.max_contour_error_true);
    // The applied force at tick k is the command of tick k - 1 (tick 0 applies its own).
    CHECK(r1.trace.tau_qa[1] == r1.trace.tau_qa[0]);
    CHECK(r0.trace.tau_qa[1] != r0.trace.tau_qa[0]);
  }
}

TEST_CASE("Encoder quantization and noise: deterministic for a seed, error above the floor") {
  const Machine m;
  SimulationOptions o = short_run(10000.0, 0.3);
  o.sensors.encoder_resolution_theta = 2 * std::numbers::pi / (1 << 24);
  o.sensors.encoder_resolution_d = 1e-8;
  o.sensors.noise_position = 1e-9;
  o.sensors.noise_velocity = 1e-7;
  o.sensors.seed = 42;
  const SimulationResult a = run(m, m, config_with(table_v_k3()), o);
  const SimulationResult b = run(m, m, config_with(table_v_k3()), o);
  o.sensors.seed = 43;
  const SimulationResult c = run(m, m, config_with(table_v_k3()), o);
  REQUIRE(a.status == SimulationStatus::completed);
  CHECK(a.max_contour_error_true == b.max_contour_error_true);
  CHECK(a.trace.x.back() == b.trace.x.back());
  CHECK(a.max_contour_error_true != c.max_contour_error_true);
  CHECK(a.max_contour_error_true > 1e-9);  // quantization is visible ...
  CHECK(a.max_contour_error_true < 1e-6);  // ... and bounded
  o.sensors = SensorModel{};
  o.sensors.velocity = VelocityMeasurement::backward_difference;
  const SimulationResult d = run(m, m, config_with(table_v_k3()), o);
  CHECK(d.status == SimulationStatus::completed);
}

TEST_CASE(
    "Encoder noise moves the measured pose by J n, the joints' noise through the kinematics") {
  // At the first tick the plant is at the path's start in both runs, so the controller's error
  // estimates differ only by the measurement: eps_noisy - eps_exact = F'^T dp with the frame F'
  // orthonormal, i.e. |dp|, where dp = (J n)_p for encoder noise n, and would be |n_p| for noise
  // on the pose. The noise n is regenerated from the seed in the order simulation.h documents
  // (carriages, then sliders, per tick). Measured relative differences from |(J n)_p|: through
  // the drive's forward kinematics 8.4e-6 (the kinematics' second order, amplified by the
  // conditioning: it scales with the noise and changes sign with it); through the first-order
  // mapping by J, which is linear, 1e-10 to 5e-8 over seeds and noise scales. At the second tick
  // the plants themselves differ too (one tick of the first tick's force difference, ~1 % of
  // the measurement's), which the check adds to J n.
  const Machine m;
  const ReferencePath path = margin_path();
  SimulationOptions o = short_run(10000.0, 3e-4);
  o.record_every = 1;
  PkmKinematics k;
  inverse_kinematics(m, path.sample(0.0).pose(), k);
  jacobian_and_conditioning(m, k);
  for (const bool through_fk : {false, true}) {
    INFO((through_fk ? "the drive's forward kinematics" : "the first-order mapping by J"));
    o.imperfections.sensor_model.reset();
    if (through_fk) o.imperfections.sensor_model = m;
    o.sensors = SensorModel{};
    const SimulationResult exact = run(m, m, config_with(table_v_k3()), o);
    o.sensors.encoder_noise_theta = 4e-8;  // rad: 5 nm at r_base
    o.sensors.encoder_noise_d = 2e-9;      // m
    o.sensors.seed = 7;
    const SimulationResult noisy = run(m, m, config_with(table_v_k3()), o);
    REQUIRE(exact.status == SimulationStatus::completed);
    REQUIRE(noisy.status == SimulationStatus::completed);
    std::mt19937_64 rng(7);
    std::normal_distribution<double> normal(0.0, 1.0);
    std::array<Vector6d, 2> n;
    for (Vector6d& nk : n)
      for (int i = 0; i < 6; ++i) nk[i] = (i < 3 ? 4e-8 : 2e-9) * normal(rng);
    const Eigen::Vector3d dp = (k.J * n[0]).head<3>();
    const double moved = (noisy.trace.eps[0] - exact.trace.eps[0]).norm();
    CHECK(moved == Approx(dp.norm()).epsilon(through_fk ? 1e-4 : 1e-6));
    CHECK(std::abs(moved - n[0].tail<3>().norm()) > 0.1 * moved);  // not the joints' own size
    // The second tick's reading carries the next six deviates (white noise, not one draw).
    PkmKinematics k1;
    inverse_kinematics(m, exact.trace.x[1], k1);
    jacobian_and_conditioning(m, k1);
    const double moved1 = (noisy.trace.eps[1] - exact.trace.eps[1]).norm();
    const Eigen::Vector3d plant_moved = (noisy.trace.x[1] - exact.trace.x[1]).head<3>();
    const double dp1 = (plant_moved + (k1.J * n[1]).head<3>()).norm();
    CHECK(moved1 == Approx(dp1).epsilon(through_fk ? 1e-4 : 1e-6));
    // The plants have moved apart by ~1 % of that, and a repeated draw would be far off:
    CHECK(plant_moved.norm() > 1e-3 * dp1);
    CHECK(std::abs((plant_moved + (k1.J * n[0]).head<3>()).norm() - dp1) > 0.1 * dp1);
    CHECK(noisy.trace.x[2] != exact.trace.x[2]);  // and the plant feels it
  }
  o.sensors.encoder_noise_d = -1e-9;
  CHECK_THROWS_AS(run(m, m, config_with(table_v_k3()), o), InputError);
}

TEST_CASE(
    "Encoder noise is added before the quantization: below half a count from the reading, "
    "it rounds away") {
  // Resolutions for which each start reading lies more than 20 standard deviations from a
  // rounding boundary: the noisy and the exact run then read the same counts at the first tick,
  // so their first error estimates are equal. Noise added after the counts would move them.
  const Machine m;
  const ReferencePath path = margin_path();
  PkmKinematics k;
  inverse_kinematics(m, path.sample(0.0).pose(), k);
  const double sd_theta = 1e-9, sd_d = 1e-10;  // rad, m
  const auto far_from_boundary = [&](int first, double res, double sd) {
    for (int i = first; i < first + 3; ++i) {
      const double f = k.q_a[i] / res - std::floor(k.q_a[i] / res);
      if (!(std::abs(f - 0.5) * res > 20.0 * sd)) return false;
    }
    return true;
  };
  double res_theta = 0.0, res_d = 0.0;
  for (double r = 1e-6; r < 2e-6 && res_theta == 0.0; r *= 1.01)
    if (far_from_boundary(0, r, sd_theta)) res_theta = r;
  for (double r = 1e-7; r < 2e-7 && res_d == 0.0; r *= 1.01)
    if (far_from_boundary(3, r, sd_d)) res_d = r;
  REQUIRE(res_theta > 0.0);
  REQUIRE(res_d > 0.0);
  for (const bool through_fk : {false, true}) {
    INFO((through_fk ? "the drive's forward kinematics" : "the first-order mapping by J"));
    SimulationOptions o = short_run(10000.0, 3e-4);
    o.record_every = 1;
    if (through_fk) o.imperfections.sensor_model = m;
    o.sensors.encoder_resolution_theta = res_theta;
    o.sensors.encoder_resolution_d = res_d;
    const SimulationResult exact = run(m, m, config_with(table_v_k3()), o);
    o.sensors.encoder_noise_theta = sd_theta;
    o.sensors.encoder_noise_d = sd_d;
    o.sensors.seed = 7;
    const SimulationResult noisy = run(m, m, config_with(table_v_k3()), o);
    REQUIRE(noisy.status == SimulationStatus::completed);
    CHECK(noisy.trace.eps[0] == exact.trace.eps[0]);
  }
}

TEST_CASE("A spindle ramp drives the plant's gyroscopic torque with xi_dot(t)") {
  const Machine m;
  SimulationOptions o = short_run(10000.0, 0.5);
  o.spindle.xi_ddot = rpm_to_rad_per_s(250000.0) / 0.5;  // 0 -> 250,000 rpm in 0.5 s
  const SimulationResult r = run(m, m, config_with(table_v_k3()), o);
  REQUIRE(r.status == SimulationStatus::completed);
  CHECK(r.trace.spindle_speed.front() == 0.0);
  CHECK(r.trace.spindle_speed.back() == Approx(rpm_to_rad_per_s(250000.0)).epsilon(1e-3));
  // gamma row = I_zz xi_ddot (Eq. 26), constant during the ramp.
  const double Izz = m.rotor_inertia_axial();
  CHECK(r.trace.tau_gyro[100][2] == Approx(Izz * o.spindle.xi_ddot).epsilon(1e-12));
  CHECK(r.max_contour_error_true <= 1e-9);  // compensated
}

TEST_CASE("A task-space disturbance moves the tool and its function form adds to the constant") {
  const Machine m;
  SimulationOptions o = short_run(10000.0, 0.3);
  o.disturbance[2] = 1.0;  // 1 N along z
  const SimulationResult a = run(m, m, config_with(table_v_k3()), o);
  o.disturbance[2] = 0.5;
  o.disturbance_fn = [](double) {
    Vector6d d = Vector6d::Zero();
    d[2] = 0.5;
    return d;
  };
  const SimulationResult b = run(m, m, config_with(table_v_k3()), o);
  REQUIRE(a.status == SimulationStatus::completed);
  CHECK(a.max_contour_error_true > 1e-7);
  CHECK(b.max_contour_error_true == Approx(a.max_contour_error_true).epsilon(1e-9));
}

TEST_CASE(
    "The singularity scan flags the paper's path near sigma = 35.25 deg, not the raised one") {
  const Machine m;
  const SingularityScan paper =
      scan_path_singularity(m, ReferencePath(HemispherePathParams{}), 1e-3, 4.0);
  REQUIRE_FALSE(paper.ok());
  CHECK(paper.min_sigma < 1e-3);
  // sigma = 45 - 10 sin(...) deg reaches 35 deg at t = 1 s, 2.33 s, 3.67 s (period 4/3 s).
  CHECK(paper.near_singular.size() == 3);
  CHECK(paper.near_singular.front().t_begin < 1.0);
  CHECK(paper.near_singular.front().t_end > 1.0);
  const Vector6d pose = paper.near_singular.front().pose_at_min;
  const double sigma = std::numbers::pi / 2 - pose[4];
  CHECK(std::abs(sigma / kDeg - 35.25) < 0.5);
  const SingularityScan raised = scan_path_singularity(m, margin_path(), 1e-3, 4.0);
  CHECK(raised.ok());
  CHECK(raised.min_sigma > m.singular_sigma_warn);
  CHECK(raised.t.size() == 4001);
}

TEST_CASE("Bad simulation settings are InputErrors that name the setting") {
  const Machine m;
  ControlLaw law(m, config_with(table_v_k3()));
  const ReferencePath path = margin_path();
  auto message = [&](SimulationOptions o) {
    try {
      (void)simulate(m, law, path, o);
    } catch (const InputError& e) {
      return std::string(e.what());
    }
    return std::string("no error");
  };
  SimulationOptions o;
  o.servo_rate_hz = 0.0;
  CHECK(message(o).find("servo_rate_hz") != std::string::npos);
  o = {};
  o.substeps = 0;
  CHECK(message(o).find("substeps") != std::string::npos);
  o = {};
  o.actuator_limit[4] = -1.0;
  CHECK(message(o).find("actuator_limit[4]") != std::string::npos);
  o = {};
  o.sensors.noise_angle = -1e-9;
  CHECK(message(o).find("noise_angle") != std::string::npos);
  o = {};
  o.record_every = 0;
  CHECK(message(o).find("record_every") != std::string::npos);
  o = {};
  o.duration = 1e-6;
  CHECK(message(o).find("shorter than one servo tick") != std::string::npos);
  CHECK_THROWS_AS(scaled_masses(m, 0.0), InputError);
}

TEST_CASE(
    "The per-tick true contour error (tracked from tick to tick) equals a wide closest-point "
    "search at every recorded tick, from a 20 um initial error down to the loop's 50 nm") {
  // A 5 % heavier plant and an initial offset: the error spans two and a half decades, and the
  // first ticks move the closest point by more than a tick's worth of path.
  const Machine model;
  const Machine plant = scaled_masses(model, 1.05);
  SimulationOptions o = short_run(50000.0, 0.3);
  o.initial_offset << 2e-5, -1e-5, 5e-6, 0.0, 0.0, 0.0;
  o.spindle = SpindleProfile{rpm_to_rad_per_s(200000.0), 0.0};
  const ReferencePath path = margin_path();
  ControlLaw law(model, config_with(table_v_k3()));
  const SimulationResult r = simulate(plant, law, path, o);
  REQUIRE(r.status == SimulationStatus::completed);
  REQUIRE(r.trace.t.size() > 1000);
  double largest = 0.0, smallest = 1.0;
  for (std::size_t i = 0; i < r.trace.t.size(); ++i) {
    const Eigen::Vector3d p = r.trace.x[i].head<3>();
    // The default options: a 0.05 s window with 33 samples, independent of the tick's search.
    const ClosestPoint wide = closest_point(path, p, r.trace.t[i]);
    INFO("t = " << r.trace.t[i] << " s, tracked " << r.trace.contour_true[i] << " m, wide "
                << wide.distance << " m");
    // At the first ticks the offset puts the tool behind the path's start.
    REQUIRE((wide.status == ClosestPointStatus::interior ||
             wide.status == ClosestPointStatus::path_start));
    CHECK(std::abs(r.trace.contour_true[i] - wide.distance) <=
          1e-12 * wide.distance + 64 * std::numeric_limits<double>::epsilon() * 0.1);
    largest = std::max(largest, wide.distance);
    smallest = std::min(smallest, wide.distance);
  }
  CHECK(largest > 1e-5);
  CHECK(smallest < 1e-7);  // the loop's error on the heavier plant, about 50 nm
  CHECK(r.contour_search_failures == 0);
}

TEST_CASE(
    "A run that reads the batch's reference table gives the bits of one that reads the path, "
    "and reads the table only where it was made from its path at its rate") {
  const Machine m;
  Machine plant = scaled_masses(m, 1.05);
  plant.l_link *= 1.0000013;
  const ReferencePath path = margin_path();
  SimulationOptions o = short_run(10000.0, 0.2);
  o.record_every = 1;
  PlantImperfections& im = o.imperfections;
  im.joint_offset << 1e-7, -1e-7, 1e-7, 2e-8, -2e-8, 2e-8;
  im.viscous_friction.setConstant(0.05);
  im.coulomb_friction.setConstant(0.01);
  im.actuator_lag_s = 5e-5;
  im.sensor_model = m;
  o.spindle.xi_dot0 = 2e4;
  const ControlLawConfig cfg = config_with(table_v_k3());
  const auto simulate_with = [&](std::shared_ptr<const ReferenceTicks> ticks) {
    SimulationOptions oo = o;
    oo.reference_ticks = std::move(ticks);
    ControlLaw law(m, cfg);
    return simulate(plant, law, path, oo);
  };
  const auto same_bits = [](const SimulationResult& a, const SimulationResult& b) {
    REQUIRE(a.status == SimulationStatus::completed);
    REQUIRE(b.status == SimulationStatus::completed);
    CHECK(a.max_contour_error_true == b.max_contour_error_true);
    CHECK(a.max_lag_error_true == b.max_lag_error_true);
    CHECK(a.max_contour_error_estimated == b.max_contour_error_estimated);
    CHECK(a.rms_contour_error_true == b.rms_contour_error_true);
    CHECK(a.peak_actuator == b.peak_actuator);
    REQUIRE(a.trace.x.size() == b.trace.x.size());
    bool all_same = true;
    for (std::size_t i = 0; i < a.trace.x.size(); ++i)
      all_same = all_same && a.trace.x[i] == b.trace.x[i] && a.trace.x_ref[i] == b.trace.x_ref[i] &&
                 a.trace.eps[i] == b.trace.eps[i] && a.trace.tau_qa[i] == b.trace.tau_qa[i];
    CHECK(all_same);
  };
  const auto n_ticks = static_cast<std::size_t>(std::llround(0.2 * 10000.0));
  const SimulationResult reads_path = simulate_with(nullptr);
  const auto table =
      std::make_shared<const ReferenceTicks>(tabulate_reference(path, 10000.0, n_ticks));
  same_bits(reads_path, simulate_with(table));

  // The table is what the run reads, sample and frame: one tick's sample moved by 1 um moves
  // the run, and so does one tick's frame rate F_dot alone (the control law's frame-rate terms).
  ReferenceTicks frame_only = *table;
  frame_only.ticks[n_ticks / 3].frame.F_dot *= 1.5;
  const SimulationResult frame_moved =
      simulate_with(std::make_shared<const ReferenceTicks>(frame_only));
  CHECK(frame_moved.trace.tau_qa[n_ticks / 3] != reads_path.trace.tau_qa[n_ticks / 3]);
  ReferenceTicks doctored = frame_only;
  doctored.ticks[n_ticks / 2].sample.p.x() += 1e-6;
  const SimulationResult moved = simulate_with(std::make_shared<const ReferenceTicks>(doctored));
  CHECK(moved.max_lag_error_true != reads_path.max_lag_error_true);

  // Read from an identical path, another object: read (the doctored sample moves the run).
  ReferenceTicks copy = doctored;
  copy.path = margin_path();
  CHECK(simulate_with(std::make_shared<const ReferenceTicks>(copy)).max_lag_error_true ==
        moved.max_lag_error_true);
  // From a path that differs by one ulp of one parameter, at another rate, or too short: not
  // read (the same doctored sample and frame change nothing).
  HemispherePathParams hp = std::get<HemispherePath>(path.impl()).params();
  hp.omega_rate = std::nextafter(hp.omega_rate, 1.0);
  ReferenceTicks foreign = doctored;
  foreign.path = ReferencePath(hp);
  CHECK_FALSE(foreign.path.identical(path));
  same_bits(reads_path, simulate_with(std::make_shared<const ReferenceTicks>(foreign)));
  ReferenceTicks other_rate = doctored;
  other_rate.servo_rate_hz = 20000.0;
  same_bits(reads_path, simulate_with(std::make_shared<const ReferenceTicks>(other_rate)));
  ReferenceTicks too_short = doctored;
  too_short.ticks.pop_back();
  same_bits(reads_path, simulate_with(std::make_shared<const ReferenceTicks>(too_short)));
}
