// Task-space dynamics of the 3-PPRS machine checked against independent computations: body
// energies from finite-difference velocities, the Lagrangian identity for h, the Christoffel
// structure, the gravity gradient, the rotor Lagrangian with spin, and energy conservation in
// free-motion simulation.
#include <catch2/catch.hpp>

#include <Eigen/Cholesky>
#include <Eigen/Eigenvalues>
#include <Eigen/Geometry>
#include <Eigen/QR>
#include <cmath>
#include <limits>
#include <numbers>
#include <random>

#include "plant_models/errors.h"
#include "plant_models/pkm_dynamics.h"

using namespace ccs;

namespace {

constexpr double kPi = std::numbers::pi;

Vector6d hemisphere_at_time(double t) {  // Eqs. 56-57
  const double sigma = kPi / 4 + kPi / 18 * std::sin(1.5 * kPi * t);
  const double omega = 0.1 * kPi * t;
  const double R = 0.030;
  Vector6d x;
  x << R * std::cos(sigma) * std::cos(omega), R * std::cos(sigma) * std::sin(omega),
      -0.08 + R * std::sin(sigma), omega, -sigma + kPi / 2, 0.0;
  return x;
}

Vector6d test_velocity() {
  Vector6d xd;
  xd << 0.02, -0.015, 0.01, 0.4, -0.3, 0.6;
  return xd;
}

// Kinetic energy of every body, from positions only (IK via atan2/acos) and central differences
// of the body positions and orientations along x(t) = x + t x_dot: independent of the Jacobians.
double kinetic_energy_by_bodies(const Machine& m, const Vector6d& x, const Vector6d& xd) {
  const double h = 1e-6;
  PkmKinematics kp, km, k0;
  inverse_kinematics(m, x + h * xd, kp);
  inverse_kinematics(m, x - h * xd, km);
  inverse_kinematics(m, x, k0);
  double T = 0.0;
  const auto vel = [&](const Eigen::Vector3d& a, const Eigen::Vector3d& b) {
    return Eigen::Vector3d((a - b) / (2 * h));
  };
  // Angular velocity from R_dot R^T (world frame).
  const auto omega_of = [&](const Eigen::Matrix3d& Rp, const Eigen::Matrix3d& Rm,
                            const Eigen::Matrix3d& R0) {
    const Eigen::Matrix3d W = (Rp - Rm) / (2 * h) * R0.transpose();
    return Eigen::Vector3d(0.5 * (W(2, 1) - W(1, 2)), 0.5 * (W(0, 2) - W(2, 0)),
                           0.5 * (W(1, 0) - W(0, 1)));
  };
  for (int i = 0; i < 3; ++i) {
    const auto rail = [&](const PkmKinematics& k) {
      return Eigen::Vector3d(m.r_base * std::cos(k.q_a[i]), m.r_base * std::sin(k.q_a[i]), 0.0);
    };
    T += 0.5 * (m.m_carriage + m.m_rail) * vel(rail(kp), rail(km)).squaredNorm();
    T += 0.5 * m.m_slider * vel(kp.B[i], km.B[i]).squaredNorm();
    // Link: frame with axes (link direction, revolute axis, third), rotated by theta and phi.
    const auto link_frame = [&](const PkmKinematics& k) {
      const Eigen::Vector3d w = (k.C[i] - k.B[i]).normalized();
      const Eigen::Vector3d t(-std::sin(k.q_a[i]), std::cos(k.q_a[i]), 0.0);
      Eigen::Matrix3d F;
      F.col(0) = w;
      F.col(1) = t;
      F.col(2) = w.cross(t);
      return F;
    };
    const Eigen::Vector3d vc = vel(0.5 * (kp.B[i] + kp.C[i]), 0.5 * (km.B[i] + km.C[i]));
    const Eigen::Matrix3d F0 = link_frame(k0);
    const Eigen::Vector3d w_link = omega_of(link_frame(kp), link_frame(km), F0);
    const Eigen::Vector3d wb = F0.transpose() * w_link;  // in (axis, t, n) coordinates
    T += 0.5 * m.m_link * vc.squaredNorm();
    T += 0.5 * (m.link_inertia_axial() * wb[0] * wb[0] +
                m.link_inertia_perp() * (wb[1] * wb[1] + wb[2] * wb[2]));
  }
  const Eigen::Vector3d w = omega_of(kp.R, km.R, k0.R);
  const Eigen::Vector3d wb = k0.R.transpose() * w;
  const auto body = [&](double mass, double offset, double Ia, double Ip) {
    const Eigen::Vector3d v = vel((x + h * xd).head<3>() + offset * kp.R.col(2),
                                  (x - h * xd).head<3>() + offset * km.R.col(2));
    return 0.5 * mass * v.squaredNorm() +
           0.5 * (Ip * (wb[0] * wb[0] + wb[1] * wb[1]) + Ia * wb[2] * wb[2]);
  };
  T += body(m.m_platform, m.l_tool, m.platform_inertia_axial(), m.platform_inertia_perp());
  T += body(m.m_rotor, 0.5 * m.l_tool, m.rotor_inertia_axial(), m.rotor_inertia_perp());
  return T;
}

// Free motion: M x_ddot = -(h + g + tau_gyro), tau_qa = 0, tau_ext = 0.
Vector6d free_acceleration(const Machine& m, const Vector6d& x, const Vector6d& xd,
                           const SpindleState& sp, PkmData& data) {
  evaluate(m, x, xd, sp, data);
  return forward_dynamics(data, Vector6d::Zero(), Vector6d::Zero());
}

}  // namespace

