#include "specs/machine_table.h"

#include <fmt/format.h>

#include <fstream>
#include <sstream>

namespace ccs {

Machine machine_from_toml(const toml::table& machine_table, const toml_util::Where& where) {
  toml_util::check_known_keys(machine_table, where,
                              {"m_carriage", "m_rail", "m_slider", "m_link", "r_link", "l_link",
                               "m_platform", "r_pf", "t_platform", "m_rotor", "r_rotor", "l_tool",
                               "r_base", "gravity", "beta_min", "singular_sigma_warn"});
  Machine m;
  // Each key is range-checked where it is written, so the message points at its line:col; the
  // ranges are the ones Machine::validate() enforces (plant_models/machine.h).
  for (const MachineParameter& p : machine_parameters()) {
    const toml::node* node = machine_table.get(p.name);
    if (!node) continue;
    const double v = toml_util::as_double(*node, where.child(p.name));
    if (const std::string e = machine_parameter_error(p, v); !e.empty()) {
      toml_util::fail(node, where.child(p.name), e);
    }
    m.*(p.member) = v;
  }
  if (m.r_pf >= m.r_base) {
    // Point at the key the file sets (r_pf first: with Table IV's r_base only a large r_pf can
    // fail this); the Table IV defaults themselves pass, so one of the two is set.
    const char* key = machine_table.get("r_pf") ? "r_pf" : "r_base";
    const toml::node* node = machine_table.get(key);
    toml_util::fail(node ? node : &machine_table, where.child(key),
                    fmt::format("r_pf ({} m) must be smaller than r_base ({} m): the platform "
                                "sits inside the base",
                                m.r_pf, m.r_base));
  }
  // The checks above are validate()'s; this keeps the two from drifting apart silently.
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
    std::ifstream in(path, std::ios::binary);
    if (in) {
      std::ostringstream ss;
      ss << in.rdbuf();
      const std::string text = ss.str();
      toml_util::check_toml_text(text, path);  // what toml++ 3.3.0 cannot read without UB
      doc = toml::parse(text, path);
    } else {
      doc = toml::parse_file(path);  // toml++'s own "could not be opened" error
    }
  } catch (const toml::parse_error& e) {
    const auto& b = e.source().begin;
    throw InputError(fmt::format("{}:{}:{}: {}", path, b.line, b.column, e.description()));
  }
  const toml_util::Where root{path, ""};
  const toml::table* table = toml_util::get_table(doc, "machine", root, true);
  return machine_from_toml(*table, root.child("machine"));
}

}  // namespace ccs
