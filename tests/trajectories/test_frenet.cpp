// Tests of the path frame (trajectories/frenet.h): the Frenet frame of Eqs. 28-30 (Eq. 29
// corrected) where the path asks for it, the axis frame (rotation-minimizing on planar paths)
// elsewhere. Orthonormal and right-handed, the corrected Eq. 29 literally, the frame rates
// against central differences of F for every path kind (straight segments and inflections
// included) and against the Frenet-Serret formulas, the helix's known curvature and torsion,
// continuity and bounded rates through the figure eight's inflections, bounded rates on a
// straight line with a tiny numerical acceleration, and the fallbacks.

#include <Eigen/Geometry>
#include <catch2/catch.hpp>
#include <cmath>
#include <limits>
#include <string>
#include <vector>

#include "plant_models/errors.h"
#include "trajectories/frenet.h"
#include "trajectories/reference_path.h"

namespace {

using ccs::FrameRule;
using ccs::FrenetFrame;
using ccs::FrenetStatus;
using ccs::PathSample;
using ccs::ReferencePath;

constexpr double kPi = 3.14159265358979323846;
constexpr double kEps = std::numeric_limits<double>::epsilon();

template <class F>
Eigen::Matrix3d central_difference(F&& f, double t, double h) {
  return (f(t - 2 * h) - 8.0 * f(t - h) + 8.0 * f(t + h) - f(t + 2 * h)) / (12.0 * h);
}

// The bounds of the planar axis frame (frenet.h): |F_dot|_F <= sqrt(2) |a| / |v| and
// |F_ddot|_F <= sqrt(2) (2 |j| / |v| + 3 |a|^2 / |v|^2).
double planar_rate_bound(const PathSample& s) { return std::sqrt(2.0) * s.a.norm() / s.v.norm(); }
double planar_rate2_bound(const PathSample& s) {
  const double v = s.v.norm();
  return std::sqrt(2.0) * (2.0 * s.j.norm() / v + 3.0 * s.a.squaredNorm() / (v * v));
}

std::vector<std::pair<std::string, ReferencePath>> curved_paths() {
  std::vector<std::pair<std::string, ReferencePath>> paths;
  paths.emplace_back("hemisphere (paper)", ReferencePath(ccs::HemispherePathParams{}));
  ccs::CirclePathParams cp;
  cp.centre = {0.02, -0.01, -0.07};
  cp.normal = {0.3, -0.2, 1.0};
  cp.radius = 0.004;
  cp.speed = 0.015;
  cp.duration = 3.0;
  paths.emplace_back("circle", ReferencePath(cp));
  ccs::HelixPathParams xp;
  xp.axis = {-0.2, 0.5, 1.0};
  xp.radius = 0.006;
  xp.pitch = -0.003;
  xp.speed = 0.012;
  paths.emplace_back("helix", ReferencePath(xp));
  return paths;
}

ccs::FigureEightPathParams tilted_eight() {
  ccs::FigureEightPathParams q;
  q.centre = {0.01, -0.005, -0.07};
  q.size = 0.004;
  q.normal = {0.2, -0.4, 1.0};
  q.major_direction = {1.0, 0.3, 0.0};
  q.period = 3.0;
  q.phase = 0.4;
  q.duration = 6.0;
  return q;
}

// Every path kind, with the times to look at: uniform, plus (figure eight) the inflections
// th = k pi and points 1e-4 .. 1e-2 s on either side.
struct PathCase {
  std::string name;
  ReferencePath path;
  std::vector<double> times;
};

std::vector<PathCase> all_path_cases() {
  std::vector<PathCase> cases;
  auto uniform = [](double T) {
    std::vector<double> t;
    for (int i = 1; i < 40; ++i) t.push_back(T * i / 40.0);
    return t;
  };
  for (auto& [name, path] : curved_paths()) cases.push_back({name, path, uniform(path.duration())});
  ccs::HemispherePathParams hp;
  hp.radius = 0.025;
  hp.sigma_centre = 50 * kPi / 180;
  hp.sigma_amplitude = 8 * kPi / 180;
  hp.sigma_rate = 3.0;
  hp.sigma_phase = 0.7;
  hp.omega_rate = -0.5;
  hp.duration = 10.0;
  cases.push_back({"hemisphere (phases, reversed omega)", ReferencePath(hp), uniform(10.0)});
  ccs::LinePathParams lp;
  lp.start = {0.001, 0.002, -0.06};
  lp.end = {-0.004, 0.007, -0.05};
  lp.speed = 0.02;
  const ReferencePath line(lp);
  cases.push_back({"line (straight segment)", line, uniform(line.duration())});
  for (const auto& [name, q] :
       {std::pair<std::string, ccs::FigureEightPathParams>{"figure eight (default)", {}},
        std::pair<std::string, ccs::FigureEightPathParams>{"figure eight (tilted)",
                                                           tilted_eight()}}) {
    const ReferencePath eight(q);
    std::vector<double> t = uniform(q.duration);
    const double w = 2 * kPi / q.period;
    for (int k = 0; k <= 3; ++k) {
      const double t_inf = (k * kPi - q.phase) / w;  // th = k pi: an inflection
      if (t_inf < 0.0 || t_inf > q.duration) continue;
      t.push_back(t_inf);
      for (double off : {1e-4, 1e-3, 1e-2}) {
        t.push_back(t_inf - off);
        t.push_back(t_inf + off);
      }
    }
    cases.push_back({name, eight, t});
  }
  return cases;
}

// A non-planar hand-made curve with an inflection at t = 0 (v x a = 0 there, the jerk turns
// the tangent), under the given frame rule with frame_axis g.
PathSample inflection_sample(double t, FrameRule rule, const Eigen::Vector3d& g) {
  const Eigen::Vector3d v0(0.01, 0.002, 0.0), a0 = 0.5 * v0, j0(0.0, 0.03, 0.04),
                                              s0(0.1, -0.2, 0.05);
  PathSample s;
  s.t = t;
  s.p = v0 * t + a0 * t * t / 2 + j0 * t * t * t / 6 + s0 * t * t * t * t / 24;
  s.v = v0 + a0 * t + j0 * t * t / 2 + s0 * t * t * t / 6;
  s.a = a0 + j0 * t + s0 * t * t / 2;
  s.j = j0 + s0 * t;
  s.snap = s0;
  s.frame_rule = rule;
  s.frame_axis = g;
  return s;
}

}  // namespace

