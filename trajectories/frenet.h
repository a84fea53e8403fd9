#pragma once
// The moving frame of a reference path ("path frame") and its first and second time
// derivatives, for the contour/lag error (Eqs. 30-37) and the control law (Eqs. 41-43 with the
// frame-rate terms). It is the paper's Frenet frame (Eqs. 28-29, corrected) wherever that is
// well defined, and a rotation-minimizing frame where the Frenet frame is not (inflections,
// straight segments).
//
// What the frame is. F = [t n b] (columns, world frame), right-handed, orthonormal, t = v / |v|.
// Each PathSample says how n and b are built (PathSample::frame_rule, frame_axis):
// - FrameRule::frenet (the hemisphere, and hand-made samples): Eq. 29 as corrected,
//     n = (v x (a x v)) / (|v| |a x v|),  b = t x n = (v x a) / |v x a|,
//   n towards the centre of curvature. status = regular.
//   Only while the curvature kappa = |v x a| / |v|^3 is >= kFrenetMinCurvature = 1 1/m
//   (radius of curvature <= 1 m; the machine's workspace is 30 mm). Below it the axis frame of
//   frame_axis is used instead, status = straight: a guard so that no sample can make the Frenet
//   rates blow up, not a smooth transition (the frame jumps where a Frenet-rule path crosses the
//   threshold). No shipped path crosses it: a curve on a sphere has kappa >= 1 / radius, and
//   HemispherePath requires radius < 1 m.
// - FrameRule::axis (line, circle, helix, figure eight): with the path's constant axis g,
//     b = (g - (g.t) t) / |g - (g.t) t|,  n = b x t.   status = axis.
//   For a planar path with g = the plane normal (circle, figure eight) b = g is constant and
//   this is the rotation-minimizing (parallel-transport, Bishop) frame: its angular velocity
//   |v| kappa_s b has no component along t. It is the Frenet frame up to sign: n = +N, b = +B
//   where the path turns counter-clockwise about g (signed curvature kappa_s > 0), n = -N,
//   b = -B where it turns clockwise. On a circle (always counter-clockwise about its normal)
//   and on a circular helix (the normal-plane part of the axis is the Frenet binormal) it is
//   exactly the Frenet frame. On a line it is constant (g fixed perpendicular to the line).
//   If g is zero, not finite or within 1e-6 rad of t, the coordinate axis least aligned with t
//   is used instead (discontinuous; the shipped paths never get there: line, circle and figure
//   eight have g perpendicular to t, a helix is refused when its tangent comes within 1e-5 rad
//   of its axis).
// - Zero speed (v = 0 or not finite): nothing is defined; F = I, F_dot = F_ddot = 0, rho = 0,
//   kappa = 0, status = stopped.
//
// Why this frame (and not a Frenet frame blended into a rotation-minimizing frame below a
// curvature, or a rotation-minimizing frame everywhere):
// - The Frenet frame is undefined where v x a = 0 and its rates grow like 1/|v x a| (F_dot,
//   through the torsion (v x a).j / |v x a|^2) and 1/|v x a|^2 (F_ddot); at a planar inflection
//   n and b change sign, so eps_n, eps_b flip and a dynamic K* keeps its state in the old frame.
//   The straight-path test used to compare the angle between v and a (which stays large at
//   constant speed as |a| -> 0) instead of the curvature, so those rates were reached.
// - Inflections and straight segments of the shipped paths are all planar (line, figure eight);
//   there the rotation-minimizing frame is closed-form (b = plane normal), needs only v, a, j
//   and no division by the curvature, and equals the Frenet frame up to sign. A blend of Frenet
//   and rotation-minimizing frames cannot be continuous at a planar inflection: past it the
//   Frenet n is minus the rotation-minimizing n, so the blend has to turn the frame by 180 deg
//   about t inside the blending band (frame rates ~ pi / band time) or flip it.
// - On the non-planar paths the Frenet frame is already well conditioned (helix: constant
//   curvature and torsion; hemisphere: kappa >= 1 / radius). A rotation-minimizing frame there
//   differs from the Frenet frame by the integral of the torsion along the path (a table for
//   the hemisphere) and would change the paper's frame on the paper's own trajectory. So the
//   hemisphere keeps Eq. 29, and circle and helix get the same frame by the axis rule.
//   Every frame here is a closed-form function of one sample: deterministic in path time, no
//   state, no table, no integration error.
//
// Rates (exact derivatives, rounding only; not finite differences). With the unit tangent's
//   t_dot = (a - (a.t) t) / |v| = |v| kappa_vec,  kappa_vec = (a - (a.t) t) / |v|^2 (1/m),
//   t_ddot = (j - 2 (t.a) t_dot - (t_dot.a + t.j) t) / |v|:
// - axis frame: w = g - (g.t) t, w_dot = -(g.t_dot) t - (g.t) t_dot,
//   w_ddot = -(g.t_ddot) t - 2 (g.t_dot) t_dot - (g.t) t_ddot; b and its rates from w by the
//   derivatives of w / |w|; n_dot = b_dot x t + b x t_dot,
//   n_ddot = b_ddot x t + 2 b_dot x t_dot + b x t_ddot. Needs v, a, j (not the snap).
//   Planar case (b = g): F_dot = [t_dot, g x t_dot, 0], F_ddot = [t_ddot, g x t_ddot, 0], so
//     |F_dot|_F = sqrt(2) |t_dot| <= sqrt(2) |a| / |v|,
//     |F_ddot|_F = sqrt(2) |t_ddot| <= sqrt(2) (2 |j| / |v| + 3 |a|^2 / |v|^2)   (1/s, 1/s^2),
//   bounded independently of the curvature: 0 on a straight line at constant speed, F_dot = 0
//   and F_ddot = [t_ddot, g x t_ddot, 0] (finite) at an inflection. In general (g not normal to
//   the path) the rates are bounded by multiples of |t_dot| / s_g, |t_ddot| / s_g and
//   (|t_dot| / s_g)^2, s_g = |g - (g.t) t| = sine of the angle between g and t.
// - Frenet frame: t from (v, a, j), b from (v x a) and its derivatives v x j and
//   a x j + v x snap, n = b x t (F_ddot needs the snap, through the derivative of the torsion).
//   F_dot = |v| F [[0, -kappa, 0], [kappa, 0, -tau], [0, tau, 0]] (Frenet-Serret),
//   tau = (v x a).j / |v x a|^2, |tau| <= |j| / (kappa |v|^3); with kappa >= kFrenetMinCurvature
//   |F_dot|_F <= sqrt(2) |v| (kappa + |j| / (kFrenetMinCurvature |v|^3)).
//
// Continuity (along any path whose position is C^3, resp. C^4 for the Frenet rule, with
// |v| > 0): F is continuous, F_dot continuous where a is, F_ddot where j is (Frenet: where the
// snap is); no status change happens along a shipped path. Through a straight segment and an
// inflection the axis frame (line, figure eight) is smooth and keeps the sign of n and b.
//
// Curvature and rho: kappa (the curvature vector kappa_vec above, world frame, 1/m) and
// rho = |v|^3 / |v x a| (Eq. 30, m; +inf where v x a = 0) are reported for every rule. In the
// frame's coordinates F^T kappa = (0, kappa_n, kappa_b): (kappa, 0) for the Frenet frame,
// (kappa_s, 0) for a planar axis frame; circular_contour_error() uses it to place the
// osculating circle whatever the orientation of the frame's normal plane.

