#pragma once
// Reference paths of the tool tip with analytic time derivatives: the paper's hemisphere
// trajectory (Eqs. 56-57, Fig. 6), straight-line, circle and helix segments, and a planar
// figure eight (lemniscate of Gerono) with two inflections per period.
//
// Conventions, stated once (the same as plant_models/machine.h):
// - SI units: m, s, rad. Positions in the machine base frame {O}, z up.
// - Pose x = [p; alpha, beta, gamma]: tool-tip position p and ZYZ Euler angles,
//   R = Rz(alpha) Ry(beta) Rz(gamma); the tool axis is R e_z (from the tip towards the spindle).
// - A path is the image of t in [0, duration()]; sample(t) evaluates the analytic formula for
//   any finite t (it extrapolates outside that interval), so callers decide what "past the end"
//   means. Time derivatives are exact (no finite differences).
// - PathSample carries the fourth derivative (snap) as well: the second time derivative of the
//   Frenet frame (needed by the Eq. 43 frame-rate terms) depends on the derivative of the
//   torsion, which needs x^(4). All paths here are analytic, so it costs a few flops.
// - PathSample also says which moving frame the path uses (frame_rule, frame_axis; see
//   trajectories/frenet.h for the frame and why): the Frenet frame for the hemisphere (its
//   curvature is >= 1 / radius everywhere), the axis frame (binormal = the normal-plane part of
//   a constant axis) for the line, circle, helix and figure eight. Both are closed-form functions
//   of the sample, so the frame is a deterministic function of path time.
//
// Per-tick use: sample() is noexcept, allocation-free and works on fixed-size Eigen types; the
// path kinds are held in a std::variant (no heap, no virtual call). Validation happens once, in
// the constructors, which throw ccs::InputError.

#include <Eigen/Core>
#include <string_view>
#include <variant>

#include "support/near_trig.h"

namespace ccs {

using Vector6d = Eigen::Matrix<double, 6, 1>;

/// Which moving frame frenet_frame() builds for a sample (trajectories/frenet.h).
enum class FrameRule : unsigned char {
  /// The Frenet frame of Eq. 29, for paths whose curvature never drops below
  /// kFrenetMinCurvature (the hemisphere: a curve on a sphere has curvature >= 1 / radius).
  /// Below it the axis frame of frame_axis is used instead (a guard for hand-made samples).
  frenet,
  /// The axis frame: b = normal-plane part of the constant axis frame_axis, n = b x t. For a
  /// planar path with frame_axis = the plane normal this is the rotation-minimizing frame and
  /// the Frenet frame up to the sign of n and b, continuous through inflections.
  axis,
};

/// Curvature (1/m) below which FrameRule::frenet falls back to the axis frame: radius of
/// curvature 1 m, 33 times the machine's 30 mm workspace. HemispherePath requires radius < 1 m.
inline constexpr double kFrenetMinCurvature = 1.0;

/// One evaluation of a reference path at time t (s).
struct PathSample {
  double t = 0.0;                                        ///< s
  Eigen::Vector3d p = Eigen::Vector3d::Zero();           ///< tool-tip position x_ref, m
  Eigen::Vector3d v = Eigen::Vector3d::Zero();           ///< dx_ref/dt, m/s
  Eigen::Vector3d a = Eigen::Vector3d::Zero();           ///< d2x_ref/dt2, m/s^2
  Eigen::Vector3d j = Eigen::Vector3d::Zero();           ///< d3x_ref/dt3 (jerk), m/s^3
  Eigen::Vector3d snap = Eigen::Vector3d::Zero();        ///< d4x_ref/dt4, m/s^4
  Eigen::Vector3d euler = Eigen::Vector3d::Zero();       ///< [alpha, beta, gamma] ZYZ, rad
  Eigen::Vector3d euler_dot = Eigen::Vector3d::Zero();   ///< rad/s
  Eigen::Vector3d euler_ddot = Eigen::Vector3d::Zero();  ///< rad/s^2
  /// Frame of this sample (trajectories/frenet.h). Hand-made samples get the Frenet frame.
  FrameRule frame_rule = FrameRule::frenet;
  /// Constant axis g of the axis frame (any length > 0; the paths store it unit): the plane
  /// normal of a circle or figure eight, the helix axis, a fixed normal of a line. Also the
  /// fallback axis of FrameRule::frenet below kFrenetMinCurvature.
  Eigen::Vector3d frame_axis = Eigen::Vector3d::UnitZ();

