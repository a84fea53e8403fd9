#include "verification/simulation.h"

#include <fmt/format.h>

#include <Eigen/Cholesky>
#include <Eigen/Eigenvalues>
#include <Eigen/LU>
#include <cmath>
#include <random>

#include "plant_models/errors.h"
#include "plant_models/pkm_dynamics.h"

namespace ccs {

namespace {

void require(bool ok, const std::string& message) {
  if (!ok) throw InputError(message);
}

void check_nonneg(double v, const char* name) {
  require(std::isfinite(v) && v >= 0.0,
          fmt::format("simulation: {} must be a finite number >= 0, found {}", name, v));
}

double spectral_radius(const Eigen::MatrixXd& A) {
  if (A.rows() == 0) return 0.0;
  const Eigen::EigenSolver<Eigen::MatrixXd> es(A, false);
  if (es.info() != Eigen::Success) {
    throw NumericalError("sampled_loop_check: eigenvalue iteration did not converge");
  }
  return es.eigenvalues().cwiseAbs().maxCoeff();
}

// Closed loop of n_a double integrators eps_ddot = -v (ZOH, period T) and the discrete
// controller x_K+ = Ad x_K + Bd y, v = Cd x_K + Dd y, y = [eps; eps_dot].
double error_loop_radius(const Eigen::MatrixXd& Ad, const Eigen::MatrixXd& Bd,
                         const Eigen::MatrixXd& Cd, const Eigen::MatrixXd& Dd, int n_a, double T,
                         bool delay) {
  const Eigen::Index nk = Ad.rows();
  Eigen::MatrixXd Ap = Eigen::MatrixXd::Identity(2 * n_a, 2 * n_a);
  Ap.topRightCorner(n_a, n_a) = T * Eigen::MatrixXd::Identity(n_a, n_a);
  Eigen::MatrixXd Bp(2 * n_a, n_a);
  Bp << -0.5 * T * T * Eigen::MatrixXd::Identity(n_a, n_a),
      -T * Eigen::MatrixXd::Identity(n_a, n_a);
  if (!delay) {
    Eigen::MatrixXd A(2 * n_a + nk, 2 * n_a + nk);
    A.topLeftCorner(2 * n_a, 2 * n_a) = Ap + Bp * Dd;
    A.topRightCorner(2 * n_a, nk) = Bp * Cd;
    A.bottomLeftCorner(nk, 2 * n_a) = Bd;
    A.bottomRightCorner(nk, nk) = Ad;
    return spectral_radius(A);
  }
  // States [x_p; v_prev; x_K]: the plant sees last tick's command.
  const Eigen::Index n = 2 * n_a + n_a + nk;
  Eigen::MatrixXd A = Eigen::MatrixXd::Zero(n, n);
  A.block(0, 0, 2 * n_a, 2 * n_a) = Ap;
  A.block(0, 2 * n_a, 2 * n_a, n_a) = Bp;
  A.block(2 * n_a, 0, n_a, 2 * n_a) = Dd;
  A.block(2 * n_a, 3 * n_a, n_a, nk) = Cd;
  A.block(3 * n_a, 0, nk, 2 * n_a) = Bd;
  A.block(3 * n_a, 3 * n_a, nk, nk) = Ad;
  return spectral_radius(A);
}

// Appends the values below the warning threshold to intervals (merging consecutive samples).
void note_sample(SingularityScan& scan, double t, double sigma, const Vector6d& pose, bool outside,
                 bool& in_interval) {
  if (sigma < scan.warn_threshold || outside) {
    if (!in_interval) {
      scan.near_singular.push_back({t, t, sigma, t, pose, outside});
      in_interval = true;
    }
    SingularityInterval& iv = scan.near_singular.back();
    iv.t_end = t;
    iv.outside_workspace = iv.outside_workspace || outside;
    if (sigma < iv.sigma_min) {
      iv.sigma_min = sigma;
      iv.t_at_min = t;
      iv.pose_at_min = pose;
    }
  } else {
    in_interval = false;
  }
}

}  // namespace

Machine scaled_masses(const Machine& machine, double factor) {
  require(std::isfinite(factor) && factor > 0.0,
          fmt::format("scaled_masses: factor must be a finite number > 0, found {}", factor));
  Machine m = machine;
  for (double* mass :
       {&m.m_carriage, &m.m_rail, &m.m_slider, &m.m_link, &m.m_platform, &m.m_rotor}) {
    *mass *= factor;
  }
  return m;
}

void SimulationOptions::validate() const {
  require(std::isfinite(servo_rate_hz) && servo_rate_hz > 0.0,
          fmt::format("simulation: servo_rate_hz must be a finite number > 0, found {}",
                      servo_rate_hz));
  require(substeps >= 1, fmt::format("simulation: substeps must be >= 1, found {}", substeps));
  require(std::isfinite(duration) && duration >= 0.0,
          fmt::format("simulation: duration must be a finite number >= 0 s (0 = the path's), "
                      "found {}",
                      duration));
  for (int i = 0; i < 6; ++i) {
    require(!std::isnan(actuator_limit[i]) && actuator_limit[i] > 0.0,
            fmt::format("simulation: actuator_limit[{}] must be > 0 (inf = none), found {}", i,
                        actuator_limit[i]));
  }
  check_nonneg(sensors.encoder_resolution_theta, "sensors.encoder_resolution_theta");
  check_nonneg(sensors.encoder_resolution_d, "sensors.encoder_resolution_d");
  check_nonneg(sensors.noise_position, "sensors.noise_position");
  check_nonneg(sensors.noise_angle, "sensors.noise_angle");
  check_nonneg(sensors.noise_velocity, "sensors.noise_velocity");
  check_nonneg(sensors.noise_angular_velocity, "sensors.noise_angular_velocity");
  require(std::isfinite(spindle.xi_dot0) && std::isfinite(spindle.xi_ddot),
          "simulation: spindle xi_dot0 / xi_ddot must be finite");
  require(disturbance.allFinite(), "simulation: disturbance holds NaN or inf");
  require(record_every >= 1,
          fmt::format("simulation: record_every must be >= 1, found {}", record_every));
  require(std::isfinite(contour_search.window) && contour_search.window > 0.0 &&
              contour_search.samples >= 3 && contour_search.max_iterations >= 1,
          "simulation: contour_search needs window > 0, samples >= 3, max_iterations >= 1");
  require(std::isfinite(divergence_limit) && divergence_limit > 0.0,
          fmt::format("simulation: divergence_limit must be a finite number > 0 m, found {}",
                      divergence_limit));
  require(std::isfinite(singularity_scan_spacing) && singularity_scan_spacing > 0.0,
          fmt::format("simulation: singularity_scan_spacing must be a finite number > 0 s, "
                      "found {}",
                      singularity_scan_spacing));
}

SingularityScan scan_path_singularity(const Machine& machine, const ReferencePath& path,
                                      double spacing, double duration) {
  require(std::isfinite(spacing) && spacing > 0.0,
          fmt::format("scan_path_singularity: spacing must be a finite number > 0 s, found {}",
                      spacing));
  require(std::isfinite(duration) && duration > 0.0,
          fmt::format("scan_path_singularity: duration must be a finite number > 0 s, found {}",
                      duration));
  SingularityScan scan;
  scan.spacing = spacing;
  scan.warn_threshold = machine.singular_sigma_warn;
  const auto n = static_cast<std::size_t>(std::ceil(duration / spacing - 1e-9));
  scan.t.reserve(n + 1);
  scan.sigma_min.reserve(n + 1);
  scan.min_sigma = std::numeric_limits<double>::infinity();
  PkmKinematics k;
  bool in_interval = false;
  for (std::size_t i = 0; i <= n; ++i) {
    const double t = i == n ? duration : static_cast<double>(i) * spacing;
    const Vector6d pose = path.sample(t).pose();
    double sigma = 0.0;
    const bool outside = !check_pose(machine, pose).ok();
    if (!outside) {
      inverse_kinematics(machine, pose, k);
      jacobian_and_conditioning(machine, k);
      sigma = k.sigma_min;
    }
    scan.t.push_back(t);
    scan.sigma_min.push_back(sigma);
    if (sigma < scan.min_sigma) {
      scan.min_sigma = sigma;
      scan.t_at_min = t;
      scan.pose_at_min = pose;
    }
    note_sample(scan, t, sigma, pose, outside, in_interval);
  }
  return scan;
}

SampledLoopCheck sampled_loop_check(const ControlLawConfig& config, double T, bool one_tick_delay) {
  require(std::isfinite(T) && T > 0.0,
          fmt::format("sampled_loop_check: T must be a finite number > 0 s, found {}", T));
  config.validate();
  SampledLoopCheck c;
  if (config.mode == ControlMode::contour_lag) {
    const DiscreteController& k = config.linear;
    c.spectral_radius_position = error_loop_radius(k.Ad, k.Bd, k.Cd, k.Dd, 3, T, one_tick_delay);
  } else {
    const Matrix36d K = diagonal_pd_gain(config.kp_axial, config.kd_axial);
    c.spectral_radius_position = error_loop_radius(Eigen::MatrixXd(0, 0), Eigen::MatrixXd(0, 6),
                                                   Eigen::MatrixXd(3, 0), K, 3, T, one_tick_delay);
  }
  const Matrix36d Ko = diagonal_pd_gain(config.kp_orientation, config.kd_orientation);
  c.spectral_radius_orientation =
      error_loop_radius(Eigen::MatrixXd(0, 0), Eigen::MatrixXd(0, 6), Eigen::MatrixXd(3, 0), Ko, 3,
                        T, one_tick_delay);
  c.stable = c.spectral_radius_position < 1.0 && c.spectral_radius_orientation < 1.0;
  if (!c.stable) {
    c.message = fmt::format(
        "the sampled {} loop is unstable at T = {} s{} (spectral radius {:.6g}); raise the servo "
        "rate or lower the gains (diagonal PD needs K_d T < 2)",
        c.spectral_radius_position >= 1.0 ? "position" : "orientation", T,
        one_tick_delay ? " with a one-tick delay" : "",
        std::max(c.spectral_radius_position, c.spectral_radius_orientation));
  }
  return c;
}

const char* to_string(SimulationStatus s) {
  switch (s) {
    case SimulationStatus::completed:
      return "completed";
    case SimulationStatus::diverged:
      return "diverged";
    case SimulationStatus::controller_failed:
      return "controller_failed";
  }
  return "unknown";
}

namespace {

// Plant right-hand side: x_ddot from an evaluated model and the applied forces.
struct PlantRhs {
  const Machine& plant;
  const SimulationOptions& opt;
  PkmData data;

