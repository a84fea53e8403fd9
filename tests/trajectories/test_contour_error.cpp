// Tests of the contour/lag error: the circular approximation (Eqs. 30-37) against the true
// contour error on circles and lines (where it is exact), the paper's literal Eqs. 31-36, the
// closest-point search against brute force on the hemisphere, and that the search stays on
// its branch where the path comes back near itself.

#include <Eigen/Geometry>
#include <catch2/catch.hpp>
#include <cmath>
#include <limits>
#include <random>

#include "plant_models/errors.h"
#include "trajectories/contour_error.h"

namespace {

using ccs::CircularContourError;
using ccs::ClosestPoint;
using ccs::ClosestPointStatus;
using ccs::FrenetFrame;
using ccs::PathSample;
using ccs::ReferencePath;

constexpr double kPi = 3.14159265358979323846;
constexpr double kEps = std::numeric_limits<double>::epsilon();

ReferencePath tilted_circle() {
  ccs::CirclePathParams cp;
  cp.centre = {0.02, -0.01, -0.07};
  cp.normal = {0.3, -0.2, 1.0};
  cp.radius = 0.01;
  cp.speed = 0.02;
  cp.duration = 5.0;
  return ReferencePath(cp);
}

// Unit directions in Frenet coordinates: the axes both ways, diagonals, and a few others.
std::vector<Eigen::Vector3d> frenet_directions() {
  std::vector<Eigen::Vector3d> d = {{1, 0, 0},  {-1, 0, 0},   {0, 1, 0},        {0, -1, 0},
                                    {0, 0, 1},  {0, 0, -1},   {1, 1, 0},        {-1, 1, 0},
                                    {1, -1, 1}, {-1, -1, -1}, {0.2, 0.9, -0.4}, {-3, 0.1, 0.5}};
  for (auto& x : d) x.normalize();
  return d;
}

// Rounding floor of a distance between points stored in double: a few ulps of the coordinates.
double position_floor(const Eigen::Vector3d& p) { return 4.0 * kEps * p.cwiseAbs().maxCoeff(); }

// A helix whose turns are 0.2 mm apart: from 0.6 pitch above a point the next turn is nearer.
ccs::HelixPathParams fine_pitch_helix() {
  ccs::HelixPathParams xp;
  xp.radius = 0.005;
  xp.pitch = 2e-4;
  xp.speed = 0.02;
  xp.duration = 10.0;
  return xp;
}

}  // namespace

TEST_CASE("on a circle the circular approximation equals the true contour error", "[contour]") {
  const ReferencePath circle = tilted_circle();
  for (double delta : {1e-7, 1e-6, 1e-5, 1e-4}) {
    for (int k = 0; k < 6; ++k) {
      const double t0 = 0.4 + 0.7 * k;
      const PathSample s = circle.sample(t0);
      const FrenetFrame f = ccs::frenet_frame(s);
      for (const Eigen::Vector3d& dir : frenet_directions()) {
        const Eigen::Vector3d x_E = s.p + delta * (f.F * dir);
        const CircularContourError c = ccs::circular_contour_error(s, f, x_E);
        const ClosestPoint cp = ccs::closest_point(circle, x_E, t0);
        REQUIRE(c.status == ccs::CircularStatus::ok);
        REQUIRE(cp.status == ClosestPointStatus::interior);
        INFO("delta " << delta << " dir " << dir.transpose() << " t0 " << t0);
        // 1e-12 relative, down to the rounding floor of the coordinates (|p| ~ 0.08 m: the
        // floor is 7e-17 m, i.e. it dominates below ~7e-5 m).
        const double err = std::abs(c.contour_circle - cp.distance);
        CHECK(err <= 1e-12 * cp.distance + position_floor(s.p));
        // Arc-length lag rho theta = speed (t0 - t*); t* is resolved to 4 eps max(T, 1 s).
        CHECK(std::abs(c.eps_circle.x() - 0.02 * (t0 - cp.t)) <=
              1e-12 * delta + 0.02 * 8 * kEps * circle.duration() + position_floor(s.p));
        // Binormal component is exact for any path.
        CHECK(std::abs(c.eps.z() + delta * dir.z()) <= 4 * kEps * delta + position_floor(s.p));
        // eps = F'^T e is a rotation of e.
        CHECK(std::abs(c.eps.norm() - delta) <= 8 * kEps * delta + position_floor(s.p));
      }
    }
  }
  // Pure-lag offsets give tiny true distances (delta^2 / 2 rho), where only the floor applies.
  // Measured (x86-64, -O2): worst relative 9.5e-13 for distances >= 1e-5 m, absolute worst
  // 1e-17 m = 0.7 ulp of the coordinates.
}

