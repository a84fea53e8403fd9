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

// The fields of a Geometry that M needs, by reference: either a Geometry's own or those of a
// PkmKinematics (dynamics_at_pose), which are then not copied.
template <class T>
struct GeometryView {
  using V3 = Eigen::Matrix<T, 3, 1>;
  const Eigen::Matrix<T, 3, 3>& H;
  const V3& axis;
  T cos_beta;
  const std::array<Eigen::Matrix<T, 3, 6>, 3>& G;
  const std::array<V3, 3>& u;
  const std::array<V3, 3>& e;
  const V3& rho;
  const V3& cphi;
  const V3& sphi;
};

template <class T>
GeometryView<T> view_of(const Geometry<T>& g) {
  return {g.H, g.axis, g.cos_beta, g.G, g.u, g.e, g.rho, g.cphi, g.sphi};
}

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

// The platform disk at p + l_tool a and the rotor at p + (l_tool/2) a (Eq. 17), both symmetric
// about the tool axis a, enter M and the body forces only through these sums over the two.
struct AxisBodies {
  double m = 0.0, ml = 0.0, mll = 0.0, Ip = 0.0, dI = 0.0;  // sum m, m l, m l^2, Ip, Ia - Ip
};

AxisBodies axis_bodies(const Machine& m) {
  const double bodies[2][4] = {
      {m.m_platform, m.l_tool, m.platform_inertia_axial(), m.platform_inertia_perp()},
      {m.m_rotor, 0.5 * m.l_tool, m.rotor_inertia_axial(), m.rotor_inertia_perp()}};
  AxisBodies s;
  for (const auto& b : bodies) {
    s.m += b[0];
    s.ml += b[0] * b[1];
    s.mll += b[0] * b[1] * b[1];
    s.Ip += b[3];
    s.dI += b[2] - b[3];
  }
  return s;
}

