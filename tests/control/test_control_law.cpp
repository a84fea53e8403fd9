// The deployable control law (control/control_law.h): Eq. 39 feedback linearization, Eqs. 41-43
// contour/lag correction with the frame-rate terms, Euler-angle PD, axial PD, the discrete K*
// state and the gains.h array constructor.
#include <catch2/catch.hpp>

#include <algorithm>
#include <cmath>
#include <limits>
#include <numbers>
#include <random>
#include <utility>

#include "control/control_law.h"
#include "plant_models/errors.h"
#include "trajectories/contour_error.h"
#include "trajectories/frenet.h"

using namespace ccs;

namespace {

constexpr double kDeg = std::numbers::pi / 180.0;

ReferencePath margin_path() {
  HemispherePathParams p;
  p.sigma_centre = std::numbers::pi / 4 + 3 * kDeg;
  p.sigma_amplitude = 7 * kDeg;
  return ReferencePath(p);
}

// A measured state near the reference sample at t: position error ~1e-6 m, velocity error
// ~1e-4 m/s, Euler error ~1e-5 rad.
struct Probe {
  PathSample ref;
  Vector6d x, xd;
};

Probe probe(double t) {
  Probe p;
  p.ref = margin_path().sample(t);
  p.x = p.ref.pose();
  p.xd = p.ref.pose_dot();
  p.x.head<3>() += Eigen::Vector3d(1.2e-6, -0.7e-6, 0.9e-6);
  p.x.tail<3>() += Eigen::Vector3d(2e-5, -1e-5, 3e-5);
  p.xd.head<3>() += Eigen::Vector3d(-1e-4, 2e-4, 0.5e-4);
  p.xd.tail<3>() += Eigen::Vector3d(1e-3, -2e-3, 0.5e-3);
  return p;
}

double rel(const Eigen::MatrixXd& a, const Eigen::MatrixXd& b) {
  return (a - b).norm() / std::max(b.norm(), 1e-300);
}

}  // namespace

TEST_CASE("Table II K1 and diagonal gains are laid out as K = [K_p K_d]") {
  const Matrix36d K = table_ii_k1();
  CHECK(K(0, 0) == 2e6);
  CHECK(K(1, 1) == 10e6);
  CHECK(K(2, 2) == 10e6);
  CHECK(K(0, 3) == 1e4);
  CHECK(K(1, 4) == 5e4);
  CHECK(K(2, 5) == 5e4);
  CHECK(K.cwiseAbs().sum() == 2e6 + 20e6 + 1e4 + 10e4);
}

TEST_CASE("Eq. 43 with the frame-rate terms makes the Frenet error obey eps_ddot = -v exactly") {
  const Machine m;
  ControlLawConfig cfg;
  cfg.estimate = ContourEstimate::frame_projection;  // eps = F^T e: Eqs. 41-43 exact
  ControlLaw law(m, cfg);
  for (const double t : {0.1, 0.37, 0.9, 1.25}) {
    const Probe p = probe(t);
    const ControlOutput& o = law.update(p.ref, p.x, p.xd, {}, 1e-4);
    REQUIRE(o.status == ControlStatus::ok);
    const FrenetFrame f = frenet_frame(p.ref);
    const Eigen::Vector3d e = p.ref.p - p.x.head<3>();
    const Eigen::Vector3d ed = p.ref.v - p.xd.head<3>();
    CHECK(rel(o.eps, f.F.transpose() * e) < 1e-14);
    CHECK(rel(o.eps_dot, f.F.transpose() * ed + f.F_dot.transpose() * e) < 1e-14);
    Vector6d y;
    y << o.eps, o.eps_dot;
    CHECK(rel(o.v, table_ii_k1() * y) < 1e-14);
    // Feedback linearization gives e_ddot = -u_x (Eq. 40); then Eq. 41's second line:
    const Eigen::Vector3d edd = -o.u_x.head<3>();
    const Eigen::Vector3d eps_ddot =
        f.F.transpose() * edd + 2.0 * f.F_dot.transpose() * ed + f.F_ddot.transpose() * e;
    CHECK(rel(eps_ddot, -o.v) < 1e-12);
  }
}

