#include "control/model_dynamics.h"

#include <Eigen/Geometry>
#include <cmath>

#include "plant_models/errors.h"

namespace ccs {

namespace {

// Copied from plant_models/pkm_dynamics.cpp (accumulate_mass<double> and point_force); keep in
// step with it (tests/control/test_model_dynamics.cpp compares the two).
inline Vector6d point_force(const Eigen::Matrix3d& H, const Eigen::Vector3d& s,
                            const Eigen::Vector3d& f) {
  Vector6d out;
  out.head<3>() = f;
  out.tail<3>().noalias() = H.transpose() * s.cross(f);
  return out;
}

// M(x) by energy equivalence (Eqs. 7-13 in task coordinates) from the pose-level kinematics.
// The same bodies and Jacobians as evaluate()'s accumulate_mass(), regrouped: every velocity row
// of chain i is c^T G_i for a 3-vector c (G_i = dC_i/dx), because theta_i, rho_i, phi_i and d_i
// are functions of C_i alone. So chain i contributes G_i^T Q_i G_i with the 3x3 Q_i = sum w c c^T
// (about 4x fewer flops than the 6x6 outer products; equal to rounding, see the tests).
Matrix6d mass_from_kinematics(const Machine& m, const PkmKinematics& k, double cos_beta) {
  using V3 = Eigen::Vector3d;
  using M3 = Eigen::Matrix3d;
  const double l = m.l_link, rb = m.r_base;
  const double m_circ = m.m_carriage + m.m_rail + m.m_slider, m_sl = m.m_slider, m_l = m.m_link;
  const double Ia_l = m.link_inertia_axial(), Ip_l = m.link_inertia_perp();
  const V3 z = V3::UnitZ();
  Matrix6d M = Matrix6d::Zero();
  for (int i = 0; i < 3; ++i) {
    const V3& u = k.u[i];
    const V3& e = k.e[i];
    const double cphi = k.cos_phi[i], sphi = k.sin_phi[i];
    const V3 c_th = e / k.rho[i];          // theta_dot = c_th^T C_dot
    const V3 c_phi = u / (l * sphi);       // phi_dot
    const V3 c_d = z - (cphi / sphi) * u;  // d_dot
    // Link centre (B_i + C_i)/2, velocity rows Cv = 0.5 (I + r_b e c_th^T + z c_d^T), and link
    // angular velocity theta_dot z + phi_dot t_i, rows Cw = [e_x c_phi^T; e_y c_phi^T; c_th^T],
    // whose component along the link direction wl is Cw^T wl = sin(phi) c_th (e is a horizontal
    // unit vector orthogonal to u). With e.e = z.z = 1 and e.z = 0, the link terms
    // m_l Cv^T Cv + Ip Cw^T Cw + (Ia - Ip) (Cw^T wl)(Cw^T wl)^T collapse to the rank-one and
    // symmetric terms below.
    const double a_th =
        m_circ * rb * rb + 0.25 * m_l * rb * rb + Ip_l + (Ia_l - Ip_l) * sphi * sphi;
    const double a_d = m_sl + 0.25 * m_l;
    M3 Q = a_th * (c_th * c_th.transpose());
    Q.noalias() += a_d * (c_d * c_d.transpose());
    Q.noalias() += Ip_l * (c_phi * c_phi.transpose());
    M3 S = (0.25 * m_l * rb) * (c_th * e.transpose());
    S.noalias() += (0.25 * m_l) * (c_d * z.transpose());
    Q += S + S.transpose();
    Q.diagonal().array() += 0.25 * m_l;
    // G^T Q G with G = [I, B]: [Q, Q B; B^T Q, B^T Q B].
    const M3 B = k.G[i].rightCols<3>();
    const M3 QB = Q * B;
    M.topLeftCorner<3, 3>() += Q;
    M.topRightCorner<3, 3>() += QB;
    M.bottomRightCorner<3, 3>().noalias() += B.transpose() * QB;
  }
  // Platform disk at p + l_tool a and rotor at p + (l_tool/2) a (Eq. 17); omega = H eta_dot.
  const double bodies[2][4] = {
      {m.m_platform, m.l_tool, m.platform_inertia_axial(), m.platform_inertia_perp()},
      {m.m_rotor, 0.5 * m.l_tool, m.rotor_inertia_axial(), m.rotor_inertia_perp()}};
  Eigen::Matrix<double, 1, 3> aH;  // a^T H = [cos beta, 0, 1]
  aH << cos_beta, 0.0, 1.0;
  const M3 HtH = k.H.transpose() * k.H;
  for (const auto& b : bodies) {
    const double mb = b[0], Ia = b[2], Ip = b[3];
    const V3 sp = b[1] * k.axis;
    M3 B;
    for (int j = 0; j < 3; ++j) B.col(j) = k.H.col(j).cross(sp);
    M.topLeftCorner<3, 3>().diagonal().array() += mb;
    M.topRightCorner<3, 3>() += mb * B;
    M.bottomRightCorner<3, 3>().noalias() += mb * (B.transpose() * B);
    M.bottomRightCorner<3, 3>().noalias() += Ip * HtH + (Ia - Ip) * (aH.transpose() * aH);
  }
  M.bottomLeftCorner<3, 3>() = M.topRightCorner<3, 3>().transpose();
  return M;
}

}  // namespace

void evaluate_dynamics(const Machine& machine, const Vector6d& x, const Vector6d& xdot,
                       const SpindleState& spindle, PkmData& data) {
  if (!xdot.allFinite()) throw InputError("evaluate_dynamics: x_dot holds NaN or inf");
  if (!std::isfinite(spindle.xi_dot) || !std::isfinite(spindle.xi_ddot)) {
    throw InputError("evaluate_dynamics: spindle xi_dot / xi_ddot is not finite");
  }
  PkmKinematics& k = data.kin;
  inverse_kinematics(machine, x, k);
  kinematic_rates(machine, xdot, k);
  // sin and cos of beta from H (Eq. 19: H = [0 -sa ca sb; 0 ca sa sb; 1 0 cb]) instead of new
  // trigonometric calls.
  const double cbeta = k.H(2, 2);
  const double sbeta = k.H(1, 1) * k.H(0, 2) - k.H(0, 1) * k.H(1, 2);
  data.M = mass_from_kinematics(machine, k, cbeta);

  // h = sum J_v^T m a_bias + J_w^T (I w_dot_bias + w x I w), as in evaluate().
  const double g0 = machine.gravity;
  const double rb = machine.r_base;
  const double m_circ = machine.m_carriage + machine.m_rail + machine.m_slider;
  const double m_sl = machine.m_slider, m_l = machine.m_link;
  const double Ia_l = machine.link_inertia_axial(), Ip_l = machine.link_inertia_perp();
  const Eigen::Vector3d z = Eigen::Vector3d::UnitZ();
  Vector6d h = Vector6d::Zero();
  Vector6d g = Vector6d::Zero();
  for (int i = 0; i < 3; ++i) {
    const auto a_th = k.Jinv.row(i).transpose();
    const auto a_d = k.Jinv.row(3 + i).transpose();
    const auto a_phi = k.Jphi.row(i).transpose();
    const double thd = k.qdot_a[i], phd = k.phidot[i];
    const double thdd = k.qddot_bias[i], ddd = k.qddot_bias[3 + i], phdd = k.phiddot_bias[i];
    const Eigen::Vector3d& u = k.u[i];
    const Eigen::Vector3d& e = k.e[i];
    h.noalias() += (m_circ * rb * rb * thdd) * a_th + (m_sl * ddd) * a_d;
    const Eigen::Vector3d aB = (rb * thdd) * e - (rb * thd * thd) * u + ddd * z;
    const Eigen::Vector3d f = (0.5 * m_l) * (aB + k.Cddot_bias[i]);
    h.noalias() += (0.5 * rb * e.dot(f)) * a_th + (0.5 * f.z()) * a_d;
    h.noalias() += 0.5 * point_force(k.H, k.s[i], f);
    const Eigen::Vector3d w(-k.cos_phi[i] * u.x(), -k.cos_phi[i] * u.y(), k.sin_phi[i]);
    const Eigen::Vector3d om = thd * z + phd * e;
    const Eigen::Vector3d omd = thdd * z + phdd * e - (phd * thd) * u;
    const Eigen::Vector3d Iom = Ip_l * om + ((Ia_l - Ip_l) * w.dot(om)) * w;
    const Eigen::Vector3d Iomd = Ip_l * omd + ((Ia_l - Ip_l) * w.dot(omd)) * w;
    const Eigen::Vector3d tau = Iomd + om.cross(Iom);
    h.noalias() += tau.z() * a_th + e.dot(tau) * a_phi;
    g.noalias() += (m_sl * g0) * a_d + (0.5 * m_l * g0) * a_d;
    g.noalias() += (0.5 * m_l * g0) * point_force(k.H, k.s[i], z);
  }
  const double bodies[2][4] = {{machine.m_platform, machine.l_tool,
                                machine.platform_inertia_axial(), machine.platform_inertia_perp()},
                               {machine.m_rotor, 0.5 * machine.l_tool,
                                machine.rotor_inertia_axial(), machine.rotor_inertia_perp()}};
  const Eigen::Vector3d& om = k.omega;
  const Eigen::Vector3d& a = k.axis;
  for (const auto& b : bodies) {
    const double mb = b[0], Ia = b[2], Ip = b[3];
    const Eigen::Vector3d sp = b[1] * a;
    const Eigen::Vector3d acc = k.omegadot_bias.cross(sp) + om.cross(om.cross(sp));
    h.noalias() += point_force(k.H, sp, mb * acc);
    const Eigen::Vector3d Iom = Ip * om + ((Ia - Ip) * a.dot(om)) * a;
    const Eigen::Vector3d Iomd = Ip * k.omegadot_bias + ((Ia - Ip) * a.dot(k.omegadot_bias)) * a;
    h.tail<3>().noalias() += k.H.transpose() * (Iomd + om.cross(Iom));
    g.noalias() += (mb * g0) * point_force(k.H, sp, z);
  }
  data.h = h;
  data.g = g;

  // Eqs. 24 and 26 (see pkm_dynamics.h).
  const double Izz = machine.rotor_inertia_axial();
  data.tau_gyro.setZero();
  data.tau_gyro[3] = Izz * (spindle.xi_ddot * cbeta - spindle.xi_dot * xdot[4] * sbeta);
  data.tau_gyro[4] = Izz * spindle.xi_dot * xdot[3] * sbeta;
  data.tau_gyro[5] = Izz * spindle.xi_ddot;
}

}  // namespace ccs
