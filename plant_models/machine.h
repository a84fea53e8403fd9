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

#include <span>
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

  /// Throws InputError naming the first parameter outside its admissible range (see
  /// machine_parameters()) or r_pf >= r_base. `what` prefixes the message, e.g.
  /// "machine: l_link must be a length in [1e-6, 10] m, found -1".
  void validate(const std::string& what = "machine") const;

  /// Every field equal (so two machines with the same parameters model the same machine; a NaN
  /// field makes them unequal).
  [[nodiscard]] bool operator==(const Machine&) const = default;

  /// Principal inertias (kg m^2) of the homogeneous bodies, from the dimensions above.
  [[nodiscard]] double link_inertia_axial() const;  // 0.5 m r^2
  [[nodiscard]] double link_inertia_perp() const;   // m (3 r^2 + L^2) / 12 about the centre
  [[nodiscard]] double platform_inertia_axial() const;
  [[nodiscard]] double platform_inertia_perp() const;
  [[nodiscard]] double rotor_inertia_axial() const;  // I_zz of Eqs. 24 and 26
  [[nodiscard]] double rotor_inertia_perp() const;
};

/// The admissible range of one Machine parameter. validate() and the `[machine]` TOML table
/// (specs/machine_table.h) enforce these, so that no admissible machine at an admissible state
/// can make evaluate() overflow: every quantity it computes is a bounded product of these
/// parameters, of the pose/velocity and of 1 / sin(phi_i) (which the reach check keeps finite).
///
///   masses  m_carriage, m_rail, m_slider, m_link, m_platform, m_rotor   [1e-6, 1e4] kg
///   lengths r_link, l_link, r_pf, t_platform, r_rotor, l_tool, r_base   [1e-6, 10] m
///   gravity                                                             [0, 100] m/s^2
///   beta_min                                                            (0, pi/2) rad
///   singular_sigma_warn                                                 (0, 1)
///   and r_pf < r_base (the platform sits inside the base circle).
///
/// Why these bounds: a milligram and a micrometre are below any real carriage, link or rotor,
/// and 10 t and 10 m are above any real parallel machine, yet both ends stay many decades away
/// from overflow and underflow (the paper's machine is 0.007-0.35 kg and 0.004-0.15 m). A lower
/// bound above 0 matters: the conditioning divides by r_pf and the kinematics by l_link, so a
/// length of 1e-308 would give inf. The principal inertias derive from these (the Machine has
/// no inertia parameters): they are finite and >= 0, at most m (3 r^2 + L^2) / 12 <= 3.4e5 kg
/// m^2. Gravity up to 100 m/s^2 (about 10 g) allows a machine tested on a shaker or in a
/// simulation check; 0 is a machine lying flat.
struct MachineParameter {
  const char* name;         ///< the field name, also the `[machine]` key
  double Machine::*member;  ///< the field
  double min, max;          ///< bounds of the admissible range
  bool min_open, max_open;  ///< the bound itself is excluded
  const char* range;        ///< for messages: "a length in [1e-6, 10] m"
};

/// Every parameter of Machine with its range, in declaration order.
[[nodiscard]] std::span<const MachineParameter> machine_parameters();

/// Empty when `value` is admissible for `p`, else the reason, e.g.
/// "must be a length in [1e-6, 10] m, found 1e+300" (NaN and inf are never admissible).
[[nodiscard]] std::string machine_parameter_error(const MachineParameter& p, double value);

/// Table IV of the paper (the default-constructed Machine).
[[nodiscard]] inline Machine table_iv_machine() { return Machine{}; }

}  // namespace ccs