TEST_CASE("Feedback linearization: with the plant equal to the model, x_ddot = x_ddot_ref + u_x") {
  const Machine m;
  ControlLaw law(m, ControlLawConfig{});
  const SpindleState spin{2.0e4, 50.0};
  for (const double t : {0.05, 0.6, 1.1}) {
    const Probe p = probe(t);
    const ControlOutput& o = law.update(p.ref, p.x, p.xd, spin, 1e-4);
    REQUIRE(o.status == ControlStatus::ok);
    PkmData d;
    evaluate(m, p.x, p.xd, spin, d);
    // tau_qa = J^T tau_x (the model's convention J^-T tau_qa = tau_x).
    CHECK(rel(o.tau_qa, d.kin.J.transpose() * o.tau_x) < 1e-10);
    const Vector6d xdd = forward_dynamics(d, o.tau_qa, Vector6d::Zero());
    CHECK(rel(xdd, o.x_ddot_cmd) < 1e-9);
    CHECK(rel(o.x_ddot_cmd.head<3>(), p.ref.a + o.u_x.head<3>()) < 1e-15);
    CHECK(o.tau_gyro[3] != 0.0);
    CHECK(o.sigma_min == Approx(d.kin.sigma_min).epsilon(1e-15));
  }
}

TEST_CASE("Gyroscopic compensation adds exactly the model's tau_gyro to tau_x") {
  const Machine m;
  ControlLawConfig on_cfg;
  ControlLawConfig off_cfg;
  off_cfg.gyro_compensation = false;
  ControlLaw on(m, on_cfg), off(m, off_cfg);
  const Probe p = probe(0.4);
  const SpindleState spin{200000.0 * 2.0 * std::numbers::pi / 60.0, 0.0};
  const Vector6d a = on.update(p.ref, p.x, p.xd, spin, 1e-4).tau_x;
  const ControlOutput& o = off.update(p.ref, p.x, p.xd, spin, 1e-4);
  CHECK(rel(a - o.tau_x, o.tau_gyro) < 1e-9);
  CHECK(o.tau_gyro.head<3>().isZero());
  CHECK(o.tau_gyro.tail<3>().norm() > 1e-4);
}

TEST_CASE("Orientation PD and axial PD act on the plain errors with their own gains") {
  const Machine m;
  ControlLawConfig cfg;
  cfg.mode = ControlMode::axial;
  cfg.kp_axial = Eigen::Vector3d(1e6, 2e6, 3e6);
  cfg.kd_axial = Eigen::Vector3d(1e3, 2e3, 3e3);
  cfg.kp_orientation = Eigen::Vector3d(4e5, 5e5, 6e5);
  cfg.kd_orientation = Eigen::Vector3d(1e3, 1.5e3, 2e3);
  ControlLaw law(m, cfg);
  const Probe p = probe(0.8);
  const ControlOutput& o = law.update(p.ref, p.x, p.xd, {}, 1e-4);
  const Eigen::Vector3d e = p.ref.p - p.x.head<3>(), ed = p.ref.v - p.xd.head<3>();
  const Eigen::Vector3d eo = p.ref.euler - p.x.tail<3>(), eod = p.ref.euler_dot - p.xd.tail<3>();
  CHECK(rel(o.u_x.head<3>(), cfg.kp_axial.cwiseProduct(e) + cfg.kd_axial.cwiseProduct(ed)) < 1e-15);
  CHECK(rel(o.u_x.tail<3>(),
            cfg.kp_orientation.cwiseProduct(eo) + cfg.kd_orientation.cwiseProduct(eod)) < 1e-15);
  CHECK(o.v.isZero());
  // The Frenet error is still estimated for comparison.
  CHECK(o.contour_estimate > 0.0);
  CHECK(o.lag_estimate > 0.0);
}

TEST_CASE("Circular and frame-projection estimates differ only at second order in the error") {
  const Machine m;
  ControlLawConfig a;
  ControlLawConfig b;
  b.estimate = ContourEstimate::frame_projection;
  ControlLaw la(m, a), lb(m, b);
  const Probe p = probe(0.3);
  const Eigen::Vector3d ea = la.update(p.ref, p.x, p.xd, {}, 1e-4).eps;
  const Eigen::Vector3d eb = lb.update(p.ref, p.x, p.xd, {}, 1e-4).eps;
  const double err = (p.ref.p - p.x.head<3>()).norm();
  const double rho = la.last().rho;
  CHECK((ea - eb).norm() > 0.0);
  CHECK((ea - eb).norm() < 4.0 * err * err / rho);
}