TEST_CASE("Frenet frame is orthonormal, right-handed and follows the corrected Eq. 29",
          "[frenet]") {
  // The hemisphere uses the Frenet rule, circle and helix the axis rule, which is the same
  // frame there (to rounding: the axis frame is built from the axis, not from v x a).
  for (const auto& [name, path] : curved_paths()) {
    INFO(name);
    for (int i = 0; i <= 100; ++i) {
      const PathSample s = path.sample(path.duration() * i / 100.0);
      const FrenetFrame f = ccs::frenet_frame(s);
      REQUIRE(f.status == (path.kind() == ccs::PathKind::hemisphere ? FrenetStatus::regular
                                                                    : FrenetStatus::axis));
      CHECK((f.F.transpose() * f.F - Eigen::Matrix3d::Identity()).norm() <= 8 * kEps);
      CHECK(std::abs(f.F.determinant() - 1.0) <= 8 * kEps);
      // Eq. 29 corrected, literally.
      const Eigen::Vector3d t = s.v / s.v.norm();
      const Eigen::Vector3d n = s.v.cross(s.a.cross(s.v)) / (s.v.norm() * s.a.cross(s.v).norm());
      CHECK((f.t() - t).norm() <= 8 * kEps);
      CHECK((f.n() - n).norm() <= 16 * kEps);
      CHECK((f.b() - t.cross(n)).norm() <= 16 * kEps);
      CHECK(f.n().dot(s.a) > 0.0);  // towards the centre of curvature
      CHECK(std::abs(f.rho - std::pow(s.v.norm(), 3) / s.v.cross(s.a).norm()) <=
            8 * kEps * f.rho);  // Eq. 30
      CHECK((f.kappa - n / f.rho).norm() <= 16 * kEps / f.rho);
    }
  }
}

