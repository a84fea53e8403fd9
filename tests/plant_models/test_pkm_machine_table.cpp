// The [machine] table: Table IV defaults, overrides, and errors with file:line:col and key path.
#include <catch2/catch.hpp>

#include <cstdio>
#include <fstream>
#include <string>

#include "plant_models/errors.h"
#include "specs/machine_table.h"

using namespace ccs;

namespace {

Machine parse(const std::string& text) {
  const toml::table doc = toml::parse(std::string_view(text), std::string_view("spec.toml"));
  const toml_util::Where root{"spec.toml", ""};
  return machine_from_toml(*toml_util::get_table(doc, "machine", root, true),
                           root.child("machine"));
}

}  // namespace

TEST_CASE("An empty [machine] table gives Table IV") {
  const Machine m = parse("[machine]\n");
  CHECK(m.m_carriage == 0.35);
  CHECK(m.m_slider == 0.35);
  CHECK(m.m_rail == 0.30);
  CHECK(m.m_platform == 0.0267);
  CHECK(m.r_pf == 0.010);
  CHECK(m.t_platform == 0.004);
  CHECK(m.m_rotor == 0.0073);
  CHECK(m.r_rotor == 0.005);
  CHECK(m.l_tool == 0.010);
  CHECK(m.m_link == 0.30);
  CHECK(m.r_link == 0.005);
  CHECK(m.l_link == 0.150);
  CHECK(m.r_base == 0.125);
  CHECK(m.gravity == 9.81);
}

TEST_CASE("[machine] keys override the defaults (integers accepted)") {
  const Machine m = parse("[machine]\nl_link = 0.2\nr_pf = 0.02\ngravity = 0\nm_rotor = 1\n");
  CHECK(m.l_link == 0.2);
  CHECK(m.r_pf == 0.02);
  CHECK(m.gravity == 0.0);
  CHECK(m.m_rotor == 1.0);
  CHECK(m.m_link == 0.30);
}

TEST_CASE("Unknown [machine] keys are errors with line:col and a suggestion") {
  CHECK_THROWS_WITH(parse("[machine]\nl_lnk = 0.2\n"),
                    Catch::Contains("spec.toml:2:") && Catch::Contains("machine.l_lnk") &&
                        Catch::Contains("did you mean 'l_link'"));
}

TEST_CASE("Non-physical [machine] values are errors naming the key") {
  CHECK_THROWS_WITH(parse("[machine]\nm_link = -0.3\n"), Catch::Contains("spec.toml:2:") &&
                                                             Catch::Contains("machine.m_link") &&
                                                             Catch::Contains("> 0"));
  CHECK_THROWS_WITH(parse("[machine]\n\nr_base = 0\n"), Catch::Contains("spec.toml:3:"));
  CHECK_THROWS_WITH(parse("[machine]\ngravity = -9.81\n"), Catch::Contains("machine.gravity"));
  CHECK_THROWS_WITH(parse("[machine]\nl_tool = \"long\"\n"), Catch::Contains("machine.l_tool"));
  CHECK_THROWS_WITH(parse("[machine]\nbeta_min = 2.0\n"), Catch::Contains("machine.beta_min"));
  CHECK_THROWS_WITH(parse("[machine]\nr_pf = 0.5\n"), Catch::Contains("r_pf"));
  CHECK_THROWS_AS(parse("[machine]\nr_link = nan\n"), InputError);
}

TEST_CASE("Machine::validate rejects non-physical parameters") {
  Machine m;
  CHECK_NOTHROW(m.validate());
  m.l_link = -1.0;
  CHECK_THROWS_WITH(m.validate(), Catch::Contains("l_link") && Catch::Contains("found -1"));
}

TEST_CASE("load_machine_file reads [machine] and reports missing tables and syntax errors") {
  const std::string path = "test_pkm_machine_table_tmp.toml";
  {
    std::ofstream f(path);
    f << "[other]\na = 1\n[machine]\nm_platform = 0.05\n";
  }
  CHECK(load_machine_file(path).m_platform == 0.05);
  {
    std::ofstream f(path);
    f << "[other]\na = 1\n";
  }
  CHECK_THROWS_WITH(load_machine_file(path), Catch::Contains("machine"));
  {
    std::ofstream f(path);
    f << "[machine\n";
  }
  CHECK_THROWS_WITH(load_machine_file(path), Catch::Contains(path + ":1:"));
  std::remove(path.c_str());
  CHECK_THROWS_AS(load_machine_file("/nonexistent/machine.toml"), InputError);
}