#include <Eigen/Core>
#include <cstddef>
#include <vector>

#include "trajectories/reference_path.h"

namespace ccs {

enum class FrenetStatus {
  regular,   ///< FrameRule::frenet, curvature >= kFrenetMinCurvature: Eq. 29
  axis,      ///< FrameRule::axis: the axis frame of the path's frame_axis
  straight,  ///< FrameRule::frenet below kFrenetMinCurvature: axis frame of frame_axis
  stopped,   ///< |v| = 0: frame undefined, identity returned
};
[[nodiscard]] const char* to_string(FrenetStatus s);

struct FrenetFrame {
  Eigen::Matrix3d F = Eigen::Matrix3d::Identity();   ///< [t n b], Eq. 28
  Eigen::Matrix3d F_dot = Eigen::Matrix3d::Zero();   ///< dF/dt, 1/s
  Eigen::Matrix3d F_ddot = Eigen::Matrix3d::Zero();  ///< d2F/dt2, 1/s^2
  /// Curvature vector dt/ds = (a - (a.t) t) / |v|^2, world frame, 1/m (0 when straight/stopped).
  Eigen::Vector3d kappa = Eigen::Vector3d::Zero();
  double rho = 0.0;  ///< radius of curvature |v|^3 / |v x a| (Eq. 30), m; +inf when v x a = 0
  FrenetStatus status = FrenetStatus::stopped;

