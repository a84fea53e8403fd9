// pkm-model: print the 3-PPRS machine model (kinematics, dynamics, gyroscopics) at one state as
// JSON. Exit codes: 0 ok, 2 bad arguments (including values outside the bounds below) /
// unreachable pose / bad machine file, 3 numerical failure (a non-finite result) or internal
// error. A pose near a parallel singularity is reported in "warnings" and on stderr.
//
//   pkm-model --x=0.0212,0,-0.0588,0,0.785,0 [--xdot=...] [--spindle-rpm N] [--spindle-accel A]
//             [--machine FILE]
//   pkm-model --cross-check SPEC   the model against MuJoCo along SPEC's [verification] path,
//             a Markdown report on stdout (exit 0 agreement within the stated tolerances, 1 not)
// Units: x in m and rad (ZYZ Euler angles), xdot in m/s and rad/s, rpm, A in rad/s^2.

#include <CLI/CLI.hpp>
#include <array>
#include <cmath>
#include <iostream>
#include <nlohmann/json.hpp>
#include <numbers>
#include <sstream>
#include <string>

#include "cross_check/mujoco_pkm.h"
#include "plant_models/errors.h"
#include "plant_models/pkm_dynamics.h"
#include "specs/machine_table.h"
#include "specs/spec_file.h"