  /// x = [p; alpha, beta, gamma] (m, rad).
  [[nodiscard]] Vector6d pose() const;
  /// dx/dt = [v; euler_dot] (m/s, rad/s).
  [[nodiscard]] Vector6d pose_dot() const;
  /// d2x/dt2 = [a; euler_ddot] (m/s^2, rad/s^2).
  [[nodiscard]] Vector6d pose_ddot() const;
};

// ------------------------------------------------------------------------------------------
// Hemisphere trajectory (paper Eqs. 56-57, Fig. 6)
// ------------------------------------------------------------------------------------------

/// Parameters of the hemisphere trajectory. Defaults are the paper's (Eq. 57):
///   sigma(t) = sigma_centre + sigma_amplitude sin(sigma_rate t + sigma_phase)
///            = pi/4 + pi/18 sin(1.5 pi t),
///   omega(t) = omega_start + omega_rate t = 0.1 pi t,   R_ws = 0.030 m,
/// and Eq. 56:
///   p     = centre + R_ws (cos sigma cos omega, cos sigma sin omega, sin sigma),
///           centre = (0, 0, -0.08) m,
///   alpha = omega,  beta = pi/2 - sigma,  gamma = gamma (0).
/// sigma is the elevation of the tip above the sphere's equator (35..55 deg); beta = pi/2 - sigma
/// is the inclination of the tool axis from z, and R e_z = (cos sigma cos omega, cos sigma sin
/// omega, sin sigma) is the outward sphere normal at p: the tool lies along the radius, its tip
/// on the sphere and pointing at the sphere centre (the paper's Eq. 56 verbatim).
/// The paper gives no duration; the default 20 s is one revolution of omega (0.1 pi t = 2 pi),
/// after which the path closes on itself (p(20) = p(0), v(20) = v(0)).
struct HemispherePathParams {
  double radius = 0.030;                                      ///< R_ws, m
  Eigen::Vector3d centre = Eigen::Vector3d(0.0, 0.0, -0.08);  ///< sphere centre, m
  double sigma_centre = 0.78539816339744830962;               ///< pi/4, rad
  double sigma_amplitude = 0.17453292519943295769;            ///< pi/18, rad
  double sigma_rate = 4.7123889803846896740;   ///< 1.5 pi, rad/s (argument of the sine)
  double sigma_phase = 0.0;                    ///< rad
  double omega_start = 0.0;                    ///< rad
  double omega_rate = 0.31415926535897932385;  ///< 0.1 pi, rad/s
  double gamma = 0.0;                          ///< constant third Euler angle, rad
  double duration = 20.0;                      ///< s
};

/// The angles whose sin and cos a trajectory's path samples take from an anchor
/// (support/near_trig.h): the hemisphere's sigma phase, sigma and azimuth. For samples along a
/// trajectory (the servo tick's reference, the closest-point tracking): to an ulp of the
/// samples without it in absolute terms, three sincos less a sample; one anchor per sequence of
/// samples (and per thread). A new one starts invalid; any time can be given to it.
struct PathAnchor {
  AngleAnchor phase, sigma, azimuth;
};

class HemispherePath {
 public:
  /// @throws InputError when radius <= 0 or >= 1 / kFrenetMinCurvature = 1 m (the path uses the
  /// Frenet frame, which needs curvature >= kFrenetMinCurvature; on a sphere it is >= 1 /
  /// radius), a value is not finite, sigma_amplitude < 0,
  /// sigma_rate < 0, omega_rate == 0 (the tip would stop at the sigma turning points),
  /// duration <= 0, or the sigma range [centre - amplitude, centre + amplitude] is not inside
  /// (0, 90) deg (open: at 90 deg the Euler angles are singular, at 0 the tip leaves the
  /// hemisphere).
  explicit HemispherePath(const HemispherePathParams& params);
  [[nodiscard]] PathSample sample(double t) const noexcept;
  /// sample(t).p alone (bit for bit the same), for searches that need only the position.
  [[nodiscard]] Eigen::Vector3d position(double t) const noexcept;
  /// sample(t) with only t, p, v, a and frame_rule set (bit for bit sample()'s; the rest zero).
  [[nodiscard]] PathSample sample_to_acceleration(double t) const noexcept;
  /// sample() and sample_to_acceleration() with their trig from `anchor` (PathAnchor).
  [[nodiscard]] PathSample sample(double t, PathAnchor& anchor) const noexcept;
  [[nodiscard]] PathSample sample_to_acceleration(double t, PathAnchor& anchor) const noexcept;
  [[nodiscard]] double duration() const noexcept { return params_.duration; }
  [[nodiscard]] const HemispherePathParams& params() const noexcept { return params_; }
  /// sigma(t) (Eq. 57), rad.
  [[nodiscard]] double sigma(double t) const noexcept;