  [[nodiscard]] Eigen::Vector3d t() const { return F.col(0); }
  [[nodiscard]] Eigen::Vector3d n() const { return F.col(1); }
  [[nodiscard]] Eigen::Vector3d b() const { return F.col(2); }
};

/// The path frame of sample `s` (uses s.v, s.a, s.j, s.snap, s.frame_rule, s.frame_axis) and its
/// derivatives; see the header comment. Never throws, never allocates (~50 ns).
[[nodiscard]] FrenetFrame frenet_frame(const PathSample& s) noexcept;

/// The reference as a servo loop reads it at tick k: the sample at t = k T and its frame.
struct ReferenceTick {
  PathSample sample;
  FrenetFrame frame;
};

namespace trajectories_detail {
// Memory for the ticks (std::bad_alloc if there is none): where the administrator lets programs
// ask for transparent huge pages and the block spans one, aligned to huge pages and advised
// MADV_HUGEPAGE, so that writing 100 MB of ticks takes 50 page faults, not 25,000 (~8 us each on
// the PVM host: 0.2 s, several times as long as computing the ticks).
void* allocate_ticks(std::size_t bytes);
void free_ticks(void* p) noexcept;
template <class T>
struct TickAllocator {
  using value_type = T;
  TickAllocator() = default;
  template <class U>
  TickAllocator(const TickAllocator<U>&) noexcept {}
  T* allocate(std::size_t n) { return static_cast<T*>(allocate_ticks(n * sizeof(T))); }
  void deallocate(T* p, std::size_t) noexcept { free_ticks(p); }
  template <class U>
  bool operator==(const TickAllocator<U>&) const noexcept {
    return true;
  }
};
}  // namespace trajectories_detail

/// The reference of a batch of runs on one path at one servo rate, read once and shared: every
/// run reads the same samples tick by tick, and computing them was ~5 % of a tick.
struct ReferenceTicks {
  ReferencePath path;          ///< the path the ticks were read from (a copy)
  double servo_rate_hz = 0.0;  ///< Hz
  /// ticks[k]: t = k T
  std::vector<ReferenceTick, trajectories_detail::TickAllocator<ReferenceTick>> ticks;
};

/// path.sample(k T, anchor) for k = 0 .. n_ticks - 1 in that order with one PathAnchor, as a
/// run reads them tick by tick (T = 1 / servo_rate_hz, t = k T as the run computes it), and
/// frenet_frame() of each: bit for bit what the run would compute on this path or on any
/// ReferencePath::identical() to it. ~500 B a tick (100 MB for the default spec's 200,000).
/// @throws InputError if servo_rate_hz is not finite and > 0.
[[nodiscard]] ReferenceTicks tabulate_reference(const ReferencePath& path, double servo_rate_hz,
                                                std::size_t n_ticks);

}  // namespace ccs
