// Regression test of evaluate(): every output of the optimized implementation against values that
// the pre-optimization implementation (commit 1de2952) computed at a few states, to 1e-13 relative.
// The reference values are in pkm_evaluate_reference.inc, written by the hidden test case below:
//   CCS_PKM_REFERENCE_OUT=tests/plant_models/pkm_evaluate_reference.inc
//   build-pkmopt/tests/test_plant_models "[.pkm_reference_dump]"
// (one command line, from the repository root).
// Regenerate only when a change of the results is intended (and say why in the commit).
#include <catch2/catch.hpp>

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <numbers>
#include <string>
#include <vector>

#include "plant_models/pkm_dynamics.h"

using namespace ccs;

namespace {

constexpr double kPi = std::numbers::pi;
constexpr double kDeg = kPi / 180.0;

Vector6d hemisphere_pose(double sigma, double omega) {  // Eqs. 56-57
  const double R = 0.030;
  Vector6d x;
  x << R * std::cos(sigma) * std::cos(omega), R * std::cos(sigma) * std::sin(omega),
      -0.08 + R * std::sin(sigma), omega, -sigma + kPi / 2, 0.0;
  return x;
}

struct Case {
  const char* name;
  Machine machine;
  Vector6d x, xdot;
  SpindleState spindle;
};

Vector6d vec6(double a, double b, double c, double d, double e, double f) {
  Vector6d v;
  v << a, b, c, d, e, f;
  return v;
}

Machine modified_machine() {  // not Table IV: catches constants baked in for the default machine
  Machine m;
  m.l_tool = 0.018;
  m.r_pf = 0.014;
  m.m_link = 0.41;
  m.l_link = 0.16;
  m.m_rotor = 0.012;
  return m;
}

std::vector<Case> cases() {
  const SpindleState spin{250000.0 * 2.0 * kPi / 60.0, 1500.0};
  return {
      {"hemisphere sigma 45 deg, omega 0", Machine{}, hemisphere_pose(45.0 * kDeg, 0.0),
       vec6(0.02, -0.015, 0.01, 0.4, -0.3, 0.6), spin},
      {"hemisphere sigma 52 deg, omega 1.3", Machine{}, hemisphere_pose(52.0 * kDeg, 1.3),
       vec6(-0.01, 0.03, -0.004, -0.7, 0.2, 1.1), spin},
      {"hemisphere sigma 38 deg, omega 4.0", Machine{}, hemisphere_pose(38.0 * kDeg, 4.0),
       vec6(0.005, 0.002, 0.02, 0.3, 0.5, -0.9), SpindleState{1000.0, -20.0}},
      {"near-singular sigma 35 deg", Machine{}, hemisphere_pose(35.0 * kDeg, 0.0),
       vec6(0.01, -0.02, 0.005, 0.3, 0.1, 0.0), spin},
      {"off-path pose with gamma", Machine{}, vec6(0.004, -0.007, -0.065, 0.9, 1.2, -0.8),
       vec6(-0.03, 0.01, 0.02, 0.2, -0.4, 0.5), SpindleState{0.0, 0.0}},
      {"modified machine", modified_machine(), vec6(-0.006, 0.003, -0.07, -2.0, 0.8, 2.5),
       vec6(0.01, 0.02, -0.01, -0.5, 0.6, 0.3), spin},
  };
}

// One output, as the reference file stores it: rows x cols values in column-major order, compared
// in blocks of consistent units (block_rows x block_cols) relative to the block's largest value.
struct Field {
  std::string name;
  int rows, cols, block_rows, block_cols;
  std::vector<double> values;
};

template <class Derived>
Field field(std::string name, const Eigen::MatrixBase<Derived>& a, int block_rows, int block_cols) {
  Field f{std::move(name),
          static_cast<int>(a.rows()),
          static_cast<int>(a.cols()),
          block_rows,
          block_cols,
          {}};
  for (Eigen::Index c = 0; c < a.cols(); ++c) {
    for (Eigen::Index r = 0; r < a.rows(); ++r) f.values.push_back(a(r, c));
  }
  return f;
}

Field scalar(std::string name, double v) { return {std::move(name), 1, 1, 1, 1, {v}}; }

// Every output of evaluate(), in a fixed order (the order of the reference file).
std::vector<Field> outputs(const PkmData& d) {
  const PkmKinematics& k = d.kin;
  std::vector<Field> f;
  f.push_back(field("x", k.x, 3, 1));
  f.push_back(field("R", k.R, 3, 3));
  f.push_back(field("H", k.H, 3, 3));
  f.push_back(field("axis", k.axis, 3, 1));
  for (int i = 0; i < 3; ++i) {
    std::string c = "[0]";
    c[1] = static_cast<char>('0' + i);
    f.push_back(field("s" + c, k.s[i], 3, 1));
    f.push_back(field("C" + c, k.C[i], 3, 1));
    f.push_back(field("B" + c, k.B[i], 3, 1));
    f.push_back(field("u" + c, k.u[i], 3, 1));
    f.push_back(field("e" + c, k.e[i], 3, 1));
    f.push_back(field("G" + c, k.G[i], 3, 3));
    f.push_back(field("Cdot" + c, k.Cdot[i], 3, 1));
    f.push_back(field("Cddot_bias" + c, k.Cddot_bias[i], 3, 1));
  }
  f.push_back(field("rho", k.rho, 1, 1));
  f.push_back(field("phi", k.phi(), 1, 1));
  f.push_back(field("cos_phi", k.cos_phi, 1, 1));
  f.push_back(field("sin_phi", k.sin_phi, 1, 1));
  f.push_back(field("q_a", k.q_a, 3, 1));
  f.push_back(field("Jinv", k.Jinv, 3, 3));
  f.push_back(field("Jphi", k.Jphi, 3, 3));
  f.push_back(scalar("reach_margin", k.reach_margin));
  f.push_back(field("J", k.J, 3, 3));
  f.push_back(scalar("sigma_min", k.sigma_min));
  f.push_back(scalar("sigma_max", k.sigma_max));
  f.push_back(scalar("cond", k.cond));
  f.push_back(scalar("det_Jinv_scaled", k.det_Jinv_scaled));
  f.push_back(scalar("status", static_cast<double>(k.status)));
  f.push_back(field("xdot", k.xdot, 3, 1));
  f.push_back(field("omega", k.omega, 3, 1));
  f.push_back(field("qdot_a", k.qdot_a, 3, 1));
  f.push_back(field("phidot", k.phidot, 3, 1));
  f.push_back(field("rhodot", k.rhodot, 3, 1));
  f.push_back(field("qddot_bias", k.qddot_bias, 3, 1));
  f.push_back(field("phiddot_bias", k.phiddot_bias, 3, 1));
  f.push_back(field("omegadot_bias", k.omegadot_bias, 3, 1));
  f.push_back(field("M", d.M, 3, 3));
  f.push_back(field("h", d.h, 3, 1));
  f.push_back(field("g", d.g, 3, 1));
  f.push_back(field("tau_gyro", d.tau_gyro, 3, 1));
  f.push_back(scalar("kinetic_energy", d.kinetic_energy));
  f.push_back(scalar("potential_energy", d.potential_energy));
  return f;
}

// Reference values, one std::vector<double> per case in the order of outputs() (see the header).
#include "pkm_evaluate_reference.inc"

}  // namespace

