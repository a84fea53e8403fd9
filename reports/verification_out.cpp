#include "reports/verification_out.h"

#include <fmt/format.h>

#include <algorithm>
#include <cmath>

#include "reports/figures.h"
#include "reports/report_util.h"

namespace ccs::reports_detail {

namespace {

constexpr double kRad2Deg = 180.0 / M_PI;

std::vector<double> times(const SimulationTrace& tr) { return tr.t; }

template <class F>
std::vector<double> map(const SimulationTrace& tr, F f) {
  std::vector<double> out;
  out.reserve(tr.t.size());
  for (std::size_t i = 0; i < tr.t.size(); ++i) out.push_back(f(i));
  return out;
}

bool has(const std::vector<std::string>& figs, const std::string& f) {
  return std::find(figs.begin(), figs.end(), f) != figs.end();
}

std::string fig(const std::vector<std::string>& figs, const std::string& f,
                const std::string& caption) {
  return has(figs, f) ? fmt::format("![{}]({})\n\n", caption, f) : "";
}

std::string run_row(const std::string& name, const SimulationResult& r) {
  return fmt::format("| {} | {} | {:.4g} | {:.4g} | {:.4g} | {:.4g} | {:.4g} | {:.4g} | {} |\n",
                     name, to_string(r.status), r.max_contour_error_true, r.rms_contour_error_true,
                     r.max_contour_error_estimated, r.max_lag_error_true, r.max_lag_error,
                     r.peak_task_force, r.saturated_ticks);
}

// The [verification.limits] checks as a Markdown table (K*'s, and the structured gain's).
std::string limits_table(const std::vector<LimitCheck>& limits) {
  std::string s = "| limit | value | max | met |\n| --- | --- | --- | --- |\n";
  for (const auto& l : limits)
    s += fmt::format("| {} | {:.4g} | {:.4g} | {} |\n", l.name, l.value, l.limit, l.ok ? "✓" : "✗");
  return s + "\n";
}

constexpr const char* kRunHeader =
    "| run | status | max true contour error (m) | rms true contour error (m) | max estimated "
    "contour error (m) | max true lag error (m) | max estimated lag error (m) | peak task force "
    "(N) | saturated ticks |\n| --- | --- | --- | --- | --- | --- | --- | --- | --- |\n";

}  // namespace

std::string verification_section(const SpecFile& spec, const VerificationReport& v,
                                 const std::vector<std::string>& figures) {
  const VerificationSpec& vs = *spec.verification;
  std::string s = "## Nonlinear verification\n\n";
  s += fmt::format("**Result: {}.** {}\n\n",
                   v.passed ? "passed" : verification_status_name(v.status), v.message);
  if (v.status == VerificationStatus::kNotSimulated) return s;
  s += "K* runs in a sampled-data simulation of the full nonlinear 3-PPRS machine (kinematics, "
       "energy-equivalence dynamics, spindle gyroscopic forces), driven by the same control-law "
       "code "
       "(`control/control_law.h`) that the exported gains load into: feedback linearization with "
       "the "
       "controller's own model (Eq. 39), contour/lag control in the Frenet frame with the "
       "frame-rate "
       "terms (Eqs. 41-43), the Euler angles under their own PD gains. Between servo ticks the "
       "plant is "
       "integrated by RK4 with the actuator forces held (zero-order hold).\n\n";
  s += fmt::format("Conditions: {}.\n\n", v.conditions);
  if (!v.plants.empty()) {
    s += "Simulated machines (the controller keeps the nominal `[machine]` model; "
         "`[verification.plant]` says how the machine differs):\n\n";
    for (const auto& p : v.plants) s += fmt::format("- {}: {}\n", p.name, p.description);
    s += "\n";
  }
  if (v.loop.poses > 0)
    s += fmt::format(
        "Sampled loop as simulated (servo period, computation delay, drive lag, velocity "
        "measurement, and each machine's mass, friction and geometry mismatch frozen at {} poses "
        "along the path, frame rotation within a tick neglected): {}, largest spectral radius "
        "{:.6g} at t = {:.4g} s on the {}. An unstable or marginal loop fails the verification "
        "whatever the simulated errors.\n\n",
        v.loop.poses, v.loop.worst.stable ? "stable" : "**not stable**",
        v.loop.worst.spectral_radius, v.loop.t_worst, v.loop.variant);
  for (const auto& w : v.warnings) s += fmt::format("> **Warning:** {}\n\n", w);

  s += "### Reference path (paper Fig. 6)\n\n";
  s += fmt::format("- kind: `{}`, duration {:.4g} s\n", v.path_kind, v.path_duration_s);
  if (vs.path_kind == PathKind::hemisphere) {
    const auto& h = vs.hemisphere;
    const double lo = (h.sigma_centre - h.sigma_amplitude) * kRad2Deg,
                 hi = (h.sigma_centre + h.sigma_amplitude) * kRad2Deg;
    s += fmt::format(
        "- hemisphere of Eqs. 56-57: radius {:.4g} m, sigma = {:.4g} deg + {:.4g} deg sin({:.4g} "
        "t), "
        "so sigma in [{:.4g}, {:.4g}] deg (the paper: 45 deg + 10 deg, [35, 55] deg)\n",
        h.radius, h.sigma_centre * kRad2Deg, h.sigma_amplitude * kRad2Deg, h.sigma_rate, lo, hi);
    if (std::abs(h.sigma_centre * kRad2Deg - 45.0) > 1e-9 ||
        std::abs(h.sigma_amplitude * kRad2Deg - 10.0) > 1e-9)
      s += "- **departure from Eq. 57:** with the machine as modelled (Table IV, spherical joints "
           "l_tool up the tool "
           "axis) the paper's path crosses a parallel singularity (det J^-1 = 0) at sigma = 35.25 "
           "deg; this "
           "spec's sigma range keeps the stated margin below instead. "
           "`examples/mmt_3pprs_paper_path.toml` keeps "
           "the paper's exact path and shows the detection.\n";
  }
  s += fmt::format(
      "- tip speed {:.4g} to {:.4g} mm/s (the paper's cutting-speed range: 4.17 to 25 mm/s)\n",
      v.speed.min.value * 1e3, v.speed.max.value * 1e3);
  s += fmt::format(
      "- minimum radius of curvature {:.4g} um at t = {:.4g} s (Eq. 30; the paper: about 200 um)\n",
      v.min_radius.value * 1e6, v.min_radius.t);
  s += fmt::format(
      "- singularity margin: smallest singular value of the dimensionless J^-1 along the path "
      "{:.4g} at t = {:.4g} s (warning threshold {:.4g}; {} interval(s) below it)\n\n",
      v.singularity.min_sigma, v.singularity.t_at_min, v.singularity.warn_threshold,
      v.singularity.near_singular.size());
  if (v.show_path) {
    s += fig(figures, "path_3d.svg", "the tool path in 3-D (paper Fig. 6a)");
    s += fig(figures, "path.svg", "tool-tip speed and singularity margin along the path");
  }
  if (v.status == VerificationStatus::kRefusedSingular) return s;

  s += "### K* on the machine\n\n";
  s += kRunHeader;
  s += run_row(v.kstar_other_plants.empty() ? "K*" : "K* on the plant", v.kstar);
  for (const auto& r : v.kstar_other_plants) s += run_row(r.name, r.result);
  for (const auto& r : v.samples) s += run_row(r.name, r.result);
  s += "\n";
  s += fmt::format(
      "- peak actuator effort per joint (theta_1..3 in N m, d_1..3 in N): {:.4g} {:.4g} {:.4g} "
      "{:.4g} {:.4g} {:.4g}\n",
      v.kstar.peak_actuator(0), v.kstar.peak_actuator(1), v.kstar.peak_actuator(2),
      v.kstar.peak_actuator(3), v.kstar.peak_actuator(4), v.kstar.peak_actuator(5));
  s += fmt::format(
      "- peak task torque {:.4g} N m; {} tick(s) near a singularity; closest-point search: {} "
      "wide retries, {} ended at a window edge\n",
      v.kstar.peak_task_torque, v.kstar.near_singular_ticks, v.kstar.contour_search_retries,
      v.kstar.contour_search_failures);
  s += "- true lag error: the distance from the reference p(t) to the closest path point; the "
       "estimated lag error is the controller's |eps_t| from the measured state\n";
  s += fmt::format(
      "- integration error: halving the RK4 step changes the maximum true contour error of the "
      "disturbed run ({:.4g} m) by {:.3g} % (the check asks < 1 %)\n\n",
      v.step_halving_max_error, 100.0 * v.step_halving_change);
  if (!v.limits.empty()) {
    s += limits_table(v.limits);
  }
  if (v.structured) {
    const StructuredVerification& sv = *v.structured;
    s += "### The structured gain on the machine\n\n";
    s += "The structured gain (exported beside K*) runs the same path on the same machines, with "
         "the same sampled-loop check and limits; its result is reported here and does not "
         "decide the verification, which is K*'s.\n\n";
    if (!sv.runs.empty()) {
      s += kRunHeader;
      for (const auto& r : sv.runs) s += run_row(r.name, r.result);
      s += "\n";
    }
    if (!sv.limits.empty()) {
      s += limits_table(sv.limits);
    }
    s += fmt::format("Structured gain: {}.\n\n", sv.message);
  }
  if (v.show_circular_vs_true) {
    s += fig(figures, "contour_error.svg", "true contour error against the circular approximation");
    s += "The circular approximation (Eqs. 30-37) is compared with the true contour error, the "
         "shortest distance from the tool tip to the reference path (paper Fig. 9): Newton's "
         "iteration on the path parameter from the previous tick's closest point, and where it "
         "does not converge nearby, a scan of the path near it with a bracketed, safeguarded "
         "Newton search.";
    {
      const SimulationTrace& tr = v.kstar.trace;
      double worst = 0.0, at = 0.0;
      for (std::size_t i = 0; i < tr.t.size(); ++i) {
        const double d = std::abs(tr.contour_estimated[i] - tr.contour_true[i]);
        if (d > worst) worst = d, at = tr.t[i];
      }
      if (!tr.t.empty())
        s += fmt::format(
            " Largest difference over the recorded ticks: {:.3g} m at t = {:.4g} s ({:.3g} of the "
            "maximum contour error).",
            worst, at, worst / std::max(v.kstar.max_contour_error_true, 1e-300));
    }
    s += "\n\n";
  }

  s += "### Studies\n\n";
  s += v.study_disturbance + ".\n\n";
  if (v.show_gyro && v.gyro_uncompensated.ticks > 0) {
    s += fmt::format(
        "**Gyroscopic torque (Fig. 7).** Without compensation the rotor's gyroscopic torque "
        "reaches {:.3g} "
        "N m, at most {:.3g} % of the Euler-angle control torque (the paper: about 5 %); with "
        "compensation on, the K* run above has a ratio of {:.3g} %.\n\n",
        v.gyro_uncompensated.peak_gyro_torque,
        100.0 * v.gyro_uncompensated.gyro_to_control_torque_ratio,
        100.0 * v.kstar.gyro_to_control_torque_ratio);
    s +=
        fig(figures, "gyro_torque.svg", "gyroscopic torque against the Euler-angle control torque");
  }
  if (!v.sweep_rpm.empty()) {
    s += "**Tracking error against spindle speed (Fig. 8),** gyroscopic compensation off:\n\n| "
         "spindle (rpm) | max true contour error (m) | max lag error (m) |\n| --- | --- | --- |\n";
    for (std::size_t i = 0; i < v.sweep_rpm.size(); ++i)
      s += fmt::format("| {:.0f} | {:.4g} | {:.4g} |\n", v.sweep_rpm[i], v.sweep_max_contour[i],
                       v.sweep_max_lag[i]);
    s += "\n";
    s += fig(figures, "spindle_sweep.svg", "tracking error against spindle speed");
  }
  if (!v.contour_vs_axial.empty()) {
    s += fmt::format(
        "**Contour/lag against axial control (Fig. 10)** at equal Frobenius norms ||K_p||_F = "
        "{:.4g}, "
        "||K_d||_F = {:.4g}:\n\n",
        v.contour_vs_axial_kp_norm, v.contour_vs_axial_kd_norm);
    s += kRunHeader;
    for (const auto& r : v.contour_vs_axial) s += run_row(r.name, r.result);
    s += "\n";
    s += fig(figures, "contour_vs_axial.svg", "contour error, contour/lag against axial control");
  }
  if (!v.table_v.empty()) {
    s += "**Table V reweighting (Fig. 11).** K_p2 of Table V is illegible in the paper's text; "
         "ours, diag(0.6e6, "
         "1.15e6, 1.15e6), matches its printed Frobenius norm 1.734e6.\n\n";
    s += kRunHeader;
    for (const auto& r : v.table_v) s += run_row(r.name, r.result);
    const double c1 = v.table_v.front().result.max_contour_error_true,
                 c3 = v.table_v.back().result.max_contour_error_true;
    const double l1 = v.table_v.front().result.max_lag_error,
                 l3 = v.table_v.back().result.max_lag_error;
    if (c1 > 0.0 && l1 > 0.0)
      s += fmt::format(
          "\nFrom controller 1 to 3 the maximum contour error changes by {:+.3g} % and the maximum "
          "lag "
          "error by {:+.3g} % (the paper: about -20 % and +300 %).\n\n",
          100.0 * (c3 / c1 - 1.0), 100.0 * (l3 / l1 - 1.0));
    s += fig(figures, "table_v.svg", "contour and lag error of the Table V controllers");
  }
  if (v.campaign) s += campaign_section(spec, *v.campaign, figures);
  return s;
}

std::vector<std::string> write_verification_figures(const VerificationReport& v,
                                                    const std::string& dir) {
  std::vector<std::string> out;
  auto path = [&](const char* f) { return dir + "/" + f; };
  // Fig. 6: path (top view), speed, singularity margin.
  const SimulationTrace& tr = v.kstar.trace;
  if (v.show_path) {
    std::vector<ChartPanel> panels;
    if (!tr.t.empty()) {
      // The path in 3-D (the paper's Fig. 6a): the reference and the tool tip under K*.
      const auto coord = [&](const std::vector<Vector6d>& pose, int a) {
        return map(tr, [&](std::size_t i) { return pose[i](a); });
      };
      // Both solid: a dashed line is written as one SVG element per dash (1 MB), and the tool
      // tip's micrometre deviations do not show at this scale (contour_error.svg shows them).
      write_path_3d(path("path_3d.svg"), "tool path: reference and the tool tip under K*",
                    {{"reference", coord(tr.x_ref, 0), coord(tr.x_ref, 1), coord(tr.x_ref, 2), 1},
                     {"tool tip, K*", coord(tr.x, 0), coord(tr.x, 1), coord(tr.x, 2), 1}});
      out.push_back("path_3d.svg");
      ChartPanel spd{"tool-tip speed", "t", "s", "speed", "m/s", {}, false, {4.17e-3, 25e-3}};
      std::vector<double> sp(tr.t.size(), 0.0);
      for (std::size_t i = 1; i + 1 < tr.t.size(); ++i)
        sp[i] = (tr.x_ref[i + 1].head<3>() - tr.x_ref[i - 1].head<3>()).norm() /
                (tr.t[i + 1] - tr.t[i - 1]);
      if (sp.size() > 2) sp.front() = sp[1], sp.back() = sp[sp.size() - 2];
      spd.series.push_back({"|v_ref|", times(tr), sp, false});
      panels.push_back(spd);
    }
    // A log-scale panel needs a positive value (a path entirely outside the workspace has
    // none; the report says so in words).
    if (std::any_of(v.singularity.sigma_min.begin(), v.singularity.sigma_min.end(),
                    [](double x) { return x > 0.0; })) {
      ChartPanel sg{"singularity margin",          "t", "s", "sigma_min(J^-1)", "", {}, true,
                    {v.singularity.warn_threshold}};
      sg.series.push_back({"sigma_min", v.singularity.t, v.singularity.sigma_min, false});
      panels.push_back(sg);
    }
    if (!panels.empty()) {
      write_line_chart(path("path.svg"), panels);
      out.push_back("path.svg");
    }
  }
  if (tr.t.empty()) return out;  // refused, failed or not simulated
  // Fig. 9: true against estimated contour error.
  if (v.show_circular_vs_true) {
    ChartPanel p{"contour error of K*", "t", "s", "contour error", "m", {}, false, {}};
    p.series.push_back({"true (closest point)", times(tr), tr.contour_true, false});
    p.series.push_back({"circular approximation", times(tr), tr.contour_estimated, false});
    // The two curves overlap at this scale; the difference is what Fig. 9 is about.
    ChartPanel d{"circular approximation minus true contour error",
                 "t",
                 "s",
                 "difference",
                 "m",
                 {},
                 false,
                 {}};
    d.series.push_back(
        {"estimate - true", times(tr),
         map(tr, [&](std::size_t i) { return tr.contour_estimated[i] - tr.contour_true[i]; }),
         false});
    write_line_chart(path("contour_error.svg"), {p, d});
    out.push_back("contour_error.svg");
  }
  // Fig. 7: gyro torque against the Euler-angle control torque (uncompensated run).
  const SimulationTrace& g = v.gyro_uncompensated.trace;
  if (v.show_gyro && !g.t.empty()) {
    ChartPanel p{"gyroscopic against control torque (compensation off)",
                 "t",
                 "s",
                 "torque",
                 "N m",
                 {},
                 true,
                 {}};
    p.series.push_back({"|tau_x (Euler rows)|", times(g),
                        map(g, [&](std::size_t i) { return g.tau_x[i].tail<3>().norm(); }), false});
    p.series.push_back({"|tau_gyro|", times(g),
                        map(g, [&](std::size_t i) { return g.tau_gyro[i].norm(); }), false});
    write_line_chart(path("gyro_torque.svg"), {p});
    out.push_back("gyro_torque.svg");
  }
  // Fig. 8: sweep.
  if (v.sweep_rpm.size() >= 2) {
    ChartPanel p{"tracking error against spindle speed (compensation off)",
                 "spindle speed",
                 "rpm",
                 "max error",
                 "m",
                 {},
                 false,
                 {}};
    p.series.push_back({"contour", v.sweep_rpm, v.sweep_max_contour, true});
    p.series.push_back({"lag", v.sweep_rpm, v.sweep_max_lag, true});
    write_line_chart(path("spindle_sweep.svg"), {p});
    out.push_back("spindle_sweep.svg");
  }
  // Fig. 10.
  if (!v.contour_vs_axial.empty() && !v.contour_vs_axial.front().result.trace.t.empty()) {
    ChartPanel p{
        "true contour error at equal gain norms", "t", "s", "contour error", "m", {}, false, {}};
    for (const auto& r : v.contour_vs_axial)
      p.series.push_back({r.name, r.result.trace.t, r.result.trace.contour_true, false});
    write_line_chart(path("contour_vs_axial.svg"), {p});
    out.push_back("contour_vs_axial.svg");
  }
  // Fig. 11.
  if (!v.table_v.empty() && !v.table_v.front().result.trace.t.empty()) {
    ChartPanel c{"(a) true contour error", "t", "s", "contour error", "m", {}, false, {}};
    ChartPanel l{"(b) lag error", "t", "s", "lag error", "m", {}, false, {}};
    for (const auto& r : v.table_v) {
      c.series.push_back({r.name, r.result.trace.t, r.result.trace.contour_true, false});
      l.series.push_back({r.name, r.result.trace.t, r.result.trace.lag, false});
    }
    write_line_chart(path("table_v.svg"), {c, l});
    out.push_back("table_v.svg");
  }
  return out;
}

}  // namespace ccs::reports_detail
