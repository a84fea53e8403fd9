// Tests of the reference paths: analytic derivatives against finite differences, the geometry
// of Eqs. 56-57 and of the line/circle/helix segments, the paper's speed range and minimum
// radius of curvature, and bad parameters.

#include <Eigen/Geometry>
#include <array>
#include <catch2/catch.hpp>
#include <cmath>
#include <limits>
#include <string>
#include <vector>

#include "plant_models/errors.h"
#include "trajectories/reference_path.h"

namespace {

using Catch::Matchers::Contains;
using ccs::PathSample;
using ccs::ReferencePath;

constexpr double kPi = 3.14159265358979323846;
constexpr double kDeg = kPi / 180.0;

// Derivative k of the position (k = 0..4).
Eigen::Vector3d deriv(const PathSample& s, int k) {
  switch (k) {
    case 0:
      return s.p;
    case 1:
      return s.v;
    case 2:
      return s.a;
    case 3:
      return s.j;
    default:
      return s.snap;
  }
}

// Fourth-order central difference (truncation ~ h^4 f^(5) / 30).
template <class F>
Eigen::Vector3d central_difference(F&& f, double t, double h) {
  return (f(t - 2 * h) - 8.0 * f(t - h) + 8.0 * f(t + h) - f(t + 2 * h)) / (12.0 * h);
}

std::vector<std::pair<std::string, ReferencePath>> all_paths() {
  std::vector<std::pair<std::string, ReferencePath>> paths;
  paths.emplace_back("hemisphere (paper)", ReferencePath(ccs::HemispherePathParams{}));
  ccs::HemispherePathParams hp;
  hp.radius = 0.025;
  hp.centre = {0.001, -0.002, -0.075};
  hp.sigma_centre = 50 * kDeg;
  hp.sigma_amplitude = 8 * kDeg;
  hp.sigma_rate = 3.0;
  hp.sigma_phase = 0.7;
  hp.omega_start = -1.1;
  hp.omega_rate = -0.5;
  hp.gamma = 0.3;
  hp.duration = 10.0;
  paths.emplace_back("hemisphere (phases, reversed omega)", ReferencePath(hp));
  ccs::LinePathParams lp;
  lp.start = {0.001, 0.002, -0.06};
  lp.end = {-0.004, 0.007, -0.05};
  lp.speed = 0.02;
  lp.euler = {0.1, 0.4, -0.2};
  paths.emplace_back("line", ReferencePath(lp));
  ccs::CirclePathParams cp;
  cp.centre = {0.02, -0.01, -0.07};
  cp.normal = {0.3, -0.2, 1.0};
  cp.start_direction = {0.0, 1.0, 0.2};
  cp.radius = 0.004;
  cp.speed = 0.015;
  cp.duration = 3.0;
  paths.emplace_back("circle (tilted)", ReferencePath(cp));
  ccs::HelixPathParams xp;
  xp.centre = {-0.01, 0.0, -0.08};
  xp.axis = {-0.2, 0.5, 1.0};
  xp.radius = 0.006;
  xp.pitch = -0.003;
  xp.speed = 0.012;
  xp.duration = 4.0;
  paths.emplace_back("helix (tilted, descending)", ReferencePath(xp));
  paths.emplace_back("figure eight (default)", ReferencePath(ccs::FigureEightPathParams{}));
  ccs::FigureEightPathParams fp;
  fp.centre = {0.01, -0.005, -0.07};
  fp.size = 0.004;
  fp.normal = {0.2, -0.4, 1.0};
  fp.major_direction = {1.0, 0.3, 0.0};
  fp.period = 3.0;
  fp.phase = 0.4;
  fp.duration = 6.0;
  fp.euler = {0.2, 0.5, -0.1};
  paths.emplace_back("figure eight (tilted, phase)", ReferencePath(fp));
  return paths;
}

}  // namespace