// M(x) by energy equivalence (Eqs. 7-13 in task coordinates): every body velocity is written as
// a Jacobian times x_dot, M = sum J_v^T m J_v + J_w^T I J_w. Every velocity of chain i is a
// linear function of C_i_dot = G_i x_dot (theta_i, rho_i, phi_i and d_i depend on C_i alone), so
// the chain contributes G_i^T Q_i G_i with a 3x3 apparent inertia Q_i at C_i; with G_i = [I, B_i]
// that is [Q, Q B; B^T Q, B^T Q B] (3x3 blocks instead of 6x6 outer products).
template <class T>
Eigen::Matrix<T, 6, 6> accumulate_mass(const Machine& m, const GeometryView<T>& g) {
  using V3 = Eigen::Matrix<T, 3, 1>;
  using M3 = Eigen::Matrix<T, 3, 3>;
  const T l(m.l_link), rb(m.r_base);
  const T m_circ(m.m_carriage + m.m_rail + m.m_slider), m_sl(m.m_slider), m_l(m.m_link);
  const T Ia_l(m.link_inertia_axial()), Ip_l(m.link_inertia_perp());
  M3 Mpp = M3::Zero(), Mpe = M3::Zero(), Mee = M3::Zero();  // blocks p-p, p-eta, eta-eta
  for (int i = 0; i < 3; ++i) {
    const V3& u = g.u[i];
    const T cphi = g.cphi[i], sphi = g.sphi[i];
    // Differentiated Eq. 2 (as in inverse_kinematics()): theta_dot = c_th^T C_dot, phi_dot =
    // c_phi^T C_dot, d_dot = c_d^T C_dot.
    // Carriage + rail + slider move on the circle r_b (speed r_b theta_dot); slider also at d_dot:
    // m_circ r_b^2 c_th c_th^T + m_sl c_d c_d^T.
    // Link: centre (B_i + C_i)/2 with velocity Cv C_dot, Cv = 0.5 (I + r_b e c_th^T + z c_d^T);
    // angular velocity theta_dot z + phi_dot e = Cw C_dot, Cw = e c_phi^T + z c_th^T, whose
    // component along the link direction w is Cw^T w = sin(phi) c_th (e is horizontal and
    // orthogonal to u). With e.e = z.z = 1 and e.z = 0, m_l Cv^T Cv + Ip Cw^T Cw +
    // (Ia - Ip) (Cw^T w)(Cw^T w)^T expands to
    //   Q = k_th c_th c_th^T + k_d c_d c_d^T + Ip c_phi c_phi^T + S + S^T + m_l / 4 I,
    //   S = (m_l r_b / 4) c_th e^T + (m_l / 4) c_d z^T.
    // In the chain's frame (u, e, z), c_th = (0, 1/rho, 0), c_phi = (1 / (l sin phi), 0, 0) and
    // c_d = (-a, 0, 1) with a = cos phi / sin phi, so Q has four distinct entries there:
    // q_uu, q_ee, q_zz and q_uz. Q B and B^T Q B are formed from the rows of B in that frame
    // (B' = [u e z]^T B) instead of as 3 x 3 products.
    const T k_th = m_circ * rb * rb + T(0.25) * m_l * rb * rb + Ip_l + (Ia_l - Ip_l) * sphi * sphi;
    const T k_d = m_sl + T(0.25) * m_l;
    const T a = cphi / sphi, inv_rho = T(1.0) / g.rho[i], inv_ls = T(1.0) / (l * sphi);
    const T q_uu = k_d * a * a + Ip_l * inv_ls * inv_ls + T(0.25) * m_l;
    const T q_ee = k_th * inv_rho * inv_rho + T(0.5) * m_l * rb * inv_rho + T(0.25) * m_l;
    const T q_zz = k_d + T(0.75) * m_l;
    const T q_uz = -(k_d + T(0.25) * m_l) * a;
    const T cu = u.x(), su = u.y();  // u = (cos theta, sin theta, 0), e = (-sin, cos, 0)
    const auto B = g.G[i].template rightCols<3>();
    const Eigen::Matrix<T, 1, 3> b_u = cu * B.row(0) + su * B.row(1);
    const Eigen::Matrix<T, 1, 3> b_e = cu * B.row(1) - su * B.row(0);
    const Eigen::Matrix<T, 1, 3> b_z = B.row(2);
    // Q B = [u e z] (Qc B'), with the rows of Qc B':
    const Eigen::Matrix<T, 1, 3> w_u = q_uu * b_u + q_uz * b_z;
    const Eigen::Matrix<T, 1, 3> w_e = q_ee * b_e;
    const Eigen::Matrix<T, 1, 3> w_z = q_uz * b_u + q_zz * b_z;
    const T q_xx = q_uu * cu * cu + q_ee * su * su, q_yy = q_uu * su * su + q_ee * cu * cu;
    const T q_xy = (q_uu - q_ee) * cu * su;
    Mpp(0, 0) += q_xx;
    Mpp(1, 1) += q_yy;
    Mpp(2, 2) += q_zz;
    Mpp(0, 1) += q_xy;
    Mpp(1, 0) += q_xy;
    Mpp(0, 2) += q_uz * cu;
    Mpp(2, 0) += q_uz * cu;
    Mpp(1, 2) += q_uz * su;
    Mpp(2, 1) += q_uz * su;
    Mpe.row(0) += cu * w_u - su * w_e;
    Mpe.row(1) += su * w_u + cu * w_e;
    Mpe.row(2) += w_z;
    Mee.noalias() += b_u.transpose() * w_u;
    Mee.noalias() += b_e.transpose() * w_e;
    Mee.noalias() += b_z.transpose() * w_z;
  }
  // Platform and rotor (AxisBodies); omega = H eta_dot. A point s = l_b a moves at
  // p_dot + B_b eta_dot with B_b = l_b B_a, (B_a)_j = H_j x a.
  const AxisBodies ab = axis_bodies(m);
  const T m_b(ab.m), ml_b(ab.ml), mll_b(ab.mll), Ip_b(ab.Ip), dI_b(ab.dI);
  M3 Ba;
  for (int j = 0; j < 3; ++j) Ba.col(j) = g.H.col(j).cross(g.axis);
  Eigen::Matrix<T, 1, 3> aH;  // a^T H = [cos beta, 0, 1]
  aH << g.cos_beta, T(0.0), T(1.0);
  Mpp.diagonal().array() += m_b;
  Mpe += ml_b * Ba;
  Mee.noalias() += mll_b * (Ba.transpose() * Ba);
  Mee.noalias() += Ip_b * (g.H.transpose() * g.H);
  Mee.noalias() += dI_b * (aH.transpose() * aH);
  Eigen::Matrix<T, 6, 6> M;
  M.template topLeftCorner<3, 3>() = Mpp;
  M.template topRightCorner<3, 3>() = Mpe;
  M.template bottomLeftCorner<3, 3>() = Mpe.transpose();
  // Exactly symmetric: B^T (Q B) is symmetric only to rounding.
  for (int r = 0; r < 3; ++r) {
    for (int c = 0; c < 3; ++c) M(3 + r, 3 + c) = r <= c ? Mee(r, c) : Mee(c, r);
  }
  return M;
}