TEST_CASE("A failed tick outputs zero force, reports why and never throws") {
  const Machine m;
  ControlLaw law(m, ControlLawConfig{});
  const Probe p = probe(0.2);
  Vector6d bad = p.x;
  bad[1] = std::numeric_limits<double>::quiet_NaN();
  CHECK(law.update(p.ref, bad, p.xd, {}, 1e-4).status == ControlStatus::invalid_measurement);
  CHECK(law.last().tau_qa.isZero());
  bad = p.x;
  bad[4] = 0.0;  // beta = 0: Euler angles singular
  CHECK(law.update(p.ref, bad, p.xd, {}, 1e-4).status == ControlStatus::outside_workspace);
  CHECK(law.last().tau_qa.isZero());
  CHECK(law.update(p.ref, p.x, p.xd, {}, 1e-4).status == ControlStatus::ok);
}

TEST_CASE("The paper's path near sigma = 35.25 deg is reported near_singular by the law") {
  const Machine m;
  ControlLaw law(m, ControlLawConfig{});
  const PathSample s = ReferencePath(HemispherePathParams{}).sample(1.0);  // sigma = 35 deg
  const ControlOutput& o = law.update(s, s.pose(), s.pose_dot(), {}, 1e-4);
  CHECK(o.status == ControlStatus::near_singular);
  CHECK(o.sigma_min < m.singular_sigma_warn);
  ControlLawConfig fast;
  fast.conditioning_check = false;
  ControlLaw law2(m, fast);
  const ControlOutput& o2 = law2.update(s, s.pose(), s.pose_dot(), {}, 1e-4);
  CHECK(o2.status == ControlStatus::ok);  // not checked, but the forces agree
  CHECK(std::isnan(o2.sigma_min));
  // The checked law maps the forces with the J its check computed (tau_qa = J^T tau_x), the
  // unchecked one by an LU of J^-T: the same to rounding, amplified by J^-1's conditioning.
  PkmKinematics k;
  inverse_kinematics(m, s.pose(), k);
  jacobian_and_conditioning(m, k);
  INFO("rel " << rel(o2.tau_qa, o.tau_qa) << ", cond " << k.cond);
  CHECK(rel(o2.tau_qa, o.tau_qa) <= 10.0 * k.cond * std::numeric_limits<double>::epsilon());
}

TEST_CASE("The gains.h array constructor gives the same controller as the Eigen one") {
  const Machine m;
  // A dynamic K* with 2 states (row-major arrays as gains.h writes them).
  const double Ad[] = {0.9, 0.05, -0.02, 0.8};
  const double Bd[] = {1e3,  2e3, 3e3, 1.0, 2.0,  3.0,  //
                       -5e2, 1e3, 0.0, 0.5, -1.0, 0.0};
  const double Cd[] = {0.5, 0.1, -1.0, 0.2, 2.0, -0.3};
  double Dd[18];
  const Matrix36d K = table_ii_k1();
  for (int i = 0; i < 3; ++i)
    for (int j = 0; j < 6; ++j) Dd[i * 6 + j] = K(i, j);
  DiscreteController dc;
  dc.Ad.resize(2, 2);
  dc.Ad << 0.9, 0.05, -0.02, 0.8;
  dc.Bd.resize(2, 6);
  dc.Bd << 1e3, 2e3, 3e3, 1.0, 2.0, 3.0, -5e2, 1e3, 0.0, 0.5, -1.0, 0.0;
  dc.Cd.resize(3, 2);
  dc.Cd << 0.5, 0.1, -1.0, 0.2, 2.0, -0.3;
  dc.Dd = K;
  dc.sample_time = 1e-4;
  ControlLawConfig cfg;
  cfg.linear = dc;
  ControlLaw a(m, cfg);
  ControlLaw b(m, ControlLawConfig{}, 2, 3, 6, Ad, Bd, Cd, Dd, 1e-4);
  REQUIRE(b.config().linear.Ad == dc.Ad);
  REQUIRE(b.config().linear.Cd == dc.Cd);
  for (int k = 0; k < 20; ++k) {
    const Probe p = probe(0.1 + 1e-4 * k);
    const Vector6d ta = a.update(p.ref, p.x, p.xd, {}, 1e-4).tau_qa;
    const Vector6d tb = b.update(p.ref, p.x, p.xd, {}, 1e-4).tau_qa;
    CHECK(ta == tb);
  }
  CHECK(a.controller_state() == b.controller_state());
  CHECK(a.controller_state().norm() > 0.0);
  // Static K* (NX = 0): the state arrays may be null.
  ControlLaw c(m, ControlLawConfig{}, 0, 3, 6, nullptr, nullptr, nullptr, Dd, 1e-4);
  ControlLaw d(m, ControlLawConfig{});
  const Probe p = probe(0.5);
  CHECK(c.update(p.ref, p.x, p.xd, {}, 1e-4).tau_qa == d.update(p.ref, p.x, p.xd, {}, 1e-4).tau_qa);
  // dt different from the design's sample time is flagged (not silently accepted).
  CHECK(a.update(p.ref, p.x, p.xd, {}, 2e-4).timing_mismatch);
  CHECK_FALSE(c.update(p.ref, p.x, p.xd, {}, 2e-4).timing_mismatch);
}

