// The [machine] table: Table IV defaults, overrides, and errors with file:line:col and key path.
#include <catch2/catch.hpp>

#include <cmath>
#include <cstdio>
#include <fstream>
#include <limits>
#include <numbers>
#include <random>
#include <string>

#include <fmt/format.h>

#include "plant_models/errors.h"
#include "plant_models/pkm_dynamics.h"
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
  CHECK_THROWS_WITH(parse("[machine]\nm_link = -0.3\n"),
                    Catch::Contains("spec.toml:2:") && Catch::Contains("machine.m_link") &&
                        Catch::Contains("[1e-6, 1e4] kg") && Catch::Contains("found -0.3"));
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
  // Regression: a finite but absurd length passed and evaluate() then overflowed to inf.
  m.l_link = 1e300;
  CHECK_THROWS_WITH(m.validate(), Catch::Contains("machine: l_link must be a length in "
                                                  "[1e-6, 10] m, found 1e+300"));
}

TEST_CASE("Out-of-range [machine] values are located errors naming the key and its range") {
  // Regression: l_link = 1e300 was accepted and pkm-model printed null matrices with exit 0.
  CHECK_THROWS_WITH(parse("[machine]\nm_link = 0.3\nl_link = 1e300\n"),
                    Catch::StartsWith("spec.toml:3:") && Catch::Contains("machine.l_link") &&
                        Catch::Contains("[1e-6, 10] m") && Catch::Contains("found 1e+300"));
  CHECK_THROWS_WITH(parse("[machine]\nm_platform = 2e4\n"),
                    Catch::StartsWith("spec.toml:2:") && Catch::Contains("machine.m_platform") &&
                        Catch::Contains("[1e-6, 1e4] kg"));
  CHECK_THROWS_WITH(parse("[machine]\ngravity = 1e3\n"),
                    Catch::StartsWith("spec.toml:2:") && Catch::Contains("[0, 100] m/s^2"));
  CHECK_THROWS_WITH(parse("[machine]\nr_rotor = 1e-308\n"),
                    Catch::StartsWith("spec.toml:2:") && Catch::Contains("machine.r_rotor"));
  CHECK_THROWS_WITH(
      parse("[machine]\nsingular_sigma_warn = inf\n"),
      Catch::StartsWith("spec.toml:2:") && Catch::Contains("machine.singular_sigma_warn"));
  // r_pf >= r_base points at the key that is set.
  CHECK_THROWS_WITH(parse("[machine]\nl_link = 0.2\nr_pf = 0.5\n"),
                    Catch::StartsWith("spec.toml:3:") && Catch::Contains("machine.r_pf") &&
                        Catch::Contains("smaller than r_base"));
  CHECK_THROWS_WITH(parse("[machine]\nr_base = 0.005\n"),
                    Catch::StartsWith("spec.toml:2:") && Catch::Contains("machine.r_base"));
}

TEST_CASE("Integers beyond 2^53 in [machine] are numbers, never an empty optional") {
  // Regression: toml++'s value<double>() is empty for an integer that a double cannot hold
  // exactly; the unchecked .value() threw std::bad_optional_access (pkm-model aborted).
  CHECK_THROWS_WITH(parse("[machine]\nm_link = 9007199254740993\n"),
                    Catch::StartsWith("spec.toml:2:") && Catch::Contains("machine.m_link") &&
                        Catch::Contains("found 9007199254740992"));
  CHECK_THROWS_AS(parse("[machine]\ngravity = -9223372036854775808\n"), InputError);
  CHECK_THROWS_AS(parse("[machine]\nbeta_min = 9223372036854775807\n"), InputError);
  CHECK_THROWS_WITH(parse("[machine]\nl_tool = 0x20000000000001\n"),
                    Catch::StartsWith("spec.toml:2:") && Catch::Contains("machine.l_tool"));
  CHECK(parse("[machine]\nm_rail = 10000\n").m_rail == 1e4);
}

TEST_CASE("Every Machine parameter: its closed bounds are admissible, beyond them is not") {
  const auto in_range = [](const MachineParameter& p, double v) {
    return machine_parameter_error(p, v).empty();
  };
  // validate() on Table IV with one parameter changed (and the other of r_pf < r_base moved
  // out of the way) agrees with the range.
  const auto validates = [](const MachineParameter& p, double v) {
    Machine m;
    m.*(p.member) = v;
    if (std::string(p.name) == "r_pf") m.r_base = 10.0;
    if (std::string(p.name) == "r_base") m.r_pf = 1e-6;
    try {
      m.validate();
      return true;
    } catch (const InputError&) {
      return false;
    }
  };
  CHECK(machine_parameters().size() == 16);
  for (const MachineParameter& p : machine_parameters()) {
    INFO(p.name);
    CHECK(validates(p, Machine{}.*(p.member)));  // Table IV is admissible
    const double below = std::nextafter(p.min, -1.0), above = std::nextafter(p.max, 1e300);
    const double inside_min = std::nextafter(p.min, 1e300),
                 inside_max = std::nextafter(p.max, -1.0);
    CHECK_FALSE(in_range(p, below));
    CHECK_FALSE(in_range(p, above));
    CHECK(in_range(p, p.min) == !p.min_open);
    CHECK(in_range(p, p.max) == !p.max_open);
    CHECK(in_range(p, inside_min));
    CHECK(in_range(p, inside_max));
    for (double v :
         {below, above, std::numeric_limits<double>::quiet_NaN(),
          std::numeric_limits<double>::infinity(), -std::numeric_limits<double>::infinity()}) {
      CHECK_FALSE(in_range(p, v));
      CHECK_FALSE(validates(p, v));
    }
    CHECK(validates(p, inside_min));
    CHECK(validates(p, inside_max));
    // The [machine] table enforces the same range, located at the key.
    CHECK_THROWS_WITH(parse(fmt::format("[machine]\n{} = {}\n", p.name, above)),
                      Catch::StartsWith("spec.toml:2:") &&
                          Catch::Contains(std::string("machine.") + p.name) &&
                          Catch::Contains(p.range));
  }
}

