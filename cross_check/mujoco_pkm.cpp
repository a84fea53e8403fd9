#include "cross_check/mujoco_pkm.h"

#include <fmt/format.h>
#include <mujoco/mujoco.h>

#include <Eigen/Dense>
#include <array>
#include <cmath>
#include <cstring>
#include <numbers>
#include <vector>

#include "plant_models/errors.h"
#include "plant_models/pkm_kinematics.h"

namespace ccs {

namespace {

using MatX = Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;
using VecX = Eigen::VectorXd;

// ZYZ Euler angles, written here from the definition R = Rz(alpha) Ry(beta) Rz(gamma).
Eigen::Matrix3d rz(double a) {
  return Eigen::AngleAxisd(a, Eigen::Vector3d::UnitZ()).toRotationMatrix();
}
Eigen::Matrix3d ry(double a) {
  return Eigen::AngleAxisd(a, Eigen::Vector3d::UnitY()).toRotationMatrix();
}
Eigen::Matrix3d rotation(const Vector6d& x) { return rz(x(3)) * ry(x(4)) * rz(x(5)); }

// omega (world) = H [alpha_dot, beta_dot, gamma_dot]: columns e_z, Rz(alpha) e_y,
// Rz(alpha) Ry(beta) e_z.
Eigen::Matrix3d euler_h(const Vector6d& x) {
  Eigen::Matrix3d H;
  H.col(0) = Eigen::Vector3d::UnitZ();
  H.col(1) = rz(x(3)) * Eigen::Vector3d::UnitY();
  H.col(2) = rz(x(3)) * ry(x(4)) * Eigen::Vector3d::UnitZ();
  return H;
}

// H_dot e_dot: the angular acceleration at zero Euler accelerations.
Eigen::Vector3d euler_h_dot_times(const Vector6d& x, const Vector6d& xd) {
  const Eigen::Matrix3d H = euler_h(x);
  const Eigen::Vector3d c2_dot = xd(3) * Eigen::Vector3d::UnitZ().cross(H.col(1));
  const Eigen::Vector3d w12 = xd(3) * H.col(0) + xd(4) * H.col(1);
  const Eigen::Vector3d c3_dot = w12.cross(H.col(2));
  return xd(4) * c2_dot + xd(5) * c3_dot;
}

std::string num(double v) { return fmt::format("{:.17g}", v); }

std::string quat_text(const Eigen::Matrix3d& R) {
  const Eigen::Quaterniond q(R);
  return fmt::format("{} {} {} {}", num(q.w()), num(q.x()), num(q.y()), num(q.z()));
}

// Point masses: spheres of this radius (their own inertia 0.4 m r^2 is negligible).
constexpr double kPointRadius = 1e-5;  // MuJoCo refuses 1e-6 (inertia below its bound)

std::string build_xml(const Machine& m, const PkmKinematics& k) {
  std::string s = fmt::format(
      "<mujoco model=\"3pprs\">\n"
      "  <compiler angle=\"radian\" inertiafromgeom=\"true\"/>\n"
      "  <option gravity=\"0 0 {}\" timestep=\"1e-4\">\n"
      "    <flag contact=\"disable\"/>\n"
      "  </option>\n"
      "  <worldbody>\n",
      num(-m.gravity));
  const Eigen::Vector3d phis = k.phi();
  for (int i = 0; i < 3; ++i) {
    const double theta = k.q_a(i), d = k.q_a(3 + i), phi = phis(i);
    s += fmt::format(
        "    <body name=\"carriage{0}\" pos=\"0 0 0\" quat=\"{1}\">\n"
        "      <joint name=\"theta{0}\" type=\"hinge\" axis=\"0 0 1\"/>\n"
        "      <geom type=\"sphere\" size=\"{2}\" pos=\"{3} 0 0\" mass=\"{4}\"/>\n"
        "      <body name=\"slider{0}\" pos=\"{3} 0 {5}\">\n"
        "        <joint name=\"d{0}\" type=\"slide\" axis=\"0 0 1\"/>\n"
        "        <geom type=\"sphere\" size=\"{2}\" mass=\"{6}\"/>\n"
        "        <body name=\"link{0}\" pos=\"0 0 0\" quat=\"{7}\">\n"
        "          <joint name=\"phi{0}\" type=\"hinge\" axis=\"0 1 0\"/>\n"
        "          <geom type=\"cylinder\" fromto=\"0 0 0 {8} 0 0\" size=\"{9}\" mass=\"{10}\"/>\n"
        "        </body>\n"
        "      </body>\n"
        "    </body>\n",
        i, quat_text(rz(theta)), num(kPointRadius), num(m.r_base), num(m.m_carriage + m.m_rail),
        num(d), num(m.m_slider), quat_text(ry(phi)), num(-m.l_link), num(m.r_link), num(m.m_link));
  }
  const Eigen::Vector3d p = k.x.head<3>();
  s += fmt::format(
      "    <body name=\"platform\" pos=\"{} {} {}\" quat=\"{}\">\n"
      "      <freejoint name=\"platform\"/>\n"
      "      <geom type=\"cylinder\" pos=\"0 0 {}\" size=\"{} {}\" mass=\"{}\"/>\n"
      "      <body name=\"rotor\" pos=\"0 0 {}\">\n"
      "        <joint name=\"xi\" type=\"hinge\" axis=\"0 0 1\"/>\n"
      "        <geom type=\"cylinder\" size=\"{} {}\" mass=\"{}\"/>\n"
      "      </body>\n"
      "    </body>\n"
      "  </worldbody>\n"
      "  <equality>\n",
      num(p(0)), num(p(1)), num(p(2)), quat_text(k.R), num(m.l_tool), num(m.r_pf),
      num(0.5 * m.t_platform), num(m.m_platform), num(0.5 * m.l_tool), num(m.r_rotor),
      num(0.5 * m.l_tool), num(m.m_rotor));
  for (int i = 0; i < 3; ++i)
    s += fmt::format(
        "    <connect body1=\"link{0}\" body2=\"platform\" anchor=\"{1} 0 0\" "
        "solref=\"0.0002 1\"/>\n",
        i, num(-m.l_link));
  s += "  </equality>\n</mujoco>\n";
  return s;
}

}  // namespace

struct MujocoPkm::Impl {
  Machine machine;
  mjModel* m = nullptr;
  mjData* d = nullptr;
  int nv = 0;
  std::array<int, 3> theta{}, dd{}, phi{};  // dof addresses
  std::array<int, 3> link_body{};
  int platform_body = 0, platform_dof = 0, platform_qpos = 0, rotor_dof = 0, rotor_qpos = 0;
  std::array<Eigen::Vector3d, 3> c_local;  // spherical-joint points in the platform frame
  Vector6d x = Vector6d::Zero(), xd = Vector6d::Zero();