TEST_CASE("Eq. 36's contour error exceeds the circle distance by rho (1 - cos theta)",
          "[contour]") {
  const ReferencePath circle = tilted_circle();
  const PathSample s = circle.sample(1.3);
  const FrenetFrame f = ccs::frenet_frame(s);
  for (const Eigen::Vector3d& dir : frenet_directions()) {
    for (double delta : {1e-6, 1e-4, 2e-3}) {
      const Eigen::Vector3d x_E = s.p + delta * (f.F * dir);
      const CircularContourError c = ccs::circular_contour_error(s, f, x_E);
      const double excess = 2.0 * c.rho * std::pow(std::sin(0.5 * c.theta), 2);
      CHECK(excess >= 0.0);
      CHECK(std::abs(c.eps.y() - c.eps_circle.y() - excess) <=
            1e-12 * std::abs(c.eps.y()) + 8 * kEps * delta);
      if (dir.x() == 0.0) {  // no lag: theta = 0 (up to rounding of x_E) and Eq. 37 is exact
        CHECK(std::abs(c.theta) <= position_floor(s.p) / c.rho);
        CHECK(std::abs(c.contour - c.contour_circle) <= 4 * kEps * delta + position_floor(s.p));
      }
    }
  }
}

TEST_CASE("circular approximation follows the paper's Eqs. 31-36 step by step", "[contour]") {
  // Literal Eqs. 31-36 (acos in Eq. 33) for tool points in the t-n plane behind the reference,
  // where Eq. 33's unsigned angle has the right sign.
  const ReferencePath circle = tilted_circle();
  const PathSample s = circle.sample(2.1);
  const FrenetFrame f = ccs::frenet_frame(s);
  for (const auto& local :
       {Eigen::Vector3d(-0.003, 0.002, 0.0), Eigen::Vector3d(-0.004, -0.001, 0.0),
        Eigen::Vector3d(-0.0005, 0.0003, 0.0)}) {
    const Eigen::Vector3d x_E = s.p + f.F * local;
    const Eigen::Vector3d p_circ = s.p + f.rho * f.n();        // Eq. 31
    const Eigen::Vector3d v_xc = (p_circ - x_E).normalized();  // Eq. 32
    const double theta = std::acos(v_xc.dot(f.n()));           // Eq. 33
    Eigen::Matrix3d R;                                         // Eq. 34
    R << std::cos(-theta), -std::sin(-theta), 0, std::sin(-theta), std::cos(-theta), 0, 0, 0, 1;
    const Eigen::Matrix3d Fr = f.F * R;                        // Eq. 35
    const Eigen::Vector3d eps = Fr.transpose() * (s.p - x_E);  // Eq. 36
    const CircularContourError c = ccs::circular_contour_error(s, f, x_E);
    CHECK((c.p_circ - p_circ).norm() <= 1e-15);
    CHECK(std::abs(c.theta - theta) <= 1e-12);
    CHECK((c.F_rot - Fr).norm() <= 1e-12);
    CHECK((c.eps - eps).norm() <= 1e-12 * eps.norm());
    CHECK(std::abs(c.contour - std::hypot(eps.y(), eps.z())) <= 1e-12 * eps.norm());  // Eq. 37
    CHECK(std::abs(c.lag - std::abs(eps.x())) <= 1e-12 * eps.norm());
    CHECK((c.F_rot.col(1) - v_xc).norm() <= 1e-12);  // n' aligned with v_XC
  }
}

