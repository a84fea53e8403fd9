#include "specs/verification_spec.h"

#include <fmt/format.h>

#include <cmath>
#include <numbers>

#include "specs/toml_util.h"

namespace ccs {

using toml_util::Where;

namespace {

constexpr double kDeg = std::numbers::pi / 180.0;

Eigen::Vector3d vec3(const toml::table& t, std::string_view key, const Where& w,
                     const Eigen::Vector3d& fallback) {
  const toml::node* n = t.get(key);
  if (!n) return fallback;
  const Eigen::VectorXd v = toml_util::as_vector(*n, w.child(key));
  if (v.size() != 3)
    toml_util::fail(n, w.child(key), fmt::format("expected 3 numbers but found {}", v.size()));
  return v;
}

double nonneg_or(const toml::table& t, std::string_view key, const Where& w, double fallback) {
  return t.get(key) ? toml_util::get_nonnegative(t, key, w) : fallback;
}

// Runs a path constructor so that its InputError points at the table it came from.
template <class Params>
void check_path(const Params& p, const toml::table* t, const Where& w) {
  try {
    (void)ReferencePath(p);
  } catch (const InputError& e) {
    toml_util::fail(t, w, e.what());
  }
}

}  // namespace

ReferencePath VerificationSpec::make_path() const {
  switch (path_kind) {
    case PathKind::hemisphere: {
      HemispherePathParams p = hemisphere;
      if (duration_s) p.duration = *duration_s;
      return ReferencePath(p);
    }
    case PathKind::line:
      return ReferencePath(line);
    case PathKind::circle: {
      CirclePathParams p = circle;
      if (duration_s) p.duration = *duration_s;
      return ReferencePath(p);
    }
    case PathKind::helix: {
      HelixPathParams p = helix;
      if (duration_s) p.duration = *duration_s;
      return ReferencePath(p);
    }
  }
  throw InputError("verification: unknown path kind");
}

VerificationSpec verification_from_toml(const toml::table& t, const std::string& file) {
  const Where w{file, "verification"};
  toml_util::check_known_keys(t, w,
                              {"path",
                               "duration_s",
                               "substeps",
                               "delay_ticks",
                               "spindle_rpm",
                               "spindle_ramp_s",
                               "gyro_compensation",
                               "estimator",
                               "orientation_kp",
                               "orientation_kd",
                               "force_limit_N",
                               "torque_limit_Nm",
                               "quantization_m",
                               "quantization_rad",
                               "noise_m",
                               "noise_rad",
                               "seed",
                               "plant_mass_scale",
                               "singularity",
                               "compare_samples",
                               "hemisphere",
                               "line",
                               "circle",
                               "helix",
                               "limits",
                               "studies"});
  VerificationSpec v;
  const std::string path = toml_util::get_string(t, "path", w);
  if (path == "hemisphere")
    v.path_kind = PathKind::hemisphere;
  else if (path == "line")
    v.path_kind = PathKind::line;
  else if (path == "circle")
    v.path_kind = PathKind::circle;
  else if (path == "helix")
    v.path_kind = PathKind::helix;
  else
    toml_util::fail(
        t.get("path"), w.child("path"),
        fmt::format("unknown path '{}' (known: hemisphere, line, circle, helix)", path));
  for (const char* other : {"hemisphere", "line", "circle", "helix"})
    if (t.get(other) && path != other)
      toml_util::fail(t.get(other), w.child(other),
                      fmt::format("a [{}] table but path = \"{}\"", other, path));
  if (t.get("duration_s")) {
    if (v.path_kind == PathKind::line)
      toml_util::fail(
          t.get("duration_s"), w.child("duration_s"),
          "a line's duration is its length / speed; set [verification.line] end or speed instead");
    v.duration_s = toml_util::get_positive(t, "duration_s", w);
  }
  // Range checks on the 64-bit values, before they are narrowed.
  const long long substeps = toml_util::get_integer_or(t, "substeps", w, 1);
  if (substeps < 1 || substeps > 64)
    toml_util::fail(t.get("substeps"), w.child("substeps"), "must be between 1 and 64");
  v.substeps = static_cast<int>(substeps);
  const long long delay = toml_util::get_integer_or(t, "delay_ticks", w, 0);
  if (delay != 0 && delay != 1)
    toml_util::fail(t.get("delay_ticks"), w.child("delay_ticks"), "must be 0 or 1");
  v.delay_ticks = static_cast<int>(delay);
  v.spindle_rpm = nonneg_or(t, "spindle_rpm", w, 0.0);
  v.spindle_ramp_s = nonneg_or(t, "spindle_ramp_s", w, 0.0);
  v.gyro_compensation = toml_util::get_bool_or(t, "gyro_compensation", w, true);
  const std::string est = toml_util::get_string_or(t, "estimator", w, "circular");
  if (est != "circular" && est != "projection")
    toml_util::fail(t.get("estimator"), w.child("estimator"),
                    fmt::format("unknown estimator '{}' (known: circular, projection)", est));
  v.circular_estimator = est == "circular";
  v.orientation_kp = vec3(t, "orientation_kp", w, v.orientation_kp);
  v.orientation_kd = vec3(t, "orientation_kd", w, v.orientation_kd);
  for (int i = 0; i < 3; ++i)
    if (!(v.orientation_kp(i) > 0.0) || !(v.orientation_kd(i) > 0.0))
      toml_util::fail(t.get(v.orientation_kp(i) > 0.0 ? "orientation_kd" : "orientation_kp"),
                      w.child(v.orientation_kp(i) > 0.0 ? "orientation_kd" : "orientation_kp"),
                      "orientation PD gains must be > 0 (the Euler-angle loop must be stable)");
  v.force_limit_N = nonneg_or(t, "force_limit_N", w, 0.0);
  v.torque_limit_Nm = nonneg_or(t, "torque_limit_Nm", w, 0.0);
  v.quantization_m = nonneg_or(t, "quantization_m", w, 0.0);
  v.quantization_rad = nonneg_or(t, "quantization_rad", w, 0.0);
  v.noise_m = nonneg_or(t, "noise_m", w, 0.0);
  v.noise_rad = nonneg_or(t, "noise_rad", w, 0.0);
  const long long seed = toml_util::get_integer_or(t, "seed", w, 1);
  if (seed < 0 || seed > 0xFFFFFFFFLL)
    toml_util::fail(t.get("seed"), w.child("seed"), "must be between 0 and 4294967295");
  v.seed = static_cast<unsigned>(seed);
  v.plant_mass_scale = toml_util::get_positive_or(t, "plant_mass_scale", w, 1.0);
  const std::string sing = toml_util::get_string_or(t, "singularity", w, "refuse");
  if (sing != "refuse" && sing != "warn")
    toml_util::fail(t.get("singularity"), w.child("singularity"),
                    fmt::format("unknown value '{}' (known: refuse, warn)", sing));
  v.refuse_singular = sing == "refuse";
  v.compare_samples = toml_util::get_bool_or(t, "compare_samples", w, true);

  if (const toml::table* h = toml_util::get_table(t, "hemisphere", w, false)) {
    const Where hw = w.child("hemisphere");
    toml_util::check_known_keys(
        *h, hw,
        {"radius", "centre", "sigma_centre_deg", "sigma_amplitude_deg", "sigma_rate",
         "sigma_phase_deg", "omega_rate", "omega_start_deg", "gamma_deg"});
    auto& p = v.hemisphere;
    p.radius = toml_util::get_positive_or(*h, "radius", hw, p.radius);
    p.centre = vec3(*h, "centre", hw, p.centre);
    p.sigma_centre =
        toml_util::get_double_or(*h, "sigma_centre_deg", hw, p.sigma_centre / kDeg) * kDeg;
    p.sigma_amplitude = nonneg_or(*h, "sigma_amplitude_deg", hw, p.sigma_amplitude / kDeg) * kDeg;
    p.sigma_rate = nonneg_or(*h, "sigma_rate", hw, p.sigma_rate);
    p.sigma_phase = toml_util::get_double_or(*h, "sigma_phase_deg", hw, 0.0) * kDeg;
    p.omega_rate = toml_util::get_double_or(*h, "omega_rate", hw, p.omega_rate);
    p.omega_start = toml_util::get_double_or(*h, "omega_start_deg", hw, 0.0) * kDeg;
    p.gamma = toml_util::get_double_or(*h, "gamma_deg", hw, 0.0) * kDeg;
    check_path(p, h, hw);
  }
  if (const toml::table* l = toml_util::get_table(t, "line", w, false)) {
    const Where lw = w.child("line");
    toml_util::check_known_keys(*l, lw, {"start", "end", "speed", "euler_deg"});
    auto& p = v.line;
    p.start = vec3(*l, "start", lw, p.start);
    p.end = vec3(*l, "end", lw, p.end);
    p.speed = toml_util::get_positive_or(*l, "speed", lw, p.speed);
    p.euler = vec3(*l, "euler_deg", lw, Eigen::Vector3d(0.0, 45.0, 0.0)) * kDeg;
    check_path(p, l, lw);
  } else {
    v.line.euler = Eigen::Vector3d(0.0, 45.0, 0.0) * kDeg;
  }
  auto circle_like = [&](auto& p, const toml::table* c, const Where& cw, bool helix) {
    p.centre = vec3(*c, "centre", cw, p.centre);
    p.radius = toml_util::get_positive_or(*c, "radius", cw, p.radius);
    p.start_direction = vec3(*c, "start_direction", cw, p.start_direction);
    p.speed = toml_util::get_positive_or(*c, "speed", cw, p.speed);
    p.duration = toml_util::get_positive_or(*c, "duration", cw, p.duration);
    p.euler = vec3(*c, "euler_deg", cw, Eigen::Vector3d(0.0, 45.0, 0.0)) * kDeg;
    (void)helix;
  };
  if (const toml::table* c = toml_util::get_table(t, "circle", w, false)) {
    const Where cw = w.child("circle");
    toml_util::check_known_keys(
        *c, cw,
        {"centre", "radius", "normal", "start_direction", "speed", "duration", "euler_deg"});
    circle_like(v.circle, c, cw, false);
    v.circle.normal = vec3(*c, "normal", cw, v.circle.normal);
    check_path(v.circle, c, cw);
  } else {
    v.circle.euler = Eigen::Vector3d(0.0, 45.0, 0.0) * kDeg;
  }
  if (const toml::table* c = toml_util::get_table(t, "helix", w, false)) {
    const Where cw = w.child("helix");
    toml_util::check_known_keys(
        *c, cw,
        {"centre", "radius", "axis", "start_direction", "pitch", "speed", "duration", "euler_deg"});
    circle_like(v.helix, c, cw, true);
    v.helix.axis = vec3(*c, "axis", cw, v.helix.axis);
    v.helix.pitch = toml_util::get_double_or(*c, "pitch", cw, v.helix.pitch);
    check_path(v.helix, c, cw);
  } else {
    v.helix.euler = Eigen::Vector3d(0.0, 45.0, 0.0) * kDeg;
  }
  if (const toml::table* l = toml_util::get_table(t, "limits", w, false)) {
    const Where lw = w.child("limits");
    toml_util::check_known_keys(*l, lw,
                                {"max_contour_error_m", "max_lag_error_m", "max_saturated_ticks"});
    if (l->get("max_contour_error_m"))
      v.max_contour_error_m = toml_util::get_positive(*l, "max_contour_error_m", lw);
    if (l->get("max_lag_error_m"))
      v.max_lag_error_m = toml_util::get_positive(*l, "max_lag_error_m", lw);
    if (l->get("max_saturated_ticks")) {
      v.max_saturated_ticks = toml_util::get_integer_or(*l, "max_saturated_ticks", lw, 0);
      if (*v.max_saturated_ticks < 0)
        toml_util::fail(l->get("max_saturated_ticks"), lw.child("max_saturated_ticks"),
                        "must be >= 0");
    }
  }
  if (const toml::table* s = toml_util::get_table(t, "studies", w, false)) {
    const Where sw = w.child("studies");
    toml_util::check_known_keys(
        *s, sw,
        {"path", "gyro", "spindle_sweep_rpm", "circular_vs_true", "contour_vs_axial", "table_v"});
    v.study_path = toml_util::get_bool_or(*s, "path", sw, true);
    v.study_gyro = toml_util::get_bool_or(*s, "gyro", sw, true);
    v.study_circular_vs_true = toml_util::get_bool_or(*s, "circular_vs_true", sw, true);
    v.study_contour_vs_axial = toml_util::get_bool_or(*s, "contour_vs_axial", sw, true);
    v.study_table_v = toml_util::get_bool_or(*s, "table_v", sw, true);
    if (const toml::node* n = s->get("spindle_sweep_rpm")) {
      const Eigen::VectorXd r = toml_util::as_vector(*n, sw.child("spindle_sweep_rpm"));
      for (Eigen::Index i = 0; i < r.size(); ++i) {
        if (r(i) < 0.0)
          toml_util::fail(n, sw.child("spindle_sweep_rpm").index(static_cast<std::size_t>(i)),
                          "must be >= 0 rpm");
        v.spindle_sweep_rpm.push_back(r(i));
      }
    }
  }
  // The path as a whole (with the duration override) must be valid.
  try {
    (void)v.make_path();
  } catch (const InputError& e) {
    toml_util::fail(&t, w, e.what());
  }
  return v;
}

}  // namespace ccs