template <class T>
Eigen::Matrix<T, 6, 6> mass_matrix_t(const Machine& m, const Eigen::Matrix<T, 6, 1>& x) {
  const Geometry<T> g = geometry_t<T>(m, x);
  return accumulate_mass<T>(m, view_of(g));
}

using Ad6 = Eigen::AutoDiffScalar<Eigen::Matrix<double, 6, 1>>;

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
  evaluate_dynamics(machine, x, xdot, spindle, data);
  jacobian_and_conditioning(machine, data.kin);
}

static void dynamics_at_pose_checked(const Machine& machine, const Vector6d& xdot,
                                     const SpindleState& spindle, PkmData& data);

// The checks of evaluate_dynamics() and dynamics_at_pose() on the rates, before any work.
static void check_rates(const Vector6d& xdot, const SpindleState& spindle) {
  if (!xdot.allFinite()) throw InputError("evaluate: x_dot holds NaN or inf");
  if (!std::isfinite(spindle.xi_dot) || !std::isfinite(spindle.xi_ddot)) {
    throw InputError("evaluate: spindle xi_dot / xi_ddot is not finite");
  }
}

void evaluate_dynamics(const Machine& machine, const Vector6d& x, const Vector6d& xdot,
                       const SpindleState& spindle, PkmData& data) {
  check_rates(xdot, spindle);
  inverse_kinematics(machine, x, data.kin);
  dynamics_at_pose_checked(machine, xdot, spindle, data);
}

void evaluate_dynamics(const Machine& machine, const Vector6d& x, const Vector6d& xdot,
                       const SpindleState& spindle, PkmData& data, KinematicsAnchor& anchor) {
  check_rates(xdot, spindle);
  inverse_kinematics(machine, x, data.kin, anchor);
  dynamics_at_pose_checked(machine, xdot, spindle, data);
}

void dynamics_at_pose(const Machine& machine, const Vector6d& xdot, const SpindleState& spindle,
                      PkmData& data) {
  check_rates(xdot, spindle);
  dynamics_at_pose_checked(machine, xdot, spindle, data);
}