TEST_CASE("on a straight line the circular approximation is the distance to the line",
          "[contour]") {
  ccs::LinePathParams lp;
  lp.start = {0.001, 0.0, -0.05};
  lp.end = {0.01, 0.004, -0.045};
  const ReferencePath line(lp);
  std::mt19937 rng(7);
  std::normal_distribution<double> nd;
  for (int i = 0; i < 50; ++i) {
    const double t0 = 0.1 + 0.01 * i;
    const PathSample s = line.sample(t0);
    const FrenetFrame f = ccs::frenet_frame(s);
    const Eigen::Vector3d x_E = s.p + 1e-5 * Eigen::Vector3d(nd(rng), nd(rng), nd(rng));
    const CircularContourError c = ccs::circular_contour_error(s, f, x_E);
    const ClosestPoint cp = ccs::closest_point(line, x_E, t0);
    CHECK(c.status == ccs::CircularStatus::straight);
    CHECK(std::isnan(c.p_circ.x()));
    CHECK(std::abs(c.contour - cp.distance) <= 1e-12 * cp.distance + position_floor(s.p));
    CHECK(c.contour == c.contour_circle);
  }
}

TEST_CASE("on the hemisphere the approximation is exact without lag and second order with it",
          "[contour]") {
  const ReferencePath path(ccs::HemispherePathParams{});
  for (int i = 0; i < 40; ++i) {
    const double t0 = 0.25 + 0.49 * i;
    const PathSample s = path.sample(t0);
    const FrenetFrame f = ccs::frenet_frame(s);
    for (double delta : {1e-7, 1e-6, 1e-5}) {
      // Offset in the normal plane: x_ref is the closest point, every estimate is exact.
      const Eigen::Vector3d off = delta * (0.6 * f.n() - 0.8 * f.b());
      const CircularContourError c0 = ccs::circular_contour_error(s, f, s.p + off);
      const ClosestPoint p0 = ccs::closest_point(path, s.p + off, t0);
      CHECK(std::abs(p0.t - t0) <= 1e-9);
      CHECK(std::abs(c0.contour - p0.distance) <= 1e-12 * delta + position_floor(s.p));
      CHECK(std::abs(c0.contour_circle - p0.distance) <= 1e-12 * delta + position_floor(s.p));
      // With a lag equal to the offset: the osculating circle is off the path by O(lag^3).
      const Eigen::Vector3d lagged = s.p + off + delta * f.t();
      const CircularContourError c1 = ccs::circular_contour_error(s, f, lagged);
      const ClosestPoint p1 = ccs::closest_point(path, lagged, t0);
      // Leading term of |x_ref(t0 + tau) - circle(tau)|, tau = lag / |v|: tau^3 / 6 |j - j_c|
      // with |j_c| <= |v|^3 / rho^2 + 3 |v| |dv/dt| / rho (the circle's own third derivative).
      const double speed = s.v.norm(), tau = delta / speed;
      const double third_order = std::pow(tau, 3) / 6.0 *
                                 (s.j.norm() + std::pow(speed, 3) / (f.rho * f.rho) +
                                  3.0 * std::abs(s.a.dot(s.v)) / f.rho);
      CHECK(std::abs(c1.contour_circle - p1.distance) <= third_order + position_floor(s.p));
      // Eq. 36's signed eps_n exceeds the circle's by rho (1 - cos theta) ~ lag^2 / (2 rho);
      // this tool is inside the circle (d_n = 0.6 delta), so Eq. 37 under-estimates by
      // ~0.6 lag^2 / (2 rho).
      // From the construction (d_t, d_n) = (delta, 0.6 delta): theta = -atan2(delta, rho - d_n),
      // excess = rho (1 - cos theta) = 2 rho sin^2(theta / 2) ~ delta^2 / (2 rho).
      const double excess = c1.eps.y() - c1.eps_circle.y();
      const double th = std::atan2(delta, f.rho - 0.6 * delta);
      const double expected = 2.0 * f.rho * std::pow(std::sin(0.5 * th), 2);
      CHECK(std::abs(excess - expected) <= 1e-9 * expected + position_floor(s.p));
      CHECK(p1.distance - c1.contour >= 0.25 * delta * delta / f.rho);
    }
  }
}