TEST_CASE("reset() zeroes the controller state so a second run repeats the first") {
  const Machine m;
  const double Ad[] = {0.5};
  const double Bd[] = {1e3, 0, 0, 1, 0, 0};
  const double Cd[] = {1.0, 0.0, 0.0};
  double Dd[18] = {};
  ControlLaw law(m, ControlLawConfig{}, 1, 3, 6, Ad, Bd, Cd, Dd, 1e-4);
  const Probe p = probe(0.5);
  const Vector6d first = law.update(p.ref, p.x, p.xd, {}, 1e-4).tau_qa;
  const Vector6d second = law.update(p.ref, p.x, p.xd, {}, 1e-4).tau_qa;
  CHECK(first != second);  // the state moved
  law.reset();
  CHECK(law.update(p.ref, p.x, p.xd, {}, 1e-4).tau_qa == first);
}

TEST_CASE("Bad gains and controller shapes are InputErrors with the expected shape") {
  const Machine m;
  auto message = [&](const ControlLawConfig& c) {
    try {
      ControlLaw law(m, c);
    } catch (const InputError& e) {
      return std::string(e.what());
    }
    return std::string("no error");
  };
  ControlLawConfig c;
  c.linear.Dd = Eigen::MatrixXd::Zero(3, 5);
  CHECK(message(c).find("expected (3, 6) but found (3, 5)") != std::string::npos);
  c = {};
  c.kd_orientation[1] = -1.0;
  CHECK(message(c).find("kd_orientation[1]") != std::string::npos);
  c = {};
  c.linear.Ad = Eigen::MatrixXd::Identity(2, 2);
  c.linear.Bd = Eigen::MatrixXd::Zero(2, 6);
  c.linear.Cd = Eigen::MatrixXd::Zero(3, 2);
  CHECK(message(c).find("sample time") != std::string::npos);
  const double D[18] = {};
  CHECK_THROWS_WITH(ControlLaw(m, ControlLawConfig{}, 0, 2, 6, nullptr, nullptr, nullptr, D, 1e-4),
                    Catch::Contains("expected NU = 3, NY = 6"));
  CHECK_THROWS_WITH(ControlLaw(m, ControlLawConfig{}, 2, 3, 6, nullptr, nullptr, nullptr, D, 1e-4),
                    Catch::Contains("null"));
  Machine bad;
  bad.m_link = -1.0;
  CHECK_THROWS_AS(ControlLaw(bad, ControlLawConfig{}), InputError);
}

namespace {

// A reachable tool pose (the hemisphere's at sigma = 45 deg, omega = 0) and paths about it.
Eigen::Vector3d reachable_point() {
  return {0.03 * std::cos(std::numbers::pi / 4), 0.0,
          -0.08 + 0.03 * std::sin(std::numbers::pi / 4)};
}
const Eigen::Vector3d kReachableEuler(0.0, std::numbers::pi / 4, 0.0);

// Horizontal figure eight, 2 mm, 2 s; th = 0 (an inflection, at the centre) at t = 0.
ReferencePath reachable_eight() {
  FigureEightPathParams q;
  q.centre = reachable_point();
  q.size = 0.002;
  q.period = 2.0;
  q.euler = kReachableEuler;
  return ReferencePath(q);
}

}  // namespace