 private:
  HemispherePathParams params_;
};

// ------------------------------------------------------------------------------------------
// Straight line, circle, helix (constant tip speed, constant tool orientation)
// ------------------------------------------------------------------------------------------

/// p(t) = start + speed t u, u = (end - start) / |end - start|, t in [0, |end - start| / speed].
/// Frame: constant, n = the normal-plane part of +z (of +x when the line is within 0.1 rad of
/// vertical), b = u x n (frame_axis = b).
struct LinePathParams {
  Eigen::Vector3d start = Eigen::Vector3d(0.0, 0.0, -0.05);  ///< m
  Eigen::Vector3d end = Eigen::Vector3d(0.01, 0.0, -0.05);   ///< m
  double speed = 0.01;                                       ///< tip speed, m/s
  Eigen::Vector3d euler = Eigen::Vector3d::Zero();           ///< fixed ZYZ tool orientation, rad
};

/// Circle of radius `radius` about `centre` in the plane normal to `normal`, traversed
/// counter-clockwise about `normal` (right-hand rule) at constant tip speed. The start point is
/// centre + radius e1, e1 = start_direction projected onto the plane and normalized.
/// Frame: axis frame with frame_axis = normal, which is the Frenet frame (n towards the centre).
struct CirclePathParams {
  Eigen::Vector3d centre = Eigen::Vector3d(0.0, 0.0, -0.05);   ///< m
  double radius = 0.01;                                        ///< m
  Eigen::Vector3d normal = Eigen::Vector3d::UnitZ();           ///< any length > 0
  Eigen::Vector3d start_direction = Eigen::Vector3d::UnitX();  ///< not parallel to normal
  double speed = 0.01;                                         ///< tip speed, m/s
  double duration = 6.2831853071795864769;          ///< s (default: one revolution at the defaults)
  Eigen::Vector3d euler = Eigen::Vector3d::Zero();  ///< fixed ZYZ tool orientation, rad
};

/// Circular helix: p(t) = centre + radius (cos th e1 + sin th e2) + (pitch / 2 pi) th a,
/// th = w t, w = speed / sqrt(radius^2 + (pitch / 2 pi)^2) (constant tip speed), a = axis/|axis|,
/// e1 from start_direction as for the circle, e2 = a x e1. pitch (m per turn) may be negative
/// (descending) or zero (a circle). Frame: axis frame with frame_axis = a; for a circular helix
/// the normal-plane part of the axis is the Frenet binormal, so this is the Frenet frame.
struct HelixPathParams {
  Eigen::Vector3d centre = Eigen::Vector3d(0.0, 0.0, -0.05);   ///< axis point at t = 0, m
  double radius = 0.01;                                        ///< m
  Eigen::Vector3d axis = Eigen::Vector3d::UnitZ();             ///< any length > 0
  Eigen::Vector3d start_direction = Eigen::Vector3d::UnitX();  ///< not parallel to axis
  double pitch = 0.002;                                        ///< rise per turn, m
  double speed = 0.01;                                         ///< tip speed, m/s
  double duration = 6.0;                                       ///< s
  Eigen::Vector3d euler = Eigen::Vector3d::Zero();             ///< fixed ZYZ tool orientation, rad
};

class LinePath {
 public:
  /// @throws InputError for non-finite values, speed <= 0 or start == end.
  explicit LinePath(const LinePathParams& params);
  [[nodiscard]] PathSample sample(double t) const noexcept;
  [[nodiscard]] double duration() const noexcept { return duration_; }
  [[nodiscard]] const LinePathParams& params() const noexcept { return params_; }