TEST_CASE("closest-point search on the hemisphere matches a brute-force dense search",
          "[contour]") {
  const ReferencePath path(ccs::HemispherePathParams{});
  std::mt19937 rng(42);
  std::uniform_real_distribution<double> ut(0.2, 19.8), ulog(-7.0, -3.5), ulag(-0.01, 0.01);
  std::normal_distribution<double> nd;
  for (int i = 0; i < 24; ++i) {
    const double t_true = (i < 4) ? 1.0 / 3.0 + 4.0 * i / 3.0 : ut(rng);  // first: sharp turns
    const double dist = std::pow(10.0, ulog(rng));
    const Eigen::Vector3d dir = Eigen::Vector3d(nd(rng), nd(rng), nd(rng)).normalized();
    const Eigen::Vector3d x_E = path.sample(t_true).p + dist * dir;
    const double t_guess = t_true + ulag(rng);  // the reference runs ahead of or behind the tool
    const ClosestPoint cp = ccs::closest_point(path, x_E, t_guess);
    // Brute force on the window: a 1e-5 s grid, then a 1e-9 s grid around its best point.
    double best = std::numeric_limits<double>::infinity(), t_best = 0.0, vmax = 0.0;
    auto scan = [&](double lo, double step, int count) {
      for (int k = 0; k <= count; ++k) {
        const PathSample s = path.sample(lo + k * step);
        const double d = (x_E - s.p).norm();
        if (d < best) {
          best = d;
          t_best = lo + k * step;
        }
        vmax = std::max(vmax, s.v.norm());
      }
    };
    scan(t_guess - 0.05, 1e-5, 10000);
    const double h = 1e-9;
    scan(t_best - 2e-5, h, 40000);
    INFO("i " << i << " t_true " << t_true << " distance " << dist << " -> " << cp.distance);
    CHECK(cp.status == ClosestPointStatus::interior);
    CHECK(cp.distance <= best + position_floor(x_E));
    // Between grid points the distance can only be lower by (v h)^2 / d.
    CHECK(best - cp.distance <= std::pow(vmax * h, 2) / cp.distance + position_floor(x_E));
    CHECK(std::abs(cp.t - t_best) <= 2 * h + 1e-6 * dist / vmax);
    CHECK(cp.orthogonality <= 1e-6);
    CHECK((cp.vector - (x_E - cp.point)).norm() == 0.0);
    CHECK(cp.evaluations < 120);
  }
}

TEST_CASE("closest-point search stays on its branch where the path comes back near itself",
          "[contour]") {
  SECTION("fine-pitch helix: the next turn is nearer than the current one") {
    const ccs::HelixPathParams xp = fine_pitch_helix();
    const ccs::ReferencePath helix(xp);
    const double turn = 2 * kPi / std::get<ccs::HelixPath>(helix.impl()).angular_rate();
    const double t0 = 3.0;
    const Eigen::Vector3d x_E = helix.sample(t0).p + 0.6 * xp.pitch * Eigen::Vector3d::UnitZ();
    const ClosestPoint local = ccs::closest_point(helix, x_E, t0);
    CHECK(local.status == ClosestPointStatus::interior);
    CHECK(std::abs(local.t - t0) < 0.01);
    // Distance between neighbouring turns is pitch cos(helix angle) = pitch (1 - 2e-5) here.
    CHECK(std::abs(local.distance - 0.6 * xp.pitch) <= 1e-4 * xp.pitch);
    // The globally nearest point is on the next turn: a global search would have jumped.
    const ClosestPoint next = ccs::closest_point(helix, x_E, t0 + turn);
    CHECK(std::abs(next.distance - 0.4 * xp.pitch) <= 1e-4 * xp.pitch);
    CHECK(next.distance < local.distance);
  }
  SECTION("slow hemisphere: adjacent passes 0.2 mm apart") {
    ccs::HemispherePathParams q;
    q.omega_rate = 0.1 * kPi / 20.0;
    q.duration = 40.0;
    const ReferencePath path(q);
    // sigma = 45 deg going up at t = 0 and going down at t = 2/3 s: two passes, a few
    // tenths of a mm apart along the parallel.
    const PathSample up = path.sample(0.0 + 4.0 / 3.0 * 5),
                     down = path.sample(2.0 / 3.0 + 4.0 / 3.0 * 5);
    const double gap = (up.p - down.p).norm();
    REQUIRE(gap < 5e-4);
    const Eigen::Vector3d x_E = up.p + 0.6 * (down.p - up.p);
    const ClosestPoint local = ccs::closest_point(path, x_E, up.t);
    CHECK(local.status == ClosestPointStatus::interior);
    CHECK(std::abs(local.t - up.t) < 0.05);
    const ClosestPoint other = ccs::closest_point(path, x_E, down.t);
    CHECK(other.distance < local.distance);
  }
  SECTION("closed hemisphere path: near t = 0 the search does not wrap to t = 20 s") {
    const ReferencePath path(ccs::HemispherePathParams{});
    const PathSample s = path.sample(0.0);
    const FrenetFrame f = ccs::frenet_frame(s);
    const Eigen::Vector3d x_E = s.p - 2e-5 * f.t() + 1e-6 * f.n();  // behind the start
    const ClosestPoint cp = ccs::closest_point(path, x_E, 0.001);
    CHECK(cp.status == ClosestPointStatus::path_start);
    CHECK(cp.t == 0.0);
    CHECK(std::abs(cp.distance - (x_E - s.p).norm()) <= 1e-18);
  }
}