TEST_CASE(
    "through the figure eight's inflection the law's eps_n, eps_b and its output stay "
    "continuous with a nonzero error (static and dynamic K*, both estimators)") {
  const Machine m;
  const ReferencePath path = reachable_eight();
  const double T = 1e-4;
  // A dynamic K*: K1 plus an integrator on each error component (so its state carries the
  // error's history in the frame's coordinates), gain 1e11 1/s^3.
  DiscreteController dyn = DiscreteController::static_gain(table_ii_k1());
  dyn.Ad = Eigen::MatrixXd::Identity(3, 3);
  dyn.Bd = Eigen::MatrixXd::Zero(3, 6);
  dyn.Bd.leftCols(3) = T * Eigen::MatrixXd::Identity(3, 3);
  dyn.Cd = 1e11 * Eigen::MatrixXd::Identity(3, 3);
  dyn.sample_time = T;
  const Eigen::Vector3d e0(1e-6, -2e-6, 1.5e-6), e0_dot(1e-4, 0.5e-4, -1e-4);  // world frame
  for (const bool dynamic : {false, true}) {
    for (const ContourEstimate est :
         {ContourEstimate::circular, ContourEstimate::frame_projection}) {
      ControlLawConfig cfg;
      cfg.estimate = est;
      if (dynamic) cfg.linear = dyn;
      ControlLaw law(m, cfg);
      INFO((dynamic ? "dynamic K*" : "static K1") << ", " << to_string(est));
      Eigen::Vector3d eps_prev = Eigen::Vector3d::Zero(), u_prev = Eigen::Vector3d::Zero(),
                      du_prev = Eigen::Vector3d::Zero();
      for (int k = -50; k <= 50; ++k) {  // 5 ms either side; k = 0 is the inflection itself
        const PathSample ref = path.sample(k * T);
        Vector6d x = ref.pose(), xd = ref.pose_dot();
        x.head<3>() -= e0;
        xd.head<3>() -= e0_dot;
        const ControlOutput& o = law.update(ref, x, xd, {}, T);
        REQUIRE((o.status == ControlStatus::ok || o.status == ControlStatus::near_singular));
        REQUIRE(o.frame_status == FrenetStatus::axis);
        INFO("tick " << k << ": eps " << o.eps.transpose() << ", u_x "
                     << o.u_x.head<3>().transpose());
        const Eigen::Vector3d u = o.u_x.head<3>();
        if (k > -50) {
          // A flip of n would move eps_n, eps_b by ~2 |e0| = 5e-6 m in one tick.
          CHECK((o.eps - eps_prev).norm() <= 1e-4 * e0.norm());
          CHECK(o.eps.y() * eps_prev.y() > 0.0);
          CHECK(o.eps.z() * eps_prev.z() > 0.0);
          // The output changes smoothly: its second difference (ramp of the integrator state,
          // turning frame) stays tiny; a dynamic state left in the old frame would kink it by
          // ~2 |Cd x_K| (~1e3 m/s^2 here).
          const Eigen::Vector3d du = u - u_prev;
          if (k > -49) CHECK((du - du_prev).norm() <= 1e-2);
          du_prev = du;
        }
        eps_prev = o.eps;
        u_prev = u;
      }
    }
  }
}

TEST_CASE(
    "circular estimate: eps, eps_dot and the output use one frame F' = F R_theta, so "
    "eps_ddot = -v with theta held") {
  const Machine m;
  ControlLaw law(m, ControlLawConfig{});  // circular estimate (default), Table II K1
  for (const double t : {0.1, 0.37, 0.9, 1.25}) {
    const Probe p = probe(t);
    const ControlOutput& o = law.update(p.ref, p.x, p.xd, {}, 1e-4);
    REQUIRE(o.status == ControlStatus::ok);
    const FrenetFrame f = frenet_frame(p.ref);
    const CircularContourError c = circular_contour_error(p.ref, f, p.x.head<3>());
    const Eigen::Matrix3d& R = c.R_theta;
    REQUIRE(std::abs(c.theta) > 1e-6);  // a real rotation: ~lag / rho
    const Eigen::Matrix3d Fp = f.F * R, Fp_dot = f.F_dot * R, Fp_ddot = f.F_ddot * R;
    const Eigen::Vector3d e = p.ref.p - p.x.head<3>();
    const Eigen::Vector3d ed = p.ref.v - p.xd.head<3>();
    CHECK(rel(o.frame, Fp) < 1e-14);
    CHECK(rel(o.eps, Fp.transpose() * e) < 1e-12);                                // Eq. 36
    CHECK(rel(o.eps_dot, Fp.transpose() * ed + Fp_dot.transpose() * e) < 1e-12);  // Eq. 41
    Vector6d y;
    y << o.eps, o.eps_dot;
    CHECK(rel(o.v, table_ii_k1() * y) < 1e-14);
    // e_ddot = -u_x (Eq. 40) in Eq. 41's second line, in F' with theta held:
    const Eigen::Vector3d edd = -o.u_x.head<3>();
    const Eigen::Vector3d eps_ddot =
        Fp.transpose() * edd + 2.0 * Fp_dot.transpose() * ed + Fp_ddot.transpose() * e;
    CHECK(rel(eps_ddot, -o.v) < 1e-12);
    // Mixing frames (eps in F', eps_dot and the output in F, as before issue 12) misses both
    // by ~theta:
    CHECK(rel(f.F.transpose() * ed + f.F_dot.transpose() * e, o.eps_dot) > 0.1 * std::abs(c.theta));
  }
}