namespace {

using ccs::Matrix6d;
using ccs::Vector6d;
using nlohmann::json;

// Bounds on the state arguments. They are workspace-scale, not machine limits: with the Machine
// parameter ranges (plant_models/machine.h, lengths <= 10 m) no chain reaches beyond about 35 m
// in x, y, and the Euler angles are periodic; the rates are far above any machine tool (1-2 m/s,
// a few rad/s) and spindle (<= 300 000 rpm). What they exclude is input such as z = 1.7e308,
// whose energies and matrices overflow to inf and would be printed as null.
constexpr double kMaxPosition = 100.0;                // m
constexpr double kMaxAngle = 2.0 * std::numbers::pi;  // rad
constexpr double kMaxSpeed = 100.0;                   // m/s
constexpr double kMaxAngularRate = 1000.0;            // rad/s
constexpr double kMaxRpm = 1e6;                       // rpm
constexpr double kMaxSpindleAccel = 1e7;              // rad/s^2

struct Bound {
  const char* name;
  double max_abs;
  const char* range;  // for messages and --help
};
constexpr std::array<Bound, 6> kPoseBounds = {{{"x", kMaxPosition, "[-100, 100] m"},
                                               {"y", kMaxPosition, "[-100, 100] m"},
                                               {"z", kMaxPosition, "[-100, 100] m"},
                                               {"alpha", kMaxAngle, "[-2 pi, 2 pi] rad"},
                                               {"beta", kMaxAngle, "[-2 pi, 2 pi] rad"},
                                               {"gamma", kMaxAngle, "[-2 pi, 2 pi] rad"}}};
constexpr std::array<Bound, 6> kRateBounds = {
    {{"x_dot", kMaxSpeed, "[-100, 100] m/s"},
     {"y_dot", kMaxSpeed, "[-100, 100] m/s"},
     {"z_dot", kMaxSpeed, "[-100, 100] m/s"},
     {"alpha_dot", kMaxAngularRate, "[-1000, 1000] rad/s"},
     {"beta_dot", kMaxAngularRate, "[-1000, 1000] rad/s"},
     {"gamma_dot", kMaxAngularRate, "[-1000, 1000] rad/s"}}};

Vector6d parse_six(const std::string& text, const std::string& option,
                   const std::array<Bound, 6>& bounds) {
  Vector6d v;
  std::stringstream ss(text);
  std::string item;
  int n = 0;
  while (std::getline(ss, item, ',')) {
    double value = 0.0;
    std::size_t used = 0;
    try {
      value = std::stod(item, &used);
    } catch (const std::exception&) {
      used = 0;
    }
    if (used == 0 || used != item.size() || !std::isfinite(value)) {
      throw ccs::InputError(option + ": '" + item + "' is not a finite number");
    }
    if (n < 6) v[n] = value;
    ++n;
  }
  if (n != 6) {
    throw ccs::InputError(option +
                          ": expected 6 comma-separated numbers (x,y,z,alpha,beta,gamma) "
                          "but found " +
                          std::to_string(n));
  }
  for (int i = 0; i < 6; ++i) {
    const Bound& b = bounds[static_cast<std::size_t>(i)];
    if (!(std::abs(v[i]) <= b.max_abs)) {
      std::ostringstream msg;
      msg << option << ": " << b.name << " = " << v[i] << " is outside " << b.range
          << " (see --help)";
      throw ccs::InputError(msg.str());
    }
  }
  return v;
}

// Second line of defence: the argument bounds and the Machine ranges keep every result finite;
// should one still be NaN or inf, that is a numerical failure (exit 3), never a model printed
// with null entries and exit 0. J is exempt at a singular pose, where it is NaN by contract
// (printed as null, with the singularity status saying why).
void require_finite(const char* what, const Eigen::Ref<const Eigen::MatrixXd>& m) {
  if (!m.allFinite()) {
    throw ccs::NumericalError(std::string("evaluate: ") + what +
                              " is not finite at this state (NaN or inf); not printing it");
  }
}

json to_json(const Eigen::Ref<const Eigen::MatrixXd>& m) {
  json rows = json::array();
  for (Eigen::Index i = 0; i < m.rows(); ++i) {
    json row = json::array();
    for (Eigen::Index j = 0; j < m.cols(); ++j) {
      row.push_back(std::isfinite(m(i, j)) ? json(m(i, j)) : json(nullptr));
    }
    rows.push_back(row);
  }
  return rows;
}

json to_json_vec(const Eigen::Ref<const Eigen::VectorXd>& v) {
  json out = json::array();
  for (Eigen::Index i = 0; i < v.size(); ++i) {
    out.push_back(std::isfinite(v[i]) ? json(v[i]) : json(nullptr));
  }
  return out;
}

// --cross-check: the tolerances are those of tests/cross_check/test_mujoco_pkm.cpp.
int cross_check_report(const std::string& spec_path) {
  const ccs::SpecFile spec = ccs::load_spec_file(spec_path);
  if (!spec.verification)
    throw ccs::InputError(spec_path + ": --cross-check needs a [verification] table (its path)");
  const ccs::ReferencePath path = spec.verification->make_path();
  std::ostringstream o;
  o << "# The machine model against MuJoCo\n\n"
    << "Spec: `" << spec_path << "` ([machine] and the [verification] path, " << path.duration()
    << " s). MuJoCo " << ccs::mujoco_version()
    << " builds the same 3-PPRS machine from the same parameters (cross_check/mujoco_pkm.h: "
       "the open tree of carriages, sliders, links, the platform and the rotor with MuJoCo's "
       "own inertias from its geometry, the closed chains as connect constraints, imposed "
       "exactly). Along 21 poses of the path: inverse dynamics (tau_qa for the path's "
       "acceleration), forward dynamics (x_ddot for those forces + 10 %), and a 0.2 s open-loop "
       "run under the path's feedforward forces, RK4 at 0.1 ms on both.\n\n"
    << "| spindle (rpm) | inverse dynamics | forward dynamics | forward, in force space | "
       "MuJoCo connect residual (m) | 0.2 s run: difference / travel |\n"
    << "| --- | --- | --- | --- | --- | --- |\n";
  bool ok = true;
  for (double rpm : {0.0, 200000.0}) {
    const ccs::CrossCheckResult r = ccs::cross_check_path(spec.machine, path, rpm);
    ok = ok && r.max_rel_inverse < 1e-10 && r.max_rel_forward < 1e-7 &&
         r.max_rel_forward_backward < 1e-10 && r.max_connect_residual < 1e-12 && r.run_rel() < 2e-6;
    char line[400];
    std::snprintf(line, sizeof line, "| %.0f | %.3g | %.3g | %.3g | %.3g | %.3g (%.3g of %.3g) |\n",
                  rpm, r.max_rel_inverse, r.max_rel_forward, r.max_rel_forward_backward,
                  r.max_connect_residual, r.run_rel(), r.run_difference, r.run_travel);
    o << line;
  }
  o << "\nRelative differences |ours - MuJoCo| / |MuJoCo| (max over the poses). Tolerances: "
       "1e-10 (inverse, and forward in force space: our inverse dynamics of MuJoCo's "
       "accelerations against the applied forces), 1e-7 (forward in x_ddot, which stacks m/s^2 "
       "and rad/s^2 through the machine's badly conditioned task-space mass matrix), 1e-12 m "
       "(MuJoCo's own constraint residual), 2e-6 (the run). Where the models differ by "
       "construction: MuJoCo needs an inertia for every body, so the point masses (carriage, "
       "rail, slider) are spheres of 10 um radius, 4e-9 of m r_base^2; the rest (link "
       "cylinders rotating with the carriage and about t_i, the platform disk, the rotor's "
       "spin relative to the platform) is the same model written twice.\n\n"
    << (ok ? "Verdict: the two models agree within the tolerances.\n"
           : "Verdict: the models DISAGREE beyond the tolerances.\n");
  std::cout << o.str();
  return ok ? 0 : 1;
}

int run(int argc, char** argv) {
  CLI::App app{
      "Print the 3-PPRS machine model (IK, J^-1, J, M, C, h, g, tau_gyro) at one state "
      "as JSON. SI units; x = [x, y, z (m), alpha, beta, gamma (rad, ZYZ)]."};
  app.footer(
      "Bounds (exit 2 outside them): positions |x|, |y|, |z| <= 100 m; angles |alpha|, |beta|, "
      "|gamma| <= 2 pi rad; velocities <= 100 m/s and <= 1000 rad/s; |spindle rpm| <= 1e6; "
      "|spindle accel| <= 1e7 rad/s^2. Machine parameters: masses in [1e-6, 1e4] kg, lengths in "
      "[1e-6, 10] m, gravity in [0, 100] m/s^2, beta_min in (0, pi/2) rad, singular_sigma_warn "
      "in (0, 1), r_pf < r_base.\n"
      "Exit codes: 0 ok (also near a singularity, with a warning), 2 bad arguments, pose outside "
      "the workspace or bad machine file, 3 numerical failure or internal error.");
  std::string x_text, xdot_text = "0,0,0,0,0,0", machine_file, cross_spec;
  double rpm = 0.0, accel = 0.0;
  app.add_option("--x", x_text, "pose x,y,z,alpha,beta,gamma (m, rad); use --x=... for negatives");
  app.add_option("--cross-check", cross_spec,
                 "compare the model with MuJoCo along this spec's [verification] path (its "
                 "[machine]); prints a Markdown report; exit 0 if within tolerance, 1 if not");
  app.add_option("--xdot", xdot_text, "task velocity (m/s, rad/s), default 0");
  app.add_option("--spindle-rpm", rpm, "spindle speed xi_dot in rpm (about the tool axis)");
  app.add_option("--spindle-accel", accel, "spindle acceleration xi_ddot in rad/s^2");
  app.add_option("--machine", machine_file, "TOML file with a [machine] table (default Table IV)");
  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& e) {
    const int code = app.exit(e);
    return code == 0 ? 0 : 2;
  }