TEST_CASE("every path's analytic derivatives up to the fourth match central differences",
          "[paths]") {
  for (const auto& [name, path] : all_paths()) {
    INFO(name);
    // Scale of each derivative over the path, for a relative test where a component is ~0.
    std::array<double, 5> scale{};
    for (int i = 0; i <= 200; ++i) {
      const PathSample s = path.sample(path.duration() * i / 200.0);
      for (int k = 0; k < 5; ++k) scale[k] = std::max(scale[k], deriv(s, k).norm());
    }
    const double h = 1e-4;  // s; truncation (h w)^4 / 30 < 1e-14 for w <= 5 rad/s
    for (int i = 1; i < 40; ++i) {
      const double t = path.duration() * i / 40.0;
      const PathSample s = path.sample(t);
      CHECK(s.t == t);
      for (int k = 1; k < 5; ++k) {
        if (scale[k] == 0.0) {
          CHECK(deriv(s, k).norm() == 0.0);
          continue;
        }
        const Eigen::Vector3d fd =
            central_difference([&](double tt) { return deriv(path.sample(tt), k - 1); }, t, h);
        INFO("t = " << t << ", derivative " << k);
        // Rounding of the differenced values: ~eps scale[k-1] / h.
        const double tol = 1e-10 * scale[k] + 1e-15 * scale[k - 1] / h;
        CHECK((fd - deriv(s, k)).norm() <= tol);
      }
      // Pose derivatives.
      const Eigen::Vector3d fd1 =
          central_difference([&](double tt) { return path.sample(tt).euler; }, t, h);
      const Eigen::Vector3d fd2 =
          central_difference([&](double tt) { return path.sample(tt).euler_dot; }, t, h);
      CHECK((fd1 - s.euler_dot).norm() <= 1e-10 * (1.0 + s.euler_dot.norm()));
      CHECK((fd2 - s.euler_ddot).norm() <= 1e-10 * (1.0 + s.euler_ddot.norm()));
      CHECK(s.pose().head<3>() == s.p);
      CHECK(s.pose().tail<3>() == s.euler);
      CHECK(s.pose_dot().tail<3>() == s.euler_dot);
      CHECK(s.pose_ddot().head<3>() == s.a);
    }
  }
}

TEST_CASE("hemisphere path satisfies Eq. 56: tip on the sphere, tool axis along the radius",
          "[paths]") {
  const ccs::HemispherePathParams q;
  const ccs::HemispherePath path(q);
  CHECK(path.duration() == 20.0);
  for (int i = 0; i <= 400; ++i) {
    const double t = 20.0 * i / 400.0;
    const PathSample s = path.sample(t);
    const double sigma = path.sigma(t);
    CHECK(sigma >= 35 * kDeg - 1e-15);
    CHECK(sigma <= 55 * kDeg + 1e-15);
    CHECK(std::abs(sigma - (kPi / 4 + kPi / 18 * std::sin(1.5 * kPi * t))) <= 1e-15);  // Eq. 57
    CHECK(std::abs((s.p - q.centre).norm() - 0.030) <= 1e-16);
    CHECK(s.p.z() > q.centre.z());  // upper hemisphere
    CHECK(std::abs(s.euler(0) - 0.1 * kPi * t) <= 1e-15);
    CHECK(std::abs(s.euler(1) - (kPi / 2 - sigma)) <= 1e-15);
    CHECK(s.euler(2) == 0.0);
    // R = Rz(alpha) Ry(beta) Rz(gamma); the tool axis R e_z is the outward sphere normal.
    const Eigen::Matrix3d R = (Eigen::AngleAxisd(s.euler(0), Eigen::Vector3d::UnitZ()) *
                               Eigen::AngleAxisd(s.euler(1), Eigen::Vector3d::UnitY()) *
                               Eigen::AngleAxisd(s.euler(2), Eigen::Vector3d::UnitZ()))
                                  .toRotationMatrix();
    CHECK((R.col(2) - (s.p - q.centre) / 0.030).norm() <= 1e-14);
  }
  // One revolution of omega closes the path smoothly.
  const PathSample s0 = path.sample(0.0), s1 = path.sample(20.0);
  CHECK((s0.p - s1.p).norm() <= 1e-15);
  CHECK((s0.v - s1.v).norm() <= 1e-15);
}

