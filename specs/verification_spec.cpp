#include "specs/verification_spec.h"

#include <fmt/format.h>

#include <cmath>
#include <numbers>

#include "plant_models/machine.h"
#include "specs/toml_util.h"

namespace ccs {

using toml_util::Where;

namespace {

constexpr double kDeg = std::numbers::pi / 180.0;

// Default tool orientation of the line, circle and helix paths, ZYZ degrees: a 50 deg tilt.
// At 45 deg the default paths (around (0, 0, -0.05) m, 10 mm long or wide) cross the parallel
// singularity near x = 4.8 mm, sigma_min(J^-1) = 2e-5; at 50 deg they stay clear of it (the
// verification runs them; tests/specs/test_verification_spec.cpp).
const Eigen::Vector3d kDefaultToolTilt(0.0, 50.0, 0.0);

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

Eigen::Matrix<double, 6, 1> vec6(const toml::table& t, std::string_view key, const Where& w,
                                 bool nonnegative) {
  const toml::node* n = t.get(key);
  if (!n) return Eigen::Matrix<double, 6, 1>::Zero();
  const Eigen::VectorXd v = toml_util::as_vector(*n, w.child(key));
  if (v.size() != 6)
    toml_util::fail(n, w.child(key),
                    fmt::format("expected 6 numbers (theta_1..3, d_1..3) but found {}", v.size()));
  for (Eigen::Index i = 0; i < 6; ++i)
    if (nonnegative && !(v(i) >= 0.0))
      toml_util::fail(n, w.child(key).index(static_cast<std::size_t>(i)), "must be >= 0");
  return v;
}

// Factors within [0.5, 2]: a machine off its model by more is a different machine (and the
// mirrored run divides by the factor).
constexpr double kMinScale = 0.5, kMaxScale = 2.0;

PlantMismatchSpec plant_mismatch_from_toml(const toml::table& t, const Where& w) {
  toml_util::check_known_keys(
      t, w,
      {"scale", "joint_offset", "spindle_speed_error", "viscous_friction", "coulomb_friction",
       "actuator_lag_s", "payload_kg", "both_directions"});
  PlantMismatchSpec p;
  p.given = true;
  if (const toml::table* sc = toml_util::get_table(t, "scale", w, false)) {
    const Where sw = w.child("scale");
    for (const auto& [key, node] : *sc) {
      const std::string name(key.str());
      const Where kw = sw.child(name);
      bool known = false;
      for (const MachineParameter& mp : machine_parameters())
        if (name == mp.name && (name.rfind("m_", 0) == 0 || name.rfind("r_", 0) == 0 ||
                                name.rfind("l_", 0) == 0 || name == "t_platform"))
          known = true;
      if (!known)
        toml_util::fail(&node, kw,
                        "not a [machine] mass or length (known: m_carriage, m_rail, m_slider, "
                        "m_link, m_platform, m_rotor, r_link, l_link, r_pf, t_platform, r_rotor, "
                        "l_tool, r_base)");
      const double f = toml_util::as_double(node, kw);
      if (!(f >= kMinScale && f <= kMaxScale))
        toml_util::fail(
            &node, kw,
            fmt::format("a factor must be in [{}, {}], found {}", kMinScale, kMaxScale, f));
      p.scale.emplace_back(name, f);
    }
  }
  p.joint_offset = vec6(t, "joint_offset", w, false);
  p.spindle_speed_error = toml_util::get_double_or(t, "spindle_speed_error", w, 0.0);
  if (!(std::abs(p.spindle_speed_error) < 0.5))
    toml_util::fail(t.get("spindle_speed_error"), w.child("spindle_speed_error"),
                    "must be between -0.5 and 0.5 (a relative error)");
  p.viscous_friction = vec6(t, "viscous_friction", w, true);
  p.coulomb_friction = vec6(t, "coulomb_friction", w, true);
  p.actuator_lag_s = nonneg_or(t, "actuator_lag_s", w, 0.0);
  if (p.actuator_lag_s != 0.0 && !(p.actuator_lag_s >= 1e-7 && p.actuator_lag_s <= 1.0))
    toml_util::fail(t.get("actuator_lag_s"), w.child("actuator_lag_s"),
                    "must be 0 (an ideal drive) or between 1e-7 s and 1 s (a drive's time "
                    "constant)");
  p.payload_kg = nonneg_or(t, "payload_kg", w, 0.0);
  if (p.payload_kg > 1e4)
    toml_util::fail(t.get("payload_kg"), w.child("payload_kg"), "must be at most 1e4 kg");
  p.both_directions = toml_util::get_bool_or(t, "both_directions", w, true);
  for (Eigen::Index i = 0; i < 6; ++i)
    if (std::abs(p.joint_offset(i)) > 0.1)
      toml_util::fail(t.get("joint_offset"),
                      w.child("joint_offset").index(static_cast<std::size_t>(i)),
                      "an encoder offset must be at most 0.1 (rad or m)");
  return p;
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
    case PathKind::figure_eight: {
      FigureEightPathParams p = figure_eight;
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
                               "integrator",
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
                               "encoder_noise_m",
                               "encoder_noise_rad",
                               "noise_m",
                               "noise_rad",
                               "noise_velocity",
                               "noise_angular_velocity",
                               "velocity",
                               "seed",
                               "plant_mass_scale",
                               "singularity",
                               "compare_samples",
                               "hemisphere",
                               "line",
                               "circle",
                               "helix",
                               "figure_eight",
                               "limits",
                               "studies",
                               "plant"});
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
  else if (path == "figure_eight")
    v.path_kind = PathKind::figure_eight;
  else
    toml_util::fail(
        t.get("path"), w.child("path"),
        fmt::format("unknown path '{}' (known: hemisphere, line, circle, helix, figure_eight)",
                    path));
  for (const char* other : {"hemisphere", "line", "circle", "helix", "figure_eight"})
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
  const std::string integ = toml_util::get_string_or(t, "integrator", w, "rk4");
  if (integ == "rk4")
    v.frozen_model = false;
  else if (integ == "rk4_frozen_model")
    v.frozen_model = true;
  else
    toml_util::fail(t.get("integrator"), w.child("integrator"),
                    fmt::format("unknown integrator '{}' (known: rk4, rk4_frozen_model)", integ));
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
  v.encoder_noise_m = nonneg_or(t, "encoder_noise_m", w, 0.0);
  v.encoder_noise_rad = nonneg_or(t, "encoder_noise_rad", w, 0.0);
  v.noise_m = nonneg_or(t, "noise_m", w, 0.0);
  v.noise_rad = nonneg_or(t, "noise_rad", w, 0.0);
  v.noise_velocity = nonneg_or(t, "noise_velocity", w, 0.0);
  v.noise_angular_velocity = nonneg_or(t, "noise_angular_velocity", w, 0.0);
  const std::string vel = toml_util::get_string_or(t, "velocity", w, "measured");
  if (vel != "measured" && vel != "differentiated")
    toml_util::fail(t.get("velocity"), w.child("velocity"),
                    fmt::format("unknown value '{}' (known: measured, differentiated)", vel));
  v.velocity_differentiated = vel == "differentiated";
  if (v.velocity_differentiated && (v.noise_velocity > 0.0 || v.noise_angular_velocity > 0.0))
    toml_util::fail(
        t.get(v.noise_velocity > 0.0 ? "noise_velocity" : "noise_angular_velocity"),
        w.child(v.noise_velocity > 0.0 ? "noise_velocity" : "noise_angular_velocity"),
        "has no effect with velocity = \"differentiated\": the backward difference of "
        "the noisy pose carries the noise (set noise_m / noise_rad or encoder_noise_m / "
        "encoder_noise_rad instead)");
  if (const toml::table* pt = toml_util::get_table(t, "plant", w, false))
    v.plant = plant_mismatch_from_toml(*pt, w.child("plant"));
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
    p.euler = vec3(*l, "euler_deg", lw, kDefaultToolTilt) * kDeg;
    check_path(p, l, lw);
  } else {
    v.line.euler = kDefaultToolTilt * kDeg;
  }
  auto circle_like = [&](auto& p, const toml::table* c, const Where& cw, bool helix) {
    p.centre = vec3(*c, "centre", cw, p.centre);
    p.radius = toml_util::get_positive_or(*c, "radius", cw, p.radius);
    p.start_direction = vec3(*c, "start_direction", cw, p.start_direction);
    p.speed = toml_util::get_positive_or(*c, "speed", cw, p.speed);
    p.duration = toml_util::get_positive_or(*c, "duration", cw, p.duration);
    p.euler = vec3(*c, "euler_deg", cw, kDefaultToolTilt) * kDeg;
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
    v.circle.euler = kDefaultToolTilt * kDeg;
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
    v.helix.euler = kDefaultToolTilt * kDeg;
  }
  if (const toml::table* c = toml_util::get_table(t, "figure_eight", w, false)) {
    const Where cw = w.child("figure_eight");
    toml_util::check_known_keys(*c, cw,
                                {"centre", "size", "normal", "major_direction", "period",
                                 "phase_deg", "duration", "euler_deg"});
    auto& p = v.figure_eight;
    p.centre = vec3(*c, "centre", cw, p.centre);
    p.size = toml_util::get_positive_or(*c, "size", cw, p.size);
    p.normal = vec3(*c, "normal", cw, p.normal);
    p.major_direction = vec3(*c, "major_direction", cw, p.major_direction);
    p.period = toml_util::get_positive_or(*c, "period", cw, p.period);
    p.phase = toml_util::get_double_or(*c, "phase_deg", cw, 0.0) * kDeg;
    p.duration = toml_util::get_positive_or(*c, "duration", cw, p.duration);
    p.euler = vec3(*c, "euler_deg", cw, kDefaultToolTilt) * kDeg;
    check_path(p, c, cw);
  } else {
    v.figure_eight.euler = kDefaultToolTilt * kDeg;
  }
  if (const toml::table* l = toml_util::get_table(t, "limits", w, false)) {
    const Where lw = w.child("limits");
    if (l->get("max_lag_error_m"))
      toml_util::fail(l->get("max_lag_error_m"), lw.child("max_lag_error_m"),
                      "name the lag error this limit bounds: max_lag_error_true_m (the closest "
                      "point's lag behind the reference) or max_lag_error_estimated_m (the "
                      "controller's estimate |eps_t| from the measured state)");
    toml_util::check_known_keys(*l, lw,
                                {"max_contour_error_m", "max_lag_error_true_m",
                                 "max_lag_error_estimated_m", "max_saturated_ticks"});
    if (l->get("max_contour_error_m"))
      v.max_contour_error_m = toml_util::get_positive(*l, "max_contour_error_m", lw);
    if (l->get("max_lag_error_true_m"))
      v.max_lag_error_true_m = toml_util::get_positive(*l, "max_lag_error_true_m", lw);
    if (l->get("max_lag_error_estimated_m"))
      v.max_lag_error_estimated_m = toml_util::get_positive(*l, "max_lag_error_estimated_m", lw);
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
