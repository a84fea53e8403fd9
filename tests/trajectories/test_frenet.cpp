// Tests of the Frenet frame (Eqs. 28-30, Eq. 29 corrected): orthonormal and right-handed, the
// corrected Eq. 29 literally, derivatives against finite differences and against the
// Frenet-Serret formulas, the helix's known curvature and torsion, and the straight-line and
// zero-speed fallbacks.

#include <Eigen/Geometry>
#include <catch2/catch.hpp>
#include <cmath>
#include <limits>
#include <string>
#include <vector>

#include "trajectories/frenet.h"
#include "trajectories/reference_path.h"

namespace {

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

}  // namespace

TEST_CASE("Frenet frame is orthonormal, right-handed and follows the corrected Eq. 29",
          "[frenet]") {
  for (const auto& [name, path] : curved_paths()) {
    INFO(name);
    for (int i = 0; i <= 100; ++i) {
      const PathSample s = path.sample(path.duration() * i / 100.0);
      const FrenetFrame f = ccs::frenet_frame(s);
      REQUIRE(f.status == FrenetStatus::regular);
      CHECK((f.F.transpose() * f.F - Eigen::Matrix3d::Identity()).norm() <= 8 * kEps);
      CHECK(std::abs(f.F.determinant() - 1.0) <= 8 * kEps);
      // Eq. 29 corrected, literally.
      const Eigen::Vector3d t = s.v / s.v.norm();
      const Eigen::Vector3d n = s.v.cross(s.a.cross(s.v)) / (s.v.norm() * s.a.cross(s.v).norm());
      CHECK((f.t() - t).norm() <= 8 * kEps);
      CHECK((f.n() - n).norm() <= 8 * kEps);
      CHECK((f.b() - t.cross(n)).norm() <= 8 * kEps);
      CHECK(f.n().dot(s.a) > 0.0);  // towards the centre of curvature
      CHECK(std::abs(f.rho - std::pow(s.v.norm(), 3) / s.v.cross(s.a).norm()) <=
            8 * kEps * f.rho);  // Eq. 30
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

TEST_CASE("Frenet frame on a straight line uses the fallback normal and reports it", "[frenet]") {
  ccs::LinePathParams lp;
  lp.start = {0, 0, -0.05};
  lp.end = {0.01, 0.01, -0.05};
  const ReferencePath line(lp);
  const PathSample s = line.sample(0.3);
  const FrenetFrame f = ccs::frenet_frame(s, Eigen::Vector3d(1.0, 0.0, 2.0));
  CHECK(f.status == FrenetStatus::straight);
  CHECK(std::isinf(f.rho));
  CHECK((f.F.transpose() * f.F - Eigen::Matrix3d::Identity()).norm() <= 8 * kEps);
  CHECK(std::abs(f.F.determinant() - 1.0) <= 8 * kEps);
  CHECK((f.t() - Eigen::Vector3d(1, 1, 0).normalized()).norm() <= 8 * kEps);
  // fallback (1, 0, 2) minus its t-component (0.5, 0.5, 0): (0.5, -0.5, 2).
  CHECK((f.n() - Eigen::Vector3d(0.5, -0.5, 2.0).normalized()).norm() <= 8 * kEps);
  CHECK(f.F_dot.norm() == 0.0);
  CHECK(f.F_ddot.norm() == 0.0);
  // A fallback parallel to t is replaced by the coordinate axis least aligned with t (z here).
  const FrenetFrame g = ccs::frenet_frame(s, Eigen::Vector3d(2.0, 2.0, 0.0));
  CHECK(g.status == FrenetStatus::straight);
  CHECK((g.n() - Eigen::Vector3d::UnitZ()).norm() <= 8 * kEps);
  const FrenetFrame z = ccs::frenet_frame(s, Eigen::Vector3d::Zero());
  CHECK((z.n() - Eigen::Vector3d::UnitZ()).norm() <= 8 * kEps);
}

TEST_CASE("Straight-instant fallback frame derivatives are those of the projected normal",
          "[frenet]") {
  // An inflection point: v x a = 0 at t = 0 but the jerk turns the tangent.
  const Eigen::Vector3d v0(0.01, 0.002, 0.0), a0 = 0.5 * v0, j0(0.0, 0.03, 0.04),
                                              s0(0.1, -0.2, 0.05);
  auto sample = [&](double t) {
    PathSample s;
    s.t = t;
    s.p = v0 * t + a0 * t * t / 2 + j0 * t * t * t / 6 + s0 * t * t * t * t / 24;
    s.v = v0 + a0 * t + j0 * t * t / 2 + s0 * t * t * t / 6;
    s.a = a0 + j0 * t + s0 * t * t / 2;
    s.j = j0 + s0 * t;
    s.snap = s0;
    return s;
  };
  const Eigen::Vector3d g(0.0, 0.0, 1.0);
  const FrenetFrame f = ccs::frenet_frame(sample(0.0), g);
  REQUIRE(f.status == FrenetStatus::straight);
  // The projected-normal frame, built literally.
  auto projected = [&](double t) {
    const PathSample s = sample(t);
    const Eigen::Vector3d tt = s.v.normalized();
    const Eigen::Vector3d n = (g - g.dot(tt) * tt).normalized();
    Eigen::Matrix3d F;
    F << tt, n, tt.cross(n);
    return F;
  };
  CHECK((projected(0.0) - f.F).norm() <= 8 * kEps);
  const double h = 1e-4;
  const Eigen::Matrix3d fd1 = central_difference(projected, 0.0, h);
  const Eigen::Matrix3d fd2 =
      (projected(-h) - 2.0 * projected(0.0) + projected(h)) / (h * h);  // O(h^2)
  // t_dot = (a - (a.t) t) / |v| = 0 at the inflection (up to rounding of a = v / 2).
  CHECK(f.F_dot.norm() <= 1e-12);
  CHECK((fd1 - f.F_dot).norm() <= 1e-9);
  CHECK(f.F_ddot.norm() > 1.0);
  CHECK((fd2 - f.F_ddot).norm() <= 1e-5 * f.F_ddot.norm());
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
}