  ~Impl() {
    if (d) mj_deleteData(d);
    if (m) mj_deleteModel(m);
  }

  std::array<int, 9> chain_dofs() const {
    return {theta[0], dd[0], phi[0], theta[1], dd[1], phi[1], theta[2], dd[2], phi[2]};
  }

  // G's columns of the chains' dofs (9 x 9): the closure solved for the chains' joints.
  Eigen::Matrix<double, 9, 9> chain_columns(const MatX& G) const {
    const std::array<int, 9> cd = chain_dofs();
    Eigen::Matrix<double, 9, 9> Gc;
    for (int j = 0; j < 9; ++j) Gc.col(j) = G.col(cd[j]);
    return Gc;
  }

  Eigen::Vector3d link_end(int i) const {
    const double* xp = d->xpos + 3 * link_body[i];
    const double* xm = d->xmat + 9 * link_body[i];
    const Eigen::Map<const Eigen::Matrix<double, 3, 3, Eigen::RowMajor>> R(xm);
    return Eigen::Vector3d(xp[0], xp[1], xp[2]) + R * Eigen::Vector3d(-machine.l_link, 0, 0);
  }
  Eigen::Vector3d platform_point(int i) const {
    const double* xp = d->xpos + 3 * platform_body;
    const double* xm = d->xmat + 9 * platform_body;
    const Eigen::Map<const Eigen::Matrix<double, 3, 3, Eigen::RowMajor>> R(xm);
    return Eigen::Vector3d(xp[0], xp[1], xp[2]) + R * c_local[i];
  }