TEST_CASE("M is symmetric positive definite along the hemisphere path (Eqs. 56-57)") {
  const Machine m;
  PkmData data;
  for (double t = 0.0; t <= 20.0; t += 0.05) {
    evaluate(m, hemisphere_at_time(t), Vector6d::Zero(), {}, data);
    INFO("t = " << t);
    CHECK((data.M - data.M.transpose()).norm() <= 1e-15 * data.M.norm());
    const Eigen::SelfAdjointEigenSolver<Matrix6d> eig(data.M);
    CHECK(eig.eigenvalues().minCoeff() > 1e-9 * eig.eigenvalues().maxCoeff());
    CHECK(Eigen::LLT<Matrix6d>(data.M).info() == Eigen::Success);
  }
}

TEST_CASE("x_dot^T M x_dot / 2 equals the sum of body kinetic energies from finite differences") {
  const Machine m;
  for (double t : {0.0, 0.3, 0.9, 4.0}) {
    const Vector6d x = hemisphere_at_time(t);
    const Vector6d xd = test_velocity();
    PkmData data;
    evaluate(m, x, xd, {}, data);
    const double T_fd = kinetic_energy_by_bodies(m, x, xd);
    INFO("t = " << t);
    CHECK(data.kinetic_energy == Approx(T_fd).epsilon(1e-8));
    CHECK(0.5 * xd.dot(mass_matrix(m, x) * xd) == Approx(data.kinetic_energy).epsilon(1e-14));
  }
}

TEST_CASE("h equals the Lagrangian identity M_dot x_dot - grad(x_dot^T M x_dot)/2 (differences)") {
  const Machine m;
  const double eps = 1e-6;
  for (double t : {0.1, 0.6, 2.2}) {
    const Vector6d x = hemisphere_at_time(t);
    const Vector6d xd = test_velocity();
    PkmData data;
    evaluate(m, x, xd, {}, data);
    const Matrix6d Mdot = (mass_matrix(m, x + eps * xd) - mass_matrix(m, x - eps * xd)) / (2 * eps);
    Vector6d grad;
    for (int k = 0; k < 6; ++k) {
      Vector6d e = Vector6d::Zero();
      e[k] = eps;
      grad[k] =
          (xd.dot(mass_matrix(m, x + e) * xd) - xd.dot(mass_matrix(m, x - e) * xd)) / (2 * eps);
    }
    const Vector6d h_fd = Mdot * xd - 0.5 * grad;
    INFO("t = " << t << ": h = " << data.h.transpose() << ", fd = " << h_fd.transpose());
    CHECK((data.h - h_fd).norm() <= 1e-7 * h_fd.norm());
  }
}

