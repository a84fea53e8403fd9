// The simulation and the control law against computations that share no code with them
// (issue 12, item 6): the gyroscopic torque against its closed form, and the simulated error of
// a dynamic K* whose states matter against the same controller on the linear sampled error
// plant, from a nonzero initial error (so its decay rate and its oscillation are measured).
#include <catch2/catch.hpp>

#include <Eigen/Geometry>
#include <cmath>
#include <random>

#include "plant_models/pkm_dynamics.h"
#include "plant_models/pkm_kinematics.h"
#include "verification/simulation.h"

using namespace ccs;

TEST_CASE(
    "the plant's gyroscopic force and the law's compensation equal the closed form "
    "I_zz (xi_dot H^T (omega x a) + xi_ddot H^T a)") {
  // a = R e_z, the tool (spin) axis; omega = H(alpha, beta) euler_dot (Eq. 19), world frame.
  // The rotor's spin Lagrangian I_zz xi_dot (omega . a) gives that generalized force on the
  // Euler-angle rows and none on the positions.
  const Machine m;
  std::mt19937_64 rng(3);
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  PkmData data;
  for (int trial = 0; trial < 50; ++trial) {
    Vector6d x;
    x << 0.003 * u(rng), 0.003 * u(rng), -0.05 + 0.003 * u(rng), 0.3 * u(rng), 0.8 + 0.05 * u(rng),
        0.3 * u(rng);
    Vector6d xd;
    for (int i = 0; i < 6; ++i) xd(i) = (i < 3 ? 0.02 : 2.0) * u(rng);
    const SpindleState sp{2e4 * u(rng), 1e3 * u(rng)};
    INFO("trial " << trial);
    REQUIRE(check_pose(m, x).ok());
    evaluate_dynamics(m, x, xd, sp, data);
    const Eigen::Matrix3d H = euler_rate_matrix_zyz(x(3), x(4));
    const Eigen::Vector3d a = rotation_zyz(x(3), x(4), x(5)).col(2);
    const Eigen::Vector3d omega = H * xd.tail<3>();
    const double Izz = m.rotor_inertia_axial();
    const Eigen::Vector3d expected =
        Izz * (sp.xi_dot * H.transpose() * omega.cross(a) + sp.xi_ddot * H.transpose() * a);
    const double scale = Izz * (std::abs(sp.xi_dot) * omega.norm() + std::abs(sp.xi_ddot));
    CHECK(data.tau_gyro.head<3>().norm() == 0.0);
    CHECK((data.tau_gyro.tail<3>() - expected).norm() <= 1e-12 * scale);

    // The control law's compensation is the same force: tau_x with it on minus off.
    ControlLawConfig on, off;
    on.gyro_compensation = true;
    off.gyro_compensation = false;
    ControlLaw law_on(m, on), law_off(m, off);
    PathSample ref;
    ref.p = x.head<3>();
    ref.v = Eigen::Vector3d(0.01, 0.0, 0.0);
    ref.a = Eigen::Vector3d(0.0, 0.01, 0.0);
    ref.euler = x.tail<3>();
    const Vector6d t_on = law_on.update(ref, x, xd, sp, 1e-4).tau_x;
    const Vector6d t_off = law_off.update(ref, x, xd, sp, 1e-4).tau_x;
    CHECK(((t_on - t_off).tail<3>() - expected).norm() <= 1e-9 * scale + 1e-15);
    CHECK((t_on - t_off).head<3>().norm() <= 1e-9 * scale + 1e-15);
  }
}