TEST_CASE("closest-point search reports a window edge and rejects bad input", "[contour]") {
  const ReferencePath path(ccs::HemispherePathParams{});
  const Eigen::Vector3d x_E = path.sample(5.2).p;
  const ClosestPoint cp = ccs::closest_point(path, x_E, 5.0);  // 0.2 s away, window 0.05 s
  CHECK(cp.status == ClosestPointStatus::window_edge);
  CHECK(std::abs(cp.t - 5.05) <= 1e-12);
  ccs::ClosestPointOptions wide;
  wide.window = 0.3;
  wide.samples = 101;
  const ClosestPoint ok = ccs::closest_point(path, x_E, 5.0, wide);
  CHECK(ok.status == ClosestPointStatus::interior);
  CHECK(std::abs(ok.t - 5.2) <= 1e-9);
  CHECK(ok.distance <= 1e-15);

  ccs::ClosestPointOptions bad;
  bad.window = 0.0;
  CHECK_THROWS_AS(ccs::closest_point(path, x_E, 5.0, bad), ccs::InputError);
  bad = {};
  bad.samples = 2;
  CHECK_THROWS_WITH(ccs::closest_point(path, x_E, 5.0, bad),
                    Catch::Matchers::Contains("samples must be >= 3, found 2"));
  CHECK_THROWS_AS(ccs::closest_point(path, Eigen::Vector3d(std::nan(""), 0, 0), 5.0),
                  ccs::InputError);
  CHECK_THROWS_AS(ccs::closest_point(path, x_E, std::numeric_limits<double>::infinity()),
                  ccs::InputError);
}

TEST_CASE(
    "the circular approximation does not depend on the orientation of the frame's normal plane",
    "[contour]") {
  // Figure eight, clockwise lobe: the path frame is the Frenet frame with n and b negated.
  ccs::FigureEightPathParams q;
  q.normal = {0.2, -0.4, 1.0};
  q.major_direction = {1.0, 0.3, 0.0};
  const ReferencePath eight(q);
  for (const double t : {0.4, 1.0, 1.7}) {  // th in (0, pi): turning clockwise about e3
    const PathSample s = eight.sample(t);
    PathSample s_frenet = s;
    s_frenet.frame_rule = ccs::FrameRule::frenet;
    const FrenetFrame f = ccs::frenet_frame(s);
    const FrenetFrame g = ccs::frenet_frame(s_frenet);
    REQUIRE(f.status == ccs::FrenetStatus::axis);
    REQUIRE(g.status == ccs::FrenetStatus::regular);
    REQUIRE((f.n() + g.n()).norm() <= 1e-12);  // n = -N here
    // The same frame turned about t by an arbitrary angle (only F is used besides kappa, rho).
    FrenetFrame h = g;
    const double psi = 0.7;
    Eigen::Matrix3d Rx;
    Rx << 1, 0, 0, 0, std::cos(psi), -std::sin(psi), 0, std::sin(psi), std::cos(psi);
    h.F = g.F * Rx;
    for (const Eigen::Vector3d& dir : frenet_directions()) {
      for (double delta : {1e-6, 1e-4}) {
        const Eigen::Vector3d x_E = s.p + delta * (g.F * dir);
        const CircularContourError cf = ccs::circular_contour_error(s, f, x_E);
        const CircularContourError cg = ccs::circular_contour_error(s_frenet, g, x_E);
        const CircularContourError ch = ccs::circular_contour_error(s, h, x_E);
        INFO("t " << t << " dir " << dir.transpose() << " delta " << delta);
        const double tol = 1e-12 * delta + position_floor(s.p);
        CHECK(cf.status == ccs::CircularStatus::ok);
        CHECK(std::abs(cf.theta - cg.theta) <= 1e-12 * std::abs(cg.theta) + 1e-15);
        CHECK(std::abs(cf.contour - cg.contour) <= tol);
        CHECK(std::abs(cf.lag - cg.lag) <= tol);
        CHECK(std::abs(cf.contour_circle - cg.contour_circle) <= tol);
        CHECK((cf.p_circ - cg.p_circ).norm() <= 1e-15);
        CHECK((cf.eps - Eigen::Vector3d(cg.eps.x(), -cg.eps.y(), -cg.eps.z())).norm() <= tol);
        CHECK((cf.eps_circle -
               Eigen::Vector3d(cg.eps_circle.x(), -cg.eps_circle.y(), -cg.eps_circle.z()))
                  .norm() <= tol);
        // eps = F'^T e with F' = F R_theta, and F' is the Frenet F' with n', b' negated.
        CHECK((cf.F_rot - f.F * cf.R_theta).norm() <= 1e-15);
        CHECK((cf.F_rot.transpose() * (s.p - x_E) - cf.eps).norm() <= tol);
        CHECK((cf.F_rot.col(0) - cg.F_rot.col(0)).norm() <= 1e-12);
        CHECK((cf.F_rot.col(1) + cg.F_rot.col(1)).norm() <= 1e-12);
        // Turned frame: eps turned by the same angle, everything else unchanged.
        CHECK((ch.eps - Rx.transpose() * cg.eps).norm() <= tol);
        CHECK(std::abs(ch.contour - cg.contour) <= tol);
        CHECK((ch.F_rot - cg.F_rot * Rx).norm() <= 1e-12);
      }
    }
  }
}