TEST_CASE("Christoffel C: C x_dot = h and M_dot - 2C is skew-symmetric") {
  const Machine m;
  const double eps = 1e-6;
  for (double t : {0.0, 0.45, 3.1}) {
    const Vector6d x = hemisphere_at_time(t);
    const Vector6d xd = test_velocity();
    PkmData data;
    evaluate(m, x, xd, {}, data);
    const Matrix6d C = christoffel(m, x, xd);
    // Two independent computations: analytic bias accelerations vs AD of M.
    CHECK((C * xd - data.h).norm() <= 1e-12 * data.h.norm());
    const Matrix6d Mdot = (mass_matrix(m, x + eps * xd) - mass_matrix(m, x - eps * xd)) / (2 * eps);
    const Matrix6d N = Mdot - 2 * C;
    CHECK((N + N.transpose()).norm() <= 1e-7 * Mdot.norm());
    // AD derivatives of M against differences.
    const auto dM = mass_matrix_derivatives(m, x);
    for (int k = 0; k < 6; ++k) {
      Vector6d e = Vector6d::Zero();
      e[k] = eps;
      const Matrix6d fd = (mass_matrix(m, x + e) - mass_matrix(m, x - e)) / (2 * eps);
      CHECK((dM[k] - fd).norm() <= 1e-7 * std::max(fd.norm(), 1e-6 * data.M.norm()));
    }
  }
}

TEST_CASE("g is the gradient of the potential energy m g z (gravity along -z)") {
  const Machine m;
  const Vector6d x = hemisphere_at_time(0.7);
  PkmData data;
  evaluate(m, x, Vector6d::Zero(), {}, data);
  const double eps = 1e-6;
  Vector6d fd;
  for (int k = 0; k < 6; ++k) {
    Vector6d e = Vector6d::Zero();
    e[k] = eps;
    fd[k] = (potential_energy(m, x + e) - potential_energy(m, x - e)) / (2 * eps);
  }
  CHECK((data.g - fd).norm() <= 1e-7 * fd.norm());
  CHECK(data.potential_energy == Approx(potential_energy(m, x)).epsilon(1e-14));
  // The z row is the weight of everything but the carriages and rails (they do not move in z).
  const double weight = 9.81 * (3 * (m.m_slider + m.m_link) + m.m_platform + m.m_rotor);
  CHECK(data.g[2] == Approx(weight).epsilon(1e-12));
  Machine flat = m;
  flat.gravity = 0.0;
  evaluate(flat, x, Vector6d::Zero(), {}, data);
  CHECK(data.g.norm() == 0.0);
}

