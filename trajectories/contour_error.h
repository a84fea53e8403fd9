#pragma once
// Contour and lag error: the paper's circular approximation (Sec. 3.1, Eqs. 30-37) for the
// servo tick, and the true contour error (shortest distance from the tool tip to the reference
// path) by a local closest-point search, for verification.
//
// Conventions, stated once:
// - Tracking error e = x_ref - x_E (Eq. 40), m, world frame; x_E is the tool-tip position.
// - Local coordinates of the tool tip: d = x_E - x_ref = -e, (d_t, d_n, d_b) = F^T d with the
//   path frame F = [t n b] of frenet.h. Below, "osculating coordinates" are those of the
//   Frenet frame O = [t k^ t x k^], k^ = kappa / |kappa| (n towards the centre of curvature);
//   the path frame's normal plane may be turned against it (O = F P, P a rotation about t by
//   phi = atan2(kappa_b, kappa_n), F^T kappa = (0, kappa_n, kappa_b): phi = 0 for the Frenet
//   frame, pi on the clockwise lobe of a figure eight). The osculating-circle construction is
//   done in O and its results are expressed in F (eps = P eps_O), so they do not depend on how
//   the frame's normal plane is oriented, and they are continuous as the curvature goes to 0.
// - The circular approximation replaces the path near x_ref(t_o) by its osculating circle:
//   radius rho (Eq. 30), centre p_circ = x_ref + rho k^ (Eq. 31), in the t-k^ plane through x_ref.
//   theta_circ is the angle at p_circ from x_ref to the projection of x_E on that plane.
//   Eq. 33 prints theta = acos(v_XC . n), which loses the sign and (through v_XC's b-component)
//   mixes in the binormal offset. Here theta = atan2(-d_t, rho - d_n): the signed angle of the
//   projection of v_XC on the t-n plane (which the paper assumes equal to v_XC), so that the
//   rotated normal n' of Eqs. 34-35 is exactly aligned with that projection. theta < 0 when the
//   tool is ahead of the reference (d_t > 0). (d_n, d_b here in osculating coordinates.)
//   Computed as theta = atan2(-d_t kappa, 1 - d_n kappa) (the same angle, no rho): theta -> 0
//   and F' -> F continuously as kappa -> 0, e.g. through an inflection. A curvature below
//   1e-200 1/m counts as straight (the difference is below kappa |d|^2).
// - Eq. 35 in the path frame: F' = F R_theta with R_theta = P R_34(theta) P^T (R_34 = Eq. 34):
//   the rotation by theta about the osculating binormal, written in F's coordinates; for the
//   Frenet frame (P = I) it is Eq. 34 literally.
// - Eq. 36's eps = F'^T e is then, in closed form,
//     eps_t = rho sin(theta),  eps_n = d_in - rho cos(theta),  eps_b = -d_b,
//   d_in = |p_circ - proj(x_E)|. Its eps_n is not the signed distance to the circle
//   d_in - rho: it exceeds it by rho (1 - cos theta) ~ lag^2 / (2 rho) >= 0, the second-order
//   price of measuring e from x_ref(t_o) instead of from the closest point. So Eq. 37
//   over-estimates the contour error of a tool outside the osculating circle and
//   under-estimates it inside (the paper's Fig. 9 remark near the minimum radius). The result
//   therefore also carries the exact distance to the osculating circle ("eps_circle"), which
//   equals the true contour error whenever the path is a circle (or a line), and differs from
//   it by O(|e|^3 / rho^2) on other smooth paths.

#include <Eigen/Core>
#include <optional>

#include "trajectories/frenet.h"
#include "trajectories/reference_path.h"