TEST_CASE(
    "through the figure eight's inflection the circular approximation is continuous and tends "
    "to the frame projection F^T e",
    "[contour]") {
  const ReferencePath eight(ccs::FigureEightPathParams{});                 // inflection at t = 0
  const Eigen::Vector3d offset = 2e-5 * Eigen::Vector3d(0.6, -0.3, 0.74);  // lag and contour
  const double dt = 1e-5;
  CircularContourError prev{};
  for (int k = -2000; k <= 2000; ++k) {
    const double t = k * dt;
    const PathSample s = eight.sample(t);
    const FrenetFrame f = ccs::frenet_frame(s);
    const Eigen::Vector3d x_E = s.p + offset;
    const CircularContourError c = ccs::circular_contour_error(s, f, x_E);
    const Eigen::Vector3d projection = f.F.transpose() * (s.p - x_E);
    INFO("t = " << t << "  rho " << c.rho);
    // eps - F^T e is the curvature correction, O(|e|^2 / rho): 0 at the inflection.
    CHECK((c.eps - projection).norm() <= 2.0 * offset.squaredNorm() / c.rho + 1e-18);
    if (k > -2000) {
      // Continuous: over a 10 us step eps moves by the frame's turn |F_dot| |e| dt and the
      // change of the O(|e|^2 / rho) correction, ~1e-11 m here; a flip of n would move it by
      // 2 |eps_n| ~ 1e-5 m.
      CHECK((c.eps - prev.eps).norm() <= 1e-6 * offset.norm());
      CHECK(c.eps.y() * prev.eps.y() > 0.0);  // no sign flip of eps_n or eps_b
      CHECK(c.eps.z() * prev.eps.z() > 0.0);
    }
    prev = c;
  }
  const CircularContourError at = ccs::circular_contour_error(
      eight.sample(0.0), ccs::frenet_frame(eight.sample(0.0)), eight.sample(0.0).p + offset);
  CHECK(std::abs(at.theta) <= 1e-12);
}