TEST_CASE("tau_gyro reduces to Eqs. 24 and 26 and matches the rotor Lagrangian with spin") {
  const Machine m;
  const double Izz = m.rotor_inertia_axial();
  const Vector6d x = hemisphere_at_time(0.35);
  const Vector6d xd = test_velocity();
  const SpindleState sp{250000.0 * 2 * kPi / 60, 3000.0};
  PkmData data;
  evaluate(m, x, xd, sp, data);
  const double b = x[4];
  CHECK(data.tau_gyro.head<3>().norm() == 0.0);
  CHECK(data.tau_gyro[3] ==
        Approx(Izz * (sp.xi_ddot * std::cos(b) - sp.xi_dot * xd[4] * std::sin(b))));  // Eq. 24, 26
  CHECK(data.tau_gyro[4] == Approx(Izz * sp.xi_dot * xd[3] * std::sin(b)));           // Eq. 24
  CHECK(data.tau_gyro[5] == Approx(Izz * sp.xi_ddot));                                // Eq. 26

  // Independent: rotor rotational energy with spin, 0.5 W^T I_w W, W = omega + xi_dot R e_z, with
  // omega from R_dot R^T (R_dot by the product rule on Rz Ry Rz, not through H). The constant
  // 0.5 I_zz xi_dot^2 is dropped (no x dependence) to keep the differences well conditioned.
  const auto Rz = [](double a) {
    Eigen::Matrix3d r;
    r << std::cos(a), -std::sin(a), 0, std::sin(a), std::cos(a), 0, 0, 0, 1;
    return r;
  };
  const auto dRz = [](double a) {
    Eigen::Matrix3d r;
    r << -std::sin(a), -std::cos(a), 0, std::cos(a), -std::sin(a), 0, 0, 0, 0;
    return r;
  };
  const auto Ry = [](double a) {
    Eigen::Matrix3d r;
    r << std::cos(a), 0, std::sin(a), 0, 1, 0, -std::sin(a), 0, std::cos(a);
    return r;
  };
  const auto dRy = [](double a) {
    Eigen::Matrix3d r;
    r << -std::sin(a), 0, std::cos(a), 0, 0, 0, -std::cos(a), 0, -std::sin(a);
    return r;
  };
  const auto T_rot = [&](const Vector6d& q, const Vector6d& qd, double xi_dot) {
    const Eigen::Matrix3d R = Rz(q[3]) * Ry(q[4]) * Rz(q[5]);
    const Eigen::Matrix3d Rdot = dRz(q[3]) * Ry(q[4]) * Rz(q[5]) * qd[3] +
                                 Rz(q[3]) * dRy(q[4]) * Rz(q[5]) * qd[4] +
                                 Rz(q[3]) * Ry(q[4]) * dRz(q[5]) * qd[5];
    const Eigen::Matrix3d W = Rdot * R.transpose();
    const Eigen::Vector3d w(W(2, 1), W(0, 2), W(1, 0));
    const Eigen::Vector3d wb = R.transpose() * w;  // the spin adds xi_dot e_z in the body frame
    return 0.5 * (m.rotor_inertia_perp() * (wb[0] * wb[0] + wb[1] * wb[1]) + Izz * wb[2] * wb[2]) +
           Izz * xi_dot * wb[2];  // 0.5 Izz (wb_z + xi_dot)^2 minus its constant part
  };
  // d/dt dT/dqd - dT/dq along q(t) = x + t xd (x_ddot = 0), xi_dot(t) = xi_dot + t xi_ddot.
  const double e = 1e-4, d = 1e-4;
  Vector6d lag = Vector6d::Zero();
  for (int k = 3; k < 6; ++k) {
    Vector6d ek = Vector6d::Zero();
    ek[k] = 1.0;
    const auto dT_dqd = [&](double t, double xi_dot) {
      const Vector6d q = x + t * xd;
      return (T_rot(q, xd + e * ek, xi_dot) - T_rot(q, xd - e * ek, xi_dot)) / (2 * e);
    };
    const auto lagrange = [&](double xi_dot, double xi_ddot) {
      const double ddt =
          (dT_dqd(d, xi_dot + d * xi_ddot) - dT_dqd(-d, xi_dot - d * xi_ddot)) / (2 * d);
      const double dTdq = (T_rot(x + d * ek, xd, xi_dot) - T_rot(x - d * ek, xd, xi_dot)) / (2 * d);
      return ddt - dTdq;
    };
    lag[k] = lagrange(sp.xi_dot, sp.xi_ddot) - lagrange(0.0, 0.0);
  }
  for (int k = 3; k < 6; ++k) {
    INFO("row " << k << ": Lagrangian " << lag[k] << ", tau_gyro " << data.tau_gyro[k]);
    CHECK(lag[k] == Approx(data.tau_gyro[k]).epsilon(1e-6).margin(1e-9 * Izz * sp.xi_dot));
  }
}

TEST_CASE("The gyroscopic force does no work at constant spin") {
  const Machine m;
  PkmData data;
  for (double t : {0.0, 0.2, 1.7}) {
    Vector6d xd = test_velocity();
    xd[3] = 0.9 - t;
    evaluate(m, hemisphere_at_time(t), xd, {26000.0, 0.0}, data);
    const double scale = data.tau_gyro.norm() * xd.norm();
    REQUIRE(scale > 0.0);
    CHECK(std::abs(xd.dot(data.tau_gyro)) <= 1e-15 * scale);
  }
  // With spin acceleration it does: power I_zz xi_ddot (cos(beta) alpha_dot + gamma_dot).
  const Vector6d x = hemisphere_at_time(0.2);
  const Vector6d xd = test_velocity();
  evaluate(m, x, xd, {26000.0, 500.0}, data);
  CHECK(xd.dot(data.tau_gyro) ==
        Approx(m.rotor_inertia_axial() * 500.0 * (std::cos(x[4]) * xd[3] + xd[5])));
}