TEST_CASE("line, circle and helix segments have their stated geometry and constant speed",
          "[paths]") {
  ccs::LinePathParams lp;
  lp.start = {0.0, 0.0, -0.05};
  lp.end = {0.003, -0.004, -0.05};
  lp.speed = 0.01;
  const ReferencePath line(lp);
  CHECK(line.kind() == ccs::PathKind::line);
  CHECK(std::abs(line.duration() - 0.5) <= 1e-15);
  CHECK((line.sample(line.duration()).p - lp.end).norm() <= 1e-16);
  CHECK(line.sample(0.2).euler == lp.euler);

  ccs::CirclePathParams cp;
  cp.centre = {0.01, 0.0, -0.06};
  cp.normal = {0.0, 0.0, 2.0};
  cp.start_direction = {1.0, 0.0, 0.5};  // projected onto the plane
  cp.radius = 0.005;
  cp.speed = 0.02;
  const ReferencePath circle(cp);
  CHECK(circle.kind() == ccs::PathKind::circle);
  CHECK((circle.sample(0.0).p - (cp.centre + Eigen::Vector3d(0.005, 0, 0))).norm() <= 1e-17);
  // Counter-clockwise about +z: starts moving along +y.
  CHECK(circle.sample(0.0).v.normalized().isApprox(Eigen::Vector3d::UnitY(), 1e-15));
  for (int i = 0; i < 50; ++i) {
    const PathSample s = circle.sample(0.1 * i);
    CHECK(std::abs((s.p - cp.centre).norm() - cp.radius) <= 1e-17);
    CHECK(std::abs(s.p.z() - cp.centre.z()) <= 1e-17);
    CHECK(std::abs(s.v.norm() - cp.speed) <= 1e-17);
  }

  ccs::HelixPathParams xp;
  xp.radius = 0.004;
  xp.pitch = 0.001;
  xp.speed = 0.01;
  const ccs::HelixPath helix(xp);
  const double turn = 2 * kPi / helix.angular_rate();
  const PathSample a = helix.sample(0.3), b = helix.sample(0.3 + turn);
  CHECK(((b.p - a.p) - Eigen::Vector3d(0, 0, 0.001)).norm() <= 1e-16);
  for (int i = 0; i < 50; ++i) CHECK(std::abs(helix.sample(0.1 * i).v.norm() - 0.01) <= 1e-17);
}