  // G (9 x nv): rows 3i..3i+2 = d(link end_i - platform point_i)/dq, at the current kinematics.
  MatX closure_jacobian() const {
    MatX G(9, nv);
    MatX jl(3, nv), jp(3, nv);
    for (int i = 0; i < 3; ++i) {
      const Eigen::Vector3d a = link_end(i), b = platform_point(i);
      mj_jac(m, d, jl.data(), nullptr, a.data(), link_body[i]);
      mj_jac(m, d, jp.data(), nullptr, b.data(), platform_body);
      G.middleRows(3 * i, 3) = jl - jp;
    }
    return G;
  }

  VecX qvel() const { return Eigen::Map<const VecX>(d->qvel, nv); }

  // G(q) v at the current qpos (kinematics recomputed).
  VecX closure_velocity(const VecX& v) {
    mj_kinematics(m, d);
    mj_comPos(m, d);
    return closure_jacobian() * v;
  }

  // G_dot qd: d/dt of G(q(t)) qd along q(t) = q + qd t, by a central difference of step h.
  VecX closure_bias() {
    const VecX v = qvel();
    std::vector<double> q0(d->qpos, d->qpos + m->nq);
    const double h = 1e-6;
    std::vector<double> q = q0;
    mj_integratePos(m, q.data(), v.data(), h);
    std::memcpy(d->qpos, q.data(), sizeof(double) * q.size());
    const VecX plus = closure_velocity(v);
    q = q0;
    mj_integratePos(m, q.data(), v.data(), -h);
    std::memcpy(d->qpos, q.data(), sizeof(double) * q.size());
    const VecX minus = closure_velocity(v);
    std::memcpy(d->qpos, q0.data(), sizeof(double) * q0.size());
    mj_forward(m, d);
    return (plus - minus) / (2.0 * h);
  }