  if (!cross_spec.empty()) return cross_check_report(cross_spec);
  if (x_text.empty()) throw ccs::InputError("--x is required (or --cross-check SPEC); see --help");
  const Vector6d x = parse_six(x_text, "--x", kPoseBounds);
  const Vector6d xdot = parse_six(xdot_text, "--xdot", kRateBounds);
  if (!(std::abs(rpm) <= kMaxRpm)) {
    throw ccs::InputError("--spindle-rpm: " + std::to_string(rpm) +
                          " is not a finite number in [-1e6, 1e6] rpm (see --help)");
  }
  if (!(std::abs(accel) <= kMaxSpindleAccel)) {
    throw ccs::InputError("--spindle-accel: " + std::to_string(accel) +
                          " is not a finite number in [-1e7, 1e7] rad/s^2 (see --help)");
  }
  ccs::Machine machine;
  if (!machine_file.empty()) machine = ccs::load_machine_file(machine_file);
  machine.validate();

  const ccs::SpindleState spindle{rpm * 2.0 * std::numbers::pi / 60.0, accel};
  ccs::PkmData data;
  ccs::evaluate(machine, x, xdot, spindle, data);
  const Matrix6d C = ccs::christoffel(machine, x, xdot);
  const ccs::Conditioning exact = ccs::exact_conditioning(machine, data.kin);
  const ccs::PkmKinematics& k = data.kin;
  require_finite("q_a", k.q_a);
  require_finite("qdot_a", k.qdot_a);
  require_finite("phi", k.phi());
  require_finite("M", data.M);
  require_finite("C", C);
  require_finite("h", data.h);
  require_finite("g", data.g);
  require_finite("tau_gyro", data.tau_gyro);
  require_finite("Jinv", k.Jinv);
  if (k.status != ccs::SingularityStatus::singular) require_finite("J", k.J);
  require_finite("the singular values of J^-1", exact.singular_values);
  require_finite("the raw singular values of J^-1", exact.singular_values_raw);
  const Eigen::Vector4d scalars(data.kinetic_energy, data.potential_energy, k.reach_margin,
                                k.det_Jinv_scaled);
  require_finite("an energy, the reach margin or det J^-1", scalars);