TEST_CASE("Frenet frame derivatives match finite differences and the Frenet-Serret formulas",
          "[frenet]") {
  for (const auto& [name, path] : curved_paths()) {
    INFO(name);
    const double h = 1e-4;
    for (int i = 1; i < 40; ++i) {
      const double t = path.duration() * i / 40.0;
      const PathSample s = path.sample(t);
      const FrenetFrame f = ccs::frenet_frame(s);
      const Eigen::Matrix3d fd1 =
          central_difference([&](double tt) { return ccs::frenet_frame(path.sample(tt)).F; }, t, h);
      const Eigen::Matrix3d fd2 = central_difference(
          [&](double tt) { return ccs::frenet_frame(path.sample(tt)).F_dot; }, t, h);
      INFO("t = " << t);
      CHECK((fd1 - f.F_dot).norm() <= 1e-9 * f.F_dot.norm() + 1e-15 / h);
      CHECK((fd2 - f.F_ddot).norm() <= 1e-9 * f.F_ddot.norm() + 1e-15 * f.F_dot.norm() / h);
      // Frenet-Serret: dF/dt = |v| F [[0, -k, 0], [k, 0, -tau], [0, tau, 0]],
      // k = |v x a| / |v|^3, tau = (v x a) . j / |v x a|^2.
      const Eigen::Vector3d c = s.v.cross(s.a);
      const double speed = s.v.norm();
      const double kappa = c.norm() / std::pow(speed, 3);
      const double tau = c.dot(s.j) / c.squaredNorm();
      Eigen::Matrix3d Omega;
      Omega << 0, -kappa, 0, kappa, 0, -tau, 0, tau, 0;
      const Eigen::Matrix3d fs = speed * f.F * Omega;
      CHECK((fs - f.F_dot).norm() <= 1e-13 * f.F_dot.norm());
    }
  }
}

TEST_CASE(
    "frame rates F_dot and F_ddot match central differences of F for every path kind, on "
    "straight segments and at and near inflections",
    "[frenet]") {
  for (const PathCase& c : all_path_cases()) {
    INFO(c.name);
    const ccs::PathKind kind = c.path.kind();
    // Scales over the path, for an absolute tolerance where a rate passes through 0.
    double s1 = 0.0, s2 = 0.0;
    for (int i = 0; i <= 400; ++i) {
      const FrenetFrame f = ccs::frenet_frame(c.path.sample(c.path.duration() * i / 400.0));
      s1 = std::max(s1, f.F_dot.norm());
      s2 = std::max(s2, f.F_ddot.norm());
    }
    const double h = 1e-4;  // s: truncation h^4 |F^(5)| / 30, negligible for these rates
    for (const double t : c.times) {
      const FrenetFrame f = ccs::frenet_frame(c.path.sample(t));
      const Eigen::Matrix3d fd1 = central_difference(
          [&](double tt) { return ccs::frenet_frame(c.path.sample(tt)).F; }, t, h);
      const Eigen::Matrix3d fd2 = central_difference(
          [&](double tt) { return ccs::frenet_frame(c.path.sample(tt)).F_dot; }, t, h);
      INFO("t = " << t << "  |F_dot| " << f.F_dot.norm() << "  |F_ddot| " << f.F_ddot.norm());
      CHECK((fd1 - f.F_dot).norm() <= 1e-9 * s1 + 1e-15 / h);
      CHECK((fd2 - f.F_ddot).norm() <= 1e-9 * s2 + 1e-15 * s1 / h);
      if (kind == ccs::PathKind::line) {
        CHECK(f.F_dot.norm() == 0.0);  // straight at constant speed: a constant frame
        CHECK(f.F_ddot.norm() == 0.0);
      }
    }
  }
  SECTION("a non-planar curve through an inflection, axis rule") {
    const Eigen::Vector3d g = Eigen::Vector3d::UnitZ();
    auto F = [&](double t) { return ccs::frenet_frame(inflection_sample(t, FrameRule::axis, g)); };
    for (const double t : {-1e-2, -1e-3, -1e-4, 0.0, 1e-4, 1e-3, 1e-2}) {
      const FrenetFrame f = F(t);
      REQUIRE(f.status == FrenetStatus::axis);
      const double h = 1e-4;
      const Eigen::Matrix3d fd1 = central_difference([&](double tt) { return F(tt).F; }, t, h);
      const Eigen::Matrix3d fd2 = central_difference([&](double tt) { return F(tt).F_dot; }, t, h);
      INFO("t = " << t);
      CHECK((fd1 - f.F_dot).norm() <= 1e-9 * (1.0 + f.F_dot.norm()));
      CHECK((fd2 - f.F_ddot).norm() <= 1e-8 * (1.0 + f.F_ddot.norm()));
    }
    // At the inflection t_dot = 0 (a = v / 2), but the jerk turns the frame: F_ddot != 0.
    CHECK(F(0.0).F_dot.norm() <= 1e-12);
    CHECK(F(0.0).F_ddot.norm() > 1.0);
  }
}