TEST_CASE("Free motion with gravity conserves T + U (RK4, 0.1 s), with and without spindle spin") {
  const Machine m;
  for (double xi_dot : {0.0, 250000.0 * 2 * kPi / 60}) {
    const SpindleState sp{xi_dot, 0.0};
    Vector6d x = hemisphere_at_time(0.0);  // sigma = 45 deg, far from the singularity
    Vector6d v;
    v << 0.01, -0.02, 0.005, 0.5, 0.2, -0.4;
    PkmData data;
    evaluate(m, x, v, sp, data);
    const double E0 = data.kinetic_energy + data.potential_energy;
    double T_max = data.kinetic_energy, drift = 0.0;
    const double dt = 2e-5;
    for (int n = 0; n < 5000; ++n) {  // 0.1 s
      const Vector6d k1x = v, k1v = free_acceleration(m, x, v, sp, data);
      const Vector6d k2x = v + 0.5 * dt * k1v;
      const Vector6d k2v = free_acceleration(m, x + 0.5 * dt * k1x, k2x, sp, data);
      const Vector6d k3x = v + 0.5 * dt * k2v;
      const Vector6d k3v = free_acceleration(m, x + 0.5 * dt * k2x, k3x, sp, data);
      const Vector6d k4x = v + dt * k3v;
      const Vector6d k4v = free_acceleration(m, x + dt * k3x, k4x, sp, data);
      x += dt / 6 * (k1x + 2 * k2x + 2 * k3x + k4x);
      v += dt / 6 * (k1v + 2 * k2v + 2 * k3v + k4v);
      evaluate(m, x, v, sp, data);
      REQUIRE(data.kin.status == SingularityStatus::ok);
      T_max = std::max(T_max, data.kinetic_energy);
      drift = std::max(drift, std::abs(data.kinetic_energy + data.potential_energy - E0));
    }
    INFO("spin " << xi_dot << " rad/s: max |E - E0| = " << drift << " J, max T = " << T_max
                 << " J, fall " << x[2] - hemisphere_at_time(0.0)[2] << " m");
    CHECK(T_max > 0.01);  // the machine really moved (it falls under gravity)
    CHECK(drift <= 1e-8 * T_max);
  }
}

TEST_CASE("Joint-space form (Eq. 4) agrees with the task-space model through the Jacobians") {
  const Machine m;
  const Vector6d x = hemisphere_at_time(0.5);
  const Vector6d xd = test_velocity();
  Vector6d xdd;
  xdd << 0.3, -0.2, 0.5, 2.0, -1.0, 3.0;
  Vector6d f_ext;
  f_ext << 0.5, -0.1, 1.2, 0.001, -0.002, 0.0005;
  PkmData data;
  evaluate(m, x, xd, {20000.0, 100.0}, data);
  const JointSpaceDynamics js = joint_space_dynamics(data);
  const Vector6d tau = inverse_dynamics(data, xdd, Vector6d::Zero());
  // q_a_ddot = J^-1 x_ddot + (J^-1)_dot x_dot.
  const Vector6d qdd = data.kin.Jinv * xdd + data.kin.qddot_bias;
  const Vector6d tau_js = js.M * qdd + js.h + js.g + js.tau_gyro;
  CHECK((tau - tau_js).norm() <= 1e-10 * tau.norm());
  const Vector6d qd = data.kin.qdot_a;
  CHECK(0.5 * qd.dot(js.M * qd) == Approx(data.kinetic_energy).epsilon(1e-9));
  // Forward dynamics inverts inverse dynamics (with an external force too).
  const Vector6d tau2 = inverse_dynamics(data, xdd, f_ext);
  CHECK((forward_dynamics(data, tau2, f_ext) - xdd).norm() <= 1e-9 * xdd.norm());
}