  json warnings = json::array();
  if (k.status != ccs::SingularityStatus::ok) {
    std::ostringstream msg;
    msg << "pose is " << (k.status == ccs::SingularityStatus::singular ? "at" : "near")
        << " a parallel singularity (det J^-1 = 0): smallest singular value of the dimensionless "
           "J^-1 is "
        << exact.singular_values[5] << " < " << machine.singular_sigma_warn << " (condition number "
        << exact.cond
        << "); J and J^-T tau_qa are unreliable and the platform can move with the actuators "
           "locked";
    warnings.push_back(msg.str());
  }

  json out;
  out["units"] = "SI: m, rad, kg, s; forces N, torques N m; q_a = [theta_1..3 (rad), d_1..3 (m)]";
  out["equation"] = "M x_ddot + h + g + tau_gyro = J^-T tau_qa + tau_ext, h = C x_dot";
  out["x"] = to_json_vec(x);
  out["xdot"] = to_json_vec(xdot);
  out["spindle"] = {{"xi_dot_rad_s", spindle.xi_dot}, {"xi_ddot_rad_s2", spindle.xi_ddot}};
  out["q_a"] = to_json_vec(k.q_a);
  out["qdot_a"] = to_json_vec(k.qdot_a);
  out["phi"] = to_json_vec(k.phi());
  out["M"] = to_json(data.M);
  out["C"] = to_json(C);
  out["h"] = to_json_vec(data.h);
  out["g"] = to_json_vec(data.g);
  out["tau_gyro"] = to_json_vec(data.tau_gyro);
  out["Jinv"] = to_json(k.Jinv);
  out["J"] = to_json(k.J);
  out["kinetic_energy"] = data.kinetic_energy;
  out["potential_energy"] = data.potential_energy;
  out["singularity"] = {
      {"status", ccs::to_string(k.status)},
      {"sigma_min", exact.singular_values[5]},
      {"sigma_max", exact.singular_values[0]},
      {"cond", std::isfinite(exact.cond) ? json(exact.cond) : json(nullptr)},
      {"det_Jinv_scaled", k.det_Jinv_scaled},
      {"warn_below", machine.singular_sigma_warn},
      {"singular_values", to_json_vec(exact.singular_values)},
      {"singular_values_raw", to_json_vec(exact.singular_values_raw)},
      {"cond_raw", std::isfinite(exact.cond_raw) ? json(exact.cond_raw) : json(nullptr)},
      {"note",
       "sigma/cond of S_q J^-1 S_x^-1, S_q = diag(r_b I, I), S_x = diag(I, r_pf I) "
       "(dimensionless); *_raw for the mixed-unit J^-1"}};
  out["reach_margin_m"] = k.reach_margin;
  out["warnings"] = warnings;
  std::cout << out.dump(2) << "\n";
  for (const auto& w : warnings)
    std::cerr << "pkm-model: warning: " << w.get<std::string>() << "\n";
  return 0;
}

}  // namespace

int main(int argc, char** argv) {
  try {
    return run(argc, argv);
  } catch (const ccs::InputError& e) {
    std::cerr << "pkm-model: error: " << e.what() << "\n";
    return 2;
  } catch (const ccs::NumericalError& e) {
    std::cerr << "pkm-model: numerical failure: " << e.what() << "\n";
    return 3;
  } catch (const std::exception& e) {
    // A bug, not the user's input: report it and exit 3 as synthesize does, instead of letting
    // it escape main and abort the process (SIGABRT).
    std::cerr << "pkm-model: internal error: " << e.what() << "\n";
    return 3;
  }
}
