#include "specs/machine_table.h"

#include <fmt/format.h>

#include <cmath>
#include <numbers>

namespace ccs {

namespace {

struct Field {
  const char* key;
  double Machine::*member;
  bool allow_zero;  // gravity may be 0 (a machine tested lying flat / in a simulation check)
};

constexpr Field kFields[] = {
    {"m_carriage", &Machine::m_carriage, false},
    {"m_rail", &Machine::m_rail, false},
    {"m_slider", &Machine::m_slider, false},
    {"m_link", &Machine::m_link, false},
    {"r_link", &Machine::r_link, false},
    {"l_link", &Machine::l_link, false},
    {"m_platform", &Machine::m_platform, false},
    {"r_pf", &Machine::r_pf, false},
    {"t_platform", &Machine::t_platform, false},
    {"m_rotor", &Machine::m_rotor, false},
    {"r_rotor", &Machine::r_rotor, false},
    {"l_tool", &Machine::l_tool, false},
    {"r_base", &Machine::r_base, false},
    {"gravity", &Machine::gravity, true},
    {"beta_min", &Machine::beta_min, false},
    {"singular_sigma_warn", &Machine::singular_sigma_warn, false},
};

}  // namespace

Machine machine_from_toml(const toml::table& machine_table, const toml_util::Where& where) {
  toml_util::check_known_keys(machine_table, where,
                              {"m_carriage", "m_rail", "m_slider", "m_link", "r_link", "l_link",
                               "m_platform", "r_pf", "t_platform", "m_rotor", "r_rotor", "l_tool",
                               "r_base", "gravity", "beta_min", "singular_sigma_warn"});
  Machine m;
  for (const Field& f : kFields) {
    const toml::node* node = machine_table.get(f.key);
    if (!node) continue;
    const double v = toml_util::as_double(*node, where.child(f.key));
    if (f.allow_zero ? v < 0.0 : v <= 0.0) {
      toml_util::fail(node, where.child(f.key),
                      fmt::format("expected a finite number {} 0 (SI units), found {}",
                                  f.allow_zero ? ">=" : ">", v));
    }
    m.*(f.member) = v;
  }
  if (const toml::node* node = machine_table.get("beta_min");
      node && m.beta_min >= std::numbers::pi / 2) {
    toml_util::fail(node, where.child("beta_min"),
                    fmt::format("expected an angle in (0, pi/2) rad, found {}", m.beta_min));
  }
  if (const toml::node* node = machine_table.get("singular_sigma_warn");
      node && m.singular_sigma_warn >= 1.0) {
    toml_util::fail(node, where.child("singular_sigma_warn"),
                    fmt::format("expected a number in (0, 1), found {}", m.singular_sigma_warn));
  }
  try {
    m.validate("inconsistent parameters");
  } catch (const InputError& e) {
    toml_util::fail(&machine_table, where, e.what());
  }
  return m;
}

Machine load_machine_file(const std::string& path) {
  toml::table doc;
  try {
    doc = toml::parse_file(path);
  } catch (const toml::parse_error& e) {
    const auto& b = e.source().begin;
    throw InputError(fmt::format("{}:{}:{}: {}", path, b.line, b.column, e.description()));
  }
  const toml_util::Where root{path, ""};
  const toml::table* table = toml_util::get_table(doc, "machine", root, true);
  return machine_from_toml(*table, root.child("machine"));
}

}  // namespace ccs