TEST_CASE(
    "inverse_dynamics_at_pose equals M x_ddot + h + g on random states, badly scaled ones "
    "included, without writing M, h or the energies") {
  // Random poses around the path (+-5 mm, +-0.15 rad), velocities and accelerations of random
  // signs over 8 decades per component (1e-5 to 1e3 m/s^2, rad/s^2), machines with every mass
  // scaled by up to 100x either way and the tool by up to 10x, spindle states up to 300,000 rpm.
  // The error is measured against the size of the terms both sides sum (below): 17 eps at worst
  // when written.
  std::mt19937_64 rng(20261225);
  std::uniform_real_distribution<double> u(-1.0, 1.0), decade(-5.0, 3.0), mscale(-2.0, 2.0);
  const double eps = std::numeric_limits<double>::epsilon();
  double worst = 0.0, worst_h = 0.0;
  int tried = 0;
  for (int trial = 0; trial < 4000; ++trial) {
    Machine m;
    if (trial % 2 == 1) {
      for (double Machine::*mass : {&Machine::m_carriage, &Machine::m_rail, &Machine::m_slider,
                                    &Machine::m_link, &Machine::m_platform, &Machine::m_rotor})
        m.*mass *= std::pow(10.0, mscale(rng));
      m.l_tool *= std::pow(10.0, 0.5 * mscale(rng));
    }
    Vector6d x = hemisphere_at_time(20.0 * (0.5 + 0.5 * u(rng)));
    for (int i = 0; i < 3; ++i) {
      x[i] += 0.005 * u(rng);
      x[3 + i] += 0.15 * u(rng);
    }
    if (!check_pose(m, x).ok()) continue;
    Vector6d xd, xdd;
    for (int i = 0; i < 6; ++i) {
      xd[i] = u(rng) * std::pow(10.0, decade(rng) - 2.0);
      xdd[i] = u(rng) * std::pow(10.0, decade(rng));
    }
    const SpindleState spin{3e5 * 2.0 * kPi / 60.0 * u(rng), 1e3 * u(rng)};
    PkmData full;
    evaluate_dynamics(m, x, xd, spin, full);
    const Vector6d expected = full.M * xdd + full.h + full.g;
    Vector6d scale = full.M.cwiseAbs() * xdd.cwiseAbs() + full.h.cwiseAbs() + full.g.cwiseAbs();
    PkmData id;
    inverse_kinematics(m, x, id.kin);
    id.M.setConstant(7.0);
    id.h.setConstant(7.0);
    id.kinetic_energy = id.potential_energy = 7.0;
    const Vector6d tau = inverse_dynamics_at_pose(m, xd, xdd, spin, id);
    ++tried;
    // Both forms sum the chains' forces F_i (each along its own u_i, e_i, z at 120 degrees) and
    // their moments at s_i, and those sums can cancel: the force rows share one scale, the
    // largest of theirs, and the moment rows (4-6) add max |s_i| times it (the three chains'
    // moments about the tool axis cancel where the pose is near symmetric).
    double s_max = 0.0;
    for (const auto& si : full.kin.s) s_max = std::max(s_max, si.norm());
    const double force_scale = scale.head<3>().maxCoeff();
    scale.head<3>().setConstant(force_scale);
    for (int i = 3; i < 6; ++i) scale[i] += s_max * force_scale;
    for (int i = 0; i < 6; ++i) {
      const double r = std::abs(tau[i] - expected[i]) / scale[i];
      worst = std::max(worst, r);
    }
    // h itself against the Christoffel form from M's automatic derivatives (C x_dot = h), on
    // every tenth state, measured against the size of the terms the Christoffel sum adds,
    // sum_jk (|dM_ij/dx_k| + |dM_ik/dx_j| + |dM_jk/dx_i|) |xd_j| |xd_k| / 2 (with the blocks'
    // shared scales as above).
    if (trial % 10 == 0) {
      const Matrix6d C = christoffel(m, x, xd);
      const std::array<Matrix6d, 6> dM = mass_matrix_derivatives(m, x);
      Vector6d h_scale = Vector6d::Zero();
      for (int i = 0; i < 6; ++i)
        for (int j = 0; j < 6; ++j)
          for (int q = 0; q < 6; ++q)
            h_scale[i] += 0.5 *
                          (std::abs(dM[q](i, j)) + std::abs(dM[j](i, q)) + std::abs(dM[i](j, q))) *
                          std::abs(xd[j] * xd[q]);
      const double h_force_scale = h_scale.head<3>().maxCoeff();
      h_scale.head<3>().setConstant(h_force_scale);
      for (int i = 3; i < 6; ++i) h_scale[i] += s_max * h_force_scale;
      for (int i = 0; i < 6; ++i)
        worst_h = std::max(worst_h, std::abs((C * xd)[i] - full.h[i]) / h_scale[i]);
    }
    // The fields it fills are dynamics_at_pose()'s bit for bit; the others are untouched.
    CHECK(id.g == full.g);
    CHECK(id.tau_gyro == full.tau_gyro);
    CHECK(id.kin.qddot_bias == full.kin.qddot_bias);
    CHECK(id.M == Matrix6d::Constant(7.0));
    CHECK(id.h == Vector6d::Constant(7.0));
    CHECK(id.kinetic_energy == 7.0);
    CHECK(id.potential_energy == 7.0);
  }
  INFO(tried << " states; worst error in units of eps times the terms' size: " << worst / eps);
  INFO("h against C x_dot: worst " << worst_h / eps << " eps times the terms' size");
  CHECK(tried > 2000);
  CHECK(worst < 100.0 * eps);
  CHECK(worst_h < 100.0 * eps);
  // x_dot and the spindle state are checked as in dynamics_at_pose().
  PkmData data;
  inverse_kinematics(Machine{}, hemisphere_at_time(0.0), data.kin);
  Vector6d bad = Vector6d::Zero();
  bad[2] = std::nan("");
  CHECK_THROWS_AS(inverse_dynamics_at_pose(Machine{}, bad, Vector6d::Zero(), {}, data), InputError);
  CHECK_THROWS_AS(inverse_dynamics_at_pose(Machine{}, Vector6d::Zero(), Vector6d::Zero(),
                                           {std::numeric_limits<double>::infinity(), 0.0}, data),
                  InputError);
}