TEST_CASE("circular estimate: eps_dot is the time derivative of eps up to the held-theta term") {
  // A 1 mm circle at 10 mm/s; the tool keeps a steady 20 um lag in the frame while its contour
  // error grows at 1 mm/s. theta ~ -lag / rho = -0.02 rad changes only through d_n:
  // theta_dot ~ 0.02 rad/s, so the held-theta term R_theta_dot^T F^T e is ~|e| theta_dot =
  // 4e-7 m/s, whereas eps_dot in the unrotated frame F misses d(eps)/dt by ~theta |eps_dot| =
  // 2e-5 m/s.
  const Machine m;
  CirclePathParams cp;
  cp.centre = reachable_point() - Eigen::Vector3d(0.001, 0.0, 0.0);
  cp.radius = 0.001;
  cp.speed = 0.01;
  cp.euler = kReachableEuler;
  const ReferencePath circle(cp);
  const Eigen::Vector3d d0(20e-6, 5e-6, 3e-6), d_rate(0.0, 1e-3, 0.0);  // frame coordinates
  ControlLaw law(m, ControlLawConfig{});
  struct Tick {
    Eigen::Vector3d eps, eps_dot;
    double theta, err;
  };
  auto tick = [&](double t0, double s) {  // at t0 + s, with d = d0 + s d_rate
    const PathSample ref = circle.sample(t0 + s);
    const FrenetFrame f = frenet_frame(ref);
    const Eigen::Vector3d d = d0 + s * d_rate;  // x - x_ref in F
    Vector6d x = ref.pose(), xd = ref.pose_dot();
    x.head<3>() += f.F * d;
    xd.head<3>() += f.F_dot * d + f.F * d_rate;
    const ControlOutput& o = law.update(ref, x, xd, {}, 1e-4);
    REQUIRE((o.status == ControlStatus::ok || o.status == ControlStatus::near_singular));
    const CircularContourError c = circular_contour_error(ref, f, x.head<3>());
    return Tick{o.eps, o.eps_dot, c.theta, o.e.norm()};
  };
  const double h = 1e-6;
  for (const double t : {0.0, 0.05, 0.1, 0.2, 0.5}) {
    const Tick mid = tick(t, 0.0), lo = tick(t, -h), hi = tick(t, h);
    const Eigen::Vector3d fd = (hi.eps - lo.eps) / (2 * h);
    const double theta_dot = (hi.theta - lo.theta) / (2 * h);
    INFO("t = " << t << ": theta " << mid.theta << ", theta_dot " << theta_dot
                << ", |fd - eps_dot| " << (fd - mid.eps_dot).norm());
    REQUIRE(std::abs(mid.theta) > 0.015);
    // Held-theta term |R_theta_dot^T F^T e| = |theta_dot| |(e_t, e_n)|, plus the difference's
    // rounding (|x| ~ 0.06 m: ~1e-17 m / 2h).
    CHECK((fd - mid.eps_dot).norm() <= 1.01 * std::abs(theta_dot) * mid.err + 1e-10);
    CHECK((fd - mid.eps_dot).norm() <= 1e-6);
  }
}

namespace {

// Every field of two outputs equal bit for bit (NaN sigma_min equal to NaN).
void check_same_output(const ControlOutput& a, const ControlOutput& b) {
  CHECK(a.status == b.status);
  CHECK(a.tau_qa == b.tau_qa);
  CHECK(a.tau_x == b.tau_x);
  CHECK(a.tau_gyro == b.tau_gyro);
  CHECK(a.x_ddot_cmd == b.x_ddot_cmd);
  CHECK(a.u_x == b.u_x);
  CHECK(a.v == b.v);
  CHECK(a.eps == b.eps);
  CHECK(a.eps_dot == b.eps_dot);
  CHECK(a.frame == b.frame);
  CHECK(a.contour_estimate == b.contour_estimate);
  CHECK(a.lag_estimate == b.lag_estimate);
  CHECK((a.sigma_min == b.sigma_min || (std::isnan(a.sigma_min) && std::isnan(b.sigma_min))));
}

// The same output to rounding (the drive's kinematics are inverse_kinematics' to an ulp:
// forward_kinematics()'s chord steps start from the guess's trig, pkm_kinematics.h): each
// task-space vector within `rel_task` of its size, the actuator forces tau_qa = J^T tau_x within
// `rel_joint` (J's rounding is J^-1's times its condition number). Returns the largest relative
// differences seen, task space and joints.
std::pair<double, double> check_close_output(const ControlOutput& a, const ControlOutput& b,
                                             double rel_task, double rel_joint) {
  const auto rel_diff = [](const auto& u, const auto& v) {
    const double scale = std::max(u.cwiseAbs().maxCoeff(), v.cwiseAbs().maxCoeff());
    const double d = (u - v).cwiseAbs().maxCoeff();
    return scale > 0.0 ? d / scale : d;
  };
  CHECK(a.status == b.status);
  const double task = std::max({rel_diff(a.tau_x, b.tau_x), rel_diff(a.tau_gyro, b.tau_gyro),
                                rel_diff(a.x_ddot_cmd, b.x_ddot_cmd), rel_diff(a.u_x, b.u_x),
                                rel_diff(a.eps, b.eps), rel_diff(a.eps_dot, b.eps_dot)});
  const double joint = rel_diff(a.tau_qa, b.tau_qa);
  CHECK(task <= rel_task);
  CHECK(joint <= rel_joint);
  CHECK(a.contour_estimate == b.contour_estimate);
  CHECK(a.lag_estimate == b.lag_estimate);
  if (std::isnan(a.sigma_min)) {
    CHECK(std::isnan(b.sigma_min));
  } else {
    CHECK(std::abs(a.sigma_min - b.sigma_min) <= rel_joint * a.sigma_min);
  }
  return {task, joint};
}

}  // namespace