TEST_CASE("Reference dump of evaluate() outputs (regenerates pkm_evaluate_reference.inc)",
          "[.pkm_reference_dump]") {
  const char* path = std::getenv("CCS_PKM_REFERENCE_OUT");
  REQUIRE(path != nullptr);
  std::FILE* out = std::fopen(path, "w");
  REQUIRE(out != nullptr);
  std::fprintf(out,
               "// evaluate() outputs of the pre-optimization implementation (commit 1de2952), in\n"
               "// the order of outputs() in test_pkm_evaluate_regression.cpp, one row per case.\n"
               "// Written by test_pkm_evaluate_regression.cpp's hidden test case; do not edit.\n"
               "const std::vector<std::vector<double>> kReference = {\n");
  for (const Case& c : cases()) {
    PkmData d;
    evaluate(c.machine, c.x, c.xdot, c.spindle, d);
    std::fprintf(out, "    {  // %s\n", c.name);
    for (const Field& f : outputs(d)) {
      std::fprintf(out, "        // %s\n       ", f.name.c_str());
      for (double v : f.values) std::fprintf(out, " %.17g,", v);
      std::fprintf(out, "\n");
    }
    std::fprintf(out, "    },\n");
  }
  std::fprintf(out, "};\n");
  REQUIRE(std::fclose(out) == 0);
}

TEST_CASE("evaluate() reproduces the pre-optimization outputs to 1e-13 relative") {
  const std::vector<Case> cs = cases();
  REQUIRE(kReference.size() == cs.size());
  for (std::size_t n = 0; n < cs.size(); ++n) {
    const Case& c = cs[n];
    INFO("case: " << c.name);
    PkmData d;
    evaluate(c.machine, c.x, c.xdot, c.spindle, d);
    const std::vector<Field> fs = outputs(d);
    std::size_t pos = 0;
    for (const Field& f : fs) {
      INFO("output: " << f.name);
      REQUIRE(pos + f.values.size() <= kReference[n].size());
      const double* ref = kReference[n].data() + pos;
      // Blocks of consistent units (e.g. the kg, kg m and kg m^2 blocks of M): the tolerance is
      // 1e-13 of the block's largest reference value (exact zeros must stay zeros).
      for (int r0 = 0; r0 < f.rows; r0 += f.block_rows) {
        for (int c0 = 0; c0 < f.cols; c0 += f.block_cols) {
          double scale = 0.0;
          for (int cc = c0; cc < c0 + f.block_cols; ++cc) {
            for (int rr = r0; rr < r0 + f.block_rows; ++rr) {
              scale = std::max(scale, std::abs(ref[cc * f.rows + rr]));
            }
          }
          for (int cc = c0; cc < c0 + f.block_cols; ++cc) {
            for (int rr = r0; rr < r0 + f.block_rows; ++rr) {
              const double expected = ref[cc * f.rows + rr];
              const double got = f.values[static_cast<std::size_t>(cc * f.rows + rr)];
              INFO("(" << rr << ", " << cc << "): got " << got << ", expected " << expected);
              CHECK(std::abs(got - expected) <= 1e-13 * scale);
            }
          }
        }
      }
      pos += f.values.size();
    }
    CHECK(pos == kReference[n].size());
  }
}