  Vector6d tau_ext(double t) const {
    Vector6d d = opt.disturbance;
    if (opt.disturbance_fn) d += opt.disturbance_fn(t);
    return d;
  }

  // Requires `data` evaluated at (x, xd) and time t.
  Vector6d accel(double t, const Vector6d& tau_qa) const {
    const Eigen::LLT<Matrix6d> llt(data.M);
    if (llt.info() != Eigen::Success) {
      throw NumericalError("simulate: the plant's M is not positive definite (Cholesky failed)");
    }
    Vector6d rhs = tau_ext(t) - data.h - data.g - data.tau_gyro;
    rhs.noalias() += data.kin.Jinv.transpose() * tau_qa;
    return llt.solve(rhs);
  }

  Vector6d eval_accel(double t, const Vector6d& x, const Vector6d& xd, const Vector6d& tau_qa) {
    evaluate_dynamics(plant, x, xd, opt.spindle.at(t), data);
    return accel(t, tau_qa);
  }
};

}  // namespace

SimulationResult simulate(const Machine& plant, ControlLaw& controller, const ReferencePath& path,
                          const SimulationOptions& opt) {
  opt.validate();
  plant.validate("simulation: plant");
  const double T = 1.0 / opt.servo_rate_hz;
  const double duration = opt.duration > 0.0 ? opt.duration : path.duration();
  const auto n_ticks = static_cast<std::size_t>(std::llround(duration * opt.servo_rate_hz));
  require(
      n_ticks >= 1,
      fmt::format("simulation: duration {} s is shorter than one servo tick ({} s)", duration, T));

  SimulationResult r;
  r.servo_rate_hz = opt.servo_rate_hz;
  r.substeps = opt.substeps;
  r.loop_check = sampled_loop_check(controller.config(), T, opt.computation_delay);
  if (opt.singularity_scan) {
    r.singularity = scan_path_singularity(plant, path, opt.singularity_scan_spacing, duration);
  }

  const PathSample ref0 = path.sample(0.0);
  Vector6d x = ref0.pose();
  Vector6d xd = ref0.pose_dot();
  {
    const PoseCheck pc = check_pose(plant, x);
    if (!pc.ok()) {
      PkmKinematics k;
      inverse_kinematics(plant, x, k);  // throws the detailed workspace error
    }
  }

  // Preallocated records.
  const std::size_t n_rec = (n_ticks + static_cast<std::size_t>(opt.record_every) - 1) /
                            static_cast<std::size_t>(opt.record_every);
  SimulationTrace& tr = r.trace;
  tr.t.reserve(n_rec);
  tr.x.reserve(n_rec);
  tr.x_ref.reserve(n_rec);
  tr.eps.reserve(n_rec);
  tr.contour_true.reserve(n_rec);
  tr.contour_estimated.reserve(n_rec);
  tr.lag.reserve(n_rec);
  tr.tau_x.reserve(n_rec);
  tr.tau_qa.reserve(n_rec);
  tr.tau_gyro.reserve(n_rec);
  tr.sigma_min.reserve(n_rec);
  tr.spindle_speed.reserve(n_rec);

  PlantRhs rhs{plant, opt, PkmData{}};
  std::mt19937_64 rng(opt.sensors.seed);
  std::normal_distribution<double> normal(0.0, 1.0);
  const SensorModel& sen = opt.sensors;
  const bool quantize = sen.encoder_resolution_theta > 0.0 || sen.encoder_resolution_d > 0.0;
  const bool noisy = sen.noise_position > 0.0 || sen.noise_angle > 0.0 ||
                     sen.noise_velocity > 0.0 || sen.noise_angular_velocity > 0.0;

  controller.reset();
  Vector6d tau_prev = Vector6d::Zero();
  Vector6d x_meas_prev = x;
  double t_closest = 0.0;
  double sum_sq = 0.0;
  std::size_t n_stats = 0;  // ticks whose contour error entered the statistics
  const double h = T / opt.substeps;

  std::size_t k = 0;
  try {
    for (; k < n_ticks; ++k) {
      const double t = static_cast<double>(k) * T;
      // 1. Plant at the tick start (RK4's first stage of the first substep).
      const SpindleState spin = opt.spindle.at(t);
      evaluate_dynamics(plant, x, xd, spin, rhs.data);

      // 2. Sensors.
      Vector6d x_meas = x, xd_meas = xd;
      if (quantize) {
        Vector6d dq = Vector6d::Zero();
        for (int i = 0; i < 6; ++i) {
          const double res = i < 3 ? sen.encoder_resolution_theta : sen.encoder_resolution_d;
          if (res > 0.0) dq[i] = res * std::round(rhs.data.kin.q_a[i] / res) - rhs.data.kin.q_a[i];
        }
        // q_meas = q_a + dq  =>  x_meas = x + J dq to first order (J^-1 dx = dq).
        const Eigen::PartialPivLU<Matrix6d> lu(rhs.data.kin.Jinv);
        x_meas += lu.solve(dq);
      }
      if (noisy) {
        for (int i = 0; i < 3; ++i) {
          x_meas[i] += sen.noise_position * normal(rng);
          x_meas[3 + i] += sen.noise_angle * normal(rng);
          xd_meas[i] += sen.noise_velocity * normal(rng);
          xd_meas[3 + i] += sen.noise_angular_velocity * normal(rng);
        }
      }
      if (sen.velocity == VelocityMeasurement::backward_difference && k > 0) {
        xd_meas = (x_meas - x_meas_prev) / T;
      }
      x_meas_prev = x_meas;

      // 3. The control law.
      const PathSample ref = path.sample(t);
      const ControlOutput& out = controller.update(ref, x_meas, xd_meas, spin, T);
      if (out.status != ControlStatus::ok && out.status != ControlStatus::near_singular) {
        r.status = SimulationStatus::controller_failed;
        r.message =
            fmt::format("the control law returned '{}' at t = {} s", to_string(out.status), t);
        break;
      }
      if (out.status == ControlStatus::near_singular) ++r.near_singular_ticks;
      if (out.timing_mismatch) ++r.timing_mismatch_ticks;

      // 4. Delay and actuator limits.
      Vector6d tau = opt.computation_delay && k > 0 ? tau_prev : out.tau_qa;
      tau_prev = out.tau_qa;
      bool clipped = false;
      for (int i = 0; i < 6; ++i) {
        r.peak_actuator[i] = std::max(r.peak_actuator[i], std::abs(tau[i]));
        if (std::abs(tau[i]) > opt.actuator_limit[i]) {
          tau[i] = std::copysign(opt.actuator_limit[i], tau[i]);
          ++r.saturated_ticks_per_joint[static_cast<std::size_t>(i)];
          clipped = true;
        }
      }
      if (clipped) ++r.saturated_ticks;

      // True contour error (from the previous closest parameter, advanced by one tick).
      const Eigen::Vector3d p = x.head<3>();
      ClosestPoint cp =
          closest_point(path, p, std::min(t_closest + T, duration), opt.contour_search);
      if (cp.status == ClosestPointStatus::window_edge) {
        ++r.contour_search_retries;
        cp = closest_point(path, p, t);
      }
      t_closest = cp.t;
      const double c_true = cp.distance;
      sum_sq += c_true * c_true;
      ++n_stats;
      if (c_true > r.max_contour_error_true) {
        r.max_contour_error_true = c_true;
        r.t_max_contour_error_true = t;
      }
      r.max_contour_error_estimated = std::max(r.max_contour_error_estimated, out.contour_estimate);
      r.max_lag_error = std::max(r.max_lag_error, out.lag_estimate);
      r.peak_task_force = std::max(r.peak_task_force, out.tau_x.head<3>().norm());
      const double euler_torque = out.tau_x.tail<3>().norm();
      const double gyro_torque = rhs.data.tau_gyro.tail<3>().norm();
      r.peak_task_torque = std::max(r.peak_task_torque, euler_torque);
      r.peak_gyro_torque = std::max(r.peak_gyro_torque, gyro_torque);
      if (euler_torque > 0.0) {
        r.gyro_to_control_torque_ratio =
            std::max(r.gyro_to_control_torque_ratio, gyro_torque / euler_torque);
      }
      if (k % static_cast<std::size_t>(opt.record_every) == 0) {
        jacobian_and_conditioning(plant, rhs.data.kin);
        tr.t.push_back(t);
        tr.x.push_back(x);
        tr.x_ref.push_back(ref.pose());
        tr.eps.push_back(out.eps);
        tr.contour_true.push_back(c_true);
        tr.contour_estimated.push_back(out.contour_estimate);
        tr.lag.push_back(out.lag_estimate);
        tr.tau_x.push_back(out.tau_x);
        tr.tau_qa.push_back(tau);
        tr.tau_gyro.push_back(rhs.data.tau_gyro.tail<3>());
        tr.sigma_min.push_back(rhs.data.kin.sigma_min);
        tr.spindle_speed.push_back(spin.xi_dot);
      }
      if (!(c_true <= opt.divergence_limit)) {
        r.status = SimulationStatus::diverged;
        r.message = fmt::format(
            "true contour error {:.6g} m exceeds the divergence limit {:.6g} m at t = {} s{}",
            c_true, opt.divergence_limit, t,
            r.loop_check.stable ? "" : fmt::format(" ({})", r.loop_check.message));
        break;
      }

      // 5. RK4 with the held forces.
      for (int s = 0; s < opt.substeps; ++s) {
        const double ts = t + s * h;
        const Vector6d a1 = s == 0 ? rhs.accel(ts, tau) : rhs.eval_accel(ts, x, xd, tau);
        const Vector6d x2 = x + 0.5 * h * xd, v2 = xd + 0.5 * h * a1;
        const Vector6d a2 = rhs.eval_accel(ts + 0.5 * h, x2, v2, tau);
        const Vector6d x3 = x + 0.5 * h * v2, v3 = xd + 0.5 * h * a2;
        const Vector6d a3 = rhs.eval_accel(ts + 0.5 * h, x3, v3, tau);
        const Vector6d x4 = x + h * v3, v4 = xd + h * a3;
        const Vector6d a4 = rhs.eval_accel(ts + h, x4, v4, tau);
        x += (h / 6.0) * (xd + 2.0 * v2 + 2.0 * v3 + v4);
        xd += (h / 6.0) * (a1 + 2.0 * a2 + 2.0 * a3 + a4);
      }
      if (!x.allFinite() || !xd.allFinite()) {
        r.status = SimulationStatus::diverged;
        r.message = fmt::format("the plant state became NaN/inf at t = {} s", t + T);
        ++k;
        break;
      }
    }
  } catch (const InputError& e) {
    // The plant left its workspace (or a stage state became non-finite): a result, not bad input.
    r.status = SimulationStatus::diverged;
    r.message = fmt::format("the plant left its workspace at t = {} s: {}",
                            static_cast<double>(k) * T, e.what());
  }
  r.ticks = k;
  r.duration_s = static_cast<double>(k) * T;
  r.rms_contour_error_true = n_stats > 0 ? std::sqrt(sum_sq / static_cast<double>(n_stats)) : 0.0;
  return r;
}

}  // namespace ccs