namespace ccs {

enum class CircularStatus {
  ok,        ///< curvature > 0, theta defined
  straight,  ///< curvature 0 (< 1e-200 1/m): the circle is the tangent line (theta = 0, F' = F)
  on_axis,   ///< x_E projects onto p_circ: theta undefined, set to 0 (contour error ~ rho)
  stopped,   ///< frame.status == stopped: eps = e in world axes, nothing else defined
};
[[nodiscard]] const char* to_string(CircularStatus s);

/// Result of circular_contour_error(). Lengths in m, angles in rad.
struct CircularContourError {
  /// Eq. 36: eps = F'^T e = [eps_t (lag), eps_n, eps_b (contour, along the path frame's n', b')].
  /// For the Frenet frame eps_n is in the osculating plane and eps_b along the binormal. This
  /// is the quantity the Eq. 43 control law regulates.
  Eigen::Vector3d eps = Eigen::Vector3d::Zero();
  double contour = 0.0;  ///< Eq. 37: sqrt(eps_n^2 + eps_b^2)
  double lag = 0.0;      ///< Eq. 37: |eps_t|
  double theta = 0.0;    ///< Eq. 33 (signed, see the header comment)
  double rho = 0.0;      ///< Eq. 30 (copied from the frame); +inf when straight
  Eigen::Matrix3d F_rot = Eigen::Matrix3d::Identity();  ///< Eq. 35: F' = F R_theta
  /// Eq. 34 in the frame's coordinates (see the header comment): F_rot = F R_theta, eps =
  /// R_theta^T F^T e. Identity when straight or stopped.
  Eigen::Matrix3d R_theta = Eigen::Matrix3d::Identity();
  /// Eq. 31: p_circ = x_ref + rho k^; NaN unless status == ok or on_axis.
  Eigen::Vector3d p_circ = Eigen::Vector3d::Zero();
  /// Exact error against the osculating circle (the line when straight), same signs as eps:
  /// [rho theta (arc-length lag), then the in-plane distance d_in - rho (> 0 outside the
  /// circle) along n' and the binormal offset along b', both in osculating coordinates and
  /// turned into the frame's (n', b') by P].
  Eigen::Vector3d eps_circle = Eigen::Vector3d::Zero();
  /// Shortest distance from x_E to the osculating circle (to the tangent line when straight).
  double contour_circle = 0.0;
  CircularStatus status = CircularStatus::stopped;
};

/// Contour and lag error of tool tip x_E (m) against reference sample `ref` with its path
/// frame `frame` = frenet_frame(ref) (Eqs. 30-37; uses frame.F, frame.kappa, frame.rho).
/// Never throws, never allocates (~60 ns). Cancellation-free: d_in - rho is formed as
/// (kappa (d_t^2 + d_n^2) - 2 d_n) / (d_in kappa + 1), so errors of 1e-9 m on a 0.03 m path
/// keep full relative precision.
[[nodiscard]] CircularContourError circular_contour_error(const PathSample& ref,
                                                          const FrenetFrame& frame,
                                                          const Eigen::Vector3d& x_E) noexcept;

// ------------------------------------------------------------------------------------------
// True contour error
// ------------------------------------------------------------------------------------------

/// Options of closest_point().
struct ClosestPointOptions {
  /// Half-width of the search window [t_guess - w, t_guess + w] (clipped to [0, duration]), s.
  /// Must exceed the expected lag in time (lag distance / speed) and stay below the time the
  /// path needs to come back near itself, so the search cannot jump to another branch.
  double window = 0.05;
  /// Uniform samples of |x_E - p(s)|^2 on the window (>= 3). The spacing must resolve the path:
  /// 2 w / (samples - 1) times the speed well below the smallest radius of curvature.
  int samples = 33;
  /// Newton/bisection iteration limit on the bracket.
  int max_iterations = 60;
};

enum class ClosestPointStatus {
  interior,     ///< stationary point inside the window: (x_E - p(s)) . v(s) = 0
  path_start,   ///< the distance is smallest at s = 0 (end of the path, not a stationary point)
  path_end,     ///< ... at s = duration
  window_edge,  ///< smallest at a window edge inside the path: widen the window or fix t_guess
};
[[nodiscard]] const char* to_string(ClosestPointStatus s);

/// Result of closest_point().
struct ClosestPoint {
  double t = 0.0;         ///< path parameter (time) of the closest point, s (to ~4 eps max(T, 1 s))
  double distance = 0.0;  ///< |x_E - p(t)|, the true contour error, m
  Eigen::Vector3d vector = Eigen::Vector3d::Zero();  ///< x_E - p(t), m
  Eigen::Vector3d point = Eigen::Vector3d::Zero();   ///< p(t), m
  /// |(x_E - p) . v| / (|x_E - p| |v|) at the result: cosine of the angle between the error
  /// vector and the tangent (0 at an interior solution; 0 when distance = 0).
  double orthogonality = 0.0;
  int evaluations = 0;  ///< path samples used
  ClosestPointStatus status = ClosestPointStatus::interior;
};

/// The point of `path` nearest to x_E (m) within the window around t_guess (s): a uniform scan
/// of the squared distance picks the best sample, whose neighbours bracket a minimum; a
/// safeguarded Newton iteration on g(s) = -(x_E - p(s)) . v(s) (g' = |v|^2 - (x_E - p) . a,
/// bisection whenever the Newton step leaves the bracket or g' <= 0) converges to it to
/// rounding. Points of other branches outside the window are never considered.
/// Allocation-free; cost ~ (samples + 5) path samples. @throws InputError for a non-finite
/// x_E or t_guess, window <= 0, samples < 3 or max_iterations < 1. @throws NumericalError when
/// an interior result fails its own check (tangential component of x_E - p above 1e-6 of the
/// distance plus 64 eps |p|), which a bracketed root cannot produce.
[[nodiscard]] ClosestPoint closest_point(const ReferencePath& path, const Eigen::Vector3d& x_E,
                                         double t_guess, const ClosestPointOptions& options = {});

/// The closest point followed from a known one, as a simulation does from tick to tick: Newton's
/// iteration on g(s) (above) from s = t_guess, with no scan and no bracket, which is how
/// closest_point() itself ends when its best sample is t_guess. Accepted only if it converges
/// (the Newton correction below the resolution of s) within `window` of t_guess and inside the
/// path, with g' > 0 at every iterate, g' >= |v|^2 / 2 at the answer (x_E within about half the
/// radius of curvature: a strict local minimum, the only one that near) and the stationarity
/// check of closest_point(); status interior. Otherwise std::nullopt: take closest_point(). The
/// answer is the minimum Newton reaches from t_guess, not a search of the window, so t_guess must
/// be nearer to it than to the path's other branches (the previous tick's parameter plus a tick
/// is). At most max_iterations + 1 path samples (2-3 from a tick-near guess), allocation-free.
/// With `anchor`, the path samples take their trig from it (PathAnchor, reference_path.h: to an
/// ulp of libm's, as a simulation's tracking does tick after tick).
/// @throws InputError for a non-finite x_E or t_guess, window <= 0 or max_iterations < 1.
[[nodiscard]] std::optional<ClosestPoint> track_closest_point(const ReferencePath& path,
                                                              const Eigen::Vector3d& x_E,
                                                              double t_guess, double window,
                                                              int max_iterations = 8,
                                                              PathAnchor* anchor = nullptr);

}  // namespace ccs