TEST_CASE(
    "update() with the model's kinematics from the drive's forward kinematics, copied or computed "
    "in the law's own workspace, gives the same output to rounding (bit for bit between the two), "
    "and ignores them for another model, another pose or an invalid chord") {
  const Machine m;
  const ReferencePath path = margin_path();
  std::mt19937 rng(5);
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  for (const bool check : {true, false}) {
    ControlLawConfig cfg;
    cfg.conditioning_check = check;
    ControlLaw plain(m, cfg), with_known(m, cfg), in_place(m, cfg);
    FkChord chord, chord_in_place;
    double worst_task = 0.0, worst_joint = 0.0;
    PkmKinematics kin;
    Vector6d x_prev = path.sample(0.0).pose(), x_prev_in_place = x_prev;
    for (int i = 0; i < 200; ++i) {
      INFO("conditioning_check " << check << ", tick " << i);
      const double t = 1e-4 * i;
      Probe p = probe(t);
      p.x.head<3>() += 1e-6 * Eigen::Vector3d(u(rng), u(rng), u(rng));
      // The drive's reading: the joints of the pose, back through the model (chord after the
      // first tick), as the simulation does it.
      PkmKinematics at_x;
      inverse_kinematics(m, p.x, at_x);
      const FkResult fk = forward_kinematics(m, at_x.q_a, x_prev, FkOptions{}, kin, chord);
      x_prev = fk.x;
      REQUIRE(chord.valid);
      const ControlOutput& a = plain.update(p.ref, fk.x, p.xd, {}, 1e-4);
      const ControlOutput& b =
          with_known.update(p.ref, fk.x, p.xd, {}, 1e-4, ModelKinematicsAtPose{&m, &kin, &chord});
      REQUIRE(a.status == ControlStatus::ok);
      PkmKinematics cond_at_x = at_x;
      jacobian_and_conditioning(m, cond_at_x);
      const double eps = std::numeric_limits<double>::epsilon();
      const auto [task, joint] = check_close_output(a, b, 16.0 * eps, 64.0 * eps * cond_at_x.cond);
      worst_task = std::max(worst_task, task);
      worst_joint = std::max(worst_joint, joint / (eps * cond_at_x.cond));
      // The same reading computed in the law's own workspace, used there in place.
      PkmKinematics& ws = in_place.kinematics_workspace();
      const FkResult fk_ws =
          forward_kinematics(m, at_x.q_a, x_prev_in_place, FkOptions{}, ws, chord_in_place);
      x_prev_in_place = fk_ws.x;
      const ControlOutput& c = in_place.update(p.ref, fk_ws.x, p.xd, {}, 1e-4,
                                               ModelKinematicsAtPose{&m, &ws, &chord_in_place});
      check_same_output(b, c);
    }
    INFO("worst relative difference from the law's own kinematics: task space "
         << worst_task << ", tau_qa " << worst_joint << " eps times cond(J^-1)");
    CHECK(worst_task + worst_joint > 0.0);  // the drive's kinematics are not the law's bits
    // Known kinematics of another machine, at another pose, or with an invalid chord: not used
    // (if they were, the output would differ by the model's or the pose's difference).
    Machine other = m;
    other.l_link *= 1.01;
    const Probe p = probe(0.05);
    PkmKinematics kin_other;
    FkChord chord_other;
    PkmKinematics at_x;
    inverse_kinematics(other, p.x, at_x);
    (void)forward_kinematics(other, at_x.q_a, p.x, FkOptions{}, kin_other, chord_other);
    REQUIRE(chord_other.valid);
    PkmKinematics kin_shifted;
    FkChord chord_shifted;
    Vector6d x_shifted = p.x;
    x_shifted[0] += 1e-7;
    inverse_kinematics(m, x_shifted, at_x);
    (void)forward_kinematics(m, at_x.q_a, x_shifted, FkOptions{}, kin_shifted, chord_shifted);
    // Kinematics at p.x itself (as the law's own inverse kinematics gives them), with a chord
    // marked invalid.
    PkmKinematics kin_here;
    inverse_kinematics(m, p.x, kin_here);
    FkChord invalid = chord_shifted;
    invalid.valid = false;
    const ModelKinematicsAtPose wrong[] = {
        {&other, &kin_other, &chord_other},  // claims another model
        {&m, &kin_shifted, &chord_shifted},  // another pose
        {&m, &kin_here, &invalid},           // the right pose, an invalid chord
        {&m, nullptr, &chord_shifted},
    };
    for (std::size_t w = 0; w < std::size(wrong); ++w) {
      INFO("conditioning_check " << check << ", wrong hint " << w);
      ControlLaw l1(m, cfg), l2(m, cfg);
      const ControlOutput& a = l1.update(p.ref, p.x, p.xd, {}, 1e-4);
      const ControlOutput& b = l2.update(p.ref, p.x, p.xd, {}, 1e-4, wrong[w]);
      check_same_output(a, b);
    }
  }
}