TEST_CASE(
    "track_closest_point from a tick-near guess finds closest_point()'s answer on every path "
    "kind, with fewer path samples, with a path anchor too",
    "[contour]") {
  ccs::HelixPathParams hx;
  hx.radius = 0.005;
  hx.pitch = 2e-3;
  hx.speed = 0.02;
  hx.duration = 4.0;
  ccs::LinePathParams ln;
  const std::vector<std::pair<const char*, ReferencePath>> paths = {
      {"hemisphere", ReferencePath(ccs::HemispherePathParams{})},
      {"circle", tilted_circle()},
      {"line", ReferencePath(ln)},
      {"helix", ReferencePath(hx)},
      {"figure eight", ReferencePath(ccs::FigureEightPathParams{})}};
  const ccs::ClosestPointOptions narrow{0.005, 5, 60};  // the simulation's search
  std::mt19937 rng(11);
  // Tool errors from 1 nm to 10 um (the simulated ones are ~1 um), well inside the smallest
  // radius of curvature (0.2 mm on the hemisphere).
  std::uniform_real_distribution<double> ulog(-9.0, -5.0), ulag(-1e-4, 1e-4), u01(0.0, 1.0);
  std::normal_distribution<double> nd;
  for (const auto& [name, path] : paths) {
    int tracked = 0, fewer = 0, track_evaluations = 0, full_evaluations = 0;
    ccs::PathAnchor anchor;  // kept over the queries, which jump along the path
    for (int i = 0; i < 200; ++i) {
      const double t_true = (0.05 + 0.9 * u01(rng)) * path.duration();
      const double dist = std::pow(10.0, ulog(rng));
      const Eigen::Vector3d dir = Eigen::Vector3d(nd(rng), nd(rng), nd(rng)).normalized();
      const Eigen::Vector3d x_E = path.sample(t_true).p + dist * dir;
      // A guess up to 0.1 ms off: a tick of 20 us plus what the tool moves meanwhile.
      const double t_guess = t_true + ulag(rng);
      const ClosestPoint full = ccs::closest_point(path, x_E, t_guess, narrow);
      const std::optional<ClosestPoint> track =
          ccs::track_closest_point(path, x_E, t_guess, narrow.window);
      INFO(name << " i " << i << " t_true " << t_true << " distance " << dist);
      REQUIRE(full.status == ClosestPointStatus::interior);
      if (!track) continue;
      ++tracked;
      if (track->evaluations < full.evaluations) ++fewer;
      track_evaluations += track->evaluations;
      full_evaluations += full.evaluations;
      CHECK(track->status == ClosestPointStatus::interior);
      // The same root of g, to the resolution of s, and the same distance to its rounding.
      const double tol_t = 4.0 * kEps * std::max(path.duration(), 1.0);
      CHECK(std::abs(track->t - full.t) <= 4.0 * tol_t);
      CHECK(std::abs(track->distance - full.distance) <=
            1e-12 * full.distance + position_floor(x_E));
      CHECK(track->orthogonality <= 1e-6);
      CHECK((track->vector - (x_E - track->point)).norm() == 0.0);
      // With the anchor (the simulation's): the same answer to the resolution of s and the
      // distance to its rounding.
      const std::optional<ClosestPoint> anchored =
          ccs::track_closest_point(path, x_E, t_guess, narrow.window, 8, &anchor);
      REQUIRE(anchored);
      CHECK(std::abs(anchored->t - track->t) <= 4.0 * tol_t);
      CHECK(std::abs(anchored->distance - track->distance) <=
            1e-12 * track->distance + position_floor(x_E));
    }
    INFO(name);
    // On smooth paths from so near a guess, Newton converges every time.
    CHECK(tracked == 200);
    CHECK(fewer == tracked);
    INFO("path samples: tracking " << track_evaluations << ", closest_point() "
                                   << full_evaluations);
    CHECK(2 * track_evaluations <= full_evaluations);
  }
}