namespace {

// The bodies' accelerations at data.kin's pose and velocity level, in joint and chain terms:
// the bias accelerations (x_ddot = 0: h) or the whole ones (x_ddot's share added: M x_ddot + h).
// References, so that h reads data.kin's bias accelerations where they are.
struct BodyAccelerations {
  const double* thdd;                         // theta_i_ddot, 3 entries
  const double* ddd;                          // d_i_ddot, 3 entries
  const double* phdd;                         // phi_i_ddot, 3 entries
  const std::array<Eigen::Vector3d, 3>& Cdd;  // C_i_ddot
  const Eigen::Vector3d& omd;                 // omega_dot
  const Eigen::Vector3d& pdd;                 // p_ddot
};

struct GeneralizedForces {
  Vector6d inertial, gravity;
  double potential_energy = 0.0;
};

// sum J_v^T m a + J_w^T (I w_dot + w x I w) over the bodies for the accelerations `acc`, and the
// gravity force dU/dx and U. With the bias accelerations this is h = C x_dot; with the whole
// ones it is M x_ddot + h (every body's velocity is its Jacobian times x_dot, so its acceleration
// is that Jacobian times x_ddot plus its bias, and M = sum J^T m J). As for M, every Jacobian row
// of chain i is c^T G_i, so the chain's share is G_i^T F_i with a force F_i at C_i;
// G_i^T F = [F; H^T (s_i x F)] (a force at the point s_i of the platform), summed over the chains
// and bodies before the one product with H^T.
// Not inlined: inlined into both callers, a 0.5 s campaign draw took more instructions
// (callgrind).
[[gnu::noinline]] GeneralizedForces generalized_forces(const Machine& machine,
                                                       const PkmKinematics& k,
                                                       const BodyAccelerations& acc) {
  const double g0 = machine.gravity;
  const double rb = machine.r_base, l = machine.l_link;
  const double m_circ = machine.m_carriage + machine.m_rail + machine.m_slider;
  const double m_sl = machine.m_slider, m_l = machine.m_link;
  const double Ia_l = machine.link_inertia_axial(), Ip_l = machine.link_inertia_perp();
  const double dI_l = Ia_l - Ip_l;
  Eigen::Vector3d h_force = Eigen::Vector3d::Zero(), h_moment = Eigen::Vector3d::Zero();
  Eigen::Vector3d g_force = Eigen::Vector3d::Zero(), g_moment = Eigen::Vector3d::Zero();
  double U = 0.0;
  for (int i = 0; i < 3; ++i) {
    // Every vector of the chain in its own frame (u, e, z), u = (cos theta, sin theta, 0),
    // e = (-sin theta, cos theta, 0) (u x e = z): there the rates are c_th = (0, 1/rho, 0),
    // c_phi = (1/(l sin phi), 0, 0) and c_d = (-a, 0, 1) with a = cos phi / sin phi (M's), and
    // the link's axis w = (-cos phi, 0, sin phi), so most products have zeros to skip.
    const double cu = k.u[i].x(), su = k.u[i].y();
    const double cphi = k.cos_phi[i], sphi = k.sin_phi[i];
    const double a = cphi / sphi, inv_rho = 1.0 / k.rho[i], inv_ls = 1.0 / (l * sphi);
    const double thd = k.qdot_a[i], phd = k.phidot[i];
    const double thdd = acc.thdd[i], ddd = acc.ddd[i], phdd = acc.phdd[i];
    const Eigen::Vector3d& Cdd = acc.Cdd[static_cast<std::size_t>(i)];
    // Link translation: centre (B_i + C_i)/2, B_i's acceleration
    // r_b theta_dd e - r_b theta_d^2 u + d_dd z.
    const double f_u = 0.5 * m_l * (-rb * thd * thd + (cu * Cdd.x() + su * Cdd.y()));
    const double f_e = 0.5 * m_l * (rb * thdd + (cu * Cdd.y() - su * Cdd.x()));
    const double f_z = 0.5 * m_l * (ddd + Cdd.z());
    // Carriage + rail + slider (r_b theta) and slider (d), and the link's share.
    double f_th = m_circ * rb * rb * thdd + 0.5 * rb * f_e;
    const double f_d = m_sl * ddd + 0.5 * f_z;
    // Link rotation: omega = (0, phi_d, theta_d), omega_dot = (-phi_d theta_d, phi_dd, theta_dd);
    // I v = Ip v + (Ia - Ip) (w.v) w; tau = I omega_dot + omega x I omega.
    const double w_om = sphi * thd, w_omd = cphi * phd * thd + sphi * thdd;
    // Only tau's e and z components are needed (F takes e.tau, f_th tau_z), and of I omega
    // only its u component enters them: (omega x I omega)_e = theta_d (I omega)_u and
    // (omega x I omega)_z = -phi_d (I omega)_u.
    const double Iom_u = -dI_l * w_om * cphi;
    const double tau_e = Ip_l * phdd + thd * Iom_u;
    const double tau_z = Ip_l * thdd + dI_l * w_omd * sphi - phd * Iom_u;
    f_th += tau_z;
    // F = f_th c_th + f_d c_d + f / 2 + tau_e c_phi, in the chain's frame, then in the world's.
    const double F_u = -a * f_d + 0.5 * f_u + tau_e * inv_ls;
    const double F_e = f_th * inv_rho + 0.5 * f_e;
    const double F_z = f_d + 0.5 * f_z;
    const Eigen::Vector3d F(cu * F_u - su * F_e, su * F_u + cu * F_e, F_z);
    h_force += F;
    h_moment += k.s[i].cross(F);
    // Gravity: slider at d_i, link centre at (d_i + C_iz)/2: (m_sl + m_l / 2) g0 c_d + m_l / 2 g0
    // z.
    const double Fg_u = -(m_sl + 0.5 * m_l) * g0 * a;
    const Eigen::Vector3d Fg(cu * Fg_u, su * Fg_u, (m_sl + m_l) * g0);
    g_force += Fg;
    g_moment += k.s[i].cross(Fg);
    U += g0 * (m_sl * k.q_a[3 + i] + 0.5 * m_l * (k.q_a[3 + i] + k.C[i].z()));
  }
  // Platform and rotor (AxisBodies): a point l_b a accelerates at p_dd + l_b v with
  // v = omega_dot x a + omega x (omega x a); I omega = Ip omega + (Ia - Ip) (a.omega) a, and
  // omega x I omega = (Ia - Ip) (a.omega) omega x a.
  const AxisBodies ab = axis_bodies(machine);
  const double m_b = ab.m, ml_b = ab.ml, mll_b = ab.mll, Ip_b = ab.Ip, dI_b = ab.dI;
  const Eigen::Vector3d& om = k.omega;
  const Eigen::Vector3d& ax = k.axis;
  const Eigen::Vector3d om_x_a = om.cross(ax);
  const Eigen::Vector3d v = acc.omd.cross(ax) + om.cross(om_x_a);
  h_force += m_b * acc.pdd + ml_b * v;
  h_moment += ax.cross(ml_b * acc.pdd + mll_b * v) + Ip_b * acc.omd +
              (dI_b * ax.dot(acc.omd)) * ax + (dI_b * ax.dot(om)) * om_x_a;
  g_force.z() += m_b * g0;
  g_moment += (ml_b * g0) * Eigen::Vector3d(ax.y(), -ax.x(), 0.0);  // a x z
  U += g0 * (m_b * k.x[2] + ml_b * ax.z());
  GeneralizedForces out;
  out.inertial << h_force, k.H.transpose() * h_moment;
  out.gravity << g_force, k.H.transpose() * g_moment;
  out.potential_energy = U;
  return out;
}

// Spindle spin: L_spin = I_zz xi_dot (cos(beta) alpha_dot + gamma_dot); Lagrange's equations
// give Eqs. 24 (xi_dot terms) and 26 (xi_ddot terms), on the left-hand side of the EoM.
Vector6d gyroscopic_force(const Machine& machine, const PkmKinematics& k, const Vector6d& xdot,
                          const SpindleState& spindle) {
  const double Izz = machine.rotor_inertia_axial();
  const double sbeta = k.sin_beta, cbeta = k.R(2, 2);
  Vector6d tau = Vector6d::Zero();
  tau[3] = Izz * (spindle.xi_ddot * cbeta - spindle.xi_dot * xdot[4] * sbeta);
  tau[4] = Izz * spindle.xi_dot * xdot[3] * sbeta;
  tau[5] = Izz * spindle.xi_ddot;
  return tau;
}

}  // namespace

