#pragma once
// The read-only description of the 3-PPRS meso-milling machine (paper Sec. 2.1, Table IV).
//
// Conventions (used by pkm_kinematics.h and pkm_dynamics.h; stated once, here):
// - SI units throughout: m, kg, s, rad; generalized forces in N (translations) and N m (angles).
// - World frame {O}: z up; gravity of magnitude `gravity` along -z, so a body of mass m at height
//   z has U = m g z (the paper's Eq. 21 prints U = -m (x)_z, a garbled sign/constant).
// - Task coordinates x = [x, y, z, alpha, beta, gamma]: tool-tip position p and ZYZ Euler angles,
//   R = Rz(alpha) Ry(beta) Rz(gamma); the tool axis is R e_z. The angles are singular at beta = 0.
// - Spherical joint of chain i: C_i = p + R c_i, c_i = (r_pf cos psi_i, r_pf sin psi_i, l_tool),
//   psi_i = 0, 120, 240 deg (Eq. 1 with the tool-tip position the paper omits).
// - Active joints q_a = [theta_1, theta_2, theta_3, d_1, d_2, d_3]: carriage angle on the base
//   circle of radius r_base (rad, generalized force = torque about z, N m) and slider height (m,
//   generalized force = vertical force, N). Passive revolute angle phi_i in (0, pi).
//
// Bodies (all rigid; Table IV masses):
//   per chain: carriage + vertical guide rail, point masses at radius r_base and fixed height;
//   slider, a point mass at B_i = (r_base cos theta_i, r_base sin theta_i, d_i);
//   link, a uniform solid cylinder from B_i to C_i;
//   platform, a uniform disk centred at p + R (0, 0, l_tool), axis along the tool;
//   spindle rotor, a solid cylinder of length l_tool centred at p + R (0, 0, l_tool / 2) (Eq. 17),
//   spinning at a prescribed rate about the tool axis.

#include <string>

namespace ccs {

struct Machine {
  // Actuator chains (Table IV).
  double m_carriage = 0.35;  ///< circular prismatic actuator (carriage), kg
  double m_rail = 0.30;      ///< vertical guide rail carried by the carriage, kg
  double m_slider = 0.35;    ///< vertical prismatic actuator (slider), kg
  // Links l_3i.
  double m_link = 0.30;   ///< kg
  double r_link = 0.005;  ///< cylinder radius, m
  double l_link = 0.150;  ///< length B_i -> C_i, m
  // Tool platform: spherical joints on a circle of radius r_pf; the disk has the same radius.
  double m_platform = 0.0267;  ///< kg
  double r_pf = 0.010;         ///< platform (and spherical-joint circle) radius, m
  double t_platform = 0.004;   ///< disk thickness, m
  // Spindle rotor.
  double m_rotor = 0.0073;  ///< kg
  double r_rotor = 0.005;   ///< m
  double l_tool = 0.010;    ///< tool length: tool tip -> platform plane; also the rotor length, m
  // Base.
  double r_base = 0.125;  ///< radius r_b of the circular base, m
  double gravity = 9.81;  ///< magnitude of gravity (acts along -z), m/s^2

  // Workspace limits (not in the paper; stated margins).
  /// Smallest admissible |sin beta| is sin(beta_min): closer to beta = 0 the Euler angles (and so
  /// M) are singular and evaluation throws. rad.
  double beta_min = 0.0174532925199432957692;  // 1 deg
  /// A pose is reported near a parallel singularity when the smallest singular value of the
  /// dimensionless inverse Jacobian (see PkmKinematics::sigma_min) is below this. Along the
  /// paper's hemisphere path (Eqs. 56-57) it is 0.033 at sigma = 55 deg, peaks at 0.11 near 43 deg
  /// and drops below 0.02 for sigma in about (33.95, 36.6) deg around the singularity at 35.25 deg.
  double singular_sigma_warn = 0.02;

  /// Throws InputError naming the first non-physical parameter (non-finite, non-positive mass or
  /// length, negative gravity, beta_min outside (0, pi/2), singular_sigma_warn outside (0, 1)).
  /// `what` prefixes the message, e.g. "machine: l_link must be a finite number > 0, found -1".
  void validate(const std::string& what = "machine") const;

  /// Principal inertias (kg m^2) of the homogeneous bodies, from the dimensions above.
  [[nodiscard]] double link_inertia_axial() const;  // 0.5 m r^2
  [[nodiscard]] double link_inertia_perp() const;   // m (3 r^2 + L^2) / 12 about the centre
  [[nodiscard]] double platform_inertia_axial() const;
  [[nodiscard]] double platform_inertia_perp() const;
  [[nodiscard]] double rotor_inertia_axial() const;  // I_zz of Eqs. 24 and 26
  [[nodiscard]] double rotor_inertia_perp() const;
};

/// Table IV of the paper (the default-constructed Machine).
[[nodiscard]] inline Machine table_iv_machine() { return Machine{}; }

}  // namespace ccs