TEST_CASE(
    "figure eight is the lemniscate of Gerono in its plane, closed, with inflections at the "
    "centre and its stated speed range and minimum radius",
    "[paths]") {
  ccs::FigureEightPathParams q;
  q.centre = {0.01, 0.0, -0.06};
  q.normal = {0.0, 0.0, 3.0};
  q.major_direction = {1.0, 0.0, 0.4};  // projected onto the plane: +x
  q.size = 0.004;
  q.period = 2.0;
  q.duration = 4.0;
  q.euler = {0.1, 0.7, 0.0};
  const ReferencePath path(q);
  CHECK(path.kind() == ccs::PathKind::figure_eight);
  CHECK(std::string(ccs::to_string(path.kind())) == "figure_eight");
  CHECK(path.duration() == 4.0);
  const auto& eight = std::get<ccs::FigureEightPath>(path.impl());
  CHECK((eight.plane_normal() - Eigen::Vector3d::UnitZ()).norm() <= 1e-16);
  const double w = kPi;  // 2 pi / period
  for (int i = 0; i <= 400; ++i) {
    const double t = 4.0 * i / 400.0;
    const PathSample s = path.sample(t);
    const double th = eight.angle(t);
    CHECK(std::abs(th - w * t) <= 1e-15 * (1.0 + th));
    const Eigen::Vector3d d = s.p - q.centre;
    const double floor = 4 * std::numeric_limits<double>::epsilon() * 0.06;  // |p| ~ 0.06 m
    CHECK(std::abs(d.z()) <= floor);                                         // in its plane
    CHECK(std::abs(d.x() - 0.004 * std::sin(th)) <= floor);                  // along e1
    CHECK(std::abs(d.y() - 0.002 * std::sin(2 * th)) <= floor);              // along e2
    CHECK(std::abs(d.y() - d.x() * std::cos(th)) <= floor);                  // y = x cos th
    CHECK(s.euler == q.euler);
    CHECK(s.euler_dot.isZero());
    CHECK(s.frame_rule == ccs::FrameRule::axis);
    CHECK(s.frame_axis == eight.plane_normal());
    // |v| = size w sqrt(cos^2 th + cos^2 2 th).
    CHECK(std::abs(s.v.norm() - 0.004 * w * std::hypot(std::cos(th), std::cos(2 * th))) <= 1e-17);
  }
  // Inflections at th = 0 and pi: at the centre, v x a = 0, moving along (+-e1 + e2) / sqrt(2).
  for (const double t : {0.0, 1.0, 2.0}) {
    const PathSample s = path.sample(t);
    CHECK((s.p - q.centre).norm() <= 1e-17);
    CHECK(s.v.cross(s.a).norm() <= 1e-18);
    const double sx = (t == 1.0) ? -1.0 : 1.0;
    CHECK((s.v.normalized() - Eigen::Vector3d(sx, 1.0, 0.0).normalized()).norm() <= 1e-15);
  }
  // The signed curvature about e3 changes sign there: clockwise on the +e1 lobe.
  auto signed_curvature = [&](double t) {
    const PathSample s = path.sample(t);
    return s.v.cross(s.a).z() / std::pow(s.v.norm(), 3);
  };
  CHECK(signed_curvature(0.5) < 0.0);
  CHECK(signed_curvature(1.5) > 0.0);
  CHECK(signed_curvature(-0.01) * signed_curvature(0.01) < 0.0);
  // Closed: one period later the same point and velocity.
  CHECK((path.sample(2.0).p - path.sample(0.0).p).norm() <= 1e-17);
  CHECK((path.sample(2.3).v - path.sample(0.3).v).norm() <= 1e-16);
  // Speed between size w sqrt(7) / 4 and size w sqrt(2); radius of curvature size at the tips,
  // smallest 0.20876 size at |cos th| = 0.62164 (independent dense scan of the closed form
  // rho = size (cos^2 th + cos^2 2 th)^1.5 / |sin th (2 sin^2 th - 3)|).
  const ccs::SpeedRange r = ccs::speed_range(path);
  CHECK(std::abs(r.min.value - 0.004 * w * std::sqrt(7.0) / 4.0) <= 1e-14);
  CHECK(std::abs(r.max.value - 0.004 * w * std::sqrt(2.0)) <= 1e-14);
  const ccs::PathExtremum m = ccs::min_radius_of_curvature(path);
  CHECK(std::abs(ccs::radius_of_curvature(path.sample(0.5)) - 0.004) <= 1e-15);  // th = pi/2
  CHECK(std::abs(m.value - 0.20875565445 * 0.004) <= 1e-12 * 0.004);
  CHECK(std::abs(std::abs(std::cos(eight.angle(m.t))) - 0.62163678566) <= 1e-6);
  CHECK(std::isinf(ccs::radius_of_curvature(path.sample(0.0))));
  // Defaults: 5 mm, 4 s: 11.1 mm/s through the centre, 5.2 mm/s slowest.
  const ReferencePath d(ccs::FigureEightPathParams{});
  CHECK(std::abs(ccs::speed_range(d).max.value - 0.005 * kPi / 2 * std::sqrt(2.0)) <= 1e-14);
  CHECK(d.duration() == 4.0);
}

TEST_CASE("hemisphere speed range covers the paper's cutting-speed range (Fig. 6b)", "[paths]") {
  const ReferencePath path(ccs::HemispherePathParams{});
  const ccs::SpeedRange r = ccs::speed_range(path);
  // Independent: |v|^2 = R^2 (sigma_dot^2 + cos^2 sigma omega_dot^2); the minimum is where
  // sigma_dot = 0 at sigma = 55 deg: R omega_dot cos(55 deg).
  CHECK(std::abs(r.min.value - 0.030 * 0.1 * kPi * std::cos(55 * kDeg)) <= 1e-15);
  // The maximum against a dense brute-force scan (spacing 1e-5 s).
  double vmax = 0.0;
  for (int i = 0; i <= 2000000; ++i) vmax = std::max(vmax, path.sample(1e-5 * i).v.norm());
  CHECK(r.max.value >= vmax);
  CHECK(r.max.value - vmax <= 1e-12);
  // Measured: 5.406 mm/s .. 25.560 mm/s. The paper's range 4.17 .. 25.00 mm/s: the path
  // reaches its top (within 2.5 %) and its lower part; it does not go below 5.4 mm/s.
  INFO("speed range " << r.min.value * 1e3 << " .. " << r.max.value * 1e3 << " mm/s");
  CHECK(r.min.value > 4.17e-3);
  CHECK(r.min.value < 6e-3);
  CHECK(std::abs(r.max.value - 25.0e-3) <= 0.025 * 25.0e-3);
  CHECK_THROWS_AS(ccs::speed_range(path, 2), ccs::InputError);
}

