#pragma once
// The Frenet frame of a reference path (paper Eqs. 28-29, corrected) and its first and second
// time derivatives, for the contour/lag control law (Eq. 43 frame-rate terms).
//
// Conventions, stated once:
// - F = [t n b] (columns, world frame), right-handed, orthonormal (Eq. 28):
//     t = v / |v|,
//     n = (v x (a x v)) / (|v| |a x v|)   (Eq. 29 as corrected in the reference notes),
//     b = t x n = (v x a) / |v x a|.
//   n points towards the centre of curvature.
// - F_dot, F_ddot are the exact time derivatives of F along the path (not finite differences):
//   t from (v, a, j), b from (v x a) and its derivatives v x j and a x j + v x snap, n = b x t.
//   F_ddot needs the fourth derivative of x_ref (the derivative of the torsion); PathSample
//   carries it.
// - Straight path (|v x a| <= kFrenetStraightSine |v| |a|, i.e. v and a parallel to within
//   1e-10 rad, or a = 0): the osculating plane is undefined. Fallback: n is the caller's
//   `fallback_normal` with its t-component removed and normalized (pass the previous tick's n
//   to keep the frame continuous, or a fixed reference direction); if that is (nearly) parallel
//   to t, the coordinate axis least aligned with t is used instead. b = t x n, rho = +inf, and
//   the derivatives are the exact derivatives of this projected frame (zero on a straight line
//   at constant speed). status = straight.
// - Zero speed (v = 0 or not finite): nothing is defined; F = I, F_dot = F_ddot = 0, rho = 0,
//   status = stopped.

#include <Eigen/Core>

#include "trajectories/reference_path.h"

namespace ccs {

/// Below this sine of the angle between v and a the path counts as straight.
inline constexpr double kFrenetStraightSine = 1e-10;

enum class FrenetStatus {
  regular,   ///< Eq. 29 frame
  straight,  ///< fallback normal (see the header comment)
  stopped,   ///< |v| = 0: frame undefined, identity returned
};
[[nodiscard]] const char* to_string(FrenetStatus s);

struct FrenetFrame {
  Eigen::Matrix3d F = Eigen::Matrix3d::Identity();   ///< [t n b], Eq. 28
  Eigen::Matrix3d F_dot = Eigen::Matrix3d::Zero();   ///< dF/dt, 1/s
  Eigen::Matrix3d F_ddot = Eigen::Matrix3d::Zero();  ///< d2F/dt2, 1/s^2
  double rho = 0.0;  ///< radius of curvature |v|^3 / |v x a| (Eq. 30), m; +inf when straight
  FrenetStatus status = FrenetStatus::stopped;

  [[nodiscard]] Eigen::Vector3d t() const { return F.col(0); }
  [[nodiscard]] Eigen::Vector3d n() const { return F.col(1); }
  [[nodiscard]] Eigen::Vector3d b() const { return F.col(2); }
};

/// Frenet frame of sample `s` (uses s.v, s.a, s.j, s.snap) and its derivatives. Never throws,
/// never allocates (~50 ns). `fallback_normal` is used only when the path is straight at s (see
/// the header comment); it need not be unit length.
[[nodiscard]] FrenetFrame frenet_frame(const PathSample& s, const Eigen::Vector3d& fallback_normal =
                                                                Eigen::Vector3d::UnitZ()) noexcept;

}  // namespace ccs