TEST_CASE("Bad evaluation inputs are InputErrors") {
  const Machine m;
  PkmData data;
  Vector6d xd = Vector6d::Zero();
  xd[0] = std::nan("");
  CHECK_THROWS_AS(evaluate(m, hemisphere_at_time(0.0), xd, {}, data), InputError);
  Vector6d far = hemisphere_at_time(0.0);
  far[0] = 0.4;
  CHECK_THROWS_AS(evaluate(m, far, Vector6d::Zero(), {}, data), InputError);
  CHECK_THROWS_AS(mass_matrix(m, far), InputError);
}

TEST_CASE(
    "spd_inverse is accurate to cond eps on random SPD matrices, badly scaled ones included") {
  // Reference: the inverse in long double (x86's 64-bit mantissa, Eigen's LLT), 2,000 times more
  // precise than double. Matrices Q diag(s) Q^T with a random orthogonal Q and eigenvalues
  // spread over up to 12 decades, half of them scaled as D A D with log10 d_i uniform in
  // [-6, 6] (entries from about 1e-12 to 1e12, as M mixes kg and kg m^2); the error is measured
  // in D's frame, where the condition number is 10^span. Also the mass matrix itself.
  using Matrix6ld = Eigen::Matrix<long double, 6, 6>;
  std::mt19937_64 rng(20261224);
  std::uniform_real_distribution<double> u(-1.0, 1.0), decades(0.0, 12.0), scale(-6.0, 6.0);
  const double eps = std::numeric_limits<double>::epsilon();
  double worst = 0.0;
  for (int trial = 0; trial < 2000; ++trial) {
    Matrix6d G;
    for (int i = 0; i < 36; ++i) G.data()[i] = u(rng);
    const Matrix6d Q = Eigen::HouseholderQR<Matrix6d>(G).householderQ();
    const double span = decades(rng);
    Vector6d s, d;
    for (int i = 0; i < 6; ++i) {
      s[i] = std::pow(10.0, span * (i / 5.0));
      d[i] = std::pow(10.0, trial % 2 == 0 ? 0.0 : scale(rng));
    }
    Matrix6d A = d.asDiagonal() * (Q * s.asDiagonal() * Q.transpose()) * d.asDiagonal();
    A = 0.5 * (A + A.transpose()).eval();
    Matrix6d inv;
    REQUIRE(spd_inverse(A, inv));
    const Matrix6ld A_ld = A.cast<long double>();
    const Matrix6d ref =
        Eigen::LLT<Matrix6ld>(A_ld).solve(Matrix6ld::Identity()).cast<double>().eval();
    const Matrix6d err_scaled = d.asDiagonal() * (inv - ref) * d.asDiagonal();
    const Matrix6d ref_scaled = d.asDiagonal() * ref * d.asDiagonal();
    const double cond = std::pow(10.0, span);
    worst = std::max(worst, err_scaled.norm() / ref_scaled.norm() / (cond * eps));
  }
  INFO("worst error in units of cond * eps: " << worst);
  CHECK(worst < 10.0);

  const Machine m;
  for (double t : {0.0, 0.7, 1.9, 3.3}) {
    const Matrix6d M = mass_matrix(m, hemisphere_at_time(t));
    Matrix6d inv;
    REQUIRE(spd_inverse(M, inv));
    const Vector6d ev = Eigen::SelfAdjointEigenSolver<Matrix6d>(M).eigenvalues();
    const double cond = ev.maxCoeff() / ev.minCoeff();
    INFO("t = " << t << " s, cond(M) = " << cond);
    CHECK((M * inv - Matrix6d::Identity()).norm() <= 10.0 * cond * eps);
  }
}