  // The platform's free-joint acceleration (p_ddot world; omega_dot in the body frame) from x_ddot.
  Vector6d platform_acc(const Vector6d& xdd) const {
    const Eigen::Matrix3d R = rotation(x);
    const Eigen::Vector3d wdot = euler_h(x) * xdd.tail<3>() + euler_h_dot_times(x, xd);
    Vector6d a;
    a << xdd.head<3>(), R.transpose() * wdot;
    return a;
  }
  Vector6d task_acc(const VecX& qacc) const {
    const Eigen::Matrix3d R = rotation(x);
    const Eigen::Vector3d wdot = R * qacc.segment<3>(platform_dof + 3);
    Vector6d xdd;
    xdd.head<3>() = qacc.segment<3>(platform_dof);
    xdd.tail<3>() = euler_h(x).lu().solve(wdot - euler_h_dot_times(x, xd));
    return xdd;
  }
};

MujocoPkm::MujocoPkm(const Machine& machine, const Vector6d& x0) : impl_(std::make_unique<Impl>()) {
  machine.validate();
  PkmKinematics k;
  inverse_kinematics(machine, x0, k);
  xml_ = build_xml(machine, k);
  Impl& s = *impl_;
  s.machine = machine;
  auto vfs = std::make_unique<mjVFS>();
  mj_defaultVFS(vfs.get());
  const int size = static_cast<int>(xml_.size());
  if (mj_makeEmptyFileVFS(vfs.get(), "pkm.xml", size) != 0)
    throw NumericalError("MuJoCo: cannot make the in-memory model file");
  const int f = mj_findFileVFS(vfs.get(), "pkm.xml");
  std::memcpy(vfs->filedata[f], xml_.data(), xml_.size());
  char err[1000] = "";
  s.m = mj_loadXML("pkm.xml", vfs.get(), err, sizeof err);
  mj_deleteVFS(vfs.get());
  if (!s.m) throw NumericalError(fmt::format("MuJoCo refused the machine model: {}", err));
  s.d = mj_makeData(s.m);
  s.nv = s.m->nv;
  const auto dof = [&](const std::string& name) {
    const int j = mj_name2id(s.m, mjOBJ_JOINT, name.c_str());
    if (j < 0) throw NumericalError("MuJoCo model: no joint " + name);
    return s.m->jnt_dofadr[j];
  };
  for (int i = 0; i < 3; ++i) {
    s.theta[i] = dof(fmt::format("theta{}", i));
    s.dd[i] = dof(fmt::format("d{}", i));
    s.phi[i] = dof(fmt::format("phi{}", i));
    s.link_body[i] = mj_name2id(s.m, mjOBJ_BODY, fmt::format("link{}", i).c_str());
    const double psi = 2.0 * std::numbers::pi * i / 3.0;
    s.c_local[i] =
        Eigen::Vector3d(machine.r_pf * std::cos(psi), machine.r_pf * std::sin(psi), machine.l_tool);
  }
  s.platform_body = mj_name2id(s.m, mjOBJ_BODY, "platform");
  s.platform_dof = dof("platform");
  s.platform_qpos = s.m->jnt_qposadr[mj_name2id(s.m, mjOBJ_JOINT, "platform")];
  s.rotor_dof = dof("xi");
  s.rotor_qpos = s.m->jnt_qposadr[mj_name2id(s.m, mjOBJ_JOINT, "xi")];
  set_state(x0, Vector6d::Zero(), 0.0);
}

MujocoPkm::~MujocoPkm() = default;

void MujocoPkm::set_state(const Vector6d& x, const Vector6d& xdot, double xi_dot) {
  Impl& s = *impl_;
  mjData* d = s.d;
  s.x = x;
  s.xd = xdot;
  const Eigen::Matrix3d R = rotation(x);
  const Eigen::Quaterniond q(R);
  double* pq = d->qpos + s.platform_qpos;
  pq[0] = x(0), pq[1] = x(1), pq[2] = x(2);
  pq[3] = q.w(), pq[4] = q.x(), pq[5] = q.y(), pq[6] = q.z();
  const std::array<int, 9> cd = s.chain_dofs();
  // The chains' joints (one qpos per dof for hinges and slides): Newton on the closure.
  std::array<int, 9> cq{};
  for (int j = 0; j < 9; ++j) {
    const int jnt = s.m->dof_jntid[cd[j]];
    cq[j] = s.m->jnt_qposadr[jnt];
  }
  double res = 0.0;
  for (int it = 0; it < 50; ++it) {
    mj_kinematics(s.m, d);
    mj_comPos(s.m, d);
    Eigen::Matrix<double, 9, 1> r;
    for (int i = 0; i < 3; ++i) r.segment<3>(3 * i) = s.link_end(i) - s.platform_point(i);
    res = r.lpNorm<Eigen::Infinity>();
    if (res < 1e-13) break;
    const MatX G = s.closure_jacobian();
    const Eigen::Matrix<double, 9, 1> step = s.chain_columns(G).partialPivLu().solve(r);
    for (int j = 0; j < 9; ++j) d->qpos[cq[j]] -= step(j);
  }
  if (!(res < 1e-12))
    throw NumericalError(fmt::format("MuJoCo model: the closure did not converge ({:.3g} m)", res));
  // Velocities: the platform's from x_dot, the rotor's xi_dot, the chains' from G qd = 0.
  VecX v = VecX::Zero(s.nv);
  v.segment<3>(s.platform_dof) = xdot.head<3>();
  v.segment<3>(s.platform_dof + 3) = R.transpose() * (euler_h(x) * xdot.tail<3>());
  v(s.rotor_dof) = xi_dot;
  const MatX G = s.closure_jacobian();
  const Eigen::Matrix<double, 9, 1> vc = s.chain_columns(G).partialPivLu().solve(-(G * v));
  for (int j = 0; j < 9; ++j) v(cd[j]) = vc(j);
  std::memcpy(d->qvel, v.data(), sizeof(double) * static_cast<std::size_t>(s.nv));
  mj_forward(s.m, d);
  connect_residual_ = 0.0;
  for (int r = 0; r < d->nefc; ++r)
    if (d->efc_type[r] == mjCNSTR_EQUALITY)
      connect_residual_ = std::max(connect_residual_, std::abs(d->efc_pos[r]));
  if (!(connect_residual_ < 1e-10))
    throw NumericalError(fmt::format(
        "MuJoCo model: its connect constraints are violated by {:.3g} m at a closed pose (the "
        "placement of the tree disagrees with the closure)",
        connect_residual_));
}

Vector6d MujocoPkm::inverse_dynamics(const Vector6d& xddot, double xi_ddot) {
  Impl& s = *impl_;
  const int nv = s.nv;
  const std::array<int, 9> cd = s.chain_dofs();
  const VecX bias = s.closure_bias();
  const MatX G = s.closure_jacobian();
  // qdd: the platform's and rotor's from the task, the chains' from the closure.
  VecX a = VecX::Zero(nv);
  a.segment<6>(s.platform_dof) = s.platform_acc(xddot);
  a(s.rotor_dof) = xi_ddot;
  const Eigen::Matrix<double, 9, 1> ac = s.chain_columns(G).partialPivLu().solve(-(G * a) - bias);
  for (int j = 0; j < 9; ++j) a(cd[j]) = ac(j);
  VecX f(nv);
  std::memcpy(s.d->qacc, a.data(), sizeof(double) * static_cast<std::size_t>(nv));
  mj_rne(s.m, s.d, 1, f.data());  // M qdd + c
  // f = S tau_qa + G^T lambda + e_rotor tau_rotor: nv equations, 6 + 9 + 1 unknowns.
  MatX A = MatX::Zero(nv, 16);
  for (int i = 0; i < 3; ++i) {
    A(s.theta[i], i) = 1.0;
    A(s.dd[i], 3 + i) = 1.0;
  }
  A.block(0, 6, nv, 9) = G.transpose();
  A(s.rotor_dof, 15) = 1.0;
  const VecX u = A.fullPivLu().solve(f);
  return u.head<6>();
}

Vector6d MujocoPkm::forward_dynamics(const Vector6d& tau_qa, double xi_ddot) {
  Impl& s = *impl_;
  const int nv = s.nv;
  const VecX bias = s.closure_bias();
  const MatX G = s.closure_jacobian();
  MatX M(nv, nv);
  mj_fullM(s.m, M.data(), s.d->qM);
  const Eigen::Map<const VecX> c(s.d->qfrc_bias, nv);
  VecX f = -c;
  for (int i = 0; i < 3; ++i) {
    f(s.theta[i]) += tau_qa(i);
    f(s.dd[i]) += tau_qa(3 + i);
  }
  // [M A^T; A 0] [qdd; -mu] = [f; b], A = [G; e_rotor^T], b = [-G_dot qd; xi_ddot].
  const int nc = 10;
  MatX K = MatX::Zero(nv + nc, nv + nc);
  K.topLeftCorner(nv, nv) = M;
  MatX Ac = MatX::Zero(nc, nv);
  Ac.topRows(9) = G;
  Ac(9, s.rotor_dof) = 1.0;
  K.topRightCorner(nv, nc) = Ac.transpose();
  K.bottomLeftCorner(nc, nv) = Ac;
  VecX rhs(nv + nc);
  rhs << f, -bias, xi_ddot;
  const VecX sol = K.fullPivLu().solve(rhs);
  return s.task_acc(sol.head(nv));
}

std::string mujoco_version() { return mj_versionString(); }

CrossCheckResult cross_check_path(const Machine& machine, const ReferencePath& path,
                                  double spindle_rpm, int points, double run_s, double step_s) {
  CrossCheckResult r;
  r.spindle_rpm = spindle_rpm;
  r.points = points;
  r.run_s = run_s;
  r.step_s = step_s;
  const double xi_dot = spindle_rpm * 2.0 * std::numbers::pi / 60.0;
  const SpindleState spin{xi_dot, 0.0};
  MujocoPkm mj(machine, path.sample(0.0).pose());
  PkmData data;
  for (int k = 0; k < points; ++k) {
    const double t = path.duration() * k / std::max(1, points - 1);
    const PathSample ps = path.sample(t);
    const Vector6d x = ps.pose(), xd = ps.pose_dot(), xdd = ps.pose_ddot();
    evaluate(machine, x, xd, spin, data);
    mj.set_state(x, xd, xi_dot);
    r.max_connect_residual = std::max(r.max_connect_residual, mj.connect_residual());
    const Vector6d tau_ours = inverse_dynamics(data, xdd, Vector6d::Zero());
    const Vector6d tau_mj = mj.inverse_dynamics(xdd, 0.0);
    r.max_rel_inverse = std::max(r.max_rel_inverse, (tau_ours - tau_mj).norm() / tau_mj.norm());
    // Forces that do not produce the path's acceleration: 10 % more on every actuator.
    const Vector6d tau = 1.1 * tau_ours;
    const Vector6d a_ours = forward_dynamics(data, tau, Vector6d::Zero());
    const Vector6d a_mj = mj.forward_dynamics(tau, 0.0);
    r.max_rel_forward = std::max(r.max_rel_forward, (a_ours - a_mj).norm() / a_mj.norm());
    // The same in force space: our inverse dynamics of MuJoCo's accelerations against tau.
    r.max_rel_forward_backward =
        std::max(r.max_rel_forward_backward,
                 (inverse_dynamics(data, a_mj, Vector6d::Zero()) - tau).norm() / tau.norm());
  }
  // Open loop from the start under the path's feedforward forces tau(t) (our inverse dynamics
  // of the reference, computed once per RK4 stage time and used by both), the same RK4 on both.
  const PathSample p0 = path.sample(0.0);
  PkmData ref;
  const auto feedforward = [&](double t) {
    const PathSample ps = path.sample(t);
    evaluate(machine, ps.pose(), ps.pose_dot(), spin, ref);
    return inverse_dynamics(ref, ps.pose_ddot(), Vector6d::Zero());
  };
  using State = Eigen::Matrix<double, 12, 1>;
  const auto f_ours = [&](double t, const State& z) {
    evaluate_dynamics(machine, z.head<6>(), z.tail<6>(), spin, data);
    State dz;
    dz << z.tail<6>(), forward_dynamics(data, feedforward(t), Vector6d::Zero());
    return dz;
  };
  const auto f_mj = [&](double t, const State& z) {
    mj.set_state(z.head<6>(), z.tail<6>(), xi_dot);
    State dz;
    dz << z.tail<6>(), mj.forward_dynamics(feedforward(t), 0.0);
    return dz;
  };
  const auto rk4 = [&](auto&& f) {
    State z;
    z << p0.pose(), p0.pose_dot();
    const int steps = static_cast<int>(std::lround(run_s / step_s));
    for (int n = 0; n < steps; ++n) {
      const double t = n * step_s, h = step_s;
      const State k1 = f(t, z), k2 = f(t + 0.5 * h, z + 0.5 * h * k1),
                  k3 = f(t + 0.5 * h, z + 0.5 * h * k2), k4 = f(t + h, z + h * k3);
      z += h / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4);
    }
    return z;
  };
  const State end_ours = rk4(f_ours), end_mj = rk4(f_mj);
  r.run_travel = (end_ours.head<6>() - p0.pose()).norm();
  r.run_difference = (end_ours.head<6>() - end_mj.head<6>()).norm();
  return r;
}

}  // namespace ccs
