#include "plant_models/machine.h"

#include <fmt/format.h>

#include <numbers>

#include "plant_models/errors.h"

namespace ccs {

namespace {

constexpr double kHalfPi = std::numbers::pi / 2;

// The ranges and their reasons are documented at MachineParameter (machine.h).
constexpr MachineParameter kParameters[] = {
    {"m_carriage", &Machine::m_carriage, 1e-6, 1e4, false, false, "a mass in [1e-6, 1e4] kg"},
    {"m_rail", &Machine::m_rail, 1e-6, 1e4, false, false, "a mass in [1e-6, 1e4] kg"},
    {"m_slider", &Machine::m_slider, 1e-6, 1e4, false, false, "a mass in [1e-6, 1e4] kg"},
    {"m_link", &Machine::m_link, 1e-6, 1e4, false, false, "a mass in [1e-6, 1e4] kg"},
    {"r_link", &Machine::r_link, 1e-6, 10.0, false, false, "a length in [1e-6, 10] m"},
    {"l_link", &Machine::l_link, 1e-6, 10.0, false, false, "a length in [1e-6, 10] m"},
    {"m_platform", &Machine::m_platform, 1e-6, 1e4, false, false, "a mass in [1e-6, 1e4] kg"},
    {"r_pf", &Machine::r_pf, 1e-6, 10.0, false, false, "a length in [1e-6, 10] m"},
    {"t_platform", &Machine::t_platform, 1e-6, 10.0, false, false, "a length in [1e-6, 10] m"},
    {"m_rotor", &Machine::m_rotor, 1e-6, 1e4, false, false, "a mass in [1e-6, 1e4] kg"},
    {"r_rotor", &Machine::r_rotor, 1e-6, 10.0, false, false, "a length in [1e-6, 10] m"},
    {"l_tool", &Machine::l_tool, 1e-6, 10.0, false, false, "a length in [1e-6, 10] m"},
    {"r_base", &Machine::r_base, 1e-6, 10.0, false, false, "a length in [1e-6, 10] m"},
    {"gravity", &Machine::gravity, 0.0, 100.0, false, false,
     "an acceleration in [0, 100] m/s^2 (acting along -z)"},
    {"beta_min", &Machine::beta_min, 0.0, kHalfPi, true, true, "an angle in (0, pi/2) rad"},
    {"singular_sigma_warn", &Machine::singular_sigma_warn, 0.0, 1.0, true, true,
     "a number in (0, 1)"},
};

}  // namespace

std::span<const MachineParameter> machine_parameters() { return kParameters; }

std::string machine_parameter_error(const MachineParameter& p, double value) {
  // Written so that NaN fails every comparison and is refused.
  const bool above_min = p.min_open ? value > p.min : value >= p.min;
  const bool below_max = p.max_open ? value < p.max : value <= p.max;
  if (above_min && below_max) return {};
  return fmt::format("must be {}, found {}", p.range, value);
}

void Machine::validate(const std::string& what) const {
  for (const MachineParameter& p : kParameters) {
    if (std::string e = machine_parameter_error(p, this->*p.member); !e.empty()) {
      throw InputError(fmt::format("{}: {} {}", what, p.name, e));
    }
  }
  if (r_pf >= r_base) {
    throw InputError(fmt::format(
        "{}: r_pf ({} m) must be smaller than r_base ({} m): the platform sits inside the base",
        what, r_pf, r_base));
  }
}

double Machine::link_inertia_axial() const { return 0.5 * m_link * r_link * r_link; }
double Machine::link_inertia_perp() const {
  return m_link * (3.0 * r_link * r_link + l_link * l_link) / 12.0;
}
double Machine::platform_inertia_axial() const { return 0.5 * m_platform * r_pf * r_pf; }
double Machine::platform_inertia_perp() const {
  return m_platform * (3.0 * r_pf * r_pf + t_platform * t_platform) / 12.0;
}
double Machine::rotor_inertia_axial() const { return 0.5 * m_rotor * r_rotor * r_rotor; }
double Machine::rotor_inertia_perp() const {
  return m_rotor * (3.0 * r_rotor * r_rotor + l_tool * l_tool) / 12.0;
}

}  // namespace ccs