 private:
  LinePathParams params_;
  Eigen::Vector3d velocity_;
  Eigen::Vector3d frame_axis_;
  double duration_;
};

/// Circle and helix share this implementation (a circle is a helix of pitch 0).
class HelixPath {
 public:
  /// @throws InputError for non-finite values, radius <= 0, speed <= 0, duration <= 0, a zero
  /// axis, a start_direction (nearly) parallel to the axis, or a pitch so steep that the tangent
  /// comes within 1e-5 rad of the axis (|pitch| / 2 pi > 1e5 radius: the frame takes its binormal
  /// from the axis). `what` prefixes the messages.
  HelixPath(const HelixPathParams& params, std::string_view what = "helix path");
  [[nodiscard]] PathSample sample(double t) const noexcept;
  [[nodiscard]] double duration() const noexcept { return params_.duration; }
  [[nodiscard]] const HelixPathParams& params() const noexcept { return params_; }
  /// Angular rate w of the helix angle, rad/s.
  [[nodiscard]] double angular_rate() const noexcept { return w_; }

 private:
  HelixPathParams params_;
  Eigen::Vector3d e1_, e2_, axis_;
  double w_, rise_rate_;  // rad/s; m/s along the axis
};

// ------------------------------------------------------------------------------------------
// Figure eight (lemniscate of Gerono): planar, closed, two inflections per period
// ------------------------------------------------------------------------------------------

/// p(t) = centre + size (sin th e1 + sin th cos th e2) = centre + size sin th e1 + (size / 2)
/// sin 2 th e2,  th = phase + 2 pi t / period.
/// e3 = normal / |normal|, e1 = major_direction projected onto the plane normal to e3 and
/// normalized, e2 = e3 x e1. The eight spans +-size along e1 and +-size / 2 along e2, and
/// crosses itself at the centre (th = 0 and pi). There the path has its two inflections: the
/// signed curvature about e3, size^2 w^3 sin th (2 sin^2 th - 3) / |v|^3 (w = 2 pi / period),
/// changes sign (< 0 on the lobe at +e1, > 0 on the lobe at -e1), so the Frenet normal flips
/// while the path frame (axis frame, frame_axis = e3: b = e3, n = e3 x t) stays smooth.
/// Starting at th = 0 the tip moves along (e1 + e2) / sqrt(2) through the centre, turns
/// clockwise about e3 round the lobe at +e1 (th in (0, pi)), crosses the centre again at th = pi
/// moving along (-e1 + e2) / sqrt(2), and turns counter-clockwise round the lobe at -e1.
/// The speed is not constant: |v| = size w sqrt(cos^2 th + cos^2 2 th), from size w sqrt(7) / 4
/// (cos^2 th = 3/8) to size w sqrt(2) (at the centre); the radius of curvature is size at the
/// lobe tips (th = pi/2, 3 pi/2), smallest (0.20876 size) where |cos th| = 0.62164, and
/// infinite at the two inflections. The tool orientation is constant (euler).
/// Defaults: size 5 mm, period 4 s (centre speed 11.1 mm/s, slowest 5.2 mm/s, smallest radius
/// of curvature 1.04 mm), one period.
struct FigureEightPathParams {
  Eigen::Vector3d centre = Eigen::Vector3d(0.0, 0.0, -0.05);   ///< crossing point, m
  double size = 0.005;                                         ///< half-length along e1, m
  Eigen::Vector3d normal = Eigen::Vector3d::UnitZ();           ///< plane normal, any length > 0
  Eigen::Vector3d major_direction = Eigen::Vector3d::UnitX();  ///< e1, not parallel to normal
  double period = 4.0;                                         ///< time of one figure eight, s
  double phase = 0.0;                                          ///< th at t = 0, rad
  double duration = 4.0;                                       ///< s
  Eigen::Vector3d euler = Eigen::Vector3d::Zero();             ///< fixed ZYZ tool orientation, rad
};

class FigureEightPath {
 public:
  /// @throws InputError for non-finite values, size <= 0, period <= 0, duration <= 0, a zero
  /// normal, or a major_direction (nearly) parallel to the normal.
  explicit FigureEightPath(const FigureEightPathParams& params);
  [[nodiscard]] PathSample sample(double t) const noexcept;
  [[nodiscard]] double duration() const noexcept { return params_.duration; }
  [[nodiscard]] const FigureEightPathParams& params() const noexcept { return params_; }
  /// th(t) = phase + 2 pi t / period, rad (inflections where sin th = 0).
  [[nodiscard]] double angle(double t) const noexcept { return params_.phase + w_ * t; }
  /// Unit plane normal e3 (= frame_axis of the samples).
  [[nodiscard]] const Eigen::Vector3d& plane_normal() const noexcept { return e3_; }