TEST_CASE("hemisphere minimum radius of curvature is of the paper's order (~200 um)", "[paths]") {
  const ReferencePath path(ccs::HemispherePathParams{});
  const ccs::PathExtremum m = ccs::min_radius_of_curvature(path);
  double brute = 1e9;
  for (int i = 0; i <= 2000000; ++i)
    brute = std::min(brute, ccs::radius_of_curvature(path.sample(1e-5 * i)));
  CHECK(m.value <= brute * (1.0 + 4 * std::numeric_limits<double>::epsilon()));
  CHECK(brute - m.value <= 1e-9 * brute);
  // Measured 254.4 um, at the top turning points sigma = 55 deg (t = 1/3 + 4k/3 s).
  INFO("min radius of curvature " << m.value * 1e6 << " um at t = " << m.t);
  CHECK(m.value > 150e-6);
  CHECK(m.value < 300e-6);
  const double sigma = std::get<ccs::HemispherePath>(path.impl()).sigma(m.t);
  CHECK(std::abs(sigma - 55 * kDeg) <= 1e-6);
  // Straight line: infinite.
  CHECK(std::isinf(ccs::min_radius_of_curvature(ReferencePath(ccs::LinePathParams{})).value));
  // Circle: its radius.
  ccs::CirclePathParams cp;
  cp.radius = 0.002;
  CHECK(std::abs(ccs::min_radius_of_curvature(ReferencePath(cp)).value - 0.002) <= 1e-17);
}

TEST_CASE("bad path parameters throw InputError naming the parameter", "[paths]") {
  using ccs::InputError;
  auto hemi = [](auto edit) {
    ccs::HemispherePathParams q;
    edit(q);
    return ReferencePath(q);
  };
  CHECK_THROWS_WITH(hemi([](auto& q) { q.radius = -0.03; }),
                    Contains("radius must be a finite number > 0, found -0.03 m"));
  CHECK_THROWS_AS(hemi([](auto& q) { q.radius = -0.03; }), InputError);
  CHECK_THROWS_WITH(hemi([](auto& q) { q.sigma_centre = 80 * kDeg; }),
                    Contains("must stay inside (0, 90) deg"));
  CHECK_THROWS_AS(hemi([](auto& q) { q.sigma_centre = 80 * kDeg; }), InputError);
  CHECK_THROWS_WITH(hemi([](auto& q) { q.sigma_centre = 5 * kDeg; }), Contains("spans [-5"));
  CHECK_THROWS_AS(hemi([](auto& q) { q.sigma_amplitude = -0.1; }), InputError);
  CHECK_THROWS_WITH(hemi([](auto& q) { q.omega_rate = 0.0; }),
                    Contains("omega_rate must be non-zero"));
  CHECK_THROWS_AS(hemi([](auto& q) { q.duration = 0.0; }), InputError);
  CHECK_THROWS_AS(hemi([](auto& q) { q.centre.x() = std::nan(""); }), InputError);

  ccs::LinePathParams lp;
  lp.speed = 0.0;
  CHECK_THROWS_WITH(ReferencePath(lp), Contains("line path: speed must be a finite number > 0"));
  lp.speed = 0.01;
  lp.end = lp.start;
  CHECK_THROWS_WITH(ReferencePath(lp), Contains("start and end must differ"));

  ccs::CirclePathParams cp;
  cp.radius = -1.0;
  CHECK_THROWS_WITH(ReferencePath(cp), Contains("circle path: radius must be a finite number > 0"));
  cp.radius = 0.01;
  cp.speed = 0.0;
  CHECK_THROWS_WITH(ReferencePath(cp), Contains("circle path: speed"));
  cp.speed = 0.01;
  cp.start_direction = {0, 0, 3};
  CHECK_THROWS_WITH(ReferencePath(cp), Contains("parallel to the axis/normal"));
  cp.start_direction = {1, 0, 0};
  cp.normal = Eigen::Vector3d::Zero();
  CHECK_THROWS_WITH(ReferencePath(cp), Contains("normal must be a non-zero vector"));

  ccs::HelixPathParams xp;
  xp.speed = -0.01;
  CHECK_THROWS_AS(ReferencePath(xp), InputError);
  xp.speed = 0.01;
  xp.pitch = std::numeric_limits<double>::infinity();
  CHECK_THROWS_WITH(ReferencePath(xp), Contains("helix path: pitch must be a finite number"));
  xp.pitch = 2 * kPi * 1.1e5 * xp.radius;
  CHECK_THROWS_WITH(ReferencePath(xp), Contains("too steep"));
  xp.pitch = 2 * kPi * 0.9e5 * xp.radius;
  CHECK_NOTHROW(ReferencePath(xp));

  CHECK_THROWS_WITH(hemi([](auto& q) { q.radius = 1.0; }), Contains("radius must be < 1 m"));

  auto eight = [](auto edit) {
    ccs::FigureEightPathParams q;
    edit(q);
    return ReferencePath(q);
  };
  CHECK_THROWS_WITH(eight([](auto& q) { q.size = 0.0; }),
                    Contains("figure-eight path: size must be a finite number > 0, found 0 m"));
  CHECK_THROWS_WITH(eight([](auto& q) { q.period = -1.0; }),
                    Contains("figure-eight path: period must be a finite number > 0"));
  CHECK_THROWS_WITH(eight([](auto& q) { q.duration = 0.0; }),
                    Contains("figure-eight path: duration must be a finite number > 0"));
  CHECK_THROWS_WITH(eight([](auto& q) { q.phase = std::nan(""); }),
                    Contains("figure-eight path: phase must be a finite number"));
  CHECK_THROWS_WITH(eight([](auto& q) { q.centre.y() = std::nan(""); }),
                    Contains("figure-eight path: centre must be finite"));
  CHECK_THROWS_WITH(eight([](auto& q) { q.euler.x() = INFINITY; }),
                    Contains("figure-eight path: euler must be finite"));
  CHECK_THROWS_WITH(eight([](auto& q) { q.normal = Eigen::Vector3d::Zero(); }),
                    Contains("figure-eight path: normal must be a non-zero vector"));
  CHECK_THROWS_WITH(eight([](auto& q) {
                      q.major_direction = {0.0, 0.0, -2.0};
                    }),
                    Contains("major_direction (0, 0, -2) is parallel to the normal"));
  CHECK_THROWS_AS(eight([](auto& q) { q.size = -1.0; }), InputError);
}