TEST_CASE(
    "through the figure eight's inflections the frame is continuous (no sign flip of n or b) "
    "and its rates stay below sqrt(2) |a|/|v| and sqrt(2) (2 |j|/|v| + 3 |a|^2/|v|^2)",
    "[frenet]") {
  for (const ccs::FigureEightPathParams& q : {ccs::FigureEightPathParams{}, tilted_eight()}) {
    const ccs::FigureEightPath eight(q);
    const Eigen::Vector3d e3 = eight.plane_normal();
    const double w = 2 * kPi / q.period;
    double max_rate = 0.0, max_rate2 = 0.0;
    for (int k = 0; k < 400; ++k) {  // rates over the whole eight (for the continuity check)
      const FrenetFrame f = ccs::frenet_frame(eight.sample(q.period * k / 400.0));
      max_rate = std::max(max_rate, f.F_dot.norm());
      max_rate2 = std::max(max_rate2, f.F_ddot.norm());
    }
    for (int m = 1; m <= 2; ++m) {
      const double t_inf = (m * kPi - q.phase) / w;  // th = pi, 2 pi: inflections
      const double dt = 1e-5;
      FrenetFrame prev = ccs::frenet_frame(eight.sample(t_inf - 2000 * dt));
      for (int k = -1999; k <= 2000; ++k) {
        const PathSample s = eight.sample(t_inf + k * dt);
        const FrenetFrame f = ccs::frenet_frame(s);
        INFO("th - th_inflection = " << k * dt * w << " rad");
        REQUIRE(f.status == FrenetStatus::axis);
        // b is the plane normal throughout, n turns with the tangent.
        CHECK((f.b() - e3).norm() <= 4 * kEps);
        CHECK(f.n().dot(prev.n()) > 0.0);
        CHECK(f.b().dot(prev.b()) > 0.0);
        // Lipschitz in t with the largest rate (+5 % for the sampled maximum): a flip of n
        // (|dn| = 2) would exceed it by 1e4.
        CHECK((f.F - prev.F).norm() <= 1.05 * max_rate * dt + 8 * kEps);
        CHECK((f.F_dot - prev.F_dot).norm() <= 1.05 * max_rate2 * dt + 8 * kEps);
        // The stated bounds of the planar axis frame.
        CHECK(f.F_dot.norm() <= planar_rate_bound(s) * (1 + 1e-12) + 1e-15);
        CHECK(f.F_ddot.norm() <= planar_rate2_bound(s) * (1 + 1e-12));
        prev = f;
      }
      // At the inflection itself: t_dot = 0 and F_ddot finite (|t_ddot| = |d(kappa_s |v|)/dt|).
      const PathSample si = eight.sample(t_inf);
      const FrenetFrame fi = ccs::frenet_frame(si);
      CHECK(fi.F_dot.norm() <= 1e-12);
      CHECK(fi.F_ddot.norm() > 1e-3 * max_rate2);
      CHECK(fi.F_ddot.norm() <= planar_rate2_bound(si));
      // The Frenet frame of the same samples (what the control law used before issue 12) flips
      // its normal across the inflection; the path frame is +-N, with the sign of the turn.
      auto frenet = [&](double t) {
        PathSample s = eight.sample(t);
        s.frame_rule = FrameRule::frenet;
        return s;
      };
      const double off = 0.05 / w;  // 0.05 rad of th either side: curvature above 1 1/m
      const FrenetFrame before = ccs::frenet_frame(frenet(t_inf - off));
      const FrenetFrame after = ccs::frenet_frame(frenet(t_inf + off));
      REQUIRE(before.status == FrenetStatus::regular);
      REQUIRE(after.status == FrenetStatus::regular);
      CHECK(before.n().dot(after.n()) < -0.99);
      const FrenetFrame pb = ccs::frenet_frame(eight.sample(t_inf - off));
      const FrenetFrame pa = ccs::frenet_frame(eight.sample(t_inf + off));
      CHECK(pb.n().dot(pa.n()) > 0.99);
      CHECK(std::abs(std::abs(pb.n().dot(before.n())) - 1.0) <= 1e-12);
      CHECK(std::abs(std::abs(pa.n().dot(after.n())) - 1.0) <= 1e-12);
    }
    INFO("largest rates over the eight: |F_dot| " << max_rate << " 1/s, |F_ddot| " << max_rate2
                                                  << " 1/s^2");
    CHECK(max_rate > 0.0);
  }
}

