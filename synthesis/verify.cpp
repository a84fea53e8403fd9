#include "synthesis/verify.h"

#include <fmt/format.h>

#include <algorithm>
#include <cmath>
#include <functional>
#include <memory>
#include <mutex>
#include <new>
#include <optional>

#include <Eigen/Cholesky>
#include <Eigen/LU>

#include "plant_models/errors.h"
#include "plant_models/pkm_dynamics.h"
#include "plant_models/pkm_kinematics.h"
#include "synthesis/detail/parallel.h"
#include "synthesis/detail/verify_options.h"
#include "trajectories/frenet.h"

namespace ccs {

namespace verify_detail {

std::shared_ptr<const ReferenceTicks> reference_ticks(const ReferencePath& path,
                                                      double servo_rate_hz, double duration) {
  const auto n_ticks = static_cast<std::size_t>(std::llround(duration * servo_rate_hz));
  constexpr std::size_t kMaxReferenceBytes = std::size_t{256} << 20;
  if (n_ticks > kMaxReferenceBytes / sizeof(ReferenceTick)) return nullptr;
  try {
    return std::make_shared<const ReferenceTicks>(tabulate_reference(path, servo_rate_hz, n_ticks));
  } catch (const std::bad_alloc&) {
    return nullptr;  // a speed-up only: without the memory the runs read the path themselves
  }
}

SimulationOptions base_options(const SpecFile& spec, const VerificationSpec& v, double duration) {
  SimulationOptions o;
  o.servo_rate_hz = spec.servo_rate_hz;
  o.substeps = v.substeps;
  o.integrator = v.frozen_model ? PlantIntegrator::rk4_frozen_model : PlantIntegrator::rk4;
  o.duration = duration;
  o.computation_delay = v.delay_ticks == 1;
  // joints 0-2 are the carriages (torque about z, N m), 3-5 the sliders (force, N)
  for (int i = 0; i < 3; ++i) {
    if (v.torque_limit_Nm > 0.0) o.actuator_limit(i) = v.torque_limit_Nm;
    if (v.force_limit_N > 0.0) o.actuator_limit(i + 3) = v.force_limit_N;
  }
  o.sensors.encoder_resolution_theta = v.quantization_rad;
  o.sensors.encoder_resolution_d = v.quantization_m;
  o.sensors.encoder_noise_theta = v.encoder_noise_rad;
  o.sensors.encoder_noise_d = v.encoder_noise_m;
  o.sensors.noise_position = v.noise_m;
  o.sensors.noise_angle = v.noise_rad;
  o.sensors.noise_velocity = v.noise_velocity;
  o.sensors.noise_angular_velocity = v.noise_angular_velocity;
  o.sensors.velocity = v.velocity_differentiated ? VelocityMeasurement::backward_difference
                                                 : VelocityMeasurement::exact;
  o.sensors.seed = v.seed;
  const double w = rpm_to_rad_per_s(v.spindle_rpm);
  // A ramp runs linearly from standstill at t = 0 to spindle_rpm at t = spindle_ramp_s and holds
  // that speed afterwards.
  if (v.spindle_ramp_s > 0.0) {
    o.spindle.xi_dot0 = 0.0;
    o.spindle.xi_ddot = w / v.spindle_ramp_s;
    o.spindle.ramp_end = v.spindle_ramp_s;
  } else {
    o.spindle.xi_dot0 = w;
  }
  o.record_every =
      std::max(1, static_cast<int>(std::lround(spec.servo_rate_hz / 1000.0)));  // 1 kHz traces
  o.singularity_scan = false;  // done once, up front
  return o;
}

ControlLawConfig law_config(const VerificationSpec& v, const DiscreteController& linear,
                            bool gyro) {
  ControlLawConfig c;
  c.mode = ControlMode::contour_lag;
  c.estimate = v.circular_estimator ? ContourEstimate::circular : ContourEstimate::frame_projection;
  c.gyro_compensation = gyro;
  c.linear = linear;
  c.kp_orientation = v.orientation_kp;
  c.kd_orientation = v.orientation_kd;
  // The runs need the singularity status of each tick, not the sigma_min value.
  c.conditioning_values = false;
  return c;
}

PlantImperfections imperfections_of(const PlantMismatchSpec& pm, int direction) {
  PlantImperfections im;
  im.joint_offset = direction * pm.joint_offset;
  im.spindle_speed_factor = 1.0 + direction * pm.spindle_speed_error;
  im.viscous_friction = pm.viscous_friction;
  im.coulomb_friction = pm.coulomb_friction;
  im.actuator_lag_s = pm.actuator_lag_s;
  im.payload_kg = pm.payload_kg;
  return im;
}

// The worst value of a statistic over the runs on the simulated machines.
double worst_of(const std::vector<const SimulationResult*>& runs,
                double SimulationResult::*member) {
  double w = 0.0;
  for (const SimulationResult* r : runs) w = std::max(w, r->*member);
  return w;
}

// [verification.limits] against the worst over the runs on the simulated machines.
std::vector<LimitCheck> limit_checks(const VerificationSpec& v,
                                     const std::vector<const SimulationResult*>& runs) {
  std::vector<LimitCheck> out;
  auto limit = [&](const char* name, double value, const std::optional<double>& lim) {
    if (lim) out.push_back({name, value, *lim, value <= *lim});
  };
  double saturated = 0.0;
  for (const SimulationResult* r : runs)
    saturated = std::max(saturated, static_cast<double>(r->saturated_ticks));
  limit("max_contour_error_m", worst_of(runs, &SimulationResult::max_contour_error_true),
        v.max_contour_error_m);
  limit("max_lag_error_true_m", worst_of(runs, &SimulationResult::max_lag_error_true),
        v.max_lag_error_true_m);
  limit("max_lag_error_estimated_m", worst_of(runs, &SimulationResult::max_lag_error),
        v.max_lag_error_estimated_m);
  if (v.max_saturated_ticks)
    limit("max_saturated_ticks", saturated, static_cast<double>(*v.max_saturated_ticks));
  return out;
}

}  // namespace verify_detail

namespace {

using verify_detail::base_options;
using verify_detail::law_config;
using verify_detail::limit_checks;
using verify_detail::worst_of;

constexpr double kStudyRpm =
    200000.0;  // rpm: spindle speed of the comparison studies when the spec has none

SimulationResult run(const Machine& plant, const Machine& model, const ControlLawConfig& cfg,
                     const ReferencePath& path, const SimulationOptions& o) {
  ControlLaw law(model, cfg);
  law.reset();
  return simulate(plant, law, path, o);
}

double frobenius(const Eigen::Vector3d& d) { return d.norm(); }

// The verification's independent simulations, run together on every core: all of them are
// known before the first starts (K*'s, the step-halving run, the samples', the structured
// gain's and the studies'), so one queue keeps both cores busy to the end, where running them
// stage by stage two at a time left a core idle after every odd stage and during the serial
// step-halving run (the default spec then: 24 runs, 25 run lengths of work with the
// step-halving run's two, took 15.5 run lengths of wall time on 2 cores, one batch 12.5; 22 runs
// since alias()). Longest first (cost: integration steps per tick; every run covers the same
// path), so that the step-halving run does not start last. Each run's result, or its exception, is
// kept by the index it was added with and handed out (or rethrown) by take(), so the caller reads
// them in its own order and the outcome does not depend on scheduling: a failed K* run is reported
// as before even if a study then threw.
class RunBatch {
 public:
  // keep_trace = false: the run's trace is dropped as soon as it ends (only its statistics are
  // read), so that the batch holds no more traces than the stages did.
  std::size_t add(std::function<SimulationResult()> job, double cost, bool keep_trace) {
    jobs_.push_back(std::move(job));
    cost_.push_back(cost);
    keep_trace_.push_back(keep_trace);
    readers_.push_back(1);
    return jobs_.size() - 1;
  }
  // `on_done(done, total)` after each run, serialized by a lock, from the thread that ran it.
  void run(const std::function<void(std::size_t, std::size_t)>& on_done) {
    const std::size_t n = jobs_.size();
    results_.assign(n, SimulationResult{});
    errors_.assign(n, nullptr);
    std::vector<std::size_t> order(n);
    for (std::size_t i = 0; i < n; ++i) order[i] = i;
    std::stable_sort(order.begin(), order.end(),
                     [&](std::size_t a, std::size_t b) { return cost_[a] > cost_[b]; });
    std::mutex done_lock;
    std::size_t done = 0;
    synthesis_detail::for_each_index_parallel(n, [&](std::size_t k) {
      const std::size_t i = order[k];
      try {
        results_[i] = jobs_[i]();
        if (!keep_trace_[i]) results_[i].trace = SimulationTrace{};
      } catch (...) {
        errors_[i] = std::current_exception();
      }
      const std::lock_guard<std::mutex> hold(done_lock);
      ++done;
      if (on_done) on_done(done, n);
    });
  }
  // Run i's result; rethrows its exception if it threw. A run that stands for several
  // (alias()) is copied for all but its last reader.
  SimulationResult take(std::size_t i) {
    if (errors_[i]) std::rethrow_exception(errors_[i]);
    if (--readers_[i] > 0) return results_[i];
    return std::move(results_[i]);
  }
  // Run i once more for another reader: two entries that would run the same machine, controller
  // and options give the same result bit for bit (every run is deterministic, its noise seeded),
  // so the second is read from the first instead of being run again. keep_trace as for add():
  // the run keeps its trace if any of its readers needs it.
  std::size_t alias(std::size_t i, bool keep_trace) {
    ++readers_[i];
    if (keep_trace) keep_trace_[i] = true;
    return i;
  }