TEST_CASE(
    "a dynamic K* whose states matter, on the nonlinear machine from a nonzero initial "
    "error, follows the same controller on the linear sampled error plant") {
  // Line path at constant speed: its frame is constant, so with the model exact the feedback-
  // linearized error obeys eps_ddot = -v exactly (Eq. 40), held over each tick.
  const Machine m;
  LinePathParams lp;
  lp.start = Eigen::Vector3d(-0.002, 0.0, -0.05);
  lp.end = Eigen::Vector3d(0.002, 0.0, -0.05);
  lp.speed = 0.004;
  lp.euler = Eigen::Vector3d(0.0, 50.0 * M_PI / 180.0, 0.0);
  const ReferencePath path{lp};
  const double T = 1e-4;  // 10 kHz
  // Per axis a PD (K_p = 1e6 1/s^2, K_d = 400 1/s: zeta = 0.2) plus a first-order filtered
  // position feedback x_K+ = 0.9 x_K + 0.1 eps_i, v_i += 3e5 x_K,i: three controller states that
  // shift the loop's poles (without them the decay rate and frequency below would differ).
  DiscreteController k;
  k.sample_time = T;
  k.Ad = 0.9 * Eigen::MatrixXd::Identity(3, 3);
  k.Bd = Eigen::MatrixXd::Zero(3, 6);
  k.Bd.leftCols(3) = 0.1 * Eigen::MatrixXd::Identity(3, 3);
  k.Cd = 3e5 * Eigen::MatrixXd::Identity(3, 3);
  k.Dd = Eigen::MatrixXd::Zero(3, 6);
  k.Dd.leftCols(3) = 1e6 * Eigen::MatrixXd::Identity(3, 3);
  k.Dd.rightCols(3) = 400.0 * Eigen::MatrixXd::Identity(3, 3);
  ControlLawConfig cfg;
  cfg.mode = ControlMode::contour_lag;
  cfg.estimate = ContourEstimate::frame_projection;
  cfg.gyro_compensation = false;
  cfg.linear = k;
  ControlLaw law(m, cfg);
  SimulationOptions o;
  o.servo_rate_hz = 1.0 / T;
  o.duration = 0.03;
  o.singularity_scan = false;
  o.initial_offset << 0.4e-6, -0.8e-6, 0.6e-6, 0.0, 0.0, 0.0;
  const SimulationResult r = simulate(m, law, path, o);
  REQUIRE(r.status == SimulationStatus::completed);
  REQUIRE(r.trace.eps.size() == r.ticks);

  // The linear sampled loop, from the simulation's first error (eps_dot(0) = 0: the machine
  // starts with the reference velocity).
  Eigen::Vector3d eps = r.trace.eps[0], eps_dot = Eigen::Vector3d::Zero();
  Eigen::Vector3d xk = Eigen::Vector3d::Zero();
  double worst = 0.0, peak = 0.0, state_effect = 0.0;
  for (std::size_t i = 0; i < r.ticks; ++i) {
    worst = std::max(worst, (r.trace.eps[i] - eps).norm());
    peak = std::max(peak, eps.norm());
    Eigen::Matrix<double, 6, 1> y;
    y << eps, eps_dot;
    const Eigen::Vector3d v = k.Cd * xk + k.Dd * y;
    state_effect = std::max(state_effect, (k.Cd * xk).norm() / std::max((k.Dd * y).norm(), 1e-300));
    xk = k.Ad * xk + k.Bd * y;
    eps += T * eps_dot - 0.5 * T * T * v;
    eps_dot -= T * v;
  }
  INFO("worst deviation " << worst << " m of a peak " << peak << " m");
  CHECK(peak > 0.9e-6);
  // Measured 2.4e-4: within a tick the held actuator forces meet a configuration-dependent
  // M(x) and g(x) (the pose moves 0.4 um per tick), which the ZOH double integrator does not
  // have. Ignoring the controller's states (5 % or more of its output, below), a wrong frame or
  // a wrong sign would deviate by far more than 1e-3.
  CHECK(worst <= 1e-3 * peak);
  CHECK(state_effect > 0.05);  // the controller's states carry a real part of its output
  // The decay is real (the linear loop gives 0.06 of the start after 30 ms), so the comparison
  // above covers the loop's decay rate and oscillation, not a resting error.
  CHECK(r.trace.eps.back().norm() < 0.1 * r.trace.eps.front().norm());
}