TEST_CASE(
    "on a straight line at constant speed a tiny numerical acceleration (|a| = 1e-9 m/s^2) "
    "leaves the frame-rate terms bounded",
    "[frenet]") {
  // A line sample with rounding-level acceleration and a jerk out of the plane of v and a:
  // before issue 12 the frame stayed Frenet ("regular": v and a at 90 deg), with
  // |F_dot| ~ |j| / |a| and |F_ddot| ~ (|j| / |a|)^2: the frame-rate terms 2 F_dot^T e_dot +
  // F_ddot^T e reached 127 m/s^2 at |a| = 1e-6 and 1.3e8 m/s^2 at 1e-9 for e = 0.1 um.
  ccs::LinePathParams lp;
  lp.start = {0.0, 0.0, -0.05};
  lp.end = {0.01, 0.01, -0.05};
  lp.speed = 0.01;
  const ReferencePath line(lp);
  const Eigen::Vector3d u = Eigen::Vector3d(1, 1, 0).normalized();
  const Eigen::Vector3d side = Eigen::Vector3d(-1, 1, 0).normalized();
  const Eigen::Vector3d e = 1e-7 * Eigen::Vector3d(0.3, -0.5, 0.8).normalized();  // 0.1 um
  const Eigen::Vector3d e_dot = 1e-5 * Eigen::Vector3d(-0.2, 0.6, 0.7).normalized();
  for (const FrameRule rule : {FrameRule::axis, FrameRule::frenet}) {
    double worst = 0.0;
    for (double a_mag = 1e-5; a_mag >= 1e-13; a_mag /= 10.0) {
      PathSample s = line.sample(0.4);
      s.a = a_mag * side;                      // |a| -> 0 at constant speed
      s.j = Eigen::Vector3d(0.0, 0.0, 0.036);  // out of the plane of v and a
      s.snap = Eigen::Vector3d(0.0, 0.0, 0.0);
      if (rule == FrameRule::frenet) s.frame_rule = FrameRule::frenet;  // hand-made sample
      const FrenetFrame f = ccs::frenet_frame(s);
      INFO("rule " << (rule == FrameRule::axis ? "axis" : "frenet") << ", |a| = " << a_mag);
      CHECK(f.status == (rule == FrameRule::axis ? FrenetStatus::axis : FrenetStatus::straight));
      CHECK((f.t() - u).norm() <= 1e-6);
      const Eigen::Vector3d terms = 2.0 * f.F_dot.transpose() * e_dot + f.F_ddot.transpose() * e;
      // |F_dot| <= sqrt(2) |a| / |v|, |F_ddot| <= sqrt(2) (2 |j| / |v| + 3 |a|^2 / |v|^2).
      const double bound =
          2.0 * planar_rate_bound(s) * e_dot.norm() + planar_rate2_bound(s) * e.norm();
      CHECK(terms.norm() <= bound);
      CHECK(terms.norm() <= 2e-6);  // m/s^2 (was 1.3e8 at |a| = 1e-9)
      CHECK(f.F_dot.norm() <= planar_rate_bound(s) * (1 + 1e-12));
      worst = std::max(worst, terms.norm());
    }
    INFO("largest frame-rate terms over |a| = 1e-5 .. 1e-13: " << worst << " m/s^2");
    CHECK(worst > 0.0);
  }
}