TEST_CASE(
    "track_closest_point declines (std::nullopt) where no strict minimum is near the guess, "
    "stays on the guess's branch, and rejects bad input",
    "[contour]") {
  SECTION("beyond the centre of a circle: the guess's point is the farthest, g' < 0") {
    ccs::CirclePathParams cp;
    cp.centre = {0.0, 0.0, 0.0};
    cp.normal = {0.0, 0.0, 1.0};
    cp.radius = 0.01;
    cp.speed = 0.02;
    cp.duration = 5.0;
    const ReferencePath circle(cp);
    const Eigen::Vector3d far = -0.5 * circle.sample(1.0).p;
    CHECK_FALSE(ccs::track_closest_point(circle, far, 1.0, 0.005));
  }
  SECTION("before the start of the path: the minimum is at s = 0, not a root of g") {
    const ReferencePath path(ccs::HemispherePathParams{});
    const PathSample s = path.sample(0.0);
    const FrenetFrame f = ccs::frenet_frame(s);
    const Eigen::Vector3d x_E = s.p - 2e-5 * f.t() + 1e-6 * f.n();
    CHECK_FALSE(ccs::track_closest_point(path, x_E, 0.0, 0.005));
    CHECK(ccs::closest_point(path, x_E, 0.0).status == ClosestPointStatus::path_start);
  }
  SECTION("a guess far from the point's root: Newton would leave the window") {
    const ReferencePath path(ccs::HemispherePathParams{});
    const Eigen::Vector3d x_E = path.sample(5.2).p;
    CHECK_FALSE(ccs::track_closest_point(path, x_E, 5.2 + 0.004, 1e-4));
  }
  SECTION("fine-pitch helix: the next turn is nearer, the tracker keeps this one") {
    const ccs::HelixPathParams xp = fine_pitch_helix();
    const ReferencePath helix(xp);
    const double turn = 2 * kPi / std::get<ccs::HelixPath>(helix.impl()).angular_rate();
    const double t0 = 3.0;
    const Eigen::Vector3d x_E = helix.sample(t0).p + 0.6 * xp.pitch * Eigen::Vector3d::UnitZ();
    // A window over the next turn too: only the tracking keeps the branch.
    const double window = 1.5 * turn;
    const std::optional<ClosestPoint> local = ccs::track_closest_point(helix, x_E, t0, window);
    REQUIRE(local);
    CHECK(std::abs(local->t - t0) < 0.01);
    CHECK(std::abs(local->distance - 0.6 * xp.pitch) <= 1e-4 * xp.pitch);
    // The search of that window finds the nearer turn.
    const ClosestPoint scan = ccs::closest_point(helix, x_E, t0, {window, 2001, 60});
    CHECK(scan.distance < 0.5 * xp.pitch);
  }
  SECTION("beyond the end of the path: the minimum is at s = duration") {
    const ReferencePath path(ccs::HemispherePathParams{});
    const double T = path.duration();
    const PathSample s = path.sample(T);
    const FrenetFrame f = ccs::frenet_frame(s);
    const Eigen::Vector3d x_E = s.p + 2e-5 * f.t() + 1e-6 * f.n();
    CHECK_FALSE(ccs::track_closest_point(path, x_E, T, 0.005));
    CHECK(ccs::closest_point(path, x_E, T).status == ClosestPointStatus::path_end);
  }
  SECTION("out of iterations, or the tool beyond half the radius of curvature") {
    const ReferencePath path(ccs::HemispherePathParams{});
    const PathSample s = path.sample(3.0);
    const FrenetFrame f = ccs::frenet_frame(s);
    const Eigen::Vector3d near = s.p + 1e-6 * f.n();
    // From 1 ms away Newton needs more than one step.
    REQUIRE(ccs::track_closest_point(path, near, 3.001, 0.005));
    CHECK_FALSE(ccs::track_closest_point(path, near, 3.001, 0.005, 1));
    // Towards the centre of curvature, 0.6 rho off the path: g' = |v|^2 (1 - 0.6) < |v|^2 / 2.
    REQUIRE(std::isfinite(f.rho));
    const Eigen::Vector3d inside = s.p + (0.6 * f.rho) * f.n();
    CHECK_FALSE(ccs::track_closest_point(path, inside, 3.0, 0.005));
    // At 0.4 rho, g' = 0.6 |v|^2: accepted (n points to the centre of curvature here).
    const std::optional<ClosestPoint> nearer =
        ccs::track_closest_point(path, s.p + (0.4 * f.rho) * f.n(), 3.0, 0.005);
    REQUIRE(nearer);
    CHECK(std::abs(nearer->distance - 0.4 * f.rho) <= 1e-3 * f.rho);
  }
  SECTION("bad input") {
    const ReferencePath path(ccs::HemispherePathParams{});
    const Eigen::Vector3d x = path.sample(1.0).p;
    const double nan = std::numeric_limits<double>::quiet_NaN();
    CHECK_THROWS_AS(ccs::track_closest_point(path, Eigen::Vector3d(nan, 0, 0), 1.0, 0.005),
                    ccs::InputError);
    CHECK_THROWS_AS(ccs::track_closest_point(path, x, nan, 0.005), ccs::InputError);
    CHECK_THROWS_AS(ccs::track_closest_point(path, x, 1.0, 0.0), ccs::InputError);
    CHECK_THROWS_AS(ccs::track_closest_point(path, x, 1.0, 0.005, 0), ccs::InputError);
  }
}
