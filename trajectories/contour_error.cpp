#include "trajectories/contour_error.h"

#include <fmt/format.h>

#include <algorithm>
#include <cmath>
#include <limits>

#include "plant_models/errors.h"
#include "support/hypot.h"
#include "trajectories/detail_minimize.h"

namespace ccs {

const char* to_string(CircularStatus s) {
  switch (s) {
    case CircularStatus::ok:
      return "ok";
    case CircularStatus::straight:
      return "straight";
    case CircularStatus::on_axis:
      return "on_axis";
    case CircularStatus::stopped:
      return "stopped";
  }
  return "unknown";
}

const char* to_string(ClosestPointStatus s) {
  switch (s) {
    case ClosestPointStatus::interior:
      return "interior";
    case ClosestPointStatus::path_start:
      return "path_start";
    case ClosestPointStatus::path_end:
      return "path_end";
    case ClosestPointStatus::window_edge:
      return "window_edge";
  }
  return "unknown";
}

CircularContourError circular_contour_error(const PathSample& ref, const FrenetFrame& frame,
                                            const Eigen::Vector3d& x_E) noexcept {
  CircularContourError r;
  const Eigen::Vector3d d_world = x_E - ref.p;  // = -e (Eq. 40)
  r.rho = frame.rho;
  if (frame.status == FrenetStatus::stopped) {
    r.eps = -d_world;
    r.eps_circle = r.eps;
    r.contour = r.contour_circle = r.eps.norm();
    r.lag = 0.0;
    r.p_circ.setConstant(std::numeric_limits<double>::quiet_NaN());
    r.status = CircularStatus::stopped;
    return r;
  }
  const Eigen::Vector3d d_frame = frame.F.transpose() * d_world;  // (d_t, d_n, d_b) in F
  // Curvature in the frame's normal plane: F^T kappa = (~0, kappa_n, kappa_b).
  const double k_n = frame.F.col(1).dot(frame.kappa), k_b = frame.F.col(2).dot(frame.kappa);
  const double kappa = hypot2(k_n, k_b);
  if (!(kappa >= 1e-200)) {
    // kappa -> 0: the circle becomes the tangent line, theta -> 0, F' = F.
    r.theta = 0.0;
    r.p_circ.setConstant(std::numeric_limits<double>::quiet_NaN());
    r.eps = -d_frame;
    r.eps_circle = r.eps;
    r.contour = r.contour_circle = hypot2(d_frame.y(), d_frame.z());
    r.lag = std::abs(d_frame.x());
    r.F_rot = frame.F;
    r.status = CircularStatus::straight;
    return r;
  }
  // P: osculating coordinates -> frame coordinates (rotation about t by phi).
  const double rho = 1.0 / kappa;
  const double cp = k_n * rho, sp = k_b * rho;
  Eigen::Matrix3d P;
  P << 1.0, 0.0, 0.0, 0.0, cp, -sp, 0.0, sp, cp;
  const double dt = d_frame.x();
  const double dn = cp * d_frame.y() + sp * d_frame.z();   // towards the centre of curvature
  const double db = -sp * d_frame.y() + cp * d_frame.z();  // along the osculating binormal
  // Eq. 31: x_ref + rho k^, as rho (rho k): rho^2 overflows below kappa = 1e-154.
  r.p_circ = ref.p + rho * (rho * frame.kappa);
  // In-plane vector from proj(x_E) to p_circ in osculating (t, k^) coordinates: (-d_t, rho -
  // d_n), the projection of v_XC (Eq. 32) on the t-k^ plane, of length d_in; times kappa:
  const double ct = -dt * kappa, cn = 1.0 - dn * kappa;
  const double D = hypot2(ct, cn);  // d_in kappa
  double c = 1.0, sn = 0.0;         // cos, sin of theta
  if (D > 0.0) {
    r.theta = std::atan2(ct, cn);  // Eq. 33, signed: atan2(-d_t, rho - d_n)
    const double inv_D = 1.0 / D;
    c = cn * inv_D;
    sn = ct * inv_D;
    r.status = CircularStatus::ok;
  } else {
    r.theta = 0.0;
    r.status = CircularStatus::on_axis;
  }
  // d_in - rho without cancellation: (d_in^2 - rho^2) / (d_in + rho).
  const double in_plane = (kappa * (dt * dt + dn * dn) - 2.0 * dn) / (D + 1.0);
  r.eps_circle = P * Eigen::Vector3d(r.theta * rho, in_plane, -db);
  r.contour_circle = hypot2(in_plane, db);
  // Eq. 34: R = [[cos(-th), -sin(-th), 0], [sin(-th), cos(-th), 0], [0, 0, 1]] in osculating
  // coordinates; in the frame's: R_theta = P R P^T, F' = F R_theta (Eq. 35).
  Eigen::Matrix3d R;
  R << c, sn, 0.0, -sn, c, 0.0, 0.0, 0.0, 1.0;
  r.R_theta = P * R * P.transpose();
  r.F_rot = frame.F * r.R_theta;
  // Eq. 36: eps = F'^T e = -P R^T (dt, dn, db).
  r.eps = P * Eigen::Vector3d(-(c * dt - sn * dn), -(sn * dt + c * dn), -db);
  r.contour = hypot2(r.eps.y(), r.eps.z());  // Eq. 37
  r.lag = std::abs(r.eps.x());
  return r;
}

// ---------------------------------------------------------------------------- closest point

namespace {

struct Eval {
  double g;      // d/ds of |x_E - p(s)|^2 / 2 = -(x_E - p) . v
  double g_dot;  // |v|^2 - (x_E - p) . a
};

Eval eval_g(const PathSample& s, const Eigen::Vector3d& x_E) {
  const Eigen::Vector3d r = x_E - s.p;
  return {-r.dot(s.v), s.v.squaredNorm() - r.dot(s.a)};
}

// The checks both searches make of the point and the guess; `who` names the function.
void check_point_and_guess(const char* who, const Eigen::Vector3d& x_E, double t_guess) {
  if (!x_E.allFinite())
    throw InputError(fmt::format("{}: x_E must be finite, found ({}, {}, {}) m", who, x_E.x(),
                                 x_E.y(), x_E.z()));
  if (!std::isfinite(t_guess))
    throw InputError(fmt::format("{}: t_guess must be finite, found {} s", who, t_guess));
}

// The resolution of the path parameter on a path of duration T (s): a Newton correction below
// it ends both searches.
double parameter_resolution(double T) {
  return 4.0 * std::numeric_limits<double>::epsilon() * std::max(T, 1.0);
}

// Writes the result at parameter s with its sample ps into out (t, point, vector, distance,
// orthogonality) and returns what the stationarity check of an interior result needs.
struct Tangential {
  double component, floor;  // of x_E - p along the tangent, and its rounding floor, m
  // At a root of g the tangential component of x_E - p is rounding of p(s) only.
  [[nodiscard]] bool stationary(double distance) const {
    return !(component > 1e-6 * distance + floor);
  }
};
Tangential fill_result(ClosestPoint& out, double s, const PathSample& ps,
                       const Eigen::Vector3d& x_E) {
  out.t = s;
  out.point = ps.p;
  out.vector = x_E - ps.p;
  out.distance = out.vector.norm();
  const double speed = ps.v.norm();
  Tangential tg;
  tg.component = speed > 0.0 ? std::abs(out.vector.dot(ps.v)) / speed : 0.0;
  out.orthogonality = out.distance > 0.0 ? tg.component / out.distance : 0.0;
  tg.floor = 64.0 * std::numeric_limits<double>::epsilon() *
             std::max(ps.p.cwiseAbs().maxCoeff(), x_E.cwiseAbs().maxCoeff());
  return tg;
}

}  // namespace

ClosestPoint closest_point(const ReferencePath& path, const Eigen::Vector3d& x_E, double t_guess,
                           const ClosestPointOptions& options) {
  check_point_and_guess("closest_point", x_E, t_guess);
  if (!std::isfinite(options.window) || !(options.window > 0.0))
    throw InputError(
        fmt::format("closest_point: options.window must be a finite number > 0, "
                    "found {} s",
                    options.window));
  if (options.samples < 3)
    throw InputError(
        fmt::format("closest_point: options.samples must be >= 3, found {}", options.samples));
  if (options.max_iterations < 1)
    throw InputError(fmt::format("closest_point: options.max_iterations must be >= 1, found {}",
                                 options.max_iterations));

  const double T = path.duration();
  double lo = std::clamp(t_guess - options.window, 0.0, T);
  double hi = std::clamp(t_guess + options.window, 0.0, T);
  ClosestPoint out;
  if (!(hi > lo)) {
    // t_guess is a full window outside the path: the nearest admissible parameter is an end.
    lo = hi = (t_guess < 0.0) ? 0.0 : T;
  }

  // Scan.
  const int n = (hi > lo) ? options.samples : 1;
  const double h = (n > 1) ? (hi - lo) / (n - 1) : 0.0;
  int best = 0;
  double best_f = std::numeric_limits<double>::infinity();
  for (int i = 0; i < n; ++i) {
    const double s = (i == n - 1) ? hi : lo + i * h;
    const double f = (x_E - path.position(s)).squaredNorm();
    if (f < best_f) {
      best_f = f;
      best = i;
    }
  }
  out.evaluations = n;
  auto param = [&](int i) { return (i == n - 1) ? hi : lo + i * h; };

  const double tol = parameter_resolution(T);

  // Safeguarded Newton (rtsafe) on g over [a, b] with g(a) <= 0 <= g(b), from s in [a, b]
  // where g = e. The last iterate is the answer: the root of g is resolved to ~eps |p| / |v|,
  // whereas f = |x_E - p|^2 is flat there and its rounding would allow a much wider spread.
  auto rtsafe = [&](double a, double b, double s, Eval e, PathSample& ps) {
    double step_prev = b - a, step = step_prev;
    for (int it = 0; it < options.max_iterations; ++it) {
      if (e.g == 0.0) break;
      // Converged when the Newton correction is below the resolution of s.
      if (e.g_dot > 0.0 && std::abs(e.g) <= tol * e.g_dot) break;
      const double s_newton = (e.g_dot > 0.0) ? s - e.g / e.g_dot : a - 1.0;
      step_prev = step;
      if (s_newton >= a && s_newton <= b && std::abs(2.0 * e.g) <= std::abs(step_prev * e.g_dot)) {
        step = s_newton - s;
        s = s_newton;
      } else {
        const double mid = 0.5 * (a + b);
        step = mid - s;
        s = mid;
      }
      ps = path.sample_to_acceleration(s);
      ++out.evaluations;
      e = eval_g(ps, x_E);
      if (e.g < 0.0)
        a = s;
      else
        b = s;
      if (std::abs(step) <= tol || b - a <= tol) break;
    }
    return s;
  };

  double s_best = param(best);
  PathSample sb = path.sample_to_acceleration(s_best);
  ++out.evaluations;
  bool stationary = false;
  if (n > 1) {
    // The minimum of f is in [param(best - 1), param(best + 1)]; find a sign change of g in
    // the half next to the best sample: g(a) <= 0 <= g(b).
    const Eval eb = eval_g(sb, x_E);
    double a, b, ga, gb;
    if (eb.g > 0.0) {
      a = param(std::max(best - 1, 0));
      b = s_best;
      gb = eb.g;
      ga = (a < s_best) ? eval_g(path.sample_to_acceleration(a), x_E).g : eb.g;
    } else {
      a = s_best;
      b = param(std::min(best + 1, n - 1));
      ga = eb.g;
      gb = (b > s_best) ? eval_g(path.sample_to_acceleration(b), x_E).g : eb.g;
    }
    ++out.evaluations;
    if (eb.g == 0.0) {
      stationary = true;
    } else if (ga <= 0.0 && gb >= 0.0 && b > a) {
      s_best = rtsafe(a, b, s_best, eb, sb);
      stationary = true;
    } else if (best > 0 && best < n - 1) {
      // No sign change of g next to the best sample: f wiggles faster than the scan resolves.
      // Derivative-free Brent on the full bracket (f there is below both ends), then rtsafe on
      // a small bracket around its answer when g changes sign there.
      const detail::MinimumResult m =
          detail::brent_minimize([&](double s) { return (x_E - path.position(s)).squaredNorm(); },
                                 param(best - 1), param(best + 1), tol);
      out.evaluations += m.evaluations;
      if (m.value <= best_f) {
        s_best = m.x;
        sb = path.sample_to_acceleration(s_best);
        const double w = 1e-6 * h;
        const double a2 = std::max(param(best - 1), s_best - w);
        const double b2 = std::min(param(best + 1), s_best + w);
        const double ga2 = eval_g(path.sample_to_acceleration(a2), x_E).g,
                     gb2 = eval_g(path.sample_to_acceleration(b2), x_E).g;
        out.evaluations += 3;
        if (ga2 <= 0.0 && gb2 >= 0.0) s_best = rtsafe(a2, b2, s_best, eval_g(sb, x_E), sb);
      }
      stationary = true;
    }
  }

  const Tangential tg = fill_result(out, s_best, sb, x_E);
  if (stationary) {
    out.status = ClosestPointStatus::interior;
    if (!tg.stationary(out.distance))
      throw NumericalError(fmt::format(
          "closest_point: the refined point at t = {} s is not a stationary point of the "
          "distance (tangential component {:.3g} m of the error vector {:.6g} m exceeds "
          "1e-6 of it plus the rounding floor {:.3g} m)",
          out.t, tg.component, out.distance, tg.floor));
  } else if (s_best <= 0.0) {
    out.status = ClosestPointStatus::path_start;
  } else if (s_best >= T) {
    out.status = ClosestPointStatus::path_end;
  } else {
    out.status = ClosestPointStatus::window_edge;
  }
  return out;
}

std::optional<ClosestPoint> track_closest_point(const ReferencePath& path,
                                                const Eigen::Vector3d& x_E, double t_guess,
                                                double window, int max_iterations,
                                                PathAnchor* anchor) {
  check_point_and_guess("track_closest_point", x_E, t_guess);
  if (!std::isfinite(window) || !(window > 0.0))
    throw InputError(
        fmt::format("track_closest_point: window must be a finite number > 0, found {} s", window));
  if (max_iterations < 1)
    throw InputError(
        fmt::format("track_closest_point: max_iterations must be >= 1, found {}", max_iterations));
  const double T = path.duration();
  const double lo = std::max(t_guess - window, 0.0), hi = std::min(t_guess + window, T);
  if (!(t_guess >= lo && t_guess <= hi)) return std::nullopt;
  // The resolution of s and the iteration as closest_point()'s rtsafe takes them, so that
  // from the same start both end on the same iterate.
  const double tol = parameter_resolution(T);
  double s = t_guess;
  const auto sample = [&](double at) {
    return anchor ? path.sample_to_acceleration(at, *anchor) : path.sample_to_acceleration(at);
  };
  PathSample ps = sample(s);
  Eval e = eval_g(ps, x_E);
  int evaluations = 1;
  bool converged = false;
  for (int it = 0; it < max_iterations; ++it) {
    // g' <= 0: no strict minimum here (a maximum, or f too flat): the scan decides.
    if (!(e.g_dot > 0.0)) return std::nullopt;
    if (e.g == 0.0 || std::abs(e.g) <= tol * e.g_dot) {
      converged = true;
      break;
    }
    const double s_newton = s - e.g / e.g_dot;
    if (!(s_newton >= lo && s_newton <= hi)) return std::nullopt;
    const double step = s_newton - s;
    s = s_newton;
    ps = sample(s);
    ++evaluations;
    e = eval_g(ps, x_E);
    if (std::abs(step) <= tol) {
      converged = e.g_dot > 0.0;
      break;
    }
  }
  if (!converged) return std::nullopt;
  // g' = |v|^2 - (x_E - p) . a >= |v|^2 / 2: the tool within about half the path's radius of
  // curvature, where the distance has one minimum this near. Farther out (errors of a large
  // fraction of a millimetre on the hemisphere) another one inside the window can be nearer:
  // the scan decides there, and a window edge is reported as such.
  if (!(e.g_dot >= 0.5 * ps.v.squaredNorm())) return std::nullopt;
  ClosestPoint out;
  out.evaluations = evaluations;
  // closest_point()'s check of an interior result; failing it here only means "search".
  const Tangential tg = fill_result(out, s, ps, x_E);
  if (!tg.stationary(out.distance)) return std::nullopt;
  out.status = ClosestPointStatus::interior;
  return out;
}

}  // namespace ccs
