// report.md: what a designer reads. Every number comes from the SpecFile or the DesignResult;
// the only hard-coded numbers are the paper's published Table III (paper_table3.h), shown
// next to ours in the comparison section.

#include <fmt/format.h>

#include <algorithm>
#include <cctype>
#include <cmath>
#include <set>

#include "reports/figures.h"
#include "reports/paper_table3.h"
#include "reports/report_util.h"
#include "reports/reports.h"
#include "reports/verification_out.h"

namespace ccs {

namespace {

using namespace reports_detail;

constexpr const char* kYes = "✓";
constexpr const char* kNo = "✗";
constexpr Eigen::Index kMaxRealizationOrder = 12;  // larger K* realizations go to gains.json only

std::string cell(std::string s) {
  std::string out;
  for (char c : s) {
    if (c == '|')
      out += "\\|";
    else if (c == '\n')
      out += ' ';
    else
      out += c;
  }
  return out;
}

std::string val(double v, int digits = 4) {
  if (std::isnan(v)) return "n/a";
  if (std::isinf(v)) return v > 0 ? "inf" : "-inf";
  return fmt::format("{:.{}g}", v, digits);
}

std::string join(const std::vector<std::string>& v, const char* sep = ", ") {
  std::string s;
  for (std::size_t i = 0; i < v.size(); ++i) s += (i ? sep : "") + v[i];
  return s;
}

std::string code_names(const std::vector<std::string>& v) {
  std::vector<std::string> q;
  for (const auto& n : v) q.push_back("`" + n + "`");
  return join(q);
}

// A matrix as an aligned text block (inside a ``` fence), %.6g per entry.
std::string matrix_block(const Eigen::MatrixXd& M, const std::string& name = "") {
  if (M.size() == 0)
    return fmt::format("```\n{}({} x {}, empty)\n```\n", name.empty() ? "" : name + " ", M.rows(),
                       M.cols());
  std::vector<std::vector<std::string>> s(static_cast<std::size_t>(M.rows()));
  std::size_t w = 1;
  for (Eigen::Index i = 0; i < M.rows(); ++i)
    for (Eigen::Index k = 0; k < M.cols(); ++k) {
      s[static_cast<std::size_t>(i)].push_back(val(M(i, k), 6));
      w = std::max(w, s[static_cast<std::size_t>(i)].back().size());
    }
  std::string out = "```\n";
  if (!name.empty()) out += fmt::format("{} ({} x {})\n", name, M.rows(), M.cols());
  for (const auto& row : s) {
    out += "[";
    for (std::size_t k = 0; k < row.size(); ++k)
      out += fmt::format("{}{:>{}}", k ? "  " : " ", row[k], w);
    out += " ]\n";
  }
  return out + "```\n";
}

std::string poles_text(const Eigen::VectorXcd& p) {
  std::vector<std::string> parts;
  for (const auto& [re, im] : sorted_poles(p)) {
    if (im == 0.0)
      parts.push_back(val(re, 6));
    else
      parts.push_back(
          fmt::format("{} {} {}j", val(re, 6), im < 0 ? "-" : "+", val(std::abs(im), 6)));
  }
  return parts.empty() ? "none" : join(parts);
}

std::string spec_header(const MeasureSpec& m) {
  return m.unit.empty() ? m.name : fmt::format("{} ({})", m.name, m.unit);
}

// A value and its mark. The digits grow (up to 12) until a failing value no longer prints like
// its threshold, so "1e-07 ✗" against "<= 1e-07" cannot happen.
std::string spec_cell(double v, double max, bool meets) {
  if (!std::isfinite(v)) return fmt::format("{} {}", val(v), kNo);
  int digits = 4;
  while (!meets && digits < 12 && val(v, digits) == val(max, digits)) ++digits;
  return fmt::format("{} {}", val(v, digits), meets ? kYes : kNo);
}

// The LP bound is judged by the pipeline's rule for every spec value (synthesis/design.h).
bool bound_meets(double bound, double max) { return bound <= max * (1.0 + kSpecTolerance); }

std::string measure_description(MeasureKind k) {
  switch (k) {
    case MeasureKind::kH2:
      return "**h2** — the H2 norm of T(outputs <- inputs), sqrt(trace(C W_c C^T)) with the "
             "controllability Gramian W_c from the Lyapunov equation A W_c + W_c A^T + B B^T = 0 "
             "(the RMS output for unit-intensity white noise on the inputs), from both Gramians, "
             "which must agree, with B B^T, the residuals and the traces in double-double and the "
             "Gramians refined until the trace's first-order correction is below 1e-12 (within "
             "1e-11 of a quadruple-precision solve on the tests' hard loops; a value whose "
             "refinement stalls is not certified).";
    case MeasureKind::kHinf:
      return "**hinf** — the H-infinity norm of T(outputs <- inputs), the peak over frequency of "
             "the largest singular value (the worst output amplitude per unit of sinusoidal "
             "input), "
             "certified by Hamiltonian bisection (Boyd-Balakrishnan / Bruinsma-Steinbuch): gamma "
             "is "
             "above the norm iff the Hamiltonian matrix of gamma has no imaginary-axis eigenvalue, "
             "and "
             "the value is certified to lie within the iteration's relative tolerance of the true "
             "norm.";
    case MeasureKind::kStepPeak:
      return "**step_peak** — the peak over time of the Euclidean norm of the output for a step of "
             "the given amplitudes (input_scale, all inputs at once), exact in time: the state is "
             "sampled exactly with e^{Ah} (0.25 rad of the fastest active mode per step) and every "
             "candidate maximum is refined by a root search on y^T y_dot, final value included.";
    case MeasureKind::kPeakToPeak:
      return "**peak_to_peak** — the peak-to-peak (L-infinity induced) gain, the L1 norm of the "
             "impulse response: max over outputs i of sum_j of the integral of |h_ij(t)| dt, with "
             "the sign changes of h_ij located and the integral between them exact.";
    case MeasureKind::kRobust:
      return "**robust** — phi = delta_D ||T(u <- w)||_inf + delta_x ||T(e <- w)||_inf (the "
             "paper's "
             "phi_ROBUST after its ref. [16]): the small-gain condition phi < 1 for a "
             "multiplicative "
             "mass-matrix uncertainty M_true = M (I + Delta), ||Delta|| <= delta_D, acting on the "
             "feedback-linearized loop (its effect is an extra input Delta times the commanded "
             "effort "
             "u), plus delta_x for the errors in C and g (an input proportional to the tracking "
             "error e). Both norms are certified H-infinity norms as above.";
  }
  return "";
}

std::string describe_spec(const MeasureSpec& m) {
  std::string s = fmt::format("`{}` ({}): ", m.name, to_string(m.measure));
  if (m.measure == MeasureKind::kRobust) {
    s += fmt::format("inputs {}; effort outputs {}; error outputs {}; delta_D = {}, delta_x = {}",
                     code_names(m.input_names), code_names(m.effort_output_names),
                     code_names(m.error_output_names), val(m.delta_D, 6), val(m.delta_x, 6));
  } else {
    s += fmt::format("{} -> {}", code_names(m.input_names), code_names(m.output_names));
    if (m.measure == MeasureKind::kStepPeak && m.input_scale.size() > 0) {
      std::vector<std::string> a;
      for (Eigen::Index i = 0; i < m.input_scale.size(); ++i) a.push_back(val(m.input_scale(i), 6));
      s += fmt::format(", step amplitudes [{}]", join(a));
    }
  }
  s += fmt::format("; met when <= {}{}", val(m.max, 6), m.unit.empty() ? "" : " " + m.unit);
  return s;
}

// ---- the paper comparison ----------------------------------------------------------------

// The paper's Table III column this spec reproduces, read from what it measures (the measure
// and the frenet_error output channels), never from its name. -1 if none.
int paper_column(const MeasureSpec& m) {
  if (m.measure == MeasureKind::kRobust) return static_cast<int>(PaperColumn::kRobust);
  const std::set<std::string> out(m.output_names.begin(), m.output_names.end());
  auto subset_of = [&](std::initializer_list<const char*> allowed) {
    if (out.empty()) return false;
    const std::set<std::string> a(allowed.begin(), allowed.end());
    return std::all_of(out.begin(), out.end(),
                       [&](const std::string& n) { return a.count(n) > 0; });
  };
  if (subset_of({"f_t", "f_n", "f_b"}) || subset_of({"u_t", "u_n", "u_b"}))
    return static_cast<int>(PaperColumn::kEffort);
  if (subset_of({"eps_n", "eps_b"})) return static_cast<int>(PaperColumn::kContour);
  if (subset_of({"eps_dot_n", "eps_dot_b"})) return static_cast<int>(PaperColumn::kContourVelocity);
  if (subset_of({"eps_t"})) return static_cast<int>(PaperColumn::kLag);
  if (subset_of({"eps_dot_t"})) return static_cast<int>(PaperColumn::kLagVelocity);
  return -1;
}

// Paper sample K1..K5 (0-based) for each of our samples: the order ([outputs]
// paper_comparison requires exactly the five Table II samples, in order).
// Generated samples ([samples] generate) come after the given ones and have no paper row.
std::vector<int> paper_samples(const SpecFile& spec, const DesignResult& r) {
  std::vector<int> idx(r.samples.size(), -1);
  if (spec.controllers.size() == static_cast<std::size_t>(kPaperSamples) &&
      r.samples.size() >= static_cast<std::size_t>(kPaperSamples))
    for (int j = 0; j < kPaperSamples; ++j) idx[static_cast<std::size_t>(j)] = j;
  return idx;
}

std::string rel_diff(double ours, double paper) {
  if (!std::isfinite(ours) || paper == 0.0) return "n/a";
  const double pct = 100.0 * (ours - paper) / paper;
  return std::abs(pct) < 0.05 ? "0.0 %" : fmt::format("{:+.1f} %", pct);
}

std::string paper_comparison(const SpecFile& spec, const DesignResult& r) {
  if (!spec.paper_comparison || spec.plant.kind != "frenet_error") return "";
  std::vector<int> col(spec.specs.size());
  std::set<int> used;
  bool any = false;
  for (std::size_t k = 0; k < spec.specs.size(); ++k) {
    col[k] = paper_column(spec.specs[k]);
    if (col[k] >= 0 && !used.insert(col[k]).second) col[k] = -1;  // each paper column once
    any = any || col[k] >= 0;
  }
  if (!any) return "";
  const std::vector<int> ps = paper_samples(spec, r);
  std::string s = "## Comparison with the paper's Table III\n\n";
  s += "Reference values: Table III of Le, Mills, Benhabib, \"Dynamic modeling and control design "
       "for a "
       "parallel-mechanism-based meso-milling machine tool\", Robotica (Sec. 4.2), as printed. The "
       "paper "
       "does not state which norm or input each spec uses; the spec file's comments (appendix) "
       "give the "
       "choices made here. Relative difference = (ours - paper) / paper.\n\n";
  s += "| controller | spec | paper column | paper | ours | rel. diff. |\n| --- | --- | --- | --- "
       "| --- | --- |\n";
  for (std::size_t k = 0; k < spec.specs.size(); ++k) {
    if (col[k] < 0) continue;
    const auto c = static_cast<std::size_t>(col[k]);
    s += fmt::format("| threshold | {} | {} | < {} | <= {} | {} |\n", cell(spec.specs[k].name),
                     kPaperColumnNames[c], val(kPaperThresholds[c]), val(spec.specs[k].max),
                     rel_diff(spec.specs[k].max, kPaperThresholds[c]));
  }
  for (std::size_t j = 0; j < r.samples.size(); ++j) {
    if (ps[j] < 0) continue;
    for (std::size_t k = 0; k < spec.specs.size(); ++k) {
      if (col[k] < 0) continue;
      const auto c = static_cast<std::size_t>(col[k]);
      const double paper = kPaperSampleValues[static_cast<std::size_t>(ps[j])][c];
      // The paper's values are continuous: compare with the continuous column in either domain.
      const double ours = k < r.samples[j].continuous.size() ? r.samples[j].continuous[k] : NAN;
      s += fmt::format("| {} (paper K{}) | {} | {} | {} | {} | {} |\n", cell(r.samples[j].name),
                       ps[j] + 1, cell(spec.specs[k].name), kPaperColumnNames[c], val(paper),
                       val(ours), rel_diff(ours, paper));
    }
  }
  if (has_kstar(r))
    for (std::size_t k = 0; k < spec.specs.size(); ++k) {
      if (col[k] < 0) continue;
      const auto c = static_cast<std::size_t>(col[k]);
      s += fmt::format("| K* exact | {} | {} | {} | {} | {} |\n", cell(spec.specs[k].name),
                       kPaperColumnNames[c], val(kPaperKStarValues[c]), val(r.combined.exact[k]),
                       rel_diff(r.combined.exact[k], kPaperKStarValues[c]));
    }
  s += "\nThe paper's K* (its Eqs. 54-55) cannot be recomputed from its own numbers: Eq. (54) "
       "lists six "
       "weights for five samples and Eq. (55) is not their weighted sum of Table II. Our K* is the "
       "one this "
       "run computed, so its row compares two different controllers; the sample rows compare the "
       "same "
       "gains.\n\n";
  return s;
}

std::string fence_for(const std::string& text) {
  std::size_t longest = 0, run = 0;
  for (char c : text) {
    run = c == '`' ? run + 1 : 0;
    longest = std::max(longest, run);
  }
  return std::string(std::max<std::size_t>(3, longest + 1), '`');
}

}  // namespace

std::string report_markdown(const SpecFile& spec, const DesignResult& r,
                            const OutputOptions& options,
                            const std::vector<std::string>& figure_files,
                            const VerificationReport* verification) {
  const GeneralizedPlant& P = spec.plant;
  const bool lp_ok = has_lp(r);
  const bool kstar = has_kstar(r);
  std::string s;
  s += fmt::format("# Design report: {}\n\n", spec.design_name);
  if (!spec.description.empty()) s += spec.description + "\n\n";
  s += fmt::format("**Verdict:** {}\n\n", r.verdict);
  const bool sampled_domain = spec.domain == DesignDomain::kSampled;
  s += sampled_domain
           ? fmt::format(
                 "**Design domain:** sampled ([design] domain = \"sampled\"): the samples, their "
                 "spec values, the LP, K* and the verdict are on the loop that runs at {} Hz (the "
                 "plant by zero-order hold with w and u held, T = {} s); LQR samples are "
                 "sampled-cost discrete LQR designs. The continuous values are shown beside.\n\n",
                 spec.servo_rate_hz, val(1.0 / spec.servo_rate_hz, 6))
           : fmt::format(
                 "**Design domain:** continuous (the paper's method; [design] domain = "
                 "\"continuous\"): the LP, K* and the verdict use the continuous-time loop; K* is "
                 "then discretized by zero-order hold for the {} Hz servo, and the sampled values "
                 "of the loop that runs are shown beside.\n\n",
                 spec.servo_rate_hz);

  // ---- the answers side by side ([samples] generate, [structured])
  if (const auto answers = design_answers(spec, r, verification); !answers.empty()) {
    const char* dom = sampled_domain ? "sampled" : "continuous";
    const char* other = sampled_domain ? "continuous" : "sampled";
    s += "## The answers side by side\n\n";
    s += fmt::format(
        "Each answer's worst normalized spec value max_k value_k / threshold_k (below 1: every "
        "spec met; the margin is 1 minus it), in the design's domain ({}, which decides) and on "
        "the {} loop{}; the sections below give every value.\n\n",
        dom, other, sampled_domain ? "" : fmt::format(" that runs at {} Hz", spec.servo_rate_hz));
    s += fmt::format(
        "| answer | found by | weights | worst normalized ({}) | margin | verdict ({}) | worst "
        "normalized ({}) | on the nonlinear machine |\n| --- | --- | --- | --- | --- | --- | --- "
        "| --- |\n",
        dom, dom, other);
    for (const auto& a : answers) {
      const bool meets = a.meets;
      const std::string verdict =
          std::string(meets ? "meets every spec" : "fails a spec") + (a.exact ? "" : " (LP bound)");
      const std::string other_cell = std::isnan(a.worst_other)
                                         ? std::string("not evaluated")
                                         : val(a.worst_other, 6) + (a.meets_other ? " ✓" : " ✗");
      std::string ver = "-";
      if (!a.verification.empty())
        ver = std::string(a.verification_passed == 1   ? "✓ "
                          : a.verification_passed == 0 ? "✗ "
                                                       : "") +
              a.verification;
      // A margin that rounds to zero prints as 0.00 %, not -0.00 %.
      const double margin = std::abs(1.0 - a.worst) < 5e-5 ? 0.0 : 100.0 * (1.0 - a.worst);
      s += fmt::format("| {} | {} | {} | {} | {:.2f} % | {} | {} | {} |\n", cell(a.name),
                       cell(a.how), a.mix.empty() ? "-" : cell(a.mix), val(a.worst, 6), margin,
                       verdict, other_cell, cell(ver));
    }
    s += "\nWhat bounds each answer from below:\n\n";
    for (const auto& a : answers) s += fmt::format("- {}: {}\n", a.name, a.certificate);
    s += "\n";
    if (r.given && r.given->exact_lambda &&
        r.given->exact_lambda->lower_bound >= r.given->worst_normalized * (1.0 - kExactLambdaTol))
      s += fmt::format(
          "On the given samples alone no mix does better than {} (worst normalized {}): the "
          "exact optimum equals its certified lower bound{}.{}\n\n",
          answers.front().mix, val(r.given->worst_normalized, 6),
          std::abs(r.given->lp.certificate_bound - r.given->worst_normalized) <=
                  1e-6 * std::max(1.0, std::abs(r.given->worst_normalized))
              ? ", and the LP's dual certificate says the same of the bound"
              : "",
          answers.size() > 1 && answers[1].name == "K*" &&
                  answers[1].worst < r.given->worst_normalized * (1.0 - 1e-6)
              ? " The generated samples are what moves K* past it."
              : "");
    if (r.generation && has_kstar(r)) {
      const double kstar_worst = answers.size() > 1 ? answers[1].worst : NAN;
      if (!(kstar_worst <= 1.0 - spec.generation.target_margin))
        s += fmt::format(
            "The target margin of {:.3g} % ([samples] target_margin) is not reached: the "
            "generation stopped because {}.\n\n",
            100.0 * spec.generation.target_margin, r.generation->stop_reason);
    }
  }

  // ---- plant
  s += "## Plant\n\n";
  s += fmt::format(
      "- kind: `{}`{}\n", P.kind,
      P.kind == "frenet_error" || P.kind == "pkm_linearized"
          ? " — the feedback-linearized contour/lag error plant in the Frenet frame (paper Eq. 40; "
            "t = lag, n = contour, b = binormal)"
          : "");
  s += fmt::format("- states: {}\n", P.n_x());
  auto channel_list = [&](const std::vector<std::string>& names) {
    std::vector<std::string> v;
    for (const auto& n : names) {
      const std::string u = channel_unit(P, n);
      v.push_back(u.empty() ? "`" + n + "`" : fmt::format("`{}` ({})", n, u));
    }
    return join(v);
  };
  s += fmt::format("- disturbance inputs w ({}): {}\n", P.n_w(), channel_list(P.w_names));
  s += fmt::format("- control inputs u ({}): {}\n", P.n_u(), channel_list(P.u_names));
  s += fmt::format("- regulated outputs z ({}): {}\n", P.n_z(), channel_list(P.z_names));
  s += fmt::format("- measured outputs y ({}): {}\n", P.n_y(), channel_list(P.y_names));
  if (P.kind == "frenet_error" || P.kind == "pkm_linearized")
    s += fmt::format(
        "- effective task mass m_eff = {} kg (f = m_eff u); measurement noise scales {} m, {} "
        "m/s\n",
        val(spec.frenet.m_eff, 6), val(spec.frenet.noise_eps, 6),
        val(spec.frenet.noise_eps_dot, 6));
  s += fmt::format("- servo rate: {} Hz\n", val(spec.servo_rate_hz, 6));
  s += fmt::format("- sign convention: {}\n\n", sign_convention(P));
  if (r.linearization) {
    const LinearizationReport& l = *r.linearization;
    s += "### Linearization check (plant kind pkm_linearized)\n\n";
    s += fmt::format(
        "The design plant is the machine's feedback-linearized error dynamics, linearized "
        "numerically "
        "on the [verification] path (controller model = [machine], plant masses x {}). With an "
        "exact "
        "model it is the ideal frenet_error plant (eps_ddot = -u + d) to 1e-9; a mismatch shows up "
        "as "
        "a state-matrix term and an input-matrix perturbation, compared here with the robust "
        "spec's "
        "delta_D{}.\n\n",
        val(l.mass_scale, 6),
        l.delta_D >= 0.0 ? fmt::format(" = {}", val(l.delta_D, 6)) : " (no robust spec)");
    s += "| t (s) | deviation from the ideal plant | input perturbation, 2-norm of (-B_u) - I |\n| "
         "--- | --- | --- |\n";
    for (const auto& p : l.points)
      s += fmt::format("| {} | {} | {} |\n", val(p.t, 6), val(p.deviation, 3),
                       val(p.input_perturbation, 4));
    s += fmt::format("\nThe design uses the first point (t = {} s).{}\n\n",
                     val(l.points.front().t, 6),
                     l.delta_D >= 0.0 && l.max_input_perturbation > l.delta_D
                         ? " **The input perturbation exceeds delta_D: the robust spec does not "
                           "cover this mismatch.**"
                         : "");
  }

  // ---- samples
  s += "## Sample controllers\n\n";
  for (std::size_t j = 0; j < r.samples.size(); ++j) {
    const SampleResult& smp = r.samples[j];
    s += fmt::format("### {} ({})\n\n", smp.name, to_string(smp.kind));
    if (smp.generated) s.append("Generated ([samples] generate; see the section below).\n\n");
    if (!smp.designed) {  // no gain to show: the solver's reason instead
      s += fmt::format("**Not designed.** {}.\n\n", smp.message);
      continue;
    }
    if (smp.kind == ControllerKind::kLqr && smp.q.size() > 0) {
      s += "LQR weights (u = -K_lqr x on (A, B_u), used as K = -K_lqr C_y^-1):\n\n";
      s += matrix_block(smp.q, "Q") + "\n" + matrix_block(smp.r, "R") + "\n";
      s +=
          fmt::format("CARE relative residual: {}. Resulting gain:\n\n", val(smp.care_residual, 3));
    }
    if (smp.kind == ControllerKind::kLqg && smp.q.size() > 0) {
      s += "LQG weights (lqr/lqg.h: LQR u = -F xhat on a Kalman filter of process-noise "
           "intensity W on w and measurement-noise intensity V on y):\n\n";
      s += matrix_block(smp.q, "Q") + "\n" + matrix_block(smp.r, "R") + "\n" +
           matrix_block(smp.w_noise, "W") + "\n" + matrix_block(smp.v_noise, "V") + "\n";
      s += fmt::format(
          "Largest CARE relative residual (control and filter): {}. Resulting controller:\n\n",
          val(smp.care_residual, 3));
    }
    if (sampled_domain && smp.kind == ControllerKind::kLqr) {
      s += fmt::format(
          "Continuous LQR gain above (for the continuous column); the gain that runs is the "
          "sampled-cost LQR of the same weights at T = {} s (lqr/dare.h, DARE relative residual "
          "{}):\n\n",
          val(1.0 / spec.servo_rate_hz, 6), val(smp.dare_residual, 3));
      s += matrix_block(smp.K_discrete.D, "K_d (u[k] = K_d y[k])");
    }
    if (smp.K.is_static()) {
      s += matrix_block(smp.K.D, fmt::format("K (u = K y; rows {}, columns {})", join(P.u_names),
                                             join(P.y_names)));
    } else {
      s += fmt::format("Dynamic controller of order {}; poles: {}.\n\n", smp.K.n_states(),
                       poles_text(poles(smp.K)));
      if (smp.K.n_states() <= kMaxRealizationOrder)
        s += matrix_block(smp.K.A, "A") + matrix_block(smp.K.B, "B") + matrix_block(smp.K.C, "C") +
             matrix_block(smp.K.D, "D");
    }
    s += fmt::format(
        "\nClosed loop (Eq. 47): {}, max real pole {} rad/s; sampled loop at {} Hz: spectral "
        "radius {}{}.\n\n",
        smp.loop.internally_stable ? "internally stable" : "**not internally stable**",
        val(smp.loop.max_real_pole, 6), spec.servo_rate_hz, val(smp.sampled_spectral_radius, 6),
        smp.message.empty() ? "" : "; " + smp.message);
  }

  // ---- the spec table (Table III layout)
  s += "## Spec values (layout of the paper's Table III)\n\n";
  s += fmt::format(
      "{} = meets the threshold, {} = does not. Each sample has a row in the design's domain "
      "({}; the LP's values) and a row in the other (marked; - where that loop is not stable). "
      "The K* bound row is the LP bound sum_j lambda_j phi_kj (Eq. 44); the K* rows are each spec "
      "evaluated on the closed loop with K*{}. A value meets its threshold when value <= "
      "threshold (1 + {:.0e}) (the measures' accuracy; synthesis/design.h) and its attained "
      "value (design.json's lower values) is not above threshold (1 + {:.0e}), which would be a "
      "witness of a violation.\n\n",
      kYes, kNo, to_string(spec.domain),
      sampled_domain ? " as designed (sampled) and on its continuous counterpart"
                     : " (continuous, exact) and on the sampled loop with K* as exported",
      kSpecTolerance, kWitnessTolerance);
  s += "| controller |";
  for (const auto& m : spec.specs) s += fmt::format(" {} |", cell(spec_header(m)));
  s += "\n| --- |";
  for (std::size_t k = 0; k < spec.specs.size(); ++k) s += " --- |";
  s += "\n| threshold |";
  for (const auto& m : spec.specs) s += fmt::format(" <= {} |", val(m.max));
  s += "\n";
  for (const auto& smp : r.samples) {
    s += fmt::format("| {} |", cell(smp.name));
    for (std::size_t k = 0; k < spec.specs.size(); ++k) {
      if (!smp.usable)
        s += !smp.designed                ? " not designed |"
             : smp.loop.internally_stable ? " unusable |"
                                          : " unstable |";
      else
        s += fmt::format(" {} |",
                         spec_cell(k < smp.values.size() ? smp.values[k] : NAN, spec.specs[k].max,
                                   k < smp.meets.size() && smp.meets[k]));
    }
    s += fmt::format("\n| {}, {} |", cell(smp.name), sampled_domain ? "continuous" : "sampled");
    const std::vector<double>& other = sampled_domain ? smp.continuous : smp.sampled;
    for (std::size_t k = 0; k < spec.specs.size(); ++k) {
      const double v = k < other.size() ? other[k] : NAN;
      s += std::isfinite(v)
               ? fmt::format(" {} |", spec_cell(v, spec.specs[k].max,
                                                k < smp.meets_other.size() && smp.meets_other[k]))
               : std::string(" - |");
    }
    s += "\n";
  }
  if (kstar) {
    s += "| K* bound (LP) |";
    for (std::size_t k = 0; k < spec.specs.size(); ++k)
      s += fmt::format(" {} |", spec_cell(r.combined.bound[k], spec.specs[k].max,
                                          bound_meets(r.combined.bound[k], spec.specs[k].max)));
    const auto row = [&](const char* name, const std::vector<double>& v,
                         const std::vector<bool>& meets) {
      s += fmt::format("\n| {} |", name);
      for (std::size_t k = 0; k < spec.specs.size(); ++k)
        s += k < v.size() && std::isfinite(v[k])
                 ? fmt::format(" {} |", spec_cell(v[k], spec.specs[k].max, meets[k]))
                 : std::string(" - |");
    };
    if (sampled_domain) {
      row("K* sampled (as designed)", r.combined.sampled, r.combined.sampled_meets);
      row("K* continuous counterpart", r.combined.exact, r.combined.meets);
    } else {
      row("K* exact", r.combined.exact, r.combined.meets);
      row("K* sampled (as exported)", r.combined.sampled, r.combined.sampled_meets);
    }
    s += "\n";
  }
  s += "\n";

  // ---- measures
  s += "## How each measure is computed\n\n";
  std::vector<MeasureKind> kinds;
  for (const auto& m : spec.specs)
    if (std::find(kinds.begin(), kinds.end(), m.measure) == kinds.end()) kinds.push_back(m.measure);
  for (MeasureKind k : kinds) s += "- " + measure_description(k) + "\n";
  s += "\nThe specs:\n\n";
  for (const auto& m : spec.specs) s += "- " + describe_spec(m) + "\n";
  s += "\nEvery measure is convex in the closed loop H (paper Sec. 4.1), which is what makes the "
       "LP bound an upper "
       "bound on the combined controller's value.\n\n";

  // ---- lambda and the LP
  s += "## Convex weights lambda (LP, Eqs. 49-51)\n\n";
  if (!lp_ok) {
    s += "The LP was not solved: no sample controller gives an internally stable closed loop.\n\n";
  } else {
    const LambdaResult& lp = r.lp;
    s += fmt::format(
        "- objective: `{}`\n- status: **{}**\n- worst normalized bound max_k (bound_k / "
        "threshold_k): {}\n",
        spec.objective == LpObjectiveName::kFeasibility ? "feasibility" : "max_margin",
        to_string(lp.status), val(lp.worst_normalized, 9));
    if (std::isfinite(lp.certificate_bound))
      s += fmt::format("- dual certificate (no mix can do better than): {}\n",
                       val(lp.certificate_bound, 6));
    std::vector<std::string> binding;
    for (int k : lp.binding_specs)
      if (k >= 0 && static_cast<std::size_t>(k) < spec.specs.size())
        binding.push_back(spec.specs[static_cast<std::size_t>(k)].name);
    s += fmt::format("- binding specs: {}\n",
                     binding.empty() ? "none reported" : code_names(binding));
    s += fmt::format("- message: {}\n\n", lp.message);
    s += "| sample | lambda |\n| --- | --- |\n";
    for (std::size_t j = 0; j < r.samples.size(); ++j)
      s += fmt::format("| {} | {} |\n", cell(r.samples[j].name),
                       val(lp.lambda(static_cast<Eigen::Index>(j)), 6));
    s += "\n";
    if (!lp.is_feasible()) {
      s += fmt::format(
          "The LP is infeasible: the best convex combination reaches a worst normalized bound of "
          "{} (> 1).",
          val(lp.worst_normalized, 6));
      if (!lp.shortfalls.empty()) {
        s += " Shortfalls of the samples on the binding specs (the value each would need, all else "
             "unchanged, "
             "for the LP to become feasible; \"none\" = improving that entry alone cannot "
             "help):\n\n";
        s += "| sample | spec | value | needed |\n| --- | --- | --- | --- |\n";
        for (const auto& sf : lp.shortfalls) {
          const std::string sn =
              sf.sample >= 0 && static_cast<std::size_t>(sf.sample) < r.samples.size()
                  ? r.samples[static_cast<std::size_t>(sf.sample)].name
                  : std::to_string(sf.sample);
          const std::string kn =
              sf.spec >= 0 && static_cast<std::size_t>(sf.spec) < spec.specs.size()
                  ? spec.specs[static_cast<std::size_t>(sf.spec)].name
                  : std::to_string(sf.spec);
          s += fmt::format("| {} | {} | {} | {} |\n", cell(sn), cell(kn), val(sf.value, 6),
                           std::isfinite(sf.needed) ? val(sf.needed, 6) : "none");
        }
      }
      s += "\n\n";
    }
    if (r.generation) {
      const SampleGenerationResult& g = *r.generation;
      s += "### Generated samples ([samples] generate)\n\n";
      s += fmt::format(
          "LQR samples (LQG output feedback, lqr/lqg.h, where the plant does not measure its "
          "whole state; then the Kalman filter's measurement-noise weights are searched too) "
          "made by column generation on this LP (synthesis/sample_generation.h): "
          "each minimizes the specs weighted by the LP's dual prices (10 % spread evenly, so "
          "that no spec is free) over a diagonal Q on a log scale, by NLopt's Subplex within two "
          "decades of the best-scoring sample, and is kept only if it scores below the LP bound "
          "under the LP's own prices (then it lowers the bound). A candidate's loop must be "
          "stable both continuous and sampled at the servo rate, and its H-infinity, robust and "
          "H2 values count as the worse of the two (a search on continuous values alone drives "
          "the gains past what the servo holds). LP bound (worst normalized) during the "
          "generation (given samples at their design-domain values, generated ones at the "
          "search's values, certified to 1e-3; the LP above uses every sample's reported "
          "values) on the given samples: {}; with the generated ones: {}. Stopped: {} ({} "
          "evaluations, {:.2f} s).\n\n",
          val(g.lp_start, 6), val(g.lp_end, 6), g.stop_reason, g.evaluations, g.seconds);
      if (!g.samples.empty()) {
        s += "| sample | priced mostly on | score under the LP prices | LP bound before | LP "
             "bound after | evaluations |\n| --- | --- | --- | --- | --- | --- |\n";
        for (const auto& gs : g.samples) {
          std::string target = "-";
          if (gs.target_spec >= 0)
            target = cell(spec.specs[static_cast<std::size_t>(gs.target_spec)].name);
          s += fmt::format("| {} | {} | {} | {} | {} | {} |\n", cell(gs.controller.name), target,
                           val(gs.priced, 6), val(gs.lp_before, 6), val(gs.lp_after, 6),
                           gs.evaluations);
        }
        s += "\n";
      }
    }
    if (r.exact_lambda) {
      const ExactLambdaResult& ex = *r.exact_lambda;
      s += "### Exact-lambda optimization ([lp] exact_lambda)\n\n";
      s += fmt::format(
          "The LP minimizes an upper bound (sum_j lambda_j phi_kj). This minimizes the worst "
          "normalized *exact* spec value F(lambda) = max_k phi_k(sum_j lambda_j H_j) / alpha_k, "
          "which is convex in lambda, by a cutting-plane method from the LP's lambda: each "
          "evaluation adds, per spec, a linear minorant valid on the whole simplex (an "
          "H-infinity peak's singular vectors, an H2 inner product, the step peak's direction, "
          "an impulse response's signs), and the LP over those cuts gives a certified lower "
          "bound (synthesis/exact_lambda.h).\n\n"
          "| | worst normalized exact value |\n| --- | --- |\n"
          "| at the LP's lambda | {} |\n| exact optimum found | {} |\n"
          "| certified lower bound (no lambda does better) | {} |\n\n"
          "{} ({} evaluations, {:.3f} s). K* uses the {} lambda:",
          val(ex.start, 9), val(ex.best, 9), val(ex.lower_bound, 9),
          ex.converged ? "Converged"
          : ex.stalled ? "Stopped: the master LP proposed a point already evaluated, whose cuts it "
                         "has, so no new cut can arise (the gap left is the measures' "
                         "certification gap plus the minorants' slack there)"
                       : "Not converged",
          ex.iterations, ex.seconds, ex.best < ex.start * (1.0 - 1e-9) ? "exact-optimal" : "LP's");
      for (std::size_t j = 0; j < r.samples.size(); ++j)
        s += fmt::format("{} {} = {}", j == 0 ? "" : ",", r.samples[j].name,
                         val(r.combined.lambda.size() > static_cast<Eigen::Index>(j)
                                 ? r.combined.lambda(static_cast<Eigen::Index>(j))
                                 : NAN,
                             6));
      s += ".";
      if (ex.lower_bound >= ex.start * (1.0 - kExactLambdaTol))
        s += " The lower bound equals the LP's answer: no mix of these samples does better, by "
             "exact evaluation as well as by the LP bound.";
      s += "\n\n";
    }
  }

  // ---- the structured gain
  if (r.structured) {
    const StructuredResult& st = *r.structured;
    s += fmt::format("## Structured gain ([structured] form = \"{}\")\n\n", st.form);
    s += "A static gain u = K y of this structure minimizing the worst normalized spec value, "
         "found by NLopt's COBYLA on the epigraph (a local search of a nonconvex problem) from "
         "K*'s DC gain and the best sample, scored like the generated samples (both loops "
         "stable; H-infinity, robust and H2 values the worse of the continuous and the sampled "
         "loop), then certified like K* (synthesis/structured.h). It is exported beside K* in "
         "gains.json and gains.h; the verdict and the exit code remain K*'s.\n\n";
    if (st.K.size() == 0) {
      s += fmt::format("No structured gain: {}\n\n", st.message);
    } else {
      s += matrix_block(st.K, "K") + "\n";
      s += fmt::format(
          "From {} (worst normalized {} there, search values); {} evaluations, {:.2f} s. "
          "Continuous loop {}, sampled loop at {} Hz {} (spectral radius {}).\n\n",
          st.start, val(st.start_value, 6), st.evaluations, st.seconds,
          st.stable ? "stable" : "not stable", spec.servo_rate_hz,
          st.sampled_stable ? "stable" : "not stable", val(st.sampled_spectral_radius, 6));
      s += "| spec | threshold | continuous | meets | sampled | meets | K* (design domain) |\n"
           "| --- | --- | --- | --- | --- | --- | --- |\n";
      for (std::size_t k = 0; k < spec.specs.size(); ++k) {
        std::string kstar_value = "-";
        if (kstar && k < r.combined.exact.size())
          kstar_value = val(sampled_domain ? r.combined.sampled[k] : r.combined.exact[k]);
        s += fmt::format("| {} | {} | {} | {} | {} | {} | {} |\n", cell(spec.specs[k].name),
                         val(spec.specs[k].max), val(st.continuous[k]), st.meets[k] ? kYes : kNo,
                         val(st.sampled[k]), st.sampled_meets[k] ? kYes : kNo, kstar_value);
      }
      s += fmt::format(
          "\nIn the design's domain it {} (worst normalized {}, margin {:.2f} %).{}\n\n",
          st.meets_all ? "meets every spec" : "does not meet every spec",
          val(st.worst_normalized, 6), 100.0 * (1.0 - st.worst_normalized),
          st.message.empty() ? "" : " Note: " + st.message);
    }
  }

  // ---- K*
  if (kstar) {
    const CombinedResult& c = r.combined;
    s += "## The combined controller K*\n\n";
    const StateSpace& Kd = sampled_domain ? c.K_star_discrete : c.K_star;
    s += fmt::format(
        "K* = (I + R* P_yu)^-1 R* with R* = sum_j lambda_j R_j (Eqs. 52-53), {}{}.\n\n- order: "
        "{} (before reduction: {})\n- {}\n- poles{}: {}\n",
        c.recovered_realization
            ? "in its recovered realization, balanced exactly (the staircase's minimal "
              "realization was set aside: see the notes)"
            : "reduced to a minimal realization",
        sampled_domain ? ", in discrete time on the ZOH plant at T (the algebra of Eqs. 47-53 "
                         "holds there unchanged)"
                       : "",
        Kd.n_states(), c.order_before_reduction,
        c.is_static ? "static gain (no controller state)" : "dynamic controller",
        sampled_domain ? " (z-plane)" : "", poles_text(c.poles));
    if (c.dc_gain)
      s += "- DC gain:\n\n" + matrix_block(*c.dc_gain) + "\n";
    else
      s += fmt::format("- DC gain: infinite (K* has a pole at {})\n\n",
                       sampled_domain ? "z = 1" : "s = 0");
    if (Kd.n_states() <= kMaxRealizationOrder) {
      s += sampled_domain ? "Realization (x[k+1] = A x[k] + B y[k], u[k] = C x[k] + D y[k]):\n\n"
                          : "Realization (x_dot = A x + B y, u = C x + D y):\n\n";
      if (!c.is_static)
        s += matrix_block(Kd.A, "A") + matrix_block(Kd.B, "B") + matrix_block(Kd.C, "C");
      s += matrix_block(Kd.D, "D") + "\n";
    } else {
      s += fmt::format("The realization (order {} > {}) is in gains.json and gains.h.\n\n",
                       Kd.n_states(), kMaxRealizationOrder);
    }
    s += sampled_domain
             ? fmt::format(
                   "Designed at T = {} s and exported as designed, without a second "
                   "discretization (gains.json, gains.h).\n\n",
                   val(c.sample_time, 6))
             : fmt::format(
                   "Discretized by zero-order hold at T = {} s for the servo loop (gains.json, "
                   "gains.h).\n\n",
                   val(c.sample_time, 6));
    s += "### Exact check\n\n";
    if (!sampled_domain)
      s += fmt::format("- closed loop (P, K*): {}, max real pole {} rad/s\n",
                       c.loop.internally_stable ? "internally stable" : "**not internally stable**",
                       val(c.loop.max_real_pole, 6));
    else
      s += fmt::format(
          "- continuous counterpart (the same lambda on the samples' continuous forms): {}\n",
          c.has_continuous ? "internally stable"
                           : "not available (a continuous loop is not stable "
                             "or its check failed; see the notes)");
    s += fmt::format(
        "- combination error ||H(P, K*) - sum_j lambda_j H_j||_2 / ||sum_j lambda_j H_j||_2 = {} "
        "(tolerance {}: {}){}\n",
        val(c.combination_error, 3), val(kCombinationTol, 3),
        c.combination_error <= kCombinationTol ? "passed" : "FAILED",
        sampled_domain ? ", on the unit circle, for w -> z and for the held vector [x; w; u] the "
                         "inter-sample measures start from"
                       : "");
    s += fmt::format("- feedthrough (D) error: {}\n", val(c.feedthrough_error, 3));
    s += fmt::format(
        "- sampled loop at the servo rate ({} Hz; plant by zero-order hold, K* as exported): "
        "spectral "
        "radius "
        "{} ({})\n\n",
        spec.servo_rate_hz, val(c.sampled_spectral_radius, 6),
        c.sampled_spectral_radius < 1.0 ? "< 1: the exported gains are stable on the servo"
                                        : ">= 1: UNSTABLE on the servo, raise the servo rate");
    s += "### LP bound, exact value, and the sampled loop\n\n";
    s += fmt::format(
        "The verdict uses the {} value. The sampled column is the same spec on the loop that "
        "runs: the plant with w and u held over T = {} s (a zero-order hold; "
        "exact for piecewise-constant disturbances), closed by the exported discrete K*. H2 is "
        "sqrt(sum_k ||h[k]||^2 / T), in the continuous unit; H-infinity is the certified norm on "
        "the unit circle; the step peak includes the response between samples; peak-to-peak is "
        "the l1 norm of the pulse response (specs/measures_sampled.h). gap = sampled / exact - "
        "1.{}\n\n",
        sampled_domain ? "sampled (as designed)" : "exact (continuous-time)", val(c.sample_time, 6),
        sampled_domain ? " In the sampled domain the exact column is K*'s continuous counterpart."
                       : "");
    s += "| spec | threshold | LP bound | exact | exact / threshold | meets (exact) | sampled | "
         "gap | meets (sampled) |\n| --- | --- | --- | --- | --- | --- | --- | --- | --- |\n";
    std::vector<std::string> large_gap;
    for (std::size_t k = 0; k < spec.specs.size(); ++k) {
      const MeasureSpec& m = spec.specs[k];
      const double smp = k < c.sampled.size() ? c.sampled[k] : std::nan("");
      const double gap = smp / c.exact[k] - 1.0;
      if (std::abs(gap) > 0.05) large_gap.push_back(m.name);
      s += fmt::format("| {} | {}{} | {} | {} | {} | {} | {} | {} | {} |\n", cell(m.name),
                       val(m.max), m.unit.empty() ? "" : " " + m.unit, val(c.bound[k]),
                       val(c.exact[k]), val(c.exact[k] / m.max), c.meets[k] ? kYes : kNo, val(smp),
                       std::isfinite(gap) ? fmt::format("{:+.2f} %", 100.0 * gap) : "-",
                       k < c.sampled_meets.size() && c.sampled_meets[k] ? kYes : kNo);
    }
    s += "\n";
    if (c.sampled_spectral_radius >= 1.0)
      s += "The sampled loop is not stable, so it has no spec values.\n\n";
    else if (!large_gap.empty())
      s += fmt::format(
          "The sampled value differs from the continuous one by more than 5 % for {}. The hold "
          "delays the control by about T/2, a phase lag of omega T / 2 rad at omega rad/s, so a "
          "loop whose bandwidth is not far below the servo rate ({:.4g} rad/s Nyquist) loses "
          "damping; the continuous value then describes a loop that never runs.{}\n\n",
          code_names(large_gap), 3.141592653589793 / c.sample_time,
          sampled_domain
              ? " In the sampled domain the two columns are also different controllers for LQR "
                "samples: the sampled-cost LQR of the same weights is the optimum among held "
                "inputs, which at this rate is not the continuous optimum's gain."
              : "");
    // The servo rate as a design variable.
    if (!c.servo_sweep.empty()) {
      s += "### The servo rate\n\n";
      s += sampled_domain
               ? "K*'s continuous counterpart discretized by zero-order hold at servo rates "
                 "around the design rate (the designed K* exists for its own period only; at the "
                 "design rate its values are those above), its sampled loop and the sampled spec "
                 "values (value / threshold; - where the loop is not stable):\n\n"
               : "K* discretized by zero-order hold at other servo rates, its sampled loop and the "
                 "sampled spec values (value / threshold; - where the loop is not stable):\n\n";
      s += "| servo rate | spectral radius |";
      for (const auto& m : spec.specs) s += fmt::format(" {} |", cell(m.name));
      s += "\n| --- | --- |";
      for (std::size_t k = 0; k < spec.specs.size(); ++k) s += " --- |";
      s += "\n";
      for (const auto& pt : c.servo_sweep) {
        s += fmt::format("| {:.6g} Hz | {} |", pt.rate_hz, val(pt.spectral_radius, 6));
        for (std::size_t k = 0; k < spec.specs.size(); ++k) {
          const double v = k < pt.sampled.size() ? pt.sampled[k] : std::nan("");
          s += std::isfinite(v)
                   ? fmt::format(" {} {} |", val(v / spec.specs[k].max), pt.meets[k] ? kYes : kNo)
                   : std::string(" - |");
        }
        s += "\n";
      }
      s += "\n";
      if (std::isnan(c.min_stable_rate_hz))
        s += fmt::format("The sampled loop is stable at every rate from {} Hz to {} Hz.\n\n",
                         val(1e-3 * spec.servo_rate_hz), val(4.0 * spec.servo_rate_hz));
      else if (std::isinf(c.min_stable_rate_hz))
        s += fmt::format("The sampled loop is not stable at any rate up to {} Hz.\n\n",
                         val(4.0 * spec.servo_rate_hz));
      else
        s += fmt::format(
            "Computed stability boundary: the sampled loop with K* is stable at {} Hz and not "
            "0.1 % below it (T = {} s); the servo runs at {:.3g} times that rate.\n\n",
            val(c.min_stable_rate_hz, 4), val(1.0 / c.min_stable_rate_hz, 4),
            spec.servo_rate_hz / c.min_stable_rate_hz);
    }
  }

  // ---- verdict
  if (verification) s += verification_section(spec, *verification, figure_files);
  s += "## Verdict\n\n" + r.verdict + "\n\n";
  if (verification)
    s += fmt::format("Nonlinear verification: {}{}\n\n", verification->message,
                     verification->passed ? "" : " The exit code is 1.");
  if (kstar) {
    std::vector<std::string> met, failed;
    for (std::size_t k = 0; k < spec.specs.size(); ++k)
      (r.combined.meets[k] ? met : failed).push_back(spec.specs[k].name);
    s += fmt::format("By exact evaluation on the closed loop with K*, {} of {} specs are met",
                     met.size(), spec.specs.size());
    s += failed.empty() ? "." : fmt::format("; not met: {}.", code_names(failed));
    if (lp_ok)
      s += fmt::format(" The LP bound is {}{}.", r.lp.is_feasible() ? "feasible" : "infeasible",
                       r.lp.is_feasible() == r.meets_all ? "" : " (the exact values decide)");
    s += "\n\n";
  }

  // ---- notes
  s += "## Notes\n\n";
  if (r.notes.empty())
    s += "None.\n\n";
  else {
    for (const auto& n : r.notes) s += "- " + n + "\n";
    s += "\n";
  }

  // ---- figures
  if (!figure_files.empty()) {
    s += "## Figures\n\n";
    for (const auto& f : figure_files) {
      if (f != "step_response.svg" && f != "spec_values.svg" && f != "servo_sweep.svg")
        continue;  // verification's are above
      const std::string alt = f == "step_response.svg" ? "Step responses of the samples and K*"
                              : f == "spec_values.svg"
                                  ? "Spec values normalized by their thresholds"
                                  : "K* on the sampled loop against the servo rate";
      s += fmt::format("![{}]({})\n\n", alt, f);
    }
  }

  // ---- reproduce
  s += "## How to reproduce\n\n";
  s += "```\n" +
       (options.command_line.empty() ? std::string("synthesize ") + spec.path
                                     : options.command_line) +
       "\n```\n\n";
  s += fmt::format("- tool version: {}\n",
                   options.tool_version.empty() ? "unknown" : options.tool_version);
  s += fmt::format("- spec file: `{}`, SHA-256 of its text: `{}`\n\n", spec.path,
                   sha256_hex(spec.text));

  s += paper_comparison(spec, r);

  // ---- appendix
  s += "## Appendix: the spec file\n\n";
  const std::string fence = fence_for(spec.text);
  s += fence + "toml\n" + spec.text + (spec.text.empty() || spec.text.back() != '\n' ? "\n" : "") +
       fence + "\n";
  return s;
}

}  // namespace ccs