TEST_CASE("Frenet frame of a helix has the helix's curvature and torsion", "[frenet]") {
  ccs::HelixPathParams xp;
  xp.radius = 0.004;
  xp.pitch = 0.0015;
  xp.speed = 0.02;
  const ccs::HelixPath helix(xp);
  const double c = xp.pitch / (2 * kPi);
  const double r2c2 = xp.radius * xp.radius + c * c;
  for (int i = 0; i < 30; ++i) {
    const PathSample s = helix.sample(0.17 * i);
    const FrenetFrame f = ccs::frenet_frame(s);
    CHECK(std::abs(f.rho - r2c2 / xp.radius) <= 1e-14 * f.rho);
    // n points at the axis, horizontally.
    const Eigen::Vector3d to_axis(-s.p.x(), -s.p.y(), 0.0);
    CHECK((f.n() - to_axis.normalized()).norm() <= 1e-14);
    // b_dot = -tau |v| n with tau = c / (r^2 + c^2).
    CHECK((f.F_dot.col(2) + (c / r2c2) * xp.speed * f.n()).norm() <= 1e-12);
  }
}

TEST_CASE("a line's frame is constant: n is the normal-plane part of +z (+x when vertical)",
          "[frenet]") {
  ccs::LinePathParams lp;
  lp.start = {0, 0, -0.05};
  lp.end = {0.01, 0.01, -0.04};
  const ReferencePath line(lp);
  const Eigen::Vector3d u = (lp.end - lp.start).normalized();
  for (const double t : {0.0, 0.3, 1.0}) {
    const FrenetFrame f = ccs::frenet_frame(line.sample(t));
    CHECK(f.status == FrenetStatus::axis);
    CHECK(std::isinf(f.rho));
    CHECK(f.kappa.norm() == 0.0);
    CHECK((f.F.transpose() * f.F - Eigen::Matrix3d::Identity()).norm() <= 8 * kEps);
    CHECK(std::abs(f.F.determinant() - 1.0) <= 8 * kEps);
    CHECK((f.t() - u).norm() <= 8 * kEps);
    const Eigen::Vector3d z = Eigen::Vector3d::UnitZ();
    CHECK((f.n() - (z - z.dot(u) * u).normalized()).norm() <= 8 * kEps);
    CHECK(f.F_dot.norm() == 0.0);
    CHECK(f.F_ddot.norm() == 0.0);
  }
  lp.end = {0.0, 0.0001, -0.04};  // 0.01 rad from vertical: n from +x
  const ReferencePath plunge(lp);
  const FrenetFrame g = ccs::frenet_frame(plunge.sample(0.2));
  const Eigen::Vector3d v = (lp.end - lp.start).normalized(), x = Eigen::Vector3d::UnitX();
  CHECK((g.n() - (x - x.dot(v) * v).normalized()).norm() <= 8 * kEps);
}

TEST_CASE(
    "below kFrenetMinCurvature the Frenet rule uses the axis frame of frame_axis, with that "
    "frame's exact derivatives",
    "[frenet]") {
  const Eigen::Vector3d g(0.0, 0.3, 1.0);
  auto sample = [&](double t) { return inflection_sample(t, FrameRule::frenet, g); };
  const FrenetFrame f = ccs::frenet_frame(sample(0.0));
  REQUIRE(f.status == FrenetStatus::straight);
  // The axis frame, built literally: b = normal-plane part of g, n = b x t.
  auto axis_frame = [&](double t) {
    const PathSample s = sample(t);
    const Eigen::Vector3d tt = s.v.normalized();
    const Eigen::Vector3d b = (g - g.dot(tt) * tt).normalized();
    Eigen::Matrix3d F;
    F << tt, b.cross(tt), b;
    return F;
  };
  CHECK((axis_frame(0.0) - f.F).norm() <= 8 * kEps);
  const double h = 1e-4;
  const Eigen::Matrix3d fd1 = central_difference(axis_frame, 0.0, h);
  const Eigen::Matrix3d fd2 =
      (axis_frame(-h) - 2.0 * axis_frame(0.0) + axis_frame(h)) / (h * h);  // O(h^2)
  // t_dot = (a - (a.t) t) / |v| = 0 at the inflection (up to rounding of a = v / 2).
  CHECK(f.F_dot.norm() <= 1e-12);
  CHECK((fd1 - f.F_dot).norm() <= 1e-9);
  CHECK(f.F_ddot.norm() > 1.0);
  CHECK((fd2 - f.F_ddot).norm() <= 1e-5 * f.F_ddot.norm());
  // Curvature just above the threshold: the Frenet frame (|v| = 0.0102 m/s, kappa = |a_perp| /
  // |v|^2).
  PathSample s = sample(0.0);
  const Eigen::Vector3d t = s.v.normalized(), side = t.cross(Eigen::Vector3d::UnitZ());
  s.a = 0.5 * s.v + 1.001 * ccs::kFrenetMinCurvature * s.v.squaredNorm() * side.normalized();
  CHECK(ccs::frenet_frame(s).status == FrenetStatus::regular);
  s.a = 0.5 * s.v + 0.999 * ccs::kFrenetMinCurvature * s.v.squaredNorm() * side.normalized();
  CHECK(ccs::frenet_frame(s).status == FrenetStatus::straight);
}

