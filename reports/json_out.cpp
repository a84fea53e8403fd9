// design.json and gains.json. The tree is built with nlohmann::ordered_json (insertion order =
// the documented key order) and printed by the small writer below, because the project wants
// doubles as %.17g (nlohmann prints the shortest round-trip form) and non-finite values as null.

#include <fmt/format.h>

#include <cmath>
#include <nlohmann/json.hpp>

#include "plant_models/errors.h"
#include "reports/report_util.h"
#include "reports/reports.h"

namespace ccs {

namespace {

using json = nlohmann::ordered_json;
using namespace reports_detail;

// A scalar as JSON text. Strings that are not valid UTF-8 (a spec path from the command line
// can hold any bytes; JSON cannot) get U+FFFD for each bad sequence instead of nlohmann's
// exception, which would have turned a valid design into an "internal error".
std::string scalar_text(const json& j) {
  return j.dump(-1, ' ', false, json::error_handler_t::replace);
}

bool is_scalar(const json& j) { return !j.is_array() && !j.is_object(); }

void write_value(const json& j, std::string& out, int indent) {
  const std::string pad(static_cast<std::size_t>(indent) * 2, ' ');
  const std::string pad_in(static_cast<std::size_t>(indent + 1) * 2, ' ');
  switch (j.type()) {
    case json::value_t::number_float:
      out += num17(j.get<double>());
      return;
    case json::value_t::object: {
      if (j.empty()) {
        out += "{}";
        return;
      }
      out += "{\n";
      bool first = true;
      for (auto it = j.begin(); it != j.end(); ++it) {
        if (!first) out += ",\n";
        first = false;
        out += pad_in + scalar_text(json(it.key())) + ": ";
        write_value(it.value(), out, indent + 1);
      }
      out += "\n" + pad + "}";
      return;
    }
    case json::value_t::array: {
      if (j.empty()) {
        out += "[]";
        return;
      }
      // Arrays of scalars (matrix rows, lambda) on one line; deeper structures one item a line.
      const bool flat = std::all_of(j.begin(), j.end(), is_scalar);
      out += flat ? "[" : "[\n";
      bool first = true;
      for (const auto& v : j) {
        if (!first) out += flat ? ", " : ",\n";
        first = false;
        if (!flat) out += pad_in;
        write_value(v, out, indent + 1);
      }
      out += flat ? "]" : "\n" + pad + "]";
      return;
    }
    default:
      out += scalar_text(j);
      return;  // strings (escaped), integers, booleans, null
  }
}

std::string dump(const json& j) {
  std::string out;
  write_value(j, out, 0);
  out += "\n";
  return out;
}

json number(double v) { return std::isfinite(v) ? json(v) : json(nullptr); }

json matrix_rows(const Eigen::MatrixXd& M) {
  json rows = json::array();
  for (Eigen::Index i = 0; i < M.rows(); ++i) {
    json row = json::array();
    for (Eigen::Index k = 0; k < M.cols(); ++k) row.push_back(number(M(i, k)));
    rows.push_back(std::move(row));
  }
  return rows;
}

json names(const std::vector<std::string>& v) { return json(v); }

json state_space_json(const StateSpace& s, const char* a, const char* b, const char* c,
                      const char* d) {
  json j = json::object();
  j[a] = matrix_rows(s.A);
  j[b] = matrix_rows(s.B);
  j[c] = matrix_rows(s.C);
  j[d] = matrix_rows(s.D);
  return j;
}

json poles_json(const Eigen::VectorXcd& p) {
  json arr = json::array();
  for (const auto& [re, im] : sorted_poles(p)) arr.push_back(json::array({number(re), number(im)}));
  return arr;
}

json per_spec_numbers(const SpecFile& spec, const std::vector<double>& v) {
  json j = json::object();
  for (std::size_t k = 0; k < spec.specs.size(); ++k)
    j[spec.specs[k].name] = k < v.size() ? number(v[k]) : json(nullptr);
  return j;
}

json per_spec_bools(const SpecFile& spec, const std::vector<bool>& v) {
  json j = json::object();
  for (std::size_t k = 0; k < spec.specs.size(); ++k)
    j[spec.specs[k].name] = k < v.size() ? json(static_cast<bool>(v[k])) : json(nullptr);
  return j;
}

json plant_json(const SpecFile& spec) {
  const GeneralizedPlant& P = spec.plant;
  json j = json::object();
  j["kind"] = P.kind;
  j["states"] = P.n_x();
  j["w"] = names(P.w_names);
  j["u"] = names(P.u_names);
  j["z"] = names(P.z_names);
  j["y"] = names(P.y_names);
  j["z_units"] = names(P.z_units);
  j["sign_convention"] = sign_convention(P);
  if (P.kind == "frenet_error") {
    j["m_eff"] = number(spec.frenet.m_eff);
    j["noise_eps"] = number(spec.frenet.noise_eps);
    j["noise_eps_dot"] = number(spec.frenet.noise_eps_dot);
  }
  return j;
}

json specs_json(const SpecFile& spec) {
  json arr = json::array();
  for (const MeasureSpec& m : spec.specs) {
    json j = json::object();
    j["name"] = m.name;
    j["measure"] = to_string(m.measure);
    j["max"] = number(m.max);
    j["unit"] = m.unit;
    j["inputs"] = names(m.input_names);
    if (m.measure == MeasureKind::kRobust) {
      json outs = names(m.effort_output_names);
      for (const auto& n : m.error_output_names) outs.push_back(n);
      j["outputs"] = std::move(outs);
      j["effort_outputs"] = names(m.effort_output_names);
      j["error_outputs"] = names(m.error_output_names);
      j["delta_D"] = number(m.delta_D);
      j["delta_x"] = number(m.delta_x);
    } else {
      j["outputs"] = names(m.output_names);
    }
    if (m.measure == MeasureKind::kStepPeak) {
      json scale = json::array();
      for (Eigen::Index i = 0; i < m.input_scale.size(); ++i)
        scale.push_back(number(m.input_scale(i)));
      j["input_scale"] = std::move(scale);
    }
    arr.push_back(std::move(j));
  }
  return arr;
}

json samples_json(const SpecFile& spec, const DesignResult& r) {
  json arr = json::array();
  for (std::size_t j = 0; j < r.samples.size(); ++j) {
    const SampleResult& s = r.samples[j];
    json o = json::object();
    o["name"] = s.name;
    o["kind"] = to_string(s.kind);
    o["order"] = s.K.n_states();
    if (s.K.is_static())
      o["K"] = matrix_rows(s.K.D);
    else
      o["state_space"] = state_space_json(s.K, "A", "B", "C", "D");
    o["generated"] = s.generated;
    if ((s.kind == ControllerKind::kLqr || s.kind == ControllerKind::kLqg) && s.q.size() > 0) {
      json l = json::object();
      l["q"] = matrix_rows(s.q);
      l["r"] = matrix_rows(s.r);
      if (s.kind == ControllerKind::kLqg) {
        l["w"] = matrix_rows(s.w_noise);
        l["v"] = matrix_rows(s.v_noise);
      }
      l["care_residual"] = number(s.care_residual);  // the larger of the two for LQG
      o[s.kind == ControllerKind::kLqg ? "lqg" : "lqr"] = std::move(l);
    }
    o["values"] = per_spec_numbers(spec, s.values);  // in the design's domain (the LP's)
    o["meets"] = per_spec_bools(spec, s.meets);
    o["continuous"] = per_spec_numbers(spec, s.continuous);
    o["sampled"] = per_spec_numbers(spec, s.sampled);
    o["meets_other"] = per_spec_bools(spec, s.meets_other);  // the other domain's column
    o["sampled_spectral_radius"] = number(s.sampled_spectral_radius);
    if (s.K_discrete.is_static())
      o["K_discrete"] = matrix_rows(s.K_discrete.D);
    else
      o["discrete_state_space"] = state_space_json(s.K_discrete, "Ad", "Bd", "Cd", "Dd");
    if (s.kind == ControllerKind::kLqr && spec.domain == DesignDomain::kSampled)
      o["dare_residual"] = number(s.dare_residual);
    o["stable"] = s.loop.internally_stable;  // the continuous loop
    o["sampled_stable"] = s.sampled_stable;
    o["usable"] = s.usable;
    o["designed"] = s.designed;  // false: the controller's design failed (message says why)
    o["closed_loop_max_real_pole"] = number(s.loop.max_real_pole);
    o["message"] = s.message;
    arr.push_back(std::move(o));
  }
  return arr;
}

json spec_name_list(const SpecFile& spec, const std::vector<int>& idx) {
  json arr = json::array();
  for (int k : idx)
    arr.push_back(k >= 0 && static_cast<std::size_t>(k) < spec.specs.size()
                      ? json(spec.specs[static_cast<std::size_t>(k)].name)
                      : json(k));
  return arr;
}

json lp_json(const SpecFile& spec, const DesignResult& r) {
  const LambdaResult& lp = r.lp;
  json j = json::object();
  j["objective"] = spec.objective == LpObjectiveName::kFeasibility ? "feasibility" : "max_margin";
  j["status"] = std::string(to_string(lp.status));
  json lambda = json::object();
  for (std::size_t s = 0; s < r.samples.size(); ++s)
    lambda[r.samples[s].name] = number(lp.lambda(static_cast<Eigen::Index>(s)));
  j["lambda"] = std::move(lambda);
  j["worst_normalized"] = number(lp.worst_normalized);
  j["certificate_bound"] = number(lp.certificate_bound);
  j["binding_specs"] = spec_name_list(spec, lp.binding_specs);
  json bound = json::object();
  for (std::size_t k = 0; k < spec.specs.size() && static_cast<Eigen::Index>(k) < lp.bound.size();
       ++k)
    bound[spec.specs[k].name] = number(lp.bound(static_cast<Eigen::Index>(k)));
  j["bound"] = std::move(bound);
  json weights = json::object();
  for (std::size_t k = 0;
       k < spec.specs.size() && static_cast<Eigen::Index>(k) < lp.spec_weights.size(); ++k)
    weights[spec.specs[k].name] = number(lp.spec_weights(static_cast<Eigen::Index>(k)));
  j["spec_weights"] = std::move(weights);
  json shortfalls = json::array();
  for (const auto& sf : lp.shortfalls) {
    json o = json::object();
    o["sample"] = sf.sample >= 0 && static_cast<std::size_t>(sf.sample) < r.samples.size()
                      ? json(r.samples[static_cast<std::size_t>(sf.sample)].name)
                      : json(sf.sample);
    o["spec"] = spec_name_list(spec, {sf.spec}).at(0);
    o["value"] = number(sf.value);
    o["needed"] = number(sf.needed);  // -inf (no value helps) becomes null
    shortfalls.push_back(std::move(o));
  }
  j["shortfalls"] = std::move(shortfalls);
  j["iterations"] = lp.iterations;
  j["message"] = lp.message;
  return j;
}

json combined_json(const SpecFile& spec, const DesignResult& r) {
  const CombinedResult& c = r.combined;
  json j = json::object();
  json lambda = json::object();
  for (std::size_t s = 0; s < r.samples.size(); ++s)
    lambda[r.samples[s].name] = number(c.lambda(static_cast<Eigen::Index>(s)));
  j["lambda"] = std::move(lambda);
  j["domain"] = to_string(c.domain);
  j["has_continuous"] = c.has_continuous;  // sampled domain: the continuous counterpart exists
  j["sampled_combination_error"] = number(c.sampled_combination_error);
  j["bound"] = per_spec_numbers(spec, c.bound);
  j["exact"] = per_spec_numbers(spec, c.exact);
  // The attained values (witnesses) of the same certified intervals [exact_lower, exact].
  j["exact_lower"] = per_spec_numbers(spec, c.exact_lower);
  j["meets"] = per_spec_bools(spec, c.meets);
  j["meets_all"] = c.meets_all;
  j["sampled_spectral_radius"] = number(c.sampled_spectral_radius);
  // The specs on the sampled loop (specs/measures_sampled.h), same units as "exact".
  j["sampled"] = per_spec_numbers(spec, c.sampled);
  j["sampled_lower"] = per_spec_numbers(spec, c.sampled_lower);
  j["sampled_meets"] = per_spec_bools(spec, c.sampled_meets);
  j["sampled_meets_all"] = c.sampled_meets_all;
  {
    std::vector<double> gap(spec.specs.size(), std::nan(""));
    for (std::size_t k = 0; k < gap.size() && k < c.sampled.size(); ++k)
      gap[k] = c.sampled[k] / c.exact[k] - 1.0;
    j["sampled_relative_gap"] = per_spec_numbers(spec, gap);
  }
  json sweep = json::array();
  for (const auto& pt : c.servo_sweep) {
    json o = json::object();
    o["rate_hz"] = number(pt.rate_hz);
    o["spectral_radius"] = number(pt.spectral_radius);
    o["stable"] = pt.stable;
    o["sampled"] = per_spec_numbers(spec, pt.sampled);
    o["meets"] = per_spec_bools(spec, pt.meets);
    sweep.push_back(std::move(o));
  }
  j["servo_sweep"] = std::move(sweep);
  j["min_stable_servo_rate_hz"] = number(c.min_stable_rate_hz);
  json k = json::object();
  // The designed K*: continuous in the continuous domain, discrete (z-plane poles) in the
  // sampled domain.
  const StateSpace& Kdes = c.domain == DesignDomain::kSampled ? c.K_star_discrete : c.K_star;
  k["time"] = c.domain == DesignDomain::kSampled ? "discrete" : "continuous";
  k["order"] = Kdes.n_states();
  k["static"] = c.is_static;
  k["A"] = matrix_rows(Kdes.A);
  k["B"] = matrix_rows(Kdes.B);
  k["C"] = matrix_rows(Kdes.C);
  k["D"] = matrix_rows(Kdes.D);
  k["poles"] = poles_json(c.poles);
  k["dc_gain"] = c.dc_gain ? matrix_rows(*c.dc_gain) : json(nullptr);
  j["controller"] = std::move(k);
  j["order_before_reduction"] = c.order_before_reduction;
  j["realization"] = c.recovered_realization ? "recovered" : "minimal";
  // The designed loop: continuous in the continuous domain, the sampled loop in the sampled one.
  const bool sampled_design = c.domain == DesignDomain::kSampled;
  j["closed_loop_stable"] = sampled_design ? c.sampled_stable : c.loop.internally_stable;
  j["closed_loop_max_real_pole"] = sampled_design ? json(nullptr) : number(c.loop.max_real_pole);
  j["combination_error"] = number(c.combination_error);
  j["feedthrough_error"] = number(c.feedthrough_error);
  j["combination_tolerance"] = number(kCombinationTol);
  // false: the exact check failed or K*'s loop is unstable though every sample's is; the
  // message says which, and the design claims nothing for K* (meets_all false, exit 1).
  j["recovered_exactly"] = c.recovered_exactly;
  j["recovery_message"] = c.recovery_message;
  j["sample_time"] = number(c.sample_time);
  return j;
}

json run_json(const SimulationResult& r) {
  json j = json::object();
  j["status"] = to_string(r.status);
  j["message"] = r.message;
  j["max_contour_error_true"] = number(r.max_contour_error_true);
  j["t_max_contour_error_true"] = number(r.t_max_contour_error_true);
  j["rms_contour_error_true"] = number(r.rms_contour_error_true);
  j["max_contour_error_estimated"] = number(r.max_contour_error_estimated);
  j["max_lag_error"] = number(r.max_lag_error);  // the controller's estimate |eps_t|
  j["max_lag_error_true"] = number(r.max_lag_error_true);
  j["peak_task_force"] = number(r.peak_task_force);
  j["peak_task_torque"] = number(r.peak_task_torque);
  json pa = json::array();
  for (int i = 0; i < 6; ++i) pa.push_back(number(r.peak_actuator(i)));
  j["peak_actuator"] = std::move(pa);
  j["saturated_ticks"] = r.saturated_ticks;
  j["gyro_to_control_torque_ratio"] = number(r.gyro_to_control_torque_ratio);
  j["peak_gyro_torque"] = number(r.peak_gyro_torque);
  j["near_singular_ticks"] = r.near_singular_ticks;
  j["contour_search_retries"] = r.contour_search_retries;
  j["contour_search_failures"] = r.contour_search_failures;
  // The run's own check: servo period, delay, drive lag, G = I (the verdict's is
  // verification.sampled_loop, with each machine's mismatch along the path).
  j["nominal_loop_spectral_radius"] = number(r.loop_check.spectral_radius);
  j["servo_rate_hz"] = number(r.servo_rate_hz);
  j["duration_s"] = number(r.duration_s);
  j["substeps"] = r.substeps;
  j["ticks"] = r.ticks;
  return j;
}

json named_runs_json(const std::vector<NamedRun>& runs) {
  json a = json::array();
  for (const auto& n : runs) {
    json j = run_json(n.result);
    j["name"] = n.name;
    a.push_back(std::move(j));
  }
  return a;
}

// [verification.limits] checks, as K*'s and the structured gain's runs report them.
json limits_json(const std::vector<LimitCheck>& limits) {
  json lim = json::array();
  for (const auto& l : limits)
    lim.push_back(json::object(
        {{"name", l.name}, {"value", number(l.value)}, {"limit", number(l.limit)}, {"ok", l.ok}}));
  return lim;
}

// A campaign's quantiles of the max errors (null where the quantile falls on a stopped run).
json quantiles_json(const CampaignQuantiles& cq) {
  json q = json::array();
  for (std::size_t i = 0; i < cq.q.size(); ++i)
    q.push_back(json::object({{"q", cq.q[i]},
                              {"max_contour_error_true", number(cq.contour[i])},
                              {"max_lag_error_true", number(cq.lag[i])}}));
  return q;
}

// [campaign]: the settings, every draw (its drawn values in the order of `parameters`) and
// the statistics. A stopped run's quantile is null.
json campaign_json(const CampaignResult& c) {
  const CampaignSpec& cs = c.settings;
  json params = json::array();
  for (const CampaignParameter& p : c.parameters)
    params.push_back(json::object({{"name", p.name},
                                   {"unit", p.unit},
                                   {"nominal", number(p.nominal)},
                                   {"varies", p.varies},
                                   {"distribution", p.distribution}}));
  json draws = json::array();
  for (const CampaignDraw& d : c.draws) {
    json values = json::array();
    for (double x : d.values) values.push_back(number(x));
    json compared = json::array();
    for (std::size_t k = 0; k < c.compared.size(); ++k)
      compared.push_back(json::object({{"controller", c.compared[k].name},
                                       {"outcome", to_string(static_cast<CampaignOutcome>(
                                                       static_cast<int>(d.compared[3 * k])))},
                                       {"max_contour_error_true", number(d.compared[3 * k + 1])},
                                       {"max_lag_error_true", number(d.compared[3 * k + 2])}}));
    draws.push_back(json::object({{"index", d.index},
                                  {"outcome", to_string(d.outcome)},
                                  {"near_singular", d.near_singular},
                                  {"sigma_min", number(d.sigma_min)},
                                  {"spectral_radius", number(d.spectral_radius)},
                                  {"max_contour_error_true", number(d.max_contour_error_true)},
                                  {"max_lag_error_true", number(d.max_lag_error_true)},
                                  {"max_lag_error_estimated", number(d.max_lag_error_estimated)},
                                  {"saturated_ticks", number(d.saturated_ticks)},
                                  {"duration_s", number(d.duration_s)},
                                  {"values", std::move(values)},
                                  {"compared", std::move(compared)}}));
  }
  json q = quantiles_json(c.quantiles);
  json cmp = json::array();
  for (const CampaignCompared& cc : c.compared) {
    json cq = quantiles_json(cc.quantiles);
    cmp.push_back(json::object({{"controller", cc.name},
                                {"passed", cc.passed},
                                {"stopped", cc.stopped},
                                {"pass_rate_interval", json::array({number(cc.pass_rate.lower),
                                                                    number(cc.pass_rate.upper)})},
                                {"quantiles", std::move(cq)}}));
  }
  json sens = json::array();
  for (const CampaignSensitivity& r : c.sensitivity)
    sens.push_back(json::object({{"parameter", r.parameter},
                                 {"spearman_contour", number(r.rho_contour)},
                                 {"spearman_lag", number(r.rho_lag)}}));
  return json::object(
      {{"draws", c.draws.size()},
       {"seed", cs.seed},
       {"duration_s", number(cs.duration_s)},
       {"confidence", number(cs.confidence)},
       {"passed", c.passed},
       {"pass_rate_interval", json::array({number(c.pass_rate.lower), number(c.pass_rate.upper)})},
       {"min_pass_rate", number(cs.min_pass_rate)},
       {"meets_min_pass_rate", c.meets_min_pass_rate},
       {"stopped", c.stopped},
       {"unstable_loop", c.unstable},
       {"near_singular", c.near_singular},
       {"message", c.message},
       {"parameters", std::move(params)},
       {"quantiles", std::move(q)},
       {"sensitivity", std::move(sens)},
       {"worst", c.worst},
       {"compared", std::move(cmp)},
       {"results", std::move(draws)}});
}

json verification_json(const VerificationReport& v) {
  json j = json::object();
  j["status"] = verification_status_name(v.status);
  j["passed"] = v.passed;
  j["message"] = v.message;
  j["warnings"] = names(v.warnings);
  j["conditions"] = v.conditions;
  json plants = json::array();
  for (const auto& p : v.plants)
    plants.push_back(json::object({{"name", p.name}, {"differs_by", p.description}}));
  j["plants"] = std::move(plants);
  j["path"] = json::object({{"kind", v.path_kind},
                            {"duration_s", number(v.path_duration_s)},
                            {"min_speed", number(v.speed.min.value)},
                            {"max_speed", number(v.speed.max.value)},
                            {"min_radius_of_curvature", number(v.min_radius.value)},
                            {"min_singularity_margin", number(v.singularity.min_sigma)},
                            {"t_min_singularity_margin", number(v.singularity.t_at_min)},
                            {"singularity_warn_threshold", number(v.singularity.warn_threshold)},
                            {"near_singular_intervals", v.singularity.near_singular.size()}});
  if (v.status == VerificationStatus::kRefusedSingular ||
      v.status == VerificationStatus::kNotSimulated)
    return j;
  // The K* run's figures, flat as the issue lists them, then the rest.
  const json k = run_json(v.kstar);
  for (auto it = k.begin(); it != k.end(); ++it) {
    if (it.key() == "status" || it.key() == "message") continue;  // the verification's own
    j[it.key()] = it.value();
  }
  j["simulation_status"] = k["status"];
  j["sampled_loop"] = json::object({{"stable", v.loop.worst.stable},
                                    {"spectral_radius", number(v.loop.worst.spectral_radius)},
                                    {"t_worst", number(v.loop.t_worst)},
                                    {"plant", v.loop.variant},
                                    {"poses_checked", v.loop.poses},
                                    {"message", v.loop.worst.message}});
  j["kstar_other_plants"] = named_runs_json(v.kstar_other_plants);
  j["step_halving"] =
      json::object({{"relative_change_of_max_contour_error", number(v.step_halving_change)},
                    {"max_contour_error_true", number(v.step_halving_max_error)}});
  j["limits"] = limits_json(v.limits);
  j["samples"] = named_runs_json(v.samples);
  if (v.structured) {
    const StructuredVerification& sv = *v.structured;
    j["structured"] = json::object(
        {{"simulated", sv.simulated},
         {"passed", sv.passed},
         {"message", sv.message},
         {"max_contour_error_true", number(sv.max_contour_error_true)},
         {"max_lag_error_true", number(sv.max_lag_error_true)},
         {"sampled_loop", json::object({{"stable", sv.loop.worst.stable},
                                        {"spectral_radius", number(sv.loop.worst.spectral_radius)},
                                        {"t_worst", number(sv.loop.t_worst)},
                                        {"plant", sv.loop.variant},
                                        {"poses_checked", sv.loop.poses}})},
         {"limits", limits_json(sv.limits)},
         {"runs", named_runs_json(sv.runs)}});
  }
  json st = json::object();
  st["disturbance"] = v.study_disturbance;
  st["gyro_uncompensated"] = run_json(v.gyro_uncompensated);
  json sweep = json::array();
  for (std::size_t i = 0; i < v.sweep_rpm.size(); ++i)
    sweep.push_back(json::object({{"rpm", number(v.sweep_rpm[i])},
                                  {"max_contour_error_true", number(v.sweep_max_contour[i])},
                                  {"max_lag_error", number(v.sweep_max_lag[i])}}));
  st["spindle_sweep"] = std::move(sweep);
  st["contour_vs_axial"] = named_runs_json(v.contour_vs_axial);
  st["contour_vs_axial_kp_norm"] = number(v.contour_vs_axial_kp_norm);
  st["contour_vs_axial_kd_norm"] = number(v.contour_vs_axial_kd_norm);
  st["table_v"] = named_runs_json(v.table_v);
  j["studies"] = std::move(st);
  if (v.campaign) j["campaign"] = campaign_json(*v.campaign);
  return j;
}

json linearization_json(const LinearizationReport& l) {
  json j = json::object();
  j["mass_scale"] = number(l.mass_scale);
  j["max_input_perturbation"] = number(l.max_input_perturbation);
  j["max_deviation"] = number(l.max_deviation);
  j["delta_D"] = l.delta_D >= 0.0 ? number(l.delta_D) : json(nullptr);
  json pts = json::array();
  for (const auto& p : l.points) {
    json B = json::array();
    for (int r = 0; r < 3; ++r)
      B.push_back(json::array({number(p.B_u(r, 0)), number(p.B_u(r, 1)), number(p.B_u(r, 2))}));
    pts.push_back(json::object({{"t", number(p.t)},
                                {"deviation", number(p.deviation)},
                                {"input_perturbation", number(p.input_perturbation)},
                                {"B_u", std::move(B)}}));
  }
  j["points"] = std::move(pts);
  return j;
}

std::string io_unit(const SpecFile& spec, const std::string& name) {
  return channel_unit(spec.plant, name);
}

}  // namespace

std::string design_json(const SpecFile& spec, const DesignResult& result,
                        const std::string& tool_version, const VerificationReport* verification) {
  json j = json::object();
  j["spec_file"] = spec.path;
  j["spec_sha256"] = sha256_hex(spec.text);
  j["design"] = spec.design_name;
  j["servo_rate_hz"] = number(spec.servo_rate_hz);
  j["domain"] = to_string(spec.domain);
  j["plant"] = plant_json(spec);
  j["specs"] = specs_json(spec);
  j["samples"] = samples_json(spec, result);
  j["lp"] = has_lp(result) ? lp_json(spec, result) : json(nullptr);
  if (result.exact_lambda) {
    const ExactLambdaResult& ex = *result.exact_lambda;
    json e = json::object();
    json lambda = json::object();
    for (std::size_t i = 0; i < result.samples.size(); ++i)
      lambda[result.samples[i].name] = number(ex.lambda(static_cast<Eigen::Index>(i)));
    e["lambda"] = std::move(lambda);
    e["worst_normalized_exact"] = number(ex.best);
    e["worst_normalized_exact_at_lp_lambda"] = number(ex.start);
    e["lower_bound"] = number(ex.lower_bound);
    e["exact"] = per_spec_numbers(spec, ex.exact);
    e["converged"] = ex.converged;
    e["stalled"] = ex.stalled;
    e["iterations"] = ex.iterations;
    e["message"] = ex.message;
    j["exact_lambda"] = std::move(e);
  } else {
    j["exact_lambda"] = nullptr;
  }
  if (result.generation) {
    const SampleGenerationResult& g = *result.generation;
    json e = json::object();
    json arr = json::array();
    for (const auto& gs : g.samples) {
      json o = json::object();
      o["name"] = gs.controller.name;
      o["prices"] = per_spec_numbers(
          spec, std::vector<double>(gs.prices.data(), gs.prices.data() + gs.prices.size()));
      o["generated_for"] = gs.target_spec >= 0
                               ? json(spec.specs[static_cast<std::size_t>(gs.target_spec)].name)
                               : json(nullptr);
      o["priced_score"] = number(gs.priced);
      o["lp_bound_before"] = number(gs.lp_before);
      o["lp_bound_after"] = number(gs.lp_after);
      o["evaluations"] = gs.evaluations;
      arr.push_back(std::move(o));
    }
    e["samples"] = std::move(arr);
    e["lp_bound_given_samples"] = number(g.lp_start);
    e["lp_bound_with_generated"] = number(g.lp_end);
    e["evaluations"] = g.evaluations;
    e["stop_reason"] = g.stop_reason;
    j["generation"] = std::move(e);
  } else {
    j["generation"] = nullptr;
  }
  if (result.structured) {
    const StructuredResult& st = *result.structured;
    json e = json::object();
    e["form"] = st.form;
    e["K"] = st.K.size() > 0 ? matrix_rows(st.K) : json(nullptr);
    e["start"] = st.start;
    e["worst_normalized_at_start"] = number(st.start_value);
    e["worst_normalized"] = number(st.worst_normalized);
    e["stable"] = st.stable;
    e["sampled_stable"] = st.sampled_stable;
    e["sampled_spectral_radius"] = number(st.sampled_spectral_radius);
    e["continuous"] = per_spec_numbers(spec, st.continuous);
    e["sampled"] = per_spec_numbers(spec, st.sampled);
    e["meets"] = per_spec_bools(spec, st.meets);
    e["sampled_meets"] = per_spec_bools(spec, st.sampled_meets);
    e["meets_all"] = st.meets_all;
    e["sampled_meets_all"] = st.sampled_meets_all;
    e["evaluations"] = st.evaluations;
    e["message"] = st.message;
    j["structured"] = std::move(e);
  } else {
    j["structured"] = nullptr;
  }
  if (result.given) {
    const GivenSamplesAnswer& g = *result.given;
    json e = json::object();
    json lambda = json::object();
    for (Eigen::Index i = 0; i < g.lambda.size(); ++i)
      lambda[result.samples[static_cast<std::size_t>(i)].name] = number(g.lambda(i));
    e["samples"] = g.n_samples;
    e["lambda"] = std::move(lambda);
    e["lp_worst_normalized"] = number(g.lp.worst_normalized);
    e["lp_dual_certificate"] = number(g.lp.certificate_bound);
    e["worst_normalized"] = number(g.worst_normalized);
    e["worst_normalized_is_exact"] = g.exact;
    e["exact_lower_bound"] = g.exact_lambda ? number(g.exact_lambda->lower_bound) : json(nullptr);
    j["given_samples"] = std::move(e);
  } else {
    j["given_samples"] = nullptr;
  }
  {
    json arr = json::array();
    for (const auto& a : design_answers(spec, result, verification))
      arr.push_back(json::object(
          {{"answer", a.name},
           {"found_by", a.how},
           {"weights", a.mix},
           {"worst_normalized", number(a.worst)},
           {"worst_normalized_is_exact", a.exact},
           {"margin", number(1.0 - a.worst)},
           {"meets_all", a.meets},
           {"worst_normalized_other_domain", number(a.worst_other)},
           {"lower_bound", a.certificate},
           {"verification", a.verification.empty() ? json(nullptr) : json(a.verification)},
           {"verification_passed",
            a.verification_passed < 0 ? json(nullptr) : json(a.verification_passed == 1)}}));
    j["answers"] = std::move(arr);
  }
  j["combined"] = has_kstar(result) ? combined_json(spec, result) : json(nullptr);
  j["meets_all"] = result.meets_all;
  j["verdict"] = result.verdict;
  j["notes"] = names(result.notes);
  if (result.linearization) j["linearization"] = linearization_json(*result.linearization);
  if (verification) j["verification"] = verification_json(*verification);
  j["tool_version"] = tool_version;
  return dump(j);
}

std::string gains_json(const SpecFile& spec, const DesignResult& result) {
  if (!has_kstar(result))
    throw InputError(
        "gains.json: the design has no combined controller K* (the pipeline stopped before "
        "the LP; see the verdict)");
  const CombinedResult& c = result.combined;
  const GeneralizedPlant& P = spec.plant;
  json j = json::object();
  j["design"] = spec.design_name;
  j["controller"] = "K*";
  j["sign_convention"] = sign_convention(P);
  j["order"] = c.K_star_discrete.n_states();
  j["static"] = c.is_static;
  j["domain"] = to_string(c.domain);
  json inputs = json::array();
  for (const auto& n : P.y_names)
    inputs.push_back(json::object({{"name", n}, {"unit", io_unit(spec, n)}}));
  json outputs = json::array();
  for (const auto& n : P.u_names)
    outputs.push_back(json::object({{"name", n}, {"unit", io_unit(spec, n)}}));
  j["inputs"] = std::move(inputs);
  j["outputs"] = std::move(outputs);
  // Sampled domain: K* was designed in discrete time; there is no continuous realization.
  j["continuous"] = c.domain == DesignDomain::kContinuous
                        ? state_space_json(c.K_star, "A", "B", "C", "D")
                        : json(nullptr);
  json d = state_space_json(c.K_star_discrete, "Ad", "Bd", "Cd", "Dd");
  d["sample_time"] = number(c.sample_time);
  d["method"] = c.domain == DesignDomain::kContinuous ? "zoh" : "designed";
  d["update"] = "x[k+1] = Ad x[k] + Bd y[k], u[k] = Cd x[k] + Dd y[k]";
  j["discrete"] = std::move(d);
  // A second controller for drives that take only that structure ([structured]).
  if (result.structured && result.structured->K.size() > 0) {
    const StructuredResult& st = *result.structured;
    json e = json::object();
    e["controller"] = "structured";
    e["form"] = st.form;
    e["K"] = matrix_rows(st.K);
    e["update"] = "u[k] = K y[k] (static: the same gain in continuous time and at the servo rate)";
    e["meets_all"] = st.meets_all;
    j["structured"] = std::move(e);
  } else {
    j["structured"] = nullptr;
  }
  return dump(j);
}

}  // namespace ccs