 private:
  FigureEightPathParams params_;
  Eigen::Vector3d e1_, e2_, e3_;
  double w_;  // rad/s
};

enum class PathKind { hemisphere, line, circle, helix, figure_eight };
/// "hemisphere", "line", "circle", "helix", "figure_eight".
[[nodiscard]] const char* to_string(PathKind kind);

/// A reference path of any kind. Value type (no heap); copy freely.
class ReferencePath {
 public:
  /// Each constructor validates its parameters. @throws InputError (see the path classes).
  explicit ReferencePath(const HemispherePathParams& params);
  explicit ReferencePath(const LinePathParams& params);
  explicit ReferencePath(const CirclePathParams& params);
  explicit ReferencePath(const HelixPathParams& params);
  explicit ReferencePath(const FigureEightPathParams& params);

  /// Position, derivatives up to the fourth and pose at time t (s). Non-allocating.
  [[nodiscard]] PathSample sample(double t) const noexcept;
  /// sample(t).p, bit for bit, at a fraction of the cost where the path has a cheaper form
  /// (the hemisphere's position needs none of the derivatives), m.
  [[nodiscard]] Eigen::Vector3d position(double t) const noexcept;
  /// sample(t)'s t, p, v and a (bit for bit; the other fields may be left zero), for searches
  /// that need no higher derivative (closest_point()).
  [[nodiscard]] PathSample sample_to_acceleration(double t) const noexcept;
  /// sample() and sample_to_acceleration() along a trajectory, the hemisphere's trig from
  /// `anchor` (PathAnchor; the other kinds have no trig to spare and ignore it).
  [[nodiscard]] PathSample sample(double t, PathAnchor& anchor) const noexcept;
  [[nodiscard]] PathSample sample_to_acceleration(double t, PathAnchor& anchor) const noexcept;
  /// The path is the image of [0, duration()], s.
  [[nodiscard]] double duration() const noexcept;
  [[nodiscard]] PathKind kind() const noexcept { return kind_; }
  /// The same kind with the same parameters, bit for bit (0.0 and -0.0 differ): then every
  /// sample of the two is the same, bit for bit.
  [[nodiscard]] bool identical(const ReferencePath& other) const noexcept;
  /// The underlying path, for parameter access: std::get<HemispherePath>(path.impl()).
  [[nodiscard]] const std::variant<HemispherePath, LinePath, HelixPath, FigureEightPath>& impl()
      const noexcept {
    return impl_;
  }

 private:
  PathKind kind_;
  std::variant<HemispherePath, LinePath, HelixPath, FigureEightPath> impl_;
};

// ------------------------------------------------------------------------------------------
// Report helpers (dense sampling + local refinement; not for the servo tick)
// ------------------------------------------------------------------------------------------

/// A value attained at time t.
struct PathExtremum {
  double value = 0.0;
  double t = 0.0;  ///< s
};

/// Tip speed |v| extremes over [0, duration()]: `samples` uniformly spaced evaluations, then a
/// Brent (golden-section + parabolic) refinement on the bracket around each sampled extremum
/// (relative tolerance ~1e-10 in t). m/s. @throws InputError when samples < 3.
struct SpeedRange {
  PathExtremum min, max;
};
[[nodiscard]] SpeedRange speed_range(const ReferencePath& path, int samples = 20001);

/// Minimum radius of curvature rho = |v|^3 / |v x a| (Eq. 30) over [0, duration()], m; sampled
/// and refined as speed_range(). +inf (at t = 0) for a straight line. @throws InputError when
/// samples < 3.
[[nodiscard]] PathExtremum min_radius_of_curvature(const ReferencePath& path, int samples = 20001);

/// rho = |v|^3 / |v x a| (Eq. 30) of one sample, m; +inf where v x a = 0, 0 where v = 0.
[[nodiscard]] double radius_of_curvature(const PathSample& s) noexcept;

}  // namespace ccs