TEST_CASE(
    "spd_inverse makes Eigen's LLT pivot test: refuses pivots <= 0, lets NaN through, reads the "
    "lower triangle only") {
  Matrix6d inv;
  Matrix6d A = Matrix6d::Identity();
  A(3, 3) = -1e-3;
  CHECK_FALSE(spd_inverse(A, inv));
  CHECK(Eigen::LLT<Matrix6d>(A).info() != Eigen::Success);
  A = Matrix6d::Identity();
  A(5, 5) = 0.0;
  CHECK_FALSE(spd_inverse(A, inv));
  // Rank one: positive leading entries, a zero pivot further down.
  Vector6d v;
  v << 1, 2, 3, 4, 5, 6;
  A = v * v.transpose();
  CHECK_FALSE(spd_inverse(A, inv));
  CHECK(Eigen::LLT<Matrix6d>(A).info() != Eigen::Success);
  // NaN in the lower triangle passes the test (x <= 0 is false) and fills the inverse with NaN,
  // as Eigen's LLT does: the simulation then reports NaN accelerations as a diverged run
  // rather than a failed factorization.
  A = 2.0 * Matrix6d::Identity();
  A(2, 1) = std::numeric_limits<double>::quiet_NaN();
  CHECK(spd_inverse(A, inv));
  CHECK(inv.array().isNaN().all());
  // Only the lower triangle is read: NaN in every entry above the diagonal changes nothing.
  Matrix6d G;
  std::mt19937_64 rng(7);
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  for (int i = 0; i < 36; ++i) G.data()[i] = u(rng);
  const Matrix6d S = G * G.transpose() + Matrix6d::Identity();
  Matrix6d poisoned = S;
  for (int j = 1; j < 6; ++j)
    for (int i = 0; i < j; ++i) poisoned(i, j) = std::numeric_limits<double>::quiet_NaN();
  Matrix6d inv_s, inv_p;
  REQUIRE(spd_inverse(S, inv_s));
  REQUIRE(spd_inverse(poisoned, inv_p));
  CHECK(inv_p == inv_s);
  CHECK((S * inv_s - Matrix6d::Identity()).cwiseAbs().maxCoeff() < 1e-13);
}