TEST_CASE(
    "conditioning_values off gives the same status and forces along the paper's path, through "
    "its near-singular stretch, with sigma_min NaN where the bound decided") {
  const Machine m;
  const ReferencePath path(HemispherePathParams{});  // sigma 35..55 deg: near-singular at 35
  ControlLawConfig values_off;
  values_off.conditioning_values = false;
  ControlLaw with_values(m, ControlLawConfig{}), without(m, values_off);
  int near = 0, decided_by_bound = 0;
  for (int i = 0; i <= 4000; ++i) {
    const double t = 2.0 * i / 4000.0;  // through sigma = 35 deg at t = 1 s
    const PathSample s = path.sample(t);
    Vector6d x = s.pose();
    x.head<3>() += Eigen::Vector3d(1e-6, -1e-6, 0.5e-6);
    const ControlOutput& a = with_values.update(s, x, s.pose_dot(), {}, 1e-4);
    const ControlOutput& b = without.update(s, x, s.pose_dot(), {}, 1e-4);
    INFO("t = " << t << ", sigma_min " << a.sigma_min);
    REQUIRE(a.status == b.status);
    CHECK(a.tau_qa == b.tau_qa);
    if (a.status == ControlStatus::near_singular) ++near;
    if (std::isnan(b.sigma_min))
      ++decided_by_bound;
    else
      CHECK(b.sigma_min == a.sigma_min);
  }
  CHECK(near >= 50);
  CHECK(decided_by_bound >= 2000);
}

TEST_CASE("update() uses the model's kinematics it is given when its checks pass") {
  // White box: with the chord's inverse J scaled by 1/2, the law's forces tau_qa = J^T tau_x
  // halve exactly if and only if it took the hint (a law that ignored every hint would pass the
  // bit-for-bit test above unnoticed).
  const Machine m;
  const Probe p = probe(0.2);
  PkmKinematics at_x, kin;
  inverse_kinematics(m, p.x, at_x);
  FkChord chord;
  const FkResult fk = forward_kinematics(m, at_x.q_a, p.x, FkOptions{}, kin, chord);
  REQUIRE(chord.valid);
  ControlLaw plain(m, ControlLawConfig{}), hinted(m, ControlLawConfig{});
  const ControlOutput a = plain.update(p.ref, fk.x, p.xd, {}, 1e-4);
  FkChord tampered_chord = chord;
  tampered_chord.J_scaled *= 0.5;
  tampered_chord.J *= 0.5;
  const ControlOutput& b =
      hinted.update(p.ref, fk.x, p.xd, {}, 1e-4, ModelKinematicsAtPose{&m, &kin, &tampered_chord});
  REQUIRE(a.status == ControlStatus::ok);
  CHECK(b.tau_x == a.tau_x);
  CHECK(b.tau_qa == 0.5 * a.tau_qa);
}
