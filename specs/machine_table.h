#pragma once
// Reading the 3-PPRS machine description (plant_models/machine.h) from a `[machine]` TOML table.
// Keys are the Machine field names in SI units (kg, m, m/s^2, rad); every key is optional and
// defaults to Table IV of the paper. Example:
//   [machine]
//   m_link = 0.30      # kg
//   l_link = 0.150     # m
//   r_base = 0.125     # m
//   beta_min = 0.0175  # rad

#include <string>

#include <toml++/toml.h>

#include "plant_models/machine.h"
#include "specs/toml_util.h"

namespace ccs {

/// The Machine described by `machine_table` (the contents of `[machine]`), starting from Table IV.
/// `where` names the file and the table's key path ("machine").
/// @throws InputError "file:line:col: machine.key: ..." for an unknown key (with a "did you mean"
/// suggestion), a value that is not a number, or a non-physical value (non-positive mass or
/// length, ...; see Machine::validate()).
[[nodiscard]] Machine machine_from_toml(const toml::table& machine_table,
                                        const toml_util::Where& where);

/// The Machine of a TOML file whose top level holds a `[machine]` table (other top-level tables
/// are ignored, so a full spec file can be passed). @throws InputError if the file cannot be read
/// or parsed (with line:col), has no [machine] table, or the table is invalid.
[[nodiscard]] Machine load_machine_file(const std::string& path);

}  // namespace ccs