TEST_CASE(
    "position(t) and sample_to_acceleration(t) are sample(t)'s p, v, a bit for bit on every path") {
  for (const auto& [name, path] : all_paths()) {
    INFO(name);
    const double T = path.duration();
    int differ = 0;
    for (int i = 0; i <= 20000; ++i) {
      // Uniform over the path, plus points a few ulps apart near t = 0 and t = T.
      const double t =
          i <= 10000 ? T * i / 10000.0 : (i % 2 ? std::nextafter(T, 0.0) : 1e-300 * (i - 10000));
      const PathSample full = path.sample(t), pva = path.sample_to_acceleration(t);
      const Eigen::Vector3d p = path.position(t), q = full.p;
      if (!(p == q) || !(pva.p == full.p) || !(pva.v == full.v) || !(pva.a == full.a) ||
          pva.t != full.t) {
        ++differ;
        UNSCOPED_INFO("t = " << t << ": position " << p.transpose() << ", sample "
                             << q.transpose());
      }
    }
    CHECK(differ == 0);
  }
}

TEST_CASE(
    "anchored path samples along a trajectory are the plain ones to a few eps of each "
    "derivative's size",
    "[paths]") {
  // The servo tick's reference (sample) and the closest-point tracking (sample_to_acceleration)
  // take the hemisphere's trig from a PathAnchor (support/near_trig.h); along the paper's path at
  // 50 kHz and across jumps (new anchors), every field against the plain sample.
  const ReferencePath path(ccs::HemispherePathParams{});
  const double eps = std::numeric_limits<double>::epsilon();
  ccs::PathAnchor a4, a2;
  double worst = 0.0;
  const auto rel = [](const Eigen::Vector3d& u, const Eigen::Vector3d& v) {
    const double scale = std::max(v.norm(), 1e-300);
    return (u - v).cwiseAbs().maxCoeff() / scale;
  };
  for (int k = 0; k < 100000; ++k) {
    const double t = k % 5000 == 4999 ? 0.37 * (k / 5000) : 2e-5 * k;
    const PathSample plain = path.sample(t), anchored = path.sample(t, a4);
    const PathSample plain2 = path.sample_to_acceleration(t),
                     anchored2 = path.sample_to_acceleration(t, a2);
    const Eigen::Vector3d centre = ccs::HemispherePathParams{}.centre;
    worst = std::max({worst, rel(anchored.p - centre, plain.p - centre), rel(anchored.v, plain.v),
                      rel(anchored.a, plain.a), rel(anchored.j, plain.j),
                      rel(anchored.snap, plain.snap), rel(anchored.euler, plain.euler),
                      rel(anchored.euler_dot, plain.euler_dot), rel(anchored2.p, plain2.p),
                      rel(anchored2.v, plain2.v), rel(anchored2.a, plain2.a)});
  }
  INFO("worst difference: " << worst / eps << " eps of the vector's size");
  CHECK(worst <= 8.0 * eps);
  // Other kinds ignore the anchor: the same bits.
  ccs::PathAnchor unused;
  const ReferencePath line(ccs::LinePathParams{});
  CHECK(line.sample(0.3, unused).p == line.sample(0.3).p);
  CHECK(!unused.phase.valid);
}