// After the checks of x_dot and the spindle state: the velocity level, M, h, g, tau_gyro and the
// energies at data.kin's pose.
static void dynamics_at_pose_checked(const Machine& machine, const Vector6d& xdot,
                                     const SpindleState& spindle, PkmData& data) {
  PkmKinematics& k = data.kin;
  kinematic_rates(machine, xdot, k);

  {
    const GeometryView<double> geo{
        k.H, k.axis, k.R(2, 2) /* cos(beta) */, k.G, k.u, k.e, k.rho, k.cos_phi, k.sin_phi};
    data.M = accumulate_mass<double>(machine, geo);
  }
  data.kinetic_energy = 0.5 * xdot.dot(data.M * xdot);

  const Eigen::Vector3d zero = Eigen::Vector3d::Zero();
  const BodyAccelerations bias{k.qddot_bias.data(), k.qddot_bias.data() + 3, k.phiddot_bias.data(),
                               k.Cddot_bias,        k.omegadot_bias,         zero};
  const GeneralizedForces f = generalized_forces(machine, k, bias);
  data.h = f.inertial;
  data.g = f.gravity;
  data.potential_energy = f.potential_energy;
  data.tau_gyro = gyroscopic_force(machine, k, xdot, spindle);
}

Vector6d inverse_dynamics_at_pose(const Machine& machine, const Vector6d& xdot,
                                  const Vector6d& xddot, const SpindleState& spindle,
                                  PkmData& data) {
  check_rates(xdot, spindle);
  PkmKinematics& k = data.kin;
  kinematic_rates(machine, xdot, k);
  // Each body's acceleration = its bias + its Jacobian times x_ddot: the joints' rows of J^-1
  // and J_phi, C_i_ddot = p_ddot + omega_dot x s_i, omega_dot = H eta_ddot + bias.
  const Eigen::Vector3d pdd = xddot.head<3>();
  const Eigen::Vector3d omd_x = k.H * xddot.tail<3>();
  const Vector6d qdd = k.qddot_bias + k.Jinv * xddot;
  const Eigen::Vector3d phdd = k.phiddot_bias + k.Jphi * xddot;
  std::array<Eigen::Vector3d, 3> Cdd;
  for (std::size_t i = 0; i < 3; ++i) Cdd[i] = k.Cddot_bias[i] + pdd + omd_x.cross(k.s[i]);
  const Eigen::Vector3d omd = k.omegadot_bias + omd_x;
  const BodyAccelerations whole{qdd.data(), qdd.data() + 3, phdd.data(), Cdd, omd, pdd};
  const GeneralizedForces f = generalized_forces(machine, k, whole);
  data.g = f.gravity;
  data.tau_gyro = gyroscopic_force(machine, k, xdot, spindle);
  return f.inertial + f.gravity;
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

bool spd_inverse(const Matrix6d& M, Matrix6d& inverse) noexcept {
  // Local arrays and fully unrolled loops: 614 instructions a call (callgrind), against about
  // 2,000 for Eigen's LLT of a fixed 6 x 6 (its dynamic-size unblocked loop with a gemv per
  // column) and the inverse from it. The simulation forms M^-1 once per plant step.
  double L[6][6] = {};
  double d_inv[6];
#pragma GCC unroll 6
  for (int j = 0; j < 6; ++j) {
    double s = M(j, j);
#pragma GCC unroll 6
    for (int k = 0; k < j; ++k) s -= L[j][k] * L[j][k];
    if (s <= 0.0) return false;
    L[j][j] = std::sqrt(s);
    d_inv[j] = 1.0 / L[j][j];
#pragma GCC unroll 6
    for (int i = j + 1; i < 6; ++i) {
      double t = M(i, j);
#pragma GCC unroll 6
      for (int k = 0; k < j; ++k) t -= L[i][k] * L[j][k];
      L[i][j] = t * d_inv[j];
    }
  }
  // W = L^-1, lower triangular: L W = I column by column.
  double W[6][6] = {};
#pragma GCC unroll 6
  for (int j = 0; j < 6; ++j) {
    W[j][j] = d_inv[j];
#pragma GCC unroll 6
    for (int i = j + 1; i < 6; ++i) {
      double v = 0.0;
#pragma GCC unroll 6
      for (int k = j; k < i; ++k) v -= L[i][k] * W[k][j];
      W[i][j] = v * d_inv[i];
    }
  }
// M^-1 = W^T W: entry (i, j), i <= j, sums over the rows k >= j where both columns are nonzero.
#pragma GCC unroll 6
  for (int j = 0; j < 6; ++j) {
#pragma GCC unroll 6
    for (int i = 0; i <= j; ++i) {
      double s = 0.0;
#pragma GCC unroll 6
      for (int k = j; k < 6; ++k) s += W[k][i] * W[k][j];
      inverse(i, j) = s;
      inverse(j, i) = s;
    }
  }
  return true;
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