TEST_CASE("Admissible machines at admissible states evaluate to finite numbers") {
  // The point of the ranges: with every parameter anywhere in its range (log-uniform, so both
  // ends are exercised), the pose anywhere in the workspace up to pkm-model's bounds (|z| <= 100
  // m, also at the very edge of a chain's reach) and the rates at pkm-model's bounds (100 m/s,
  // 1000 rad/s, 1e6 rpm, 1e7 rad/s^2), evaluate(), christoffel() and exact_conditioning() give
  // finite numbers, J included unless the pose is singular.
  std::mt19937_64 rng(20240611);
  std::uniform_real_distribution<double> unit(0.0, 1.0);
  const auto log_uniform = [&](double lo, double hi) { return lo * std::pow(hi / lo, unit(rng)); };
  const auto sign = [&] { return unit(rng) < 0.5 ? -1.0 : 1.0; };
  int evaluated = 0, near_edge = 0;
  for (int trial = 0; trial < 20000 && evaluated < 600; ++trial) {
    Machine m;
    for (const MachineParameter& p : machine_parameters()) {
      const double lo = p.min > 0.0 ? p.min : 1e-12;
      m.*(p.member) = std::min(log_uniform(lo, p.max), std::nextafter(p.max, 0.0));
    }
    m.gravity = 100.0 * unit(rng);
    m.beta_min = log_uniform(1e-12, 1.5);
    m.r_pf = log_uniform(1e-6, 10.0);
    // The pose: orientation first, the platform centre near the base axis, then r_base chosen
    // so that chain 1 is somewhere in its reach (at the very edge one time in four).
    const double beta = m.beta_min + (std::numbers::pi - 2.0 * m.beta_min) * unit(rng);
    Vector6d x;
    x << 0.0, 0.0, 200.0 * unit(rng) - 100.0, 2.0 * std::numbers::pi * (2.0 * unit(rng) - 1.0),
        beta * sign(), 2.0 * std::numbers::pi * (2.0 * unit(rng) - 1.0);
    const Eigen::Matrix3d R = rotation_zyz(x[3], x[4], x[5]);
    const Eigen::Vector3d s1 = R * Eigen::Vector3d(m.r_pf, 0.0, m.l_tool);
    x[0] = -s1.x() + 0.01 * m.l_link * (2.0 * unit(rng) - 1.0);
    x[1] = -s1.y() + 0.01 * m.l_link * (2.0 * unit(rng) - 1.0);
    const bool edge = unit(rng) < 0.25;
    const double u = edge ? sign() * (1.0 - 1e-12) : 2.0 * unit(rng) - 1.0;
    const Eigen::Vector3d C1 = x.head<3>() + s1;
    m.r_base = std::hypot(C1.x(), C1.y()) + m.l_link * u;
    if (std::abs(x[0]) > 100.0 || std::abs(x[1]) > 100.0) continue;
    try {
      m.validate();
    } catch (const InputError&) {
      continue;  // r_base or r_pf out of range: not an admissible machine
    }
    if (!check_pose(m, x).ok()) continue;
    Vector6d xd;
    xd << sign() * 100.0, sign() * 100.0, sign() * 100.0, sign() * 1000.0, sign() * 1000.0,
        sign() * 1000.0;
    const SpindleState spindle{sign() * 1e6 * 2.0 * std::numbers::pi / 60.0, sign() * 1e7};
    PkmData d;
    evaluate(m, x, xd, spindle, d);
    const Matrix6d C = christoffel(m, x, xd);
    const Conditioning cond = exact_conditioning(m, d.kin);
    INFO("trial " << trial);
    const bool finite = d.M.allFinite() && d.h.allFinite() && d.g.allFinite() &&
                        d.tau_gyro.allFinite() && d.kin.q_a.allFinite() &&
                        d.kin.qdot_a.allFinite() && d.kin.phi().allFinite() &&
                        d.kin.Jinv.allFinite() && std::isfinite(d.kinetic_energy) &&
                        std::isfinite(d.potential_energy) && C.allFinite() &&
                        cond.singular_values.allFinite() && cond.singular_values_raw.allFinite() &&
                        (d.kin.status == SingularityStatus::singular || d.kin.J.allFinite());
    CHECK(finite);
    ++evaluated;
    if (edge) ++near_edge;
  }
  CHECK(evaluated >= 300);
  CHECK(near_edge >= 30);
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