TEST_CASE("ReferencePath::identical: the same kind and every parameter bit for bit") {
  using namespace ccs;
  HemispherePathParams h;
  LinePathParams l;
  CirclePathParams c;
  HelixPathParams x;
  FigureEightPathParams f;
  const std::vector<ReferencePath> paths = {ReferencePath(h), ReferencePath(l), ReferencePath(c),
                                            ReferencePath(x), ReferencePath(f)};
  for (std::size_t i = 0; i < paths.size(); ++i)
    for (std::size_t j = 0; j < paths.size(); ++j) CHECK(paths[i].identical(paths[j]) == (i == j));
  CHECK(ReferencePath(h).identical(ReferencePath(h)));  // another object, the same values
  // One ulp of any one parameter, or the sign of a zero, makes another path.
  const auto ulp = [](double v) { return std::nextafter(v, 1e300); };
  std::vector<HemispherePathParams> hs(12, h);
  hs[0].radius = ulp(h.radius);
  hs[1].centre.x() = ulp(h.centre.x());
  hs[2].centre.y() = ulp(h.centre.y());
  hs[3].centre.z() = ulp(h.centre.z());
  hs[4].sigma_centre = ulp(h.sigma_centre);
  hs[5].sigma_amplitude = ulp(h.sigma_amplitude);
  hs[6].sigma_rate = ulp(h.sigma_rate);
  hs[7].sigma_phase = -0.0;
  hs[8].omega_start = -0.0;
  hs[9].omega_rate = ulp(h.omega_rate);
  hs[10].gamma = -0.0;
  hs[11].duration = ulp(h.duration);
  for (const auto& p : hs) CHECK_FALSE(ReferencePath(p).identical(paths[0]));
  std::vector<HelixPathParams> xs(8, x);
  xs[0].centre.y() = ulp(x.centre.y());
  xs[1].radius = ulp(x.radius);
  xs[2].axis.y() = 1e-3;
  xs[3].start_direction.z() = 1e-3;
  xs[4].pitch = ulp(x.pitch);
  xs[5].speed = ulp(x.speed);
  xs[6].duration = ulp(x.duration);
  xs[7].euler.z() = ulp(x.euler.z());
  for (const auto& p : xs) CHECK_FALSE(ReferencePath(p).identical(paths[3]));
  std::vector<LinePathParams> ls(4, l);
  ls[0].start.y() = ulp(l.start.y());
  ls[1].end.x() = ulp(l.end.x());
  ls[2].speed = ulp(l.speed);
  ls[3].euler.x() = -0.0;
  for (const auto& p : ls) CHECK_FALSE(ReferencePath(p).identical(paths[1]));
  std::vector<FigureEightPathParams> fs(8, f);
  fs[0].centre.x() = -0.0;
  fs[1].size = ulp(f.size);
  fs[2].normal.x() = 1e-3;
  fs[3].major_direction.z() = 1e-3;
  fs[4].period = ulp(f.period);
  fs[5].phase = -0.0;
  fs[6].duration = ulp(f.duration);
  fs[7].euler.y() = ulp(f.euler.y());
  for (const auto& p : fs) CHECK_FALSE(ReferencePath(p).identical(paths[4]));
  // A circle is a helix inside, but not the helix with the same numbers.
  CirclePathParams c2 = c;
  c2.radius = ulp(c.radius);
  CHECK_FALSE(ReferencePath(c2).identical(paths[2]));
}