TEST_CASE("an axis parallel to t, zero or not finite is replaced by the axis least aligned with t",
          "[frenet]") {
  ccs::LinePathParams lp;
  lp.start = {0, 0, -0.05};
  lp.end = {0.01, 0.01, -0.05};
  PathSample s = ReferencePath(lp).sample(0.3);
  for (const Eigen::Vector3d& g :
       {Eigen::Vector3d(2.0, 2.0, 0.0), Eigen::Vector3d(Eigen::Vector3d::Zero()),
        Eigen::Vector3d(std::numeric_limits<double>::quiet_NaN(), 0.0, 1.0)}) {
    s.frame_axis = g;
    const FrenetFrame f = ccs::frenet_frame(s);
    CHECK(f.status == FrenetStatus::axis);
    CHECK((f.b() - Eigen::Vector3d::UnitZ()).norm() <= 8 * kEps);  // z: least aligned with t
    CHECK((f.F.transpose() * f.F - Eigen::Matrix3d::Identity()).norm() <= 8 * kEps);
  }
}

TEST_CASE("Frenet frame at zero speed reports stopped and returns the identity", "[frenet]") {
  PathSample s;
  s.a = Eigen::Vector3d(1, 0, 0);
  const FrenetFrame f = ccs::frenet_frame(s);
  CHECK(f.status == FrenetStatus::stopped);
  CHECK(f.F == Eigen::Matrix3d::Identity());
  CHECK(f.F_dot.norm() == 0.0);
  CHECK(f.rho == 0.0);
  CHECK(std::string(ccs::to_string(f.status)) == "stopped");
  CHECK(std::string(ccs::to_string(FrenetStatus::axis)) == "axis");
  CHECK(std::string(ccs::to_string(FrenetStatus::straight)) == "straight");
  CHECK(std::string(ccs::to_string(FrenetStatus::regular)) == "regular");
}

TEST_CASE("tabulate_reference reads the path as a run does: tick by tick with one anchor") {
  ccs::HemispherePathParams hp;
  hp.sigma_centre = 0.8;
  hp.sigma_amplitude = 0.12;
  const ReferencePath path(hp);
  const double rate = 50000.0;
  const std::size_t n = 3000;
  const ccs::ReferenceTicks table = ccs::tabulate_reference(path, rate, n);
  CHECK(table.path.identical(path));
  CHECK(table.servo_rate_hz == rate);
  REQUIRE(table.ticks.size() == n);
  const double T = 1.0 / rate;
  ccs::PathAnchor anchor;
  bool same = true;
  for (std::size_t k = 0; k < n; ++k) {
    const PathSample s = path.sample(static_cast<double>(k) * T, anchor);
    const FrenetFrame f = ccs::frenet_frame(s);
    const ccs::ReferenceTick& tk = table.ticks[k];
    same = same && tk.sample.t == s.t && tk.sample.p == s.p && tk.sample.v == s.v &&
           tk.sample.a == s.a && tk.sample.j == s.j && tk.sample.snap == s.snap &&
           tk.sample.euler == s.euler && tk.sample.euler_dot == s.euler_dot &&
           tk.sample.euler_ddot == s.euler_ddot && tk.sample.frame_rule == s.frame_rule &&
           tk.sample.frame_axis == s.frame_axis && tk.frame.F == f.F && tk.frame.F_dot == f.F_dot &&
           tk.frame.F_ddot == f.F_ddot && tk.frame.kappa == f.kappa && tk.frame.rho == f.rho &&
           tk.frame.status == f.status;
  }
  CHECK(same);
  CHECK_THROWS_AS(ccs::tabulate_reference(path, 0.0, 10), ccs::InputError);
  CHECK_THROWS_AS(ccs::tabulate_reference(path, std::nan(""), 10), ccs::InputError);
}