 private:
  std::vector<std::function<SimulationResult()>> jobs_;
  std::vector<double> cost_;
  std::vector<bool> keep_trace_;
  std::vector<int> readers_;  // take() calls still to come
  std::vector<SimulationResult> results_;
  std::vector<std::exception_ptr> errors_;
};

// The structured gain's runs, one per machine, added to `batch`; `out` gets the message and
// the loop verdict now if K cannot be simulated (then no run is added). Returns the runs'
// indices in `batch`. `path` must outlive the batch's run.
std::vector<std::size_t> add_structured_runs(const SpecFile& spec, const Eigen::MatrixXd& K,
                                             const std::vector<PlantVariant>& variants,
                                             const ReferencePath& path, RunBatch& batch,
                                             StructuredVerification& out,
                                             std::shared_ptr<const ReferenceTicks> reference = {}) {
  const VerificationSpec& v = *spec.verification;
  if (K.rows() != 3 || K.cols() != 6 || !K.allFinite() || variants.empty()) {
    out.message = fmt::format(
        "not simulated: the machine's control law takes a 3 x 6 gain [K_p K_d] (this one is "
        "{} x {}{})",
        K.rows(), K.cols(), K.allFinite() ? "" : ", not finite");
    return {};
  }
  SimulationOptions opts = base_options(spec, v, path.duration());
  opts.reference_ticks = std::move(reference);
  const ControlLawConfig cfg =
      law_config(v, DiscreteController::static_gain(Matrix36d(K)), v.gyro_compensation);
  out.loop = sampled_loop_verdict(spec, cfg, variants);
  std::vector<std::size_t> runs;
  for (const PlantVariant& pv : variants)
    runs.push_back(batch.add(
        [&spec, &path, cfg, opts, pv] {
          SimulationOptions o = opts;
          o.imperfections = pv.imperfections;
          return run(pv.machine, spec.machine, cfg, path, o);
        },
        opts.substeps, false));
  return runs;
}

// The structured gain's verdict from its runs (add_structured_runs, after the batch ran).
void finish_structured(const SpecFile& spec, const std::vector<PlantVariant>& variants,
                       const std::vector<std::size_t>& run_indices, RunBatch& batch,
                       StructuredVerification& out) {
  if (run_indices.empty()) return;  // not simulated: the message is set
  const VerificationSpec& v = *spec.verification;
  for (std::size_t i = 0; i < run_indices.size(); ++i) {
    SimulationResult r = batch.take(run_indices[i]);  // the statistics only (no trace)
    out.runs.push_back({"structured gain on the " + variants[i].name, std::move(r)});
  }
  std::vector<const SimulationResult*> runs;
  for (const auto& r : out.runs) {
    runs.push_back(&r.result);
    if (r.result.status != SimulationStatus::completed) {
      out.message = fmt::format("fails: the run of the {} stopped: {} ({}){}", r.name,
                                to_string(r.result.status), r.result.message,
                                out.loop.worst.stable ? "" : "; " + out.loop.worst.message);
      return;
    }
  }
  out.simulated = true;
  out.limits = limit_checks(v, runs);
  out.max_contour_error_true = worst_of(runs, &SimulationResult::max_contour_error_true);
  out.max_lag_error_true = worst_of(runs, &SimulationResult::max_lag_error_true);
  const bool limits_ok =
      std::all_of(out.limits.begin(), out.limits.end(), [](const LimitCheck& l) { return l.ok; });
  out.passed = limits_ok && out.loop.worst.stable;
  std::string failed;
  for (const auto& l : out.limits)
    if (!l.ok)
      failed += fmt::format("{}{} = {:.4g} > {:.4g}", failed.empty() ? "" : ", ", l.name, l.value,
                            l.limit);
  const std::string over =
      variants.size() > 1 ? fmt::format(" (worst of {} machines)", variants.size()) : "";
  if (!out.loop.worst.stable)
    out.message = fmt::format("fails: at t = {:.4g} s on the {}, {}", out.loop.t_worst,
                              out.loop.variant, out.loop.worst.message);
  else if (!limits_ok)
    out.message = "fails its limits: " + failed;
  else
    out.message = fmt::format(
        "{} on the nonlinear machine: max true contour error {:.3g} m, max true lag {:.3g} m{}, "
        "sampled loop stable (spectral radius {:.6g})",
        out.limits.empty() ? "simulated (no limits set)" : "verified", out.max_contour_error_true,
        out.max_lag_error_true, over, out.loop.worst.spectral_radius);
}

}  // namespace

const char* to_string(VerificationStatus s) {
  switch (s) {
    case VerificationStatus::kPassed:
      return "passed";
    case VerificationStatus::kFailedLimits:
      return "failed_limits";
    case VerificationStatus::kRefusedSingular:
      return "refused_singular";
    case VerificationStatus::kSimulationFailed:
      return "simulation_failed";
    case VerificationStatus::kNotSimulated:
      return "not_simulated";
    case VerificationStatus::kUnstableLoop:
      return "unstable_loop";
  }
  return "?";
}

namespace {

// Lengths that change the kinematics (a drive then measures the pose through its model's
// geometry); r_link, t_platform and r_rotor only change inertias.
bool is_geometry(const std::string& name) {
  return name == "l_link" || name == "r_pf" || name == "l_tool" || name == "r_base";
}

std::string vec6_text(const Vector6d& v) {
  return fmt::format("[{:.3g} {:.3g} {:.3g} {:.3g} {:.3g} {:.3g}]", v(0), v(1), v(2), v(3), v(4),
                     v(5));
}

PlantVariant make_variant(const SpecFile& spec, int direction) {
  const VerificationSpec& v = *spec.verification;
  const PlantMismatchSpec& pm = v.plant;
  auto factor = [&](double f) { return direction > 0 ? f : 1.0 / f; };
  PlantVariant pv;
  pv.name = direction > 0 ? "plant" : "mirrored plant";
  pv.machine = scaled_masses(spec.machine, factor(v.plant_mass_scale));
  std::vector<std::string> parts;
  if (v.plant_mass_scale != 1.0)
    parts.push_back(fmt::format("every mass x {:.4g}", factor(v.plant_mass_scale)));
  bool geometry = false;
  for (const auto& [name, f] : pm.scale) {
    for (const MachineParameter& mp : machine_parameters())
      if (name == mp.name) pv.machine.*(mp.member) *= factor(f);
    parts.push_back(fmt::format("{} x {:.8g}", name, factor(f)));
    geometry = geometry || (is_geometry(name) && f != 1.0);
  }
  try {
    pv.machine.validate("the simulated machine");
  } catch (const InputError& e) {
    throw InputError(
        fmt::format("{}: {} ({})", spec.where("verification.plant.scale"), e.what(), pv.name));
  }
  pv.imperfections = verify_detail::imperfections_of(pm, direction);
  PlantImperfections& im = pv.imperfections;
  if (geometry || !im.joint_offset.isZero(0.0)) im.sensor_model = spec.machine;
  if (!im.joint_offset.isZero(0.0))
    parts.push_back("encoder offsets " + vec6_text(im.joint_offset) + " rad/m");
  if (pm.spindle_speed_error != 0.0)
    parts.push_back(fmt::format("rotor speed {:+.3g} % off the compensated speed",
                                100.0 * direction * pm.spindle_speed_error));
  if (!im.viscous_friction.isZero(0.0))
    parts.push_back("viscous friction " + vec6_text(im.viscous_friction) + " N m s/rad, N s/m");
  if (!im.coulomb_friction.isZero(0.0))
    parts.push_back("Coulomb friction " + vec6_text(im.coulomb_friction) + " N m, N");
  if (im.actuator_lag_s > 0.0)
    parts.push_back(fmt::format("drive lag {:.3g} ms", 1e3 * im.actuator_lag_s));
  if (im.payload_kg > 0.0)
    parts.push_back(fmt::format("payload {:.3g} kg at the tool", im.payload_kg));
  if (im.sensor_model) parts.push_back("pose measured through the model's forward kinematics");
  std::string d;
  for (const auto& p : parts) d += (d.empty() ? "" : ", ") + p;
  pv.description = d.empty() ? "identical to the controller's model" : d;
  return pv;
}

}  // namespace

std::vector<PlantVariant> plant_variants(const SpecFile& spec) {
  if (!spec.verification) throw InputError("plant_variants: the spec has no [verification] table");
  const VerificationSpec& v = *spec.verification;
  const PlantMismatchSpec& pm = v.plant;
  std::vector<PlantVariant> out{make_variant(spec, +1)};
  bool mirrorable =
      v.plant_mass_scale != 1.0 || pm.spindle_speed_error != 0.0 || !pm.joint_offset.isZero(0.0);
  for (const auto& [name, f] : pm.scale) mirrorable = mirrorable || f != 1.0;
  // both_directions defaults to true with or without a [verification.plant] table, so that a
  // plant_mass_scale alone is also simulated lighter and heavier.
  if (pm.both_directions && mirrorable) out.push_back(make_variant(spec, -1));
  return out;
}

LoopVerdict sampled_loop_verdict(const SpecFile& spec, const ControlLawConfig& cfg,
                                 const std::vector<PlantVariant>& variants, int samples) {
  const VerificationSpec& v = *spec.verification;
  const ReferencePath path = v.make_path();
  const double duration = path.duration();
  const double T = 1.0 / spec.servo_rate_hz;
  LoopVerdict out;
  bool first = true;
  PkmKinematics k, km;
  for (const PlantVariant& pv : variants) {
    for (int i = 0; i < samples; ++i) {
      const double t = duration * i / std::max(1, samples - 1);
      const PathSample ps = path.sample(t);
      const Vector6d x = ps.pose();
      if (!check_pose(pv.machine, x).ok() || !check_pose(spec.machine, x).ok()) continue;
      LoopModel lm;
      lm.actuator_lag_s = pv.imperfections.actuator_lag_s;
      Matrix6d Mp = mass_matrix(pv.machine, x);
      Mp.topLeftCorner<3, 3>().diagonal().array() += pv.imperfections.payload_kg;
      const Matrix6d Mm = mass_matrix(spec.machine, x);
      const Eigen::LDLT<Matrix6d> ldlt(Mp);
      inverse_kinematics(pv.machine, x, k);
      inverse_kinematics(spec.machine, x, km);
      const Eigen::PartialPivLU<Matrix6d> Jinv_m(km.Jinv);
      const Matrix6d B = pv.imperfections.viscous_friction.asDiagonal();
      Matrix6d P = Matrix6d::Identity();
      P.topLeftCorner<3, 3>() = frenet_frame(ps).F;
      // The controller maps its task force through its model's J (tau_qa = J_model^T tau_x); the
      // machine applies it through its own J^-T: (J_plant^-1)^T J_model^T.
      const Matrix6d force_map =
          k.Jinv.transpose() * Jinv_m.transpose().solve(Matrix6d::Identity());
      lm.G = P.transpose() * ldlt.solve(force_map * Mm) * P;
      lm.D = P.transpose() * ldlt.solve(k.Jinv.transpose() * B * k.Jinv) * P;
      // Measured through the model's kinematics, a pose error e reads J_model J_plant^-1 e.
      if (pv.imperfections.sensor_model) lm.S = P.transpose() * Jinv_m.solve(k.Jinv) * P;
      lm.differentiated_velocity = v.velocity_differentiated;
      const SampledLoopCheck c = sampled_loop_check(cfg, T, v.delay_ticks == 1, lm);
      ++out.poses;
      // Worse: not stable before stable, then the larger spectral radius.
      const bool worse =
          first || (c.stable != out.worst.stable ? !c.stable
                                                 : c.spectral_radius > out.worst.spectral_radius);
      if (worse) {
        out.worst = c;
        out.t_worst = t;
        out.variant = pv.name;
      }
      first = false;
    }
  }
  if (out.poses == 0) {
    out.worst.stable = false;
    out.worst.message =
        "no pose of the path is admissible for both the simulated machine and the controller's "
        "model, so the sampled loop could not be checked";
  }
  return out;
}

std::vector<std::pair<std::string, Matrix36d>> table_v_controllers() {
  return {
      {"TableV-1", diagonal_pd_gain({1e6, 1e6, 1e6}, {9e3, 9e3, 9e3})},
      {"TableV-2", diagonal_pd_gain({0.6e6, 1.15e6, 1.15e6}, {6.5e3, 10e3, 10e3})},
      {"TableV-3", diagonal_pd_gain({0.3e6, 1.21e6, 1.21e6}, {4.5e3, 10.5e3, 10.5e3})},
  };
}

void check_verification_budget(const SpecFile& spec) {
  if (!spec.verification) return;
  const VerificationSpec& v = *spec.verification;
  const double duration = v.make_path().duration();
  const double ticks = duration * spec.servo_rate_hz;
  const double records = ticks / std::max(1, base_options(spec, v, duration).record_every);
  // One tick costs ~1 us and one recorded sample ~300 bytes of traces; a run is repeated for the
  // samples and the studies.
  if (!(ticks <= kMaxVerificationTicks) || !(records <= kMaxVerificationRecords))
    throw InputError(fmt::format(
        "{}: the verification would simulate {:.3g} s at {:.6g} Hz = {:.3g} servo ticks "
        "({:.3g} recorded samples); at most {:.0e} ticks and {:.0e} recorded samples per run "
        "are allowed (shorten the path or lower the servo rate)",
        spec.where("verification.duration_s"), duration, spec.servo_rate_hz, ticks, records,
        kMaxVerificationTicks, kMaxVerificationRecords));
  (void)plant_variants(spec);  // an inadmissible scaled machine is a located input error
}

SimulationResult simulate_design_path(const SpecFile& spec, const DiscreteController& linear,
                                      double duration_s, std::size_t variant) {
  if (!spec.verification)
    throw InputError("simulate: the spec has no [verification] table (the path to simulate)");
  check_verification_budget(spec);
  const VerificationSpec& v = *spec.verification;
  const std::vector<PlantVariant> variants = plant_variants(spec);
  if (variant >= variants.size())
    throw InputError(fmt::format("simulate: machine {} requested, the spec simulates {} (0..{})",
                                 variant, variants.size(), variants.size() - 1));
  const ReferencePath path = v.make_path();
  const double duration =
      duration_s > 0.0 ? std::min(duration_s, path.duration()) : path.duration();
  SimulationOptions o = base_options(spec, v, duration);
  o.imperfections = variants[variant].imperfections;
  return run(variants[variant].machine, spec.machine, law_config(v, linear, v.gyro_compensation),
             path, o);
}

StructuredVerification verify_structured_gain(const SpecFile& spec, const Eigen::MatrixXd& K,
                                              const std::vector<PlantVariant>& variants) {
  if (!spec.verification)
    throw InputError("verify_structured_gain: the spec has no [verification] table");
  StructuredVerification out;
  const ReferencePath path = spec.verification->make_path();
  RunBatch batch;
  const auto runs = add_structured_runs(spec, K, variants, path, batch, out);
  batch.run({});
  finish_structured(spec, variants, runs, batch, out);
  return out;
}

std::shared_ptr<const ReferenceTicks> verification_reference(const SpecFile& spec) {
  if (!spec.verification) return nullptr;
  const ReferencePath path = spec.verification->make_path();
  return verify_detail::reference_ticks(path, spec.servo_rate_hz, path.duration());
}

VerificationReport verify_design(const SpecFile& spec, const DesignResult& design,
                                 const std::function<void(double, const std::string&)>& progress,
                                 std::shared_ptr<const ReferenceTicks> reference) {
  if (!spec.verification) throw InputError("verify_design: the spec has no [verification] table");
  check_verification_budget(spec);
  const VerificationSpec& v = *spec.verification;
  if (design.combined.lambda.size() == 0) {
    VerificationReport none;
    none.status = VerificationStatus::kNotSimulated;
    none.message =
        "not simulated: the design has no combined controller K* (no sample stabilizes the plant)";
    return none;
  }
  auto say = [&](double f, const std::string& what) {
    if (progress) progress(f, what);
  };
  VerificationReport rep;
  rep.show_path = v.study_path;
  rep.show_gyro = v.study_gyro;
  rep.show_circular_vs_true = v.study_circular_vs_true;
  const ReferencePath path = v.make_path();
  const double duration = path.duration();
  rep.path_kind = to_string(path.kind());
  rep.path_duration_s = duration;
  rep.speed = speed_range(path);
  rep.min_radius = min_radius_of_curvature(path);

  const Machine& model = spec.machine;
  rep.plants = plant_variants(spec);
  const Machine& plant = rep.plants.front().machine;
  std::string sensing;
  if (v.noise_m > 0.0 || v.noise_rad > 0.0) sensing += ", pose noise";
  if (v.noise_velocity > 0.0 || v.noise_angular_velocity > 0.0) sensing += ", velocity noise";
  if (v.encoder_noise_m > 0.0 || v.encoder_noise_rad > 0.0) sensing += ", encoder noise";
  if (v.quantization_m > 0.0 || v.quantization_rad > 0.0) sensing += ", encoder quantization";
  sensing +=
      v.velocity_differentiated ? ", velocity by backward difference" : ", velocity measured";
  rep.conditions = fmt::format(
      "spindle {:.0f} rpm{}, gyroscopic compensation {}, {} kHz servo, {} RK4 step(s) per "
      "tick{}{}{}{}; {} simulated machine{} (below)",
      v.spindle_rpm, v.spindle_ramp_s > 0.0 ? " (ramped from 0)" : "",
      v.gyro_compensation ? "on" : "off", spec.servo_rate_hz / 1e3, v.substeps,
      v.frozen_model ? " with the plant's model evaluated once per step" : "",
      v.delay_ticks ? ", one-tick computation delay" : "",
      (v.force_limit_N > 0.0 || v.torque_limit_Nm > 0.0) ? ", actuator limits" : "", sensing,
      rep.plants.size(), rep.plants.size() > 1 ? "s" : "");

  // 1. The path against the machine's parallel singularity, before anything runs.
  say(0.0, "singularity scan");
  rep.singularity = scan_path_singularity(model, path, 1e-3, duration);
  if (!rep.singularity.ok()) {
    std::string where;
    for (const auto& iv : rep.singularity.near_singular)
      where += fmt::format(
          "{}t = {:.3f}..{:.3f} s (sigma_min {:.3g} at t = {:.3f} s, pose x = [{:.4f} {:.4f} "
          "{:.4f}] m, "
          "[{:.2f} {:.2f} {:.2f}] deg){}",
          where.empty() ? "" : "; ", iv.t_begin, iv.t_end, iv.sigma_min, iv.t_at_min,
          iv.pose_at_min(0), iv.pose_at_min(1), iv.pose_at_min(2), iv.pose_at_min(3) * 180.0 / M_PI,
          iv.pose_at_min(4) * 180.0 / M_PI, iv.pose_at_min(5) * 180.0 / M_PI,
          iv.outside_workspace ? " outside the workspace" : "");
    const std::string msg = fmt::format(
        "the reference path comes within the singularity warning threshold (smallest singular "
        "value of "
        "the dimensionless J^-1 below {:.3g}) in {} interval(s): {}",
        rep.singularity.warn_threshold, rep.singularity.near_singular.size(), where);
    if (v.refuse_singular) {
      rep.status = VerificationStatus::kRefusedSingular;
      // The advice names what this path kind has to change.
      const std::string advice =
          v.path_kind == PathKind::hemisphere
              ? "Raise the path's sigma centre or reduce its amplitude (the default spec uses "
                "sigma in [39, 53] deg)"
              : fmt::format(
                    "Change the tool orientation ([verification.{}] euler_deg: beta away from 0, "
                    "where the ZYZ angles are singular, and from tilts where the machine "
                    "is singular) or move the path in the workspace",
                    to_string(v.path_kind));
      rep.message = "not simulated: " + msg + ". " + advice +
                    ", or set singularity = \"warn\" to simulate anyway.";
      return rep;
    }
    rep.warnings.push_back(msg +
                           "; simulated anyway (singularity = \"warn\"): J^-T is unreliable there");
  }

  SimulationOptions opts = base_options(spec, v, duration);
  opts.imperfections = rep.plants.front().imperfections;
  // Every run below reads the same reference at the same ticks: read once (bit for bit what
  // each run would compute), here unless the caller read it while the design ran.
  opts.reference_ticks = reference
                             ? std::move(reference)
                             : verify_detail::reference_ticks(path, spec.servo_rate_hz, duration);
  const DiscreteController kstar = DiscreteController::from_state_space(
      design.combined.K_star_discrete, design.combined.sample_time);
  const ControlLawConfig kcfg = law_config(v, kstar, v.gyro_compensation);

  // The sampled loop as it runs (servo rate, delay, drive lag, mass and friction mismatch of
  // every simulated machine along the path): an unstable or marginal loop fails the
  // verification whatever the simulated errors are; a 4 s run may not show a slow divergence.
  say(0.02, "sampled-loop check");
  rep.loop = sampled_loop_verdict(spec, kcfg, rep.plants);

  // 2. Every run, in one batch on all cores (RunBatch): K* on each machine, K* with the study
  // disturbance and again with half the integration step (the step-halving check), the samples
  // for comparison, the structured gain and the studies.
  ControlLawConfig disturbed = kcfg;
  disturbed.gyro_compensation = false;
  SimulationOptions dist_opts = opts;
  if (dist_opts.spindle.xi_dot0 == 0.0 && dist_opts.spindle.xi_ddot == 0.0)
    dist_opts.spindle.xi_dot0 = rpm_to_rad_per_s(kStudyRpm);
  rep.study_disturbance = fmt::format(
      "The comparison studies run with the rotor's gyroscopic force uncompensated at {:.0f} rpm "
      "(plus the "
      "mass mismatch above), so that there is a disturbance to compare the controllers on",
      dist_opts.spindle.xi_ddot > 0.0 ? v.spindle_rpm
                                      : dist_opts.spindle.xi_dot0 * 60.0 / (2.0 * M_PI));
  SimulationOptions half = dist_opts;
  half.substeps = 2 * dist_opts.substeps;
  RunBatch batch;
  // Every job below captures by value what is local to a loop or block, and by reference only
  // what lives to the end of this function.
  // Runs whose trace the outputs draw keep it (keep_trace); the rest keep their statistics.
  const auto add = [&](const ControlLawConfig& cfg, const SimulationOptions& o, bool keep_trace,
                       const Machine* on = nullptr) {
    const Machine& m = on ? *on : plant;
    return batch.add([&m, &model, &path, cfg, o] { return run(m, model, cfg, path, o); },
                     o.substeps, keep_trace);
  };
  const std::size_t kstar_run = add(kcfg, opts, true);
  const std::size_t disturbed_run = add(disturbed, dist_opts, true);
  const std::size_t halved_run = add(disturbed, half, false);
  std::vector<std::size_t> other_plant_runs;
  for (std::size_t i = 1; i < rep.plants.size(); ++i) {
    SimulationOptions o = opts;
    o.imperfections = rep.plants[i].imperfections;
    other_plant_runs.push_back(add(kcfg, o, true, &rep.plants[i].machine));
  }
  // The samples, for comparison.
  std::vector<std::pair<std::string, std::size_t>> sample_runs;
  if (v.compare_samples)
    for (const auto& s : design.samples) {
      if (!s.usable) continue;
      const DiscreteController dc =
          DiscreteController::from_state_space(s.K_discrete, 1.0 / spec.servo_rate_hz);
      sample_runs.emplace_back(s.name, add(law_config(v, dc, v.gyro_compensation), opts, false));
    }
  // The structured gain ([structured]), the second controller the outputs export: on every
  // simulated machine, with the same loop check and limits as K*. Its verdict is reported
  // beside K*'s and does not decide the verification (the design's verdict is K*'s).
  std::optional<StructuredVerification> structured;
  std::vector<std::size_t> structured_runs;
  if (design.structured && design.structured->K.size() > 0) {
    structured.emplace();
    structured_runs = add_structured_runs(spec, design.structured->K, rep.plants, path, batch,
                                          *structured, opts.reference_ticks);
  }
  // Studies.
  std::vector<std::size_t> sweep_runs;
  for (double rpm : v.spindle_sweep_rpm) {
    SimulationOptions o = dist_opts;
    o.spindle = SpindleProfile{rpm_to_rad_per_s(rpm), 0.0};
    // The sweep's point at the studies' own constant speed is the disturbed run itself.
    sweep_runs.push_back(o.spindle == dist_opts.spindle ? batch.alias(disturbed_run, false)
                                                        : add(disturbed, o, false));
  }
  const auto tv = table_v_controllers();
  std::size_t contour_run = 0, axial_run = 0;
  // Equal Frobenius norms of K_p and K_d (paper Fig. 10): Table V controller 3 in the Frenet
  // frame against uniform Cartesian gains with the same norms.
  const Matrix36d& K3 = tv[2].second;
  const Eigen::Vector3d kp3 = K3.leftCols<3>().diagonal(), kd3 = K3.rightCols<3>().diagonal();
  if (v.study_contour_vs_axial) {
    ControlLawConfig axial = disturbed;
    axial.mode = ControlMode::axial;
    axial.kp_axial = Eigen::Vector3d::Constant(frobenius(kp3) / std::sqrt(3.0));
    axial.kd_axial = Eigen::Vector3d::Constant(frobenius(kd3) / std::sqrt(3.0));
    axial_run = add(axial, dist_opts, true);
  }
  std::vector<std::size_t> table_v_runs;
  if (v.study_table_v)
    for (const auto& [name, K] : tv) {
      ControlLawConfig c = disturbed;
      c.linear = DiscreteController::static_gain(K);
      table_v_runs.push_back(add(c, dist_opts, true));
    }
  if (v.study_contour_vs_axial) {
    // The contour/lag side is Table V controller 3 on the same machine and options: with the
    // Table V study on, that run is read twice instead of run twice.
    ControlLawConfig contour = disturbed;
    contour.linear = DiscreteController::static_gain(K3);
    contour_run =
        v.study_table_v ? batch.alias(table_v_runs[2], true) : add(contour, dist_opts, true);
  }
  say(0.05, "simulations");
  batch.run([&](std::size_t done, std::size_t total) {
    say(0.05 + 0.94 * static_cast<double>(done) / static_cast<double>(total),
        fmt::format("run {} of {}", done, total));
  });

  rep.kstar = batch.take(kstar_run);
  rep.gyro_uncompensated = batch.take(disturbed_run);
  for (std::size_t i = 1; i < rep.plants.size(); ++i)
    rep.kstar_other_plants.push_back(
        {"K* on the " + rep.plants[i].name, batch.take(other_plant_runs[i - 1])});
  const SimulationResult halved = batch.take(halved_run);
  rep.step_halving_max_error = rep.gyro_uncompensated.max_contour_error_true;
  rep.step_halving_change =
      std::abs(halved.max_contour_error_true - rep.gyro_uncompensated.max_contour_error_true) /
      std::max(rep.gyro_uncompensated.max_contour_error_true, 1e-300);
  if (rep.step_halving_change > 0.01)
    rep.warnings.push_back(fmt::format(
        "halving the integration step changes the maximum contour error by {:.2g} % (> 1 %): raise "
        "[verification].substeps",
        100.0 * rep.step_halving_change));
  for (const auto& other : rep.kstar_other_plants)
    if (rep.kstar.status == SimulationStatus::completed &&
        other.result.status != SimulationStatus::completed) {
      rep.status = VerificationStatus::kSimulationFailed;
      rep.message = fmt::format("the run of {} stopped: {} ({})", other.name,
                                to_string(other.result.status), other.result.message);
      return rep;
    }
  if (rep.kstar.status != SimulationStatus::completed) {
    rep.status = VerificationStatus::kSimulationFailed;
    rep.message =
        fmt::format("the K* run stopped: {} ({})", to_string(rep.kstar.status), rep.kstar.message);
    return rep;
  }
  for (const auto& [name, index] : sample_runs)
    rep.samples.push_back({name, batch.take(index)});  // the statistics only (no trace)
  if (structured) {
    finish_structured(spec, rep.plants, structured_runs, batch, *structured);
    rep.structured = std::move(*structured);
  }
  for (std::size_t i = 0; i < sweep_runs.size(); ++i) {
    const SimulationResult r = batch.take(sweep_runs[i]);
    rep.sweep_rpm.push_back(v.spindle_sweep_rpm[i]);
    rep.sweep_max_contour.push_back(r.max_contour_error_true);
    rep.sweep_max_lag.push_back(r.max_lag_error);
  }
  if (v.study_contour_vs_axial) {
    rep.contour_vs_axial_kp_norm = frobenius(kp3);
    rep.contour_vs_axial_kd_norm = frobenius(kd3);
    rep.contour_vs_axial.push_back({"contour/lag (Table V-3)", batch.take(contour_run)});
    rep.contour_vs_axial.push_back({"axial (equal norms)", batch.take(axial_run)});
  }
  for (std::size_t i = 0; i < table_v_runs.size(); ++i)
    rep.table_v.push_back({tv[i].first, batch.take(table_v_runs[i])});

  // 5. Limits, the worst over the simulated machines.
  std::vector<const SimulationResult*> kstar_runs = {&rep.kstar};
  for (const auto& o : rep.kstar_other_plants) kstar_runs.push_back(&o.result);
  rep.limits = limit_checks(v, kstar_runs);
  const double max_contour = worst_of(kstar_runs, &SimulationResult::max_contour_error_true);
  const double max_lag_true = worst_of(kstar_runs, &SimulationResult::max_lag_error_true);
  const bool limits_ok =
      std::all_of(rep.limits.begin(), rep.limits.end(), [](const LimitCheck& l) { return l.ok; });
  std::size_t search_failures = rep.kstar.contour_search_failures;
  for (const auto& o : rep.kstar_other_plants) search_failures += o.result.contour_search_failures;
  if (search_failures > 0)
    rep.warnings.push_back(fmt::format(
        "the closest-point search ended at its window edge after the wide retry on {} tick(s): "
        "there the contour error is the distance to a nearby path point, an upper bound of the "
        "true one",
        search_failures));
  rep.passed = limits_ok && rep.loop.worst.stable;
  rep.status = !rep.loop.worst.stable ? VerificationStatus::kUnstableLoop
               : limits_ok            ? VerificationStatus::kPassed
                                      : VerificationStatus::kFailedLimits;
  const std::string runs_over =
      rep.plants.size() > 1 ? fmt::format(" (worst of {} machines)", rep.plants.size()) : "";
  if (!rep.loop.worst.stable) {
    rep.message = fmt::format(
        "the verification fails: at t = {:.4g} s on the {}, {} (the simulated errors do not "
        "decide: a short run may not show the divergence)",
        rep.loop.t_worst, rep.loop.variant, rep.loop.worst.message);
  } else if (rep.passed && rep.limits.empty()) {
    // An all-of over no limits proves nothing: say what was done, not "verified".
    rep.message = fmt::format(
        "K* simulated on the nonlinear machine, no limits set ([verification.limits] is empty): "
        "max true contour error {:.3g} m, max true lag {:.3g} m{}",
        max_contour, max_lag_true, runs_over);
  } else if (rep.passed) {
    rep.message = fmt::format(
        "K* verified on the nonlinear machine: max true contour error {:.3g} m, max true lag "
        "{:.3g} m{}, sampled loop stable (spectral radius {:.6g})",
        max_contour, max_lag_true, runs_over, rep.loop.worst.spectral_radius);
  } else {
    std::string failed;
    for (const auto& l : rep.limits)
      if (!l.ok)
        failed += fmt::format("{}{} = {:.4g} > {:.4g}", failed.empty() ? "" : ", ", l.name, l.value,
                              l.limit);
    rep.message = "the nonlinear verification fails its limits: " + failed;
  }
  say(1.0, "done");
  return rep;
}

}  // namespace ccs
