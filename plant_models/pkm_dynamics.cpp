#include "plant_models/pkm_dynamics.h"

#include <fmt/format.h>

#include <Eigen/Cholesky>
#include <Eigen/Geometry>
#include <cmath>
#include <numbers>
#include <unsupported/Eigen/AutoDiff>

#include "plant_models/errors.h"

namespace ccs {

namespace {

constexpr double kPsi[3] = {0.0, 2.0 * std::numbers::pi / 3.0, 4.0 * std::numbers::pi / 3.0};

// Pose-level geometry that M needs, for scalar T (double or an automatic-differentiation type).
template <class T>
struct Geometry {
  using V3 = Eigen::Matrix<T, 3, 1>;
  Eigen::Matrix<T, 3, 3> H;
  V3 axis;
  T cos_beta;
  std::array<Eigen::Matrix<T, 3, 6>, 3> G;
  std::array<V3, 3> u, e;
  V3 rho, cphi, sphi;
};

// The same formulas as inverse_kinematics(), but only algebraic functions of C_i and sin/cos of
// the Euler angles (no atan2/acos), so that automatic differentiation is exact to rounding.
template <class T>
Geometry<T> geometry_t(const Machine& m, const Eigen::Matrix<T, 6, 1>& x) {
  using std::cos;
  using std::sin;
  using std::sqrt;
  using V3 = Eigen::Matrix<T, 3, 1>;
  Geometry<T> g;
  const T ca = cos(x[3]), sa = sin(x[3]), cb = cos(x[4]), sb = sin(x[4]);
  const T cg = cos(x[5]), sg = sin(x[5]);
  Eigen::Matrix<T, 3, 3> R;
  R << ca * cb * cg - sa * sg, -ca * cb * sg - sa * cg, ca * sb,  //
      sa * cb * cg + ca * sg, -sa * cb * sg + ca * cg, sa * sb,   //
      -sb * cg, sb * sg, cb;
  g.H << T(0.0), -sa, ca * sb, T(0.0), ca, sa * sb, T(1.0), T(0.0), cb;  // Eq. 19
  g.axis = R.col(2);
  g.cos_beta = cb;
  const T l(m.l_link), rb(m.r_base);
  for (int i = 0; i < 3; ++i) {
    const V3 c(T(m.r_pf * std::cos(kPsi[i])), T(m.r_pf * std::sin(kPsi[i])), T(m.l_tool));
    const V3 s = R * c;
    const V3 C = x.template head<3>() + s;
    g.rho[i] = sqrt(C.x() * C.x() + C.y() * C.y());
    g.u[i] = V3(C.x() / g.rho[i], C.y() / g.rho[i], T(0.0));
    g.e[i] = V3(-g.u[i].y(), g.u[i].x(), T(0.0));
    g.cphi[i] = (rb - g.rho[i]) / l;
    g.sphi[i] = sqrt(T(1.0) - g.cphi[i] * g.cphi[i]);
    g.G[i].template leftCols<3>().setIdentity();
    for (int j = 0; j < 3; ++j) g.G[i].col(3 + j) = g.H.col(j).cross(s);
  }
  return g;
}

// M(x) by energy equivalence (Eqs. 7-13 in task coordinates): every body velocity is written as
// a Jacobian times x_dot, M = sum J_v^T m J_v + J_w^T I J_w.
template <class T>
Eigen::Matrix<T, 6, 6> accumulate_mass(const Machine& m, const Geometry<T>& g) {
  using V3 = Eigen::Matrix<T, 3, 1>;
  using M36 = Eigen::Matrix<T, 3, 6>;
  using R6 = Eigen::Matrix<T, 1, 6>;
  Eigen::Matrix<T, 6, 6> M = Eigen::Matrix<T, 6, 6>::Zero();
  const T l(m.l_link), rb(m.r_base);
  const T m_circ(m.m_carriage + m.m_rail + m.m_slider), m_sl(m.m_slider), m_l(m.m_link);
  const T Ia_l(m.link_inertia_axial()), Ip_l(m.link_inertia_perp());
  for (int i = 0; i < 3; ++i) {
    const M36& G = g.G[i];
    const V3& u = g.u[i];
    const V3& e = g.e[i];
    const T cphi = g.cphi[i], sphi = g.sphi[i];
    // Differentiated Eq. 2 (as in inverse_kinematics()).
    const R6 a_th = (e.transpose() * G) / g.rho[i];
    const R6 a_rho = u.transpose() * G;
    const R6 a_phi = a_rho / (l * sphi);
    const R6 a_d = G.row(2) - (cphi / sphi) * a_rho;
    // Carriage + rail + slider move on the circle r_b (speed r_b theta_dot); slider also at d_dot.
    M.noalias() += (m_circ * rb * rb) * (a_th.transpose() * a_th);
    M.noalias() += m_sl * (a_d.transpose() * a_d);
    // Link: centre (B_i + C_i)/2, angular velocity theta_dot z + phi_dot t_i.
    M36 Jv = T(0.5) * G;
    Jv.row(0) += (T(0.5) * rb * e.x()) * a_th;
    Jv.row(1) += (T(0.5) * rb * e.y()) * a_th;
    Jv.row(2) += T(0.5) * a_d;
    M36 Jw;
    Jw.row(0) = e.x() * a_phi;
    Jw.row(1) = e.y() * a_phi;
    Jw.row(2) = a_th;
    const V3 w(-cphi * u.x(), -cphi * u.y(), sphi);  // link direction B_i -> C_i
    const R6 wJ = w.transpose() * Jw;
    M.noalias() += m_l * (Jv.transpose() * Jv);
    M.noalias() += Ip_l * (Jw.transpose() * Jw);
    M.noalias() += (Ia_l - Ip_l) * (wJ.transpose() * wJ);
  }
  // Platform disk at p + l_tool a and rotor at p + (l_tool/2) a (Eq. 17); omega = H eta_dot.
  const double bodies[2][4] = {
      {m.m_platform, m.l_tool, m.platform_inertia_axial(), m.platform_inertia_perp()},
      {m.m_rotor, 0.5 * m.l_tool, m.rotor_inertia_axial(), m.rotor_inertia_perp()}};
  Eigen::Matrix<T, 1, 3> aH;  // a^T H = [cos beta, 0, 1]
  aH << g.cos_beta, T(0.0), T(1.0);
  const Eigen::Matrix<T, 3, 3> HtH = g.H.transpose() * g.H;
  for (const auto& b : bodies) {
    const T mb(b[0]), Ia(b[2]), Ip(b[3]);
    const V3 sp = T(b[1]) * g.axis;
    M36 Jv;
    Jv.template leftCols<3>().setIdentity();
    for (int j = 0; j < 3; ++j) Jv.col(3 + j) = g.H.col(j).cross(sp);
    M.noalias() += mb * (Jv.transpose() * Jv);
    M.template bottomRightCorner<3, 3>().noalias() += Ip * HtH + (Ia - Ip) * (aH.transpose() * aH);
  }
  return M;
}

template <class T>
Eigen::Matrix<T, 6, 6> mass_matrix_t(const Machine& m, const Eigen::Matrix<T, 6, 1>& x) {
  return accumulate_mass<T>(m, geometry_t<T>(m, x));
}

using Ad6 = Eigen::AutoDiffScalar<Eigen::Matrix<double, 6, 1>>;

// G^T f for G = [I, -[s]x H]: [f; H^T (s x f)].
inline Vector6d point_force(const Eigen::Matrix3d& H, const Eigen::Vector3d& s,
                            const Eigen::Vector3d& f) {
  Vector6d out;
  out.head<3>() = f;
  out.tail<3>().noalias() = H.transpose() * s.cross(f);
  return out;
}

}  // namespace

Matrix6d mass_matrix(const Machine& machine, const Vector6d& x) {
  const PoseCheck check = check_pose(machine, x);
  if (!check.ok()) {
    PkmKinematics k;
    inverse_kinematics(machine, x, k);  // throws the detailed workspace error
  }
  return mass_matrix_t<double>(machine, x);
}

std::array<Matrix6d, 6> mass_matrix_derivatives(const Machine& machine, const Vector6d& x) {
  (void)mass_matrix(machine, x);  // workspace check with the detailed message
  Eigen::Matrix<Ad6, 6, 1> xa;
  for (int k = 0; k < 6; ++k) xa[k] = Ad6(x[k], 6, k);
  const Eigen::Matrix<Ad6, 6, 6> Ma = mass_matrix_t<Ad6>(machine, xa);
  std::array<Matrix6d, 6> dM;
  for (int i = 0; i < 6; ++i) {
    for (int j = 0; j < 6; ++j) {
      for (int k = 0; k < 6; ++k) dM[k](i, j) = Ma(i, j).derivatives()[k];
    }
  }
  return dM;
}

Matrix6d christoffel(const Machine& machine, const Vector6d& x, const Vector6d& xdot) {
  if (!xdot.allFinite()) throw InputError("christoffel: x_dot holds NaN or inf");
  const std::array<Matrix6d, 6> dM = mass_matrix_derivatives(machine, x);
  // C = 0.5 (M_dot + D - D^T) with D(:, j) = dM/dx_j x_dot: the Christoffel sum regrouped.
  Matrix6d Mdot = Matrix6d::Zero();
  Matrix6d D;
  for (int j = 0; j < 6; ++j) {
    Mdot += dM[j] * xdot[j];
    D.col(j).noalias() = dM[j] * xdot;
  }
  return 0.5 * (Mdot + D - D.transpose());
}

double potential_energy(const Machine& machine, const Vector6d& x) {
  PkmKinematics k;
  inverse_kinematics(machine, x, k);
  double U = 0.0;
  for (int i = 0; i < 3; ++i) {
    U += machine.m_slider * k.q_a[3 + i] + machine.m_link * 0.5 * (k.q_a[3 + i] + k.C[i].z());
  }
  U += machine.m_platform * (x[2] + machine.l_tool * k.axis.z());
  U += machine.m_rotor * (x[2] + 0.5 * machine.l_tool * k.axis.z());
  return machine.gravity * U;
}

void evaluate(const Machine& machine, const Vector6d& x, const Vector6d& xdot,
              const SpindleState& spindle, PkmData& data) {
  if (!xdot.allFinite()) throw InputError("evaluate: x_dot holds NaN or inf");
  if (!std::isfinite(spindle.xi_dot) || !std::isfinite(spindle.xi_ddot)) {
    throw InputError("evaluate: spindle xi_dot / xi_ddot is not finite");
  }
  PkmKinematics& k = data.kin;
  inverse_kinematics(machine, x, k);
  jacobian_and_conditioning(machine, k);
  kinematic_rates(machine, xdot, k);

  {
    Geometry<double> geo;
    geo.H = k.H;
    geo.axis = k.axis;
    geo.cos_beta = std::cos(x[4]);
    geo.G = k.G;
    geo.u = k.u;
    geo.e = k.e;
    geo.rho = k.rho;
    geo.cphi = k.cos_phi;
    geo.sphi = k.sin_phi;
    data.M = accumulate_mass<double>(machine, geo);
  }
  data.kinetic_energy = 0.5 * xdot.dot(data.M * xdot);

  // h = sum J_v^T m a_bias + J_w^T (I w_dot_bias + w x I w) with the analytic bias accelerations;
  // this equals C x_dot for the Christoffel C (checked in the tests against christoffel()).
  const double g0 = machine.gravity;
  const double rb = machine.r_base;
  const double m_circ = machine.m_carriage + machine.m_rail + machine.m_slider;
  const double m_sl = machine.m_slider, m_l = machine.m_link;
  const double Ia_l = machine.link_inertia_axial(), Ip_l = machine.link_inertia_perp();
  const Eigen::Vector3d z = Eigen::Vector3d::UnitZ();
  Vector6d h = Vector6d::Zero();
  Vector6d g = Vector6d::Zero();
  double U = 0.0;
  for (int i = 0; i < 3; ++i) {
    const auto a_th = k.Jinv.row(i).transpose();
    const auto a_d = k.Jinv.row(3 + i).transpose();
    const auto a_phi = k.Jphi.row(i).transpose();
    const double thd = k.qdot_a[i], phd = k.phidot[i];
    const double thdd = k.qddot_bias[i], ddd = k.qddot_bias[3 + i], phdd = k.phiddot_bias[i];
    const Eigen::Vector3d& u = k.u[i];
    const Eigen::Vector3d& e = k.e[i];
    h.noalias() += (m_circ * rb * rb * thdd) * a_th + (m_sl * ddd) * a_d;
    // Link translation.
    const Eigen::Vector3d aB = (rb * thdd) * e - (rb * thd * thd) * u + ddd * z;
    const Eigen::Vector3d f = (0.5 * m_l) * (aB + k.Cddot_bias[i]);
    h.noalias() += (0.5 * rb * e.dot(f)) * a_th + (0.5 * f.z()) * a_d;
    h.noalias() += 0.5 * point_force(k.H, k.s[i], f);
    // Link rotation: w = theta_dot z + phi_dot e, w_dot = theta_dd z + phi_dd e - phi_d theta_d u.
    const Eigen::Vector3d w(-k.cos_phi[i] * u.x(), -k.cos_phi[i] * u.y(), k.sin_phi[i]);
    const Eigen::Vector3d om = thd * z + phd * e;
    const Eigen::Vector3d omd = thdd * z + phdd * e - (phd * thd) * u;
    const Eigen::Vector3d Iom = Ip_l * om + ((Ia_l - Ip_l) * w.dot(om)) * w;
    const Eigen::Vector3d Iomd = Ip_l * omd + ((Ia_l - Ip_l) * w.dot(omd)) * w;
    const Eigen::Vector3d tau = Iomd + om.cross(Iom);
    h.noalias() += tau.z() * a_th + e.dot(tau) * a_phi;
    // Gravity: slider at d_i, link centre at (d_i + C_iz)/2.
    g.noalias() += (m_sl * g0) * a_d + (0.5 * m_l * g0) * a_d;
    g.noalias() += (0.5 * m_l * g0) * point_force(k.H, k.s[i], z);
    U += g0 * (m_sl * k.q_a[3 + i] + 0.5 * m_l * (k.q_a[3 + i] + k.C[i].z()));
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
    U += mb * g0 * (x[2] + sp.z());
  }
  data.h = h;
  data.g = g;
  data.potential_energy = U;

  // Spindle spin: L_spin = I_zz xi_dot (cos(beta) alpha_dot + gamma_dot); Lagrange's equations
  // give Eqs. 24 (xi_dot terms) and 26 (xi_ddot terms), on the left-hand side of the EoM.
  const double Izz = machine.rotor_inertia_axial();
  const double sbeta = std::sin(x[4]), cbeta = std::cos(x[4]);
  data.tau_gyro.setZero();
  data.tau_gyro[3] = Izz * (spindle.xi_ddot * cbeta - spindle.xi_dot * xdot[4] * sbeta);
  data.tau_gyro[4] = Izz * spindle.xi_dot * xdot[3] * sbeta;
  data.tau_gyro[5] = Izz * spindle.xi_ddot;
}

JointSpaceDynamics joint_space_dynamics(const PkmData& data) {
  if (data.kin.status == SingularityStatus::singular) {
    throw NumericalError(
        "joint_space_dynamics: J^-1 is singular at this pose (parallel singularity); the "
        "active-joint-space model does not exist here");
  }
  const Matrix6d& J = data.kin.J;
  JointSpaceDynamics out;
  out.M.noalias() = J.transpose() * data.M * J;
  out.M = 0.5 * (out.M + out.M.transpose());
  // x_ddot = J q_ddot + J_dot q_dot and J_dot q_dot = -J (J^-1)_dot x_dot.
  const Vector6d Jqb = J * data.kin.qddot_bias;
  out.h.noalias() = J.transpose() * (data.h - data.M * Jqb);
  out.g.noalias() = J.transpose() * data.g;
  out.tau_gyro.noalias() = J.transpose() * data.tau_gyro;
  return out;
}

Vector6d forward_dynamics(const PkmData& data, const Vector6d& tau_qa, const Vector6d& tau_ext) {
  const Eigen::LLT<Matrix6d> llt(data.M);
  if (llt.info() != Eigen::Success) {
    throw NumericalError("forward_dynamics: M is not positive definite (Cholesky failed)");
  }
  const Vector6d rhs =
      data.kin.Jinv.transpose() * tau_qa + tau_ext - data.h - data.g - data.tau_gyro;
  return llt.solve(rhs);
}

Vector6d inverse_dynamics(const PkmData& data, const Vector6d& xddot, const Vector6d& tau_ext) {
  if (data.kin.status == SingularityStatus::singular) {
    throw NumericalError(
        "inverse_dynamics: J^-1 is singular at this pose (parallel singularity); the actuator "
        "forces are not determined");
  }
  return data.kin.J.transpose() * (data.M * xddot + data.h + data.g + data.tau_gyro - tau_ext);
}

}  // namespace ccs
