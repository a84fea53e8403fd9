// The report's Monte-Carlo campaign section, its JSON and its figures (synthesis/campaign.h).

#include <fmt/format.h>

#include <algorithm>
#include <cmath>
#include <limits>

#include "reports/figures.h"
#include "reports/report_util.h"
#include "reports/verification_out.h"

namespace ccs::reports_detail {

namespace {

std::string num(double x) { return std::isfinite(x) ? fmt::format("{:.4g}", x) : "stopped"; }

// The drawn values of the quantities that vary, "name = value unit".
std::string varied_values(const CampaignResult& c, const CampaignDraw& d) {
  std::string s;
  for (std::size_t j = 0; j < c.parameters.size(); ++j) {
    const CampaignParameter& p = c.parameters[j];
    if (!p.varies) continue;
    s += fmt::format("{}{} = {:.9g}{}{}", s.empty() ? "" : ", ", p.name, d.values[j],
                     p.unit.empty() ? "" : " ", p.unit);
  }
  return s.empty() ? "(nothing varies)" : s;
}

std::optional<double> contour_limit(const SpecFile& spec) {
  return spec.verification ? spec.verification->max_contour_error_m : std::nullopt;
}

}  // namespace

std::string campaign_section(const SpecFile& spec, const CampaignResult& c,
                             const std::vector<std::string>& figures) {
  const CampaignSpec& cs = c.settings;
  const VerificationSpec& v = *spec.verification;
  const double path_s = v.make_path().duration();
  const double run_s = cs.duration_s > 0.0 ? std::min(cs.duration_s, path_s) : path_s;
  std::string s = "### Monte-Carlo campaign\n\n";
  s += fmt::format(
      "{} machines drawn from the tolerances below (seed {}; draw i depends on the seed and i "
      "only, so any draw can be re-run alone: `ccs::run_campaign_draw(spec, K*, i)`), each "
      "running K* for {:.4g} s of the {:.4g} s path with the verification's control law, "
      "sensors and limits. A draw passes when its run completes, its sampled loop (with its "
      "own delay and mismatch, at 41 poses along the whole path, also where the run is "
      "shorter: the machine has to hold the whole path) is stable and it meets every "
      "[verification.limits] limit{}. The friction, drive lag and encoder offsets of "
      "[verification.plant] are kept in every draw; its mass scale and scale factors are "
      "replaced by the draws, which centre on the controller's [machine]. The inertias follow "
      "the masses and dimensions. The machine is drawn symmetric: one value per body kind, "
      "shared by the three chains.\n\n",
      c.draws.size(), cs.seed, run_s, path_s,
      v.max_contour_error_m || v.max_lag_error_true_m || v.max_lag_error_estimated_m ||
              v.max_saturated_ticks
          ? ""
          : " (none are set)");
  s += "| quantity | unit | nominal | distribution |\n| --- | --- | --- | --- |\n";
  for (const CampaignParameter& p : c.parameters)
    if (p.varies || p.nominal != 0.0)
      s += fmt::format("| {} | {} | {:.6g} | {} |\n", p.name, p.unit.empty() ? "-" : p.unit,
                       p.nominal, p.distribution);
  s += "\n(Quantities that are zero in every draw are not listed.)\n\n";
  s += fmt::format("**{}.**\n\n", c.message);
  s += "| outcome | draws |\n| --- | --- |\n";
  for (int o = 0; o < kCampaignOutcomes; ++o) {
    const auto oc = static_cast<CampaignOutcome>(o);
    const auto k = std::count_if(c.draws.begin(), c.draws.end(),
                                 [&](const CampaignDraw& d) { return d.outcome == oc; });
    s += fmt::format("| {} | {} |\n", to_string(oc), k);
  }
  s += fmt::format("| near a singularity (counted in the rows above too) | {} |\n\n",
                   c.near_singular);
  s += "| quantile | max true contour error (m) | max true lag error (m) |\n| --- | --- | --- |\n";
  for (std::size_t i = 0; i < c.quantiles.q.size(); ++i)
    s += fmt::format("| {} | {} | {} |\n",
                     c.quantiles.q[i] == 1.0 ? std::string("max")
                                             : fmt::format("{:g} %", 100.0 * c.quantiles.q[i]),
                     num(c.quantiles.contour[i]), num(c.quantiles.lag[i]));
  s += "\n(Linear interpolation between order statistics; a run that stopped counts as larger "
       "than any error, so a quantile that falls on one says \"stopped\".)\n\n";
  if (!c.compared.empty()) {
    const double pct = 100.0 * cs.confidence;
    s += fmt::format(
        "**Compared on the same drawn machines** ([campaign] compare: the same draws, sensors "
        "and limits; K*'s row decides):\n\n| controller | passed | pass rate ({:.4g} % "
        "interval) | median max true contour error (m) | 95 % | max | runs stopped |\n| --- | "
        "--- | --- | --- | --- | --- | --- |\n",
        pct);
    const auto row = [&](const std::string& name, std::int64_t passed, const Interval& ci,
                         const CampaignQuantiles& q, std::int64_t halted) {
      s += fmt::format("| {} | {} of {} | [{:.1f}, {:.1f}] % | {} | {} | {} | {} |\n", name, passed,
                       c.draws.size(), 100.0 * ci.lower, 100.0 * ci.upper, num(q.contour[0]),
                       num(q.contour[2]), num(q.contour[4]), halted);
    };
    row("K*", c.passed, c.pass_rate, c.quantiles, c.stopped);
    for (const CampaignCompared& cc : c.compared)
      row(cc.name, cc.passed, cc.pass_rate, cc.quantiles, cc.stopped);
    s += "\n";
  }
  s += "**The worst draws** (by max true contour error):\n\n| draw | outcome | max true contour "
       "error (m) | max true lag error (m) | spectral radius | sigma_min | drawn values |\n| --- "
       "| --- | --- | --- | --- | --- | --- |\n";
  for (std::int64_t i : c.worst) {
    const CampaignDraw& d = c.draws[static_cast<std::size_t>(i)];
    s += fmt::format("| {} | {} | {:.4g} | {:.4g} | {:.6g} | {:.3g} | {} |\n", d.index,
                     to_string(d.outcome), d.max_contour_error_true, d.max_lag_error_true,
                     d.spectral_radius, d.sigma_min, varied_values(c, d));
  }
  s += "\n";
  if (c.near_singular > 0) {
    std::string names;
    int shown = 0;
    for (const CampaignDraw& d : c.draws)
      if (d.near_singular && shown++ < 20)
        names +=
            fmt::format("{}{} (sigma_min {:.3g})", names.empty() ? "" : ", ", d.index, d.sigma_min);
    s += fmt::format(
        "Draws whose path comes within the drawn machine's singularity margin (sigma_min of the "
        "dimensionless J^-1 below {:.3g}); they are simulated and counted like the others: "
        "{}{}.\n\n",
        spec.machine.singular_sigma_warn, names,
        c.near_singular > 20 ? fmt::format(" and {} more", c.near_singular - 20) : "");
  }
  if (!c.sensitivity.empty()) {
    const double n = static_cast<double>(c.draws.size());
    s += fmt::format(
        "**Sensitivity:** Spearman rank correlation of each drawn quantity with the draw's max "
        "true contour error and max true lag error, over all {} draws (a stopped run ranks "
        "highest). With independent draws, |rho| below about 1.96 / sqrt(n - 1) = {:.2g} is "
        "not distinguishable from 0 at 95 %.\n\n| quantity | rho (contour) | rho (lag) |\n| --- "
        "| --- | --- |\n",
        c.draws.size(), n > 1.0 ? 1.96 / std::sqrt(n - 1.0) : 1.0);
    for (const CampaignSensitivity& r : c.sensitivity)
      s += fmt::format("| {} | {} | {} |\n", r.parameter,
                       std::isfinite(r.rho_contour) ? fmt::format("{:+.3f}", r.rho_contour) : "-",
                       std::isfinite(r.rho_lag) ? fmt::format("{:+.3f}", r.rho_lag) : "-");
    s += "\n";
  }
  for (const auto& [f, caption] :
       {std::pair<const char*, const char*>{"campaign_histogram.svg",
                                            "campaign: distribution of the max errors"},
        {"campaign_sensitivity.svg", "campaign: max contour error against the top quantities"}})
    if (std::find(figures.begin(), figures.end(), f) != figures.end())
      s += fmt::format("![{}]({})\n\n", caption, f);
  return s;
}

std::vector<std::string> write_campaign_figures(const SpecFile& spec, const CampaignResult& c,
                                                const std::string& dir) {
  std::vector<std::string> out;
  std::vector<double> contour, lag;
  for (const CampaignDraw& d : c.draws)
    if (!stopped(d.outcome) && std::isfinite(d.max_contour_error_true) &&
        std::isfinite(d.max_lag_error_true))
      contour.push_back(d.max_contour_error_true), lag.push_back(d.max_lag_error_true);
  if (contour.empty()) return out;
  // Histograms as step outlines, sqrt(n) bins (5..40) between the smallest and largest value.
  const auto histogram = [&](const std::vector<double>& x, const std::string& what,
                             std::optional<double> limit) {
    const int bins =
        std::clamp(static_cast<int>(std::lround(std::sqrt(static_cast<double>(x.size())))), 5, 40);
    double lo = *std::min_element(x.begin(), x.end()), hi = *std::max_element(x.begin(), x.end());
    if (hi <= lo) hi = lo + std::max(1e-12, 1e-3 * std::abs(lo));
    std::vector<double> count(static_cast<std::size_t>(bins), 0.0);
    for (double e : x) {
      const int b = std::min(bins - 1, static_cast<int>((e - lo) / (hi - lo) * bins));
      count[static_cast<std::size_t>(b)] += 1.0;
    }
    // The outline starts at 0 and runs on (at 0 draws) past the limit, so that the axis shows
    // the errors' distance from zero and from the limit.
    Series h{"draws", {0.0}, {0.0}};
    for (int b = 0; b < bins; ++b) {
      const double x0 = lo + (hi - lo) * b / bins, x1 = lo + (hi - lo) * (b + 1) / bins;
      h.x.insert(h.x.end(), {x0, x0, x1, x1});
      const double y = count[static_cast<std::size_t>(b)];
      h.y.insert(h.y.end(), {0.0, y, y, 0.0});
    }
    h.x.push_back(1.05 * std::max(hi, limit.value_or(hi)));
    h.y.push_back(0.0);
    const std::size_t stopped = c.draws.size() - x.size();
    ChartPanel p{fmt::format("{} over {} completed draws{}", what, x.size(),
                             stopped ? fmt::format(" ({} stopped, not shown)", stopped) : ""),
                 what,
                 "m",
                 "draws",
                 "",
                 {std::move(h)},
                 false,
                 {}};
    if (limit) {
      const double top = *std::max_element(count.begin(), count.end());
      p.series.push_back({"limit", {*limit, *limit}, {0.0, top}});
    }
    return p;
  };
  const VerificationSpec& v = *spec.verification;
  write_line_chart(dir + "/campaign_histogram.svg",
                   {histogram(contour, "max true contour error", v.max_contour_error_m),
                    histogram(lag, "max true lag error", v.max_lag_error_true_m)});
  out.push_back("campaign_histogram.svg");
  std::vector<ChartPanel> panels;
  for (const CampaignSensitivity& r : c.sensitivity) {
    if (panels.size() == 2 || !std::isfinite(r.rho_contour)) break;
    std::size_t j = 0;
    while (c.parameters[j].name != r.parameter) ++j;
    // At most kScatterPoints markers (every k-th draw, by index): an SVG of 1e5 markers is
    // megabytes and shows no more.
    constexpr std::size_t kScatterPoints = 2000;
    const std::size_t every = 1 + (c.draws.size() - 1) / kScatterPoints;
    Series pts{every > 1 ? fmt::format("every {}th draw", every) : "draws", {}, {}, true};
    for (std::size_t i = 0; i < c.draws.size(); i += every) {
      const CampaignDraw& d = c.draws[i];
      if (std::isfinite(d.max_contour_error_true) && !stopped(d.outcome))
        pts.x.push_back(d.values[j]), pts.y.push_back(d.max_contour_error_true);
    }
    if (pts.x.empty()) break;
    ChartPanel p{fmt::format("max true contour error against {} (Spearman rho {:+.2f})",
                             r.parameter, r.rho_contour),
                 r.parameter,
                 c.parameters[j].unit,
                 "max true contour error",
                 "m",
                 {std::move(pts)},
                 false,
                 {}};
    if (contour_limit(spec)) p.hlines.push_back(*contour_limit(spec));
    panels.push_back(std::move(p));
  }
  if (!panels.empty()) {
    write_line_chart(dir + "/campaign_sensitivity.svg", panels);
    out.push_back("campaign_sensitivity.svg");
  }
  return out;
}

}  // namespace ccs::reports_detail
