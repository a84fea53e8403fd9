#include "plant_models/machine.h"

#include <fmt/format.h>

#include <cmath>
#include <numbers>

#include "plant_models/errors.h"

namespace ccs {

namespace {

void require_positive(const std::string& what, const char* name, double v) {
  if (!std::isfinite(v) || v <= 0.0) {
    throw InputError(fmt::format("{}: {} must be a finite number > 0, found {}", what, name, v));
  }
}

}  // namespace

void Machine::validate(const std::string& what) const {
  require_positive(what, "m_carriage", m_carriage);
  require_positive(what, "m_rail", m_rail);
  require_positive(what, "m_slider", m_slider);
  require_positive(what, "m_link", m_link);
  require_positive(what, "r_link", r_link);
  require_positive(what, "l_link", l_link);
  require_positive(what, "m_platform", m_platform);
  require_positive(what, "r_pf", r_pf);
  require_positive(what, "t_platform", t_platform);
  require_positive(what, "m_rotor", m_rotor);
  require_positive(what, "r_rotor", r_rotor);
  require_positive(what, "l_tool", l_tool);
  require_positive(what, "r_base", r_base);
  if (!std::isfinite(gravity) || gravity < 0.0) {
    throw InputError(
        fmt::format("{}: gravity must be a finite number >= 0 (m/s^2, acting along -z), found {}",
                    what, gravity));
  }
  if (!std::isfinite(beta_min) || beta_min <= 0.0 || beta_min >= std::numbers::pi / 2) {
    throw InputError(
        fmt::format("{}: beta_min must be in (0, pi/2) rad, found {}", what, beta_min));
  }
  if (!std::isfinite(singular_sigma_warn) || singular_sigma_warn <= 0.0 ||
      singular_sigma_warn >= 1.0) {
    throw InputError(fmt::format("{}: singular_sigma_warn must be in (0, 1), found {}", what,
                                 singular_sigma_warn));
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
