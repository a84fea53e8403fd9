#include "trajectories/reference_path.h"

#include <fmt/format.h>

#include <Eigen/Geometry>
#include <bit>
#include <cmath>
#include <cstdint>
#include <limits>

#include "plant_models/errors.h"
#include "trajectories/detail_minimize.h"

namespace ccs {

namespace {

constexpr double kPi = 3.14159265358979323846;
constexpr double kRadToDeg = 180.0 / kPi;

void require_finite(std::string_view what, std::string_view name, double v, std::string_view unit) {
  if (!std::isfinite(v))
    throw InputError(
        fmt::format("{}: {} must be a finite number, found {} {}", what, name, v, unit));
}

void require_positive(std::string_view what, std::string_view name, double v,
                      std::string_view unit) {
  if (!std::isfinite(v) || !(v > 0.0))
    throw InputError(
        fmt::format("{}: {} must be a finite number > 0, found {} {}", what, name, v, unit));
}

void require_finite(std::string_view what, std::string_view name, const Eigen::Vector3d& v,
                    std::string_view unit) {
  if (!v.allFinite())
    throw InputError(fmt::format("{}: {} must be finite, found ({}, {}, {}) {}", what, name, v.x(),
                                 v.y(), v.z(), unit));
}

Eigen::Vector3d unit_vector(std::string_view what, std::string_view name,
                            const Eigen::Vector3d& v) {
  require_finite(what, name, v, "");
  const double n = v.norm();
  if (!(n > 0.0))
    throw InputError(fmt::format("{}: {} must be a non-zero vector, found ({}, {}, {})", what, name,
                                 v.x(), v.y(), v.z()));
  return v / n;
}

}  // namespace

Vector6d PathSample::pose() const {
  Vector6d x;
  x << p, euler;
  return x;
}
Vector6d PathSample::pose_dot() const {
  Vector6d x;
  x << v, euler_dot;
  return x;
}
Vector6d PathSample::pose_ddot() const {
  Vector6d x;
  x << a, euler_ddot;
  return x;
}

// ---------------------------------------------------------------------------- hemisphere

HemispherePath::HemispherePath(const HemispherePathParams& params) : params_(params) {
  constexpr std::string_view what = "hemisphere path";
  require_positive(what, "radius", params.radius, "m");
  if (!(params.radius < 1.0 / kFrenetMinCurvature))
    throw InputError(fmt::format(
        "{}: radius must be < {} m, found {} m: the hemisphere uses the Frenet frame, which needs "
        "a curvature >= {} 1/m (on a sphere it is >= 1 / radius)",
        what, 1.0 / kFrenetMinCurvature, params.radius, kFrenetMinCurvature));
  require_finite(what, "centre", params.centre, "m");
  require_finite(what, "sigma_centre", params.sigma_centre, "rad");
  require_finite(what, "sigma_amplitude", params.sigma_amplitude, "rad");
  require_finite(what, "sigma_rate", params.sigma_rate, "rad/s");
  require_finite(what, "sigma_phase", params.sigma_phase, "rad");
  require_finite(what, "omega_start", params.omega_start, "rad");
  require_finite(what, "omega_rate", params.omega_rate, "rad/s");
  require_finite(what, "gamma", params.gamma, "rad");
  require_positive(what, "duration", params.duration, "s");
  if (params.sigma_amplitude < 0.0)
    throw InputError(fmt::format("{}: sigma_amplitude must be >= 0, found {} rad", what,
                                 params.sigma_amplitude));
  if (params.sigma_rate < 0.0)
    throw InputError(
        fmt::format("{}: sigma_rate must be >= 0, found {} rad/s", what, params.sigma_rate));
  if (params.omega_rate == 0.0)
    throw InputError(fmt::format(
        "{}: omega_rate must be non-zero (found 0 rad/s): the tip speed would be zero where "
        "sigma turns and the Frenet frame (Eq. 29) is undefined there",
        what));
  const double lo = params.sigma_centre - params.sigma_amplitude;
  const double hi = params.sigma_centre + params.sigma_amplitude;
  if (!(lo > 0.0) || !(hi < kPi / 2))
    throw InputError(
        fmt::format("{}: the inclination sigma must stay inside (0, 90) deg, but sigma_centre +- "
                    "sigma_amplitude = {} +- {} deg spans [{}, {}] deg",
                    what, params.sigma_centre * kRadToDeg, params.sigma_amplitude * kRadToDeg,
                    lo * kRadToDeg, hi * kRadToDeg));
}

double HemispherePath::sigma(double t) const noexcept {
  return params_.sigma_centre +
         params_.sigma_amplitude * std::sin(params_.sigma_rate * t + params_.sigma_phase);
}

Eigen::Vector3d HemispherePath::position(double t) const noexcept {
  const HemispherePathParams& q = params_;
  // sample()'s p with its roundings: x = 0 + C_0 u_x,0 (the k = 0 term of its sum), ...
  const double phi = q.sigma_rate * t + q.sigma_phase;
  const double s0 = q.sigma_centre + q.sigma_amplitude * std::sin(phi);
  const double om = q.omega_start + q.omega_rate * t;
  const double ss = std::sin(s0), cs = std::cos(s0);
  const double so = std::sin(om), co = std::cos(om);
  const double x = 0.0 + 1.0 * cs * (1.0 * co);
  const double y = 0.0 + 1.0 * cs * (1.0 * so);
  return q.centre + q.radius * Eigen::Vector3d(x, y, ss);
}

namespace {

// Eqs. 56-57 and the derivatives of p up to order N (2: p, v, a for the closest-point search; 4:
// everything sample() gives). The terms of orders <= N are computed by the same operations for
// every N, so p, v and a are the same bits for N = 2 and N = 4.
template <int N>
PathSample hemisphere_sample(const HemispherePathParams& q, double t,
                             PathAnchor* anchor = nullptr) noexcept {
  static_assert(N == 2 || N == 4);
  // sin and cos of a, by libm or from the anchor's angle.
  const auto trig = [anchor](double a, AngleAnchor PathAnchor::*which, double& s, double& c) {
    if (anchor) {
      sincos_anchored(a, anchor->*which, s, c);
    } else {
      s = std::sin(a);
      c = std::cos(a);
    }
  };
  // Eq. 57 and its derivatives: sigma^(k), k = 0..N; omega is linear in t.
  const double phi = q.sigma_rate * t + q.sigma_phase;
  double sphi, cphi;
  trig(phi, &PathAnchor::phase, sphi, cphi);
  const double A = q.sigma_amplitude, W = q.sigma_rate;
  const double s0 = q.sigma_centre + A * sphi;
  const double s1 = A * W * cphi;
  const double s2 = -A * W * W * sphi;
  const double s3 = -A * W * W * W * cphi;
  const double s4 = A * W * W * W * W * sphi;
  const double om = q.omega_start + q.omega_rate * t;
  const double Om = q.omega_rate;
  double ss, cs, so, co;
  trig(s0, &PathAnchor::sigma, ss, cs);
  trig(om, &PathAnchor::azimuth, so, co);

  // Faa di Bruno for f(sigma(t)), f = cos and sin: d^k f / d sigma^k = fk[k].
  auto chain = [&](const double f1, const double f2, const double f3, const double f4,
                   double out[5], const double f0) {
    out[0] = f0;
    out[1] = f1 * s1;
    out[2] = f2 * s1 * s1 + f1 * s2;
    if constexpr (N >= 3) {
      out[3] = f3 * s1 * s1 * s1 + 3.0 * f2 * s1 * s2 + f1 * s3;
      out[4] = f4 * s1 * s1 * s1 * s1 + 6.0 * f3 * s1 * s1 * s2 +
               f2 * (3.0 * s2 * s2 + 4.0 * s1 * s3) + f1 * s4;
    } else {
      (void)f3, (void)f4;
    }
  };
  double C[5], S[5];
  chain(-ss, -cs, ss, cs, C, cs);  // cos(sigma(t))
  chain(cs, -ss, -cs, ss, S, ss);  // sin(sigma(t))

  // u(omega(t)) = (cos omega, sin omega): u^(k) = Om^k rot^k(u), rot(x, y) = (-y, x).
  double ux[5], uy[5];
  {
    double px = co, py = so, scale = 1.0;
    for (int k = 0; k <= N; ++k) {
      ux[k] = scale * px;
      uy[k] = scale * py;
      const double nx = -py, ny = px;
      px = nx;
      py = ny;
      scale *= Om;
    }
  }
  static constexpr double binom[5][5] = {
      {1, 0, 0, 0, 0}, {1, 1, 0, 0, 0}, {1, 2, 1, 0, 0}, {1, 3, 3, 1, 0}, {1, 4, 6, 4, 1}};
  Eigen::Vector3d d[5];
  for (int k = 0; k <= N; ++k) {
    double x = 0.0, y = 0.0;
    for (int i = 0; i <= k; ++i) {
      x += binom[k][i] * C[i] * ux[k - i];
      y += binom[k][i] * C[i] * uy[k - i];
    }
    d[k] = q.radius * Eigen::Vector3d(x, y, S[k]);
  }

  PathSample s;
  s.t = t;
  s.p = q.centre + d[0];  // Eq. 56
  s.v = d[1];
  s.a = d[2];
  s.frame_rule = FrameRule::frenet;  // curvature >= 1 / radius > kFrenetMinCurvature
  if constexpr (N >= 4) {
    s.j = d[3];
    s.snap = d[4];
    s.euler = Eigen::Vector3d(om, kPi / 2 - s0, q.gamma);  // Eq. 56: alpha, beta, gamma
    s.euler_dot = Eigen::Vector3d(Om, -s1, 0.0);
    s.euler_ddot = Eigen::Vector3d(0.0, -s2, 0.0);
  }
  return s;
}

}  // namespace

PathSample HemispherePath::sample(double t) const noexcept {
  return hemisphere_sample<4>(params_, t);
}

PathSample HemispherePath::sample_to_acceleration(double t) const noexcept {
  return hemisphere_sample<2>(params_, t);
}

PathSample HemispherePath::sample(double t, PathAnchor& anchor) const noexcept {
  return hemisphere_sample<4>(params_, t, &anchor);
}

PathSample HemispherePath::sample_to_acceleration(double t, PathAnchor& anchor) const noexcept {
  return hemisphere_sample<2>(params_, t, &anchor);
}

// ---------------------------------------------------------------------------- line

LinePath::LinePath(const LinePathParams& params) : params_(params) {
  constexpr std::string_view what = "line path";
  require_finite(what, "start", params.start, "m");
  require_finite(what, "end", params.end, "m");
  require_finite(what, "euler", params.euler, "rad");
  require_positive(what, "speed", params.speed, "m/s");
  const double length = (params.end - params.start).norm();
  if (!(length > 0.0))
    throw InputError(fmt::format("{}: start and end must differ, both are ({}, {}, {}) m", what,
                                 params.start.x(), params.start.y(), params.start.z()));
  const Eigen::Vector3d u = (params.end - params.start) / length;
  velocity_ = params.speed * u;
  duration_ = length / params.speed;
  // Constant frame: n = normal-plane part of +z (of +x within 0.1 rad of vertical), b = u x n.
  const Eigen::Vector3d up =
      std::abs(u.z()) < std::cos(0.1) ? Eigen::Vector3d::UnitZ() : Eigen::Vector3d::UnitX();
  const Eigen::Vector3d n = (up - up.dot(u) * u).normalized();
  frame_axis_ = u.cross(n).normalized();
}

PathSample LinePath::sample(double t) const noexcept {
  PathSample s;
  s.t = t;
  s.p = params_.start + t * velocity_;
  s.v = velocity_;
  s.euler = params_.euler;
  s.frame_rule = FrameRule::axis;
  s.frame_axis = frame_axis_;
  return s;
}

// ---------------------------------------------------------------------------- helix / circle

HelixPath::HelixPath(const HelixPathParams& params, std::string_view what) : params_(params) {
  require_finite(what, "centre", params.centre, "m");
  require_positive(what, "radius", params.radius, "m");
  require_finite(what, "pitch", params.pitch, "m");
  require_positive(what, "speed", params.speed, "m/s");
  require_positive(what, "duration", params.duration, "s");
  require_finite(what, "euler", params.euler, "rad");
  axis_ = unit_vector(what, "axis", params.axis);
  const Eigen::Vector3d d = unit_vector(what, "start_direction", params.start_direction);
  const Eigen::Vector3d in_plane = d - d.dot(axis_) * axis_;
  // Below ~1e-6 the start point would be ill-defined by rounding of the inputs.
  if (!(in_plane.norm() > 1e-6))
    throw InputError(fmt::format(
        "{}: start_direction ({}, {}, {}) is parallel to the axis/normal ({}, {}, {}); give a "
        "direction in the plane of the circle",
        what, params.start_direction.x(), params.start_direction.y(), params.start_direction.z(),
        params.axis.x(), params.axis.y(), params.axis.z()));
  e1_ = in_plane.normalized();
  e2_ = axis_.cross(e1_);
  const double h = params.pitch / (2.0 * kPi);
  // The frame's binormal is the normal-plane part of the axis, of length radius / hypot(radius,
  // h) = sine of the angle between tangent and axis.
  if (!(params.radius >= 1e-5 * std::hypot(params.radius, h)))
    throw InputError(fmt::format(
        "{}: pitch {} m is too steep for radius {} m: the tangent comes within 1e-5 rad of the "
        "axis (need |pitch| / 2 pi <= 1e5 radius; the path frame takes its binormal from the axis)",
        what, params.pitch, params.radius));
  w_ = params.speed / std::hypot(params.radius, h);
  rise_rate_ = h * w_;
}

PathSample HelixPath::sample(double t) const noexcept {
  const double th = w_ * t;
  const double c = std::cos(th), sn = std::sin(th);
  const double r = params_.radius;
  const Eigen::Vector3d radial = c * e1_ + sn * e2_;       // d/dth: tangential
  const Eigen::Vector3d tangential = -sn * e1_ + c * e2_;  // d/dth: -radial
  const double w2 = w_ * w_;
  PathSample s;
  s.t = t;
  s.p = params_.centre + r * radial + (rise_rate_ * t) * axis_;
  s.v = (r * w_) * tangential + rise_rate_ * axis_;
  s.a = (-r * w2) * radial;
  s.j = (-r * w2 * w_) * tangential;
  s.snap = (r * w2 * w2) * radial;
  s.euler = params_.euler;
  s.frame_rule = FrameRule::axis;  // = the Frenet frame of a circular helix
  s.frame_axis = axis_;
  return s;
}

// ---------------------------------------------------------------------------- figure eight

FigureEightPath::FigureEightPath(const FigureEightPathParams& params) : params_(params) {
  constexpr std::string_view what = "figure-eight path";
  require_finite(what, "centre", params.centre, "m");
  require_positive(what, "size", params.size, "m");
  require_positive(what, "period", params.period, "s");
  require_finite(what, "phase", params.phase, "rad");
  require_positive(what, "duration", params.duration, "s");
  require_finite(what, "euler", params.euler, "rad");
  e3_ = unit_vector(what, "normal", params.normal);
  const Eigen::Vector3d d = unit_vector(what, "major_direction", params.major_direction);
  const Eigen::Vector3d in_plane = d - d.dot(e3_) * e3_;
  if (!(in_plane.norm() > 1e-6))
    throw InputError(fmt::format(
        "{}: major_direction ({}, {}, {}) is parallel to the normal ({}, {}, {}); give a "
        "direction in the plane of the figure eight",
        what, params.major_direction.x(), params.major_direction.y(), params.major_direction.z(),
        params.normal.x(), params.normal.y(), params.normal.z()));
  e1_ = in_plane.normalized();
  e2_ = e3_.cross(e1_);
  w_ = 2.0 * kPi / params.period;
}

PathSample FigureEightPath::sample(double t) const noexcept {
  // x = size sin th, y = (size / 2) sin 2 th; d^k/dt^k sin(m th) = (m w)^k sin(m th + k pi / 2).
  const double th = params_.phase + w_ * t;
  const double s1 = std::sin(th), c1 = std::cos(th);
  const double s2 = 2.0 * s1 * c1, c2 = (c1 - s1) * (c1 + s1);
  const double a = params_.size, w = w_;
  const double sx[5] = {s1, c1, -s1, -c1, s1};
  const double sy[5] = {s2, c2, -s2, -c2, s2};
  Eigen::Vector3d d[5];
  double fx = a, fy = 0.5 * a;
  for (int k = 0; k < 5; ++k) {
    d[k] = (fx * sx[k]) * e1_ + (fy * sy[k]) * e2_;
    fx *= w;
    fy *= 2.0 * w;
  }
  PathSample s;
  s.t = t;
  s.p = params_.centre + d[0];
  s.v = d[1];
  s.a = d[2];
  s.j = d[3];
  s.snap = d[4];
  s.euler = params_.euler;
  s.frame_rule = FrameRule::axis;  // planar: the rotation-minimizing frame, b = e3
  s.frame_axis = e3_;
  return s;
}

// ---------------------------------------------------------------------------- ReferencePath

const char* to_string(PathKind kind) {
  switch (kind) {
    case PathKind::hemisphere:
      return "hemisphere";
    case PathKind::line:
      return "line";
    case PathKind::circle:
      return "circle";
    case PathKind::helix:
      return "helix";
    case PathKind::figure_eight:
      return "figure_eight";
  }
  return "unknown";
}

namespace {
HelixPathParams circle_as_helix(const CirclePathParams& c) {
  unit_vector("circle path", "normal", c.normal);  // named as the user knows it
  HelixPathParams h;
  h.centre = c.centre;
  h.radius = c.radius;
  h.axis = c.normal;
  h.start_direction = c.start_direction;
  h.pitch = 0.0;
  h.speed = c.speed;
  h.duration = c.duration;
  h.euler = c.euler;
  return h;
}
}  // namespace

ReferencePath::ReferencePath(const HemispherePathParams& params)
    : kind_(PathKind::hemisphere), impl_(HemispherePath(params)) {}
ReferencePath::ReferencePath(const LinePathParams& params)
    : kind_(PathKind::line), impl_(LinePath(params)) {}
ReferencePath::ReferencePath(const CirclePathParams& params)
    : kind_(PathKind::circle), impl_(HelixPath(circle_as_helix(params), "circle path")) {}
ReferencePath::ReferencePath(const HelixPathParams& params)
    : kind_(PathKind::helix), impl_(HelixPath(params, "helix path")) {}
ReferencePath::ReferencePath(const FigureEightPathParams& params)
    : kind_(PathKind::figure_eight), impl_(FigureEightPath(params)) {}

PathSample ReferencePath::sample(double t) const noexcept {
  return std::visit([t](const auto& path) { return path.sample(t); }, impl_);
}

PathSample ReferencePath::sample_to_acceleration(double t) const noexcept {
  if (const auto* h = std::get_if<HemispherePath>(&impl_)) return h->sample_to_acceleration(t);
  return sample(t);
}

// No interprocedural optimization (under LTO too), for tabulate_reference() as frenet_frame().
[[gnu::noipa]] PathSample ReferencePath::sample(double t, PathAnchor& anchor) const noexcept {
  if (const auto* h = std::get_if<HemispherePath>(&impl_)) return h->sample(t, anchor);
  return sample(t);
}

PathSample ReferencePath::sample_to_acceleration(double t, PathAnchor& anchor) const noexcept {
  if (const auto* h = std::get_if<HemispherePath>(&impl_))
    return h->sample_to_acceleration(t, anchor);
  return sample(t);
}

Eigen::Vector3d ReferencePath::position(double t) const noexcept {
  if (const auto* h = std::get_if<HemispherePath>(&impl_)) return h->position(t);
  return sample(t).p;
}

namespace {

// Bit-for-bit equality of the parameters (a field added to a parameter struct must be added
// here too: the sizes below catch a new field).
bool same(double a, double b) {
  return std::bit_cast<std::uint64_t>(a) == std::bit_cast<std::uint64_t>(b);
}
bool same(const Eigen::Vector3d& a, const Eigen::Vector3d& b) {
  return same(a.x(), b.x()) && same(a.y(), b.y()) && same(a.z(), b.z());
}
static_assert(sizeof(HemispherePathParams) == 12 * sizeof(double));
bool same(const HemispherePathParams& a, const HemispherePathParams& b) {
  return same(a.radius, b.radius) && same(a.centre, b.centre) &&
         same(a.sigma_centre, b.sigma_centre) && same(a.sigma_amplitude, b.sigma_amplitude) &&
         same(a.sigma_rate, b.sigma_rate) && same(a.sigma_phase, b.sigma_phase) &&
         same(a.omega_start, b.omega_start) && same(a.omega_rate, b.omega_rate) &&
         same(a.gamma, b.gamma) && same(a.duration, b.duration);
}
static_assert(sizeof(LinePathParams) == 10 * sizeof(double));
bool same(const LinePathParams& a, const LinePathParams& b) {
  return same(a.start, b.start) && same(a.end, b.end) && same(a.speed, b.speed) &&
         same(a.euler, b.euler);
}
static_assert(sizeof(HelixPathParams) == 16 * sizeof(double));
bool same(const HelixPathParams& a, const HelixPathParams& b) {
  return same(a.centre, b.centre) && same(a.radius, b.radius) && same(a.axis, b.axis) &&
         same(a.start_direction, b.start_direction) && same(a.pitch, b.pitch) &&
         same(a.speed, b.speed) && same(a.duration, b.duration) && same(a.euler, b.euler);
}
static_assert(sizeof(FigureEightPathParams) == 16 * sizeof(double));
bool same(const FigureEightPathParams& a, const FigureEightPathParams& b) {
  return same(a.centre, b.centre) && same(a.size, b.size) && same(a.normal, b.normal) &&
         same(a.major_direction, b.major_direction) && same(a.period, b.period) &&
         same(a.phase, b.phase) && same(a.duration, b.duration) && same(a.euler, b.euler);
}

}  // namespace

bool ReferencePath::identical(const ReferencePath& other) const noexcept {
  if (kind_ != other.kind_ || impl_.index() != other.impl_.index()) return false;
  return std::visit(
      [&other](const auto& path) {
        using Path = std::decay_t<decltype(path)>;
        return same(path.params(), std::get<Path>(other.impl_).params());
      },
      impl_);
}

double ReferencePath::duration() const noexcept {
  return std::visit([](const auto& path) { return path.duration(); }, impl_);
}

// ---------------------------------------------------------------------------- report helpers

double radius_of_curvature(const PathSample& s) noexcept {
  const double speed = s.v.norm();
  if (!(speed > 0.0)) return 0.0;
  const double cross = s.v.cross(s.a).norm();
  if (!(cross > 0.0)) return std::numeric_limits<double>::infinity();
  return speed * speed * speed / cross;  // Eq. 30
}

namespace {

// Minimum of f over [0, T]: dense scan, then Brent on the bracket around the best sample.
template <class F>
PathExtremum scan_minimum(F&& f, double T, int samples, const char* what) {
  if (samples < 3)
    throw InputError(fmt::format("{}: samples must be >= 3, found {}", what, samples));
  const double h = T / (samples - 1);
  int best = 0;
  double best_value = f(0.0);
  for (int i = 1; i < samples; ++i) {
    const double v = f(i * h);
    if (v < best_value) {
      best_value = v;
      best = i;
    }
  }
  if (!std::isfinite(best_value)) return {best_value, best * h};
  const double lo = std::max(0.0, (best - 1) * h), hi = std::min(T, (best + 1) * h);
  const detail::MinimumResult r = detail::brent_minimize(f, lo, hi, 1e-10 * T);
  if (r.value < best_value) return {r.value, r.x};
  return {best_value, best * h};
}

}  // namespace

SpeedRange speed_range(const ReferencePath& path, int samples) {
  const double T = path.duration();
  SpeedRange r;
  r.min =
      scan_minimum([&](double t) { return path.sample(t).v.norm(); }, T, samples, "speed_range");
  const PathExtremum neg =
      scan_minimum([&](double t) { return -path.sample(t).v.norm(); }, T, samples, "speed_range");
  r.max = {-neg.value, neg.t};
  return r;
}

PathExtremum min_radius_of_curvature(const ReferencePath& path, int samples) {
  return scan_minimum([&](double t) { return radius_of_curvature(path.sample(t)); },
                      path.duration(), samples, "min_radius_of_curvature");
}

}  // namespace ccs
