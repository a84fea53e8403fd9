#include "trajectories/frenet.h"

#include <fmt/format.h>

#include <sys/mman.h>

#include <Eigen/Geometry>
#include <algorithm>
#include <cmath>
#include <cstddef>
#include <cstdlib>
#include <limits>
#include <new>

#include "plant_models/errors.h"
#include "support/heap_pages.h"

namespace ccs {

const char* to_string(FrenetStatus s) {
  switch (s) {
    case FrenetStatus::regular:
      return "regular";
    case FrenetStatus::axis:
      return "axis";
    case FrenetStatus::straight:
      return "straight";
    case FrenetStatus::stopped:
      return "stopped";
  }
  return "unknown";
}

namespace {

// u = w / |w| and its first two time derivatives from w, w_dot, w_ddot (|w| > 0):
//   r_dot = u.w_dot, u_dot = (w_dot - u r_dot) / r,
//   r_ddot = u_dot.w_dot + u.w_ddot, u_ddot = (w_ddot - 2 u_dot r_dot - u r_ddot) / r.
struct UnitDerivatives {
  Eigen::Vector3d u, u_dot, u_ddot;
};

UnitDerivatives normalize_with_derivatives(const Eigen::Vector3d& w, const Eigen::Vector3d& w_dot,
                                           const Eigen::Vector3d& w_ddot) {
  // One division by |w| and nine products: the control law's frame takes two of these every servo
  // tick, whose eighteen divisions were about 1 % of a campaign draw's time (perf).
  const double inv_r = 1.0 / w.norm();
  UnitDerivatives d;
  d.u = w * inv_r;
  const double r_dot = d.u.dot(w_dot);
  d.u_dot = (w_dot - d.u * r_dot) * inv_r;
  const double r_ddot = d.u_dot.dot(w_dot) + d.u.dot(w_ddot);
  d.u_ddot = (w_ddot - 2.0 * r_dot * d.u_dot - r_ddot * d.u) * inv_r;
  return d;
}

// The axis frame of g (see the header): b = normalized normal-plane part of g, n = b x t.
void axis_frame(const UnitDerivatives& t, Eigen::Vector3d g, UnitDerivatives& n,
                UnitDerivatives& b) noexcept {
  const double g_norm = g.norm();
  bool usable = std::isfinite(g_norm) && g_norm > 0.0;
  if (usable) {
    g /= g_norm;
    usable = (g - g.dot(t.u) * t.u).norm() > 1e-6;
  }
  if (!usable) {
    int k = 0;
    t.u.cwiseAbs().minCoeff(&k);
    g = Eigen::Vector3d::Unit(k);
  }
  const double gt = g.dot(t.u), gt1 = g.dot(t.u_dot), gt2 = g.dot(t.u_ddot);
  const Eigen::Vector3d w = g - gt * t.u;
  const Eigen::Vector3d w1 = -gt1 * t.u - gt * t.u_dot;
  const Eigen::Vector3d w2 = -gt2 * t.u - 2.0 * gt1 * t.u_dot - gt * t.u_ddot;
  b = normalize_with_derivatives(w, w1, w2);
  n.u = b.u.cross(t.u);
  n.u_dot = b.u_dot.cross(t.u) + b.u.cross(t.u_dot);
  n.u_ddot = b.u_ddot.cross(t.u) + 2.0 * b.u_dot.cross(t.u_dot) + b.u.cross(t.u_ddot);
}

}  // namespace

// No interprocedural optimization (no inlining, no cloning): tabulate_reference() below and the
// control law then run the same machine code, so that a table's frames are the control law's
// own to the bit whatever the flags allow (an inlined copy may contract multiplies and adds into
// FMAs differently where the target has them).
[[gnu::noipa]] FrenetFrame frenet_frame(const PathSample& s) noexcept {
  FrenetFrame f;
  const double speed = s.v.norm();
  if (!(speed > 0.0) || !std::isfinite(speed)) return f;  // stopped

  // Eq. 29, t = v / |v|.
  const UnitDerivatives t = normalize_with_derivatives(s.v, s.a, s.j);
  const Eigen::Vector3d c = s.v.cross(s.a);
  const double c_norm = c.norm();
  const double speed3 = speed * speed * speed;
  UnitDerivatives n, b;
  if (s.frame_rule == FrameRule::frenet && c_norm >= kFrenetMinCurvature * speed3) {
    // b = (v x a) / |v x a|; (v x a)' = v x j; (v x a)'' = a x j + v x snap.
    b = normalize_with_derivatives(c, s.v.cross(s.j), s.a.cross(s.j) + s.v.cross(s.snap));
    // Eq. 29 (corrected): n = b x t = (v x (a x v)) / (|v| |a x v|).
    n.u = b.u.cross(t.u);
    n.u_dot = b.u_dot.cross(t.u) + b.u.cross(t.u_dot);
    n.u_ddot = b.u_ddot.cross(t.u) + 2.0 * b.u_dot.cross(t.u_dot) + b.u.cross(t.u_ddot);
    f.status = FrenetStatus::regular;
  } else {
    axis_frame(t, s.frame_axis, n, b);
    f.status = s.frame_rule == FrameRule::axis ? FrenetStatus::axis : FrenetStatus::straight;
  }
  f.kappa = t.u_dot / speed;
  f.rho = c_norm > 0.0 ? speed3 / c_norm : std::numeric_limits<double>::infinity();  // Eq. 30
  f.F << t.u, n.u, b.u;
  f.F_dot << t.u_dot, n.u_dot, b.u_dot;
  f.F_ddot << t.u_ddot, n.u_ddot, b.u_ddot;
  return f;
}

namespace trajectories_detail {

void* allocate_ticks(std::size_t bytes) {
  // The huge page size whether or not the program moved its heaps onto huge pages: the advice
  // below concerns this block alone (a library user's, e.g. the Python module's, too).
  static const std::size_t page = support_detail::transparent_huge_page_size();
  const std::size_t align = page != 0 && bytes >= page ? page : alignof(std::max_align_t);
  const std::size_t size = (std::max<std::size_t>(bytes, 1) + align - 1) / align * align;
  void* p = std::aligned_alloc(align, size);
  if (p == nullptr) throw std::bad_alloc();
  if (align == page) ::madvise(p, size, MADV_HUGEPAGE);  // a hint: the ticks are the same without
  return p;
}

void free_ticks(void* p) noexcept { std::free(p); }

}  // namespace trajectories_detail

ReferenceTicks tabulate_reference(const ReferencePath& path, double servo_rate_hz,
                                  std::size_t n_ticks) {
  if (!(std::isfinite(servo_rate_hz) && servo_rate_hz > 0.0))
    throw InputError(fmt::format(
        "tabulate_reference: servo_rate_hz must be finite and > 0, found {}", servo_rate_hz));
  ReferenceTicks out{path, servo_rate_hz, {}};
  out.ticks.reserve(n_ticks);
  const double T = 1.0 / servo_rate_hz;  // as simulate() forms t
  PathAnchor anchor;
  for (std::size_t k = 0; k < n_ticks; ++k) {
    const PathSample s = path.sample(static_cast<double>(k) * T, anchor);
    out.ticks.push_back({s, frenet_frame(s)});
  }
  return out;
}

}  // namespace ccs
