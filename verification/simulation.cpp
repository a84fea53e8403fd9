#include "verification/simulation.h"

#include <fmt/format.h>

#include <Eigen/Eigenvalues>
#include <Eigen/LU>
#include <cmath>
#include <limits>
#include <random>

#include "plant_models/errors.h"
#include "plant_models/pkm_dynamics.h"
#include "plant_models/stability.h"
#include "plant_models/state_space.h"

namespace ccs {

namespace {

void require(bool ok, const std::string& message) {
  if (!ok) throw InputError(message);
}

void check_nonneg(double v, const char* name) {
  require(std::isfinite(v) && v >= 0.0,
          fmt::format("simulation: {} must be a finite number >= 0, found {}", name, v));
}

// The sampled error loop of n axes: plant e_ddot = -G a - D e_dot (a = u, or a first-order lag
// of u) under a zero-order hold of period T; the drive measures S e and S e_dot (or, with
// `differentiated`, the backward difference (S e_k - S e_k-1) / T), y = [S e; rate]; the
// discrete controller x_K+ = Ak x_K + Bk y, u = Ck x_K + Dk y; with `delay` the plant sees last
// tick's u. Returns the stability of the closed loop by the project's rule (balanced dgeev).
Stability error_loop_stability(const Eigen::MatrixXd& G, const Eigen::MatrixXd& D,
                               const Eigen::MatrixXd& S, double lag, bool differentiated,
                               const Eigen::MatrixXd& Ak, const Eigen::MatrixXd& Bk,
                               const Eigen::MatrixXd& Ck, const Eigen::MatrixXd& Dk, double T,
                               bool delay) {
  const Eigen::Index n = G.rows();
  const Eigen::Index nc = lag > 0.0 ? 3 * n : 2 * n;
  StateSpace c;
  c.A = Eigen::MatrixXd::Zero(nc, nc);
  c.B = Eigen::MatrixXd::Zero(nc, n);
  c.A.block(0, n, n, n).setIdentity();
  c.A.block(n, n, n, n) = -D;
  if (lag > 0.0) {
    c.A.block(n, 2 * n, n, n) = -G;
    c.A.block(2 * n, 2 * n, n, n) = -Eigen::MatrixXd::Identity(n, n) / lag;
    c.B.block(2 * n, 0, n, n) = Eigen::MatrixXd::Identity(n, n) / lag;
  } else {
    c.B.block(n, 0, n, n) = -G;
  }
  c.C = Eigen::MatrixXd::Identity(2 * n, nc);
  c.D = Eigen::MatrixXd::Zero(2 * n, n);
  const StateSpace d = discretize_zoh(c, T);
  // The discrete plant the controller sees: states x_p (and e_prev), output y.
  const Eigen::Index np = differentiated ? nc + n : nc;
  Eigen::MatrixXd Ap = Eigen::MatrixXd::Zero(np, np), Bp = Eigen::MatrixXd::Zero(np, n),
                  Cy = Eigen::MatrixXd::Zero(2 * n, np);
  Ap.topLeftCorner(nc, nc) = d.A;
  Bp.topRows(nc) = d.B;
  Cy.block(0, 0, n, n) = S;
  if (differentiated) {
    Ap.block(nc, 0, n, n).setIdentity();  // e_prev+ = e
    Cy.block(n, 0, n, n) = S / T;
    Cy.block(n, nc, n, n) = -S / T;
  } else {
    Cy.block(n, n, n, n) = S;
  }
  const Eigen::Index nk = Ak.rows();
  if (!delay) {
    Eigen::MatrixXd A(np + nk, np + nk);
    A.topLeftCorner(np, np) = Ap + Bp * Dk * Cy;
    A.topRightCorner(np, nk) = Bp * Ck;
    A.bottomLeftCorner(nk, np) = Bk * Cy;
    A.bottomRightCorner(nk, nk) = Ak;
    return discrete_stability(A);
  }
  // States [x_p; u_prev; x_K].
  Eigen::MatrixXd A = Eigen::MatrixXd::Zero(np + n + nk, np + n + nk);
  A.block(0, 0, np, np) = Ap;
  A.block(0, np, np, n) = Bp;
  A.block(np, 0, n, np) = Dk * Cy;
  A.block(np, np + n, n, nk) = Ck;
  A.block(np + n, 0, nk, np) = Bk * Cy;
  A.block(np + n, np + n, nk, nk) = Ak;
  return discrete_stability(A);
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

bool PlantImperfections::ideal() const {
  return joint_offset.isZero(0.0) && spindle_speed_factor == 1.0 && viscous_friction.isZero(0.0) &&
         coulomb_friction.isZero(0.0) && actuator_lag_s == 0.0 && payload_kg == 0.0 &&
         !sensor_model;
}

void SimulationOptions::validate() const {
  const PlantImperfections& im = imperfections;
  require(im.joint_offset.allFinite(), "simulation: imperfections.joint_offset holds NaN or inf");
  require(std::isfinite(im.spindle_speed_factor) && im.spindle_speed_factor >= 0.0,
          fmt::format("simulation: imperfections.spindle_speed_factor must be a finite number >= "
                      "0, found {}",
                      im.spindle_speed_factor));
  for (int i = 0; i < 6; ++i) {
    check_nonneg(im.viscous_friction[i], "imperfections.viscous_friction");
    check_nonneg(im.coulomb_friction[i], "imperfections.coulomb_friction");
  }
  check_nonneg(im.actuator_lag_s, "imperfections.actuator_lag_s");
  check_nonneg(im.payload_kg, "imperfections.payload_kg");
  require(im.sensor_model || im.joint_offset.isZero(0.0),
          "simulation: imperfections.joint_offset needs a sensor_model (the encoders are read "
          "through the model's forward kinematics)");
  if (im.sensor_model) im.sensor_model->validate("simulation: sensor model");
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
  check_nonneg(sensors.encoder_noise_theta, "sensors.encoder_noise_theta");
  check_nonneg(sensors.encoder_noise_d, "sensors.encoder_noise_d");
  check_nonneg(sensors.noise_position, "sensors.noise_position");
  check_nonneg(sensors.noise_angle, "sensors.noise_angle");
  check_nonneg(sensors.noise_velocity, "sensors.noise_velocity");
  check_nonneg(sensors.noise_angular_velocity, "sensors.noise_angular_velocity");
  require(std::isfinite(spindle.xi_dot0) && std::isfinite(spindle.xi_ddot),
          "simulation: spindle xi_dot0 / xi_ddot must be finite");
  require(disturbance.allFinite(), "simulation: disturbance holds NaN or inf");
  require(initial_offset.allFinite(), "simulation: initial_offset holds NaN or inf");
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

SampledLoopCheck sampled_loop_check(const ControlLawConfig& config, double T, bool one_tick_delay,
                                    const LoopModel& model) {
  require(std::isfinite(T) && T > 0.0,
          fmt::format("sampled_loop_check: T must be a finite number > 0 s, found {}", T));
  require(model.G.allFinite() && model.D.allFinite() && model.S.allFinite() &&
              std::isfinite(model.actuator_lag_s) && model.actuator_lag_s >= 0.0,
          "sampled_loop_check: the loop model holds NaN/inf or a negative actuator lag");
  config.validate();
  // The position controller on y = [eps; eps_dot] and the Euler-angle PD on [eta; eta_dot].
  Eigen::MatrixXd Ak, Bk, Ck, Dk;
  if (config.mode == ControlMode::contour_lag) {
    const DiscreteController& k = config.linear;
    Ak = k.Ad, Bk = k.Bd, Ck = k.Cd, Dk = k.Dd;
  } else {
    Ak.resize(0, 0), Bk.resize(0, 6), Ck.resize(3, 0);
    Dk = diagonal_pd_gain(config.kp_axial, config.kd_axial);
  }
  const Eigen::MatrixXd Ko = diagonal_pd_gain(config.kp_orientation, config.kd_orientation);
  const Eigen::MatrixXd I3 = Eigen::MatrixXd::Identity(3, 3);
  const double lag = model.actuator_lag_s;
  SampledLoopCheck c;
  const bool diff = model.differentiated_velocity;
  const Stability pos = error_loop_stability(I3, model.D.topLeftCorner<3, 3>(), I3, lag, diff, Ak,
                                             Bk, Ck, Dk, T, one_tick_delay);
  const Stability ori = error_loop_stability(I3, model.D.bottomRightCorner<3, 3>(), I3, lag, diff,
                                             Eigen::MatrixXd(0, 0), Eigen::MatrixXd(0, 6),
                                             Eigen::MatrixXd(3, 0), Ko, T, one_tick_delay);
  c.spectral_radius_position = pos.abscissa;
  c.spectral_radius_orientation = ori.abscissa;
  // The coupled loop: e = [eps; eta], y = [eps; eta; eps_dot; eta_dot], u = [v; v_eta].
  const Eigen::Index nk = Ak.rows();
  Eigen::MatrixXd Sp = Eigen::MatrixXd::Zero(6, 12), So = Eigen::MatrixXd::Zero(6, 12);
  for (int i = 0; i < 3; ++i) {
    Sp(i, i) = Sp(3 + i, 6 + i) = 1.0;
    So(i, 3 + i) = So(3 + i, 9 + i) = 1.0;
  }
  Eigen::MatrixXd Bc = Bk * Sp, Cc = Eigen::MatrixXd::Zero(6, nk), Dc(6, 12);
  Cc.topRows(3) = Ck;
  Dc << Dk * Sp, Ko * So;
  const Stability all =
      error_loop_stability(model.G, model.D, model.S, lag, diff, Ak, Bc, Cc, Dc, T, one_tick_delay);
  // The nominal loops (G = I: the machine as the controller models it) must be stable too: a
  // loop that is stable only because this machine happens to be heavier is no verdict.
  c.spectral_radius = std::max({pos.abscissa, ori.abscissa, all.abscissa});
  c.stable = pos.stable() && ori.stable() && all.stable();
  if (!c.stable) {
    const char* which = !pos.stable()   ? "position"
                        : !ori.stable() ? "orientation"
                                        : "coupled (plant/model mismatch)";
    const double rho = !pos.stable() ? pos.abscissa : !ori.stable() ? ori.abscissa : all.abscissa;
    std::string modelled = fmt::format("T = {:.6g} s", T);
    if (one_tick_delay) modelled += ", a one-tick computation delay";
    if (lag > 0.0) modelled += fmt::format(", an actuator lag of {:.3g} s", lag);
    if (diff) modelled += ", the velocity by backward difference";
    // The bound K_d T < 2 holds for the diagonal PD without delay and lag only.
    const bool plain = !one_tick_delay && lag == 0.0 && !diff;
    c.message = fmt::format(
        "the sampled {} loop is {} with {} (spectral radius {:.6g}{}); raise the servo rate or "
        "lower the gains{}",
        which, rho >= 1.0 ? "unstable" : "marginal (within the stability margin of |z| = 1)",
        modelled, rho, rho >= 1.0 ? "" : ", see plant_models/stability.h",
        plain ? " (a diagonal PD without delay needs 0 < K_p T^2 / 2 < K_d T < 2)"
              : " (the delay, the lag and a differentiated velocity lower the ideal loop's bound "
                "K_d T < 2)");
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
  // The drive's force over the current tick: command + (start - command) exp(-(t - t_k) / lag),
  // at the stage times t = t_k + j h / 2 (j = 0 .. 2 substeps), whose decay factors
  // exp(-j h / (2 lag)) are the same every tick: computed once (set_lag_decay()), which saves
  // a tick five exp calls (about 2 % of a campaign draw's time, perf).
  Vector6d command = Vector6d::Zero(), start = Vector6d::Zero();
  std::vector<double> lag_decay{};  // by half-step j; empty without a lag

  void set_lag_decay(double h, int substeps) {
    const double lag = opt.imperfections.actuator_lag_s;
    lag_decay.clear();
    if (lag <= 0.0) return;
    for (int j = 0; j <= 2 * substeps; ++j) lag_decay.push_back(std::exp(-(j * (0.5 * h)) / lag));
  }

  Vector6d tau_ext(double t) const {
    Vector6d d = opt.disturbance;
    if (opt.disturbance_fn) d += opt.disturbance_fn(t);
    return d;
  }

  SpindleState spindle(double t) const {
    SpindleState s = opt.spindle.at(t);
    s.xi_dot *= opt.imperfections.spindle_speed_factor;
    s.xi_ddot *= opt.imperfections.spindle_speed_factor;
    return s;
  }

  // The force at the stage time t_k + j h / 2.
  Vector6d applied(int j) const {
    if (lag_decay.empty()) return command;
    return command + (start - command) * lag_decay[static_cast<std::size_t>(j)];
  }

  // Requires `data` evaluated at (x, xd) and time t = t_k + j h / 2.
  Vector6d accel(double t, int j, const Vector6d& xd) {
    const PlantImperfections& im = opt.imperfections;
    if (im.payload_kg > 0.0) {
      data.M.topLeftCorner<3, 3>().diagonal().array() += im.payload_kg;
      data.g(2) += im.payload_kg * plant.gravity;
    }
    if (!spd_inverse(data.M, m_inv)) {
      throw NumericalError("simulate: the plant's M is not positive definite (Cholesky failed)");
    }
    return frozen_accel(t, j, xd);
  }

  // x_ddot at (t, xd), t = t_k + j h / 2, with M, h, g, tau_gyro and J^-1 of the last accel()
  // (the pose and velocity of that evaluation): the applied force, friction and disturbance at
  // (t, xd) exactly.
  Vector6d frozen_accel(double t, int j, const Vector6d& xd) {
    const PlantImperfections& im = opt.imperfections;
    Vector6d tau_qa = applied(j);
    if (has_friction) {
      const Vector6d qd = data.kin.Jinv * xd;
      for (int i = 0; i < 6; ++i)
        tau_qa[i] -=
            im.viscous_friction[i] * qd[i] +
            im.coulomb_friction[i] * std::tanh(qd[i] / PlantImperfections::kCoulombSmoothing);
    }
    Vector6d rhs = tau_ext(t) - data.h - data.g - data.tau_gyro;
    rhs.noalias() += data.kin.Jinv.transpose() * tau_qa;
    return solve_m(rhs);
  }

  // M^-1 b with M^-1 formed once per evaluation of M (spd_inverse(): M = L L^T, M^-1 = L^-T
  // L^-1): the four RK4 stages of a tick then each take a 6 x 6 product, whose rows
  // are independent, instead of two triangular solves, whose every element waits on the one
  // before (Eigen's LLT solve, four per tick, was 10.6 % of the default spec's run time by
  // perf). M is symmetric positive definite with a condition number of ~1e5 here: the explicit
  // inverse costs ~cond eps relative, far below the integration error the step-halving check
  // measures.
  Vector6d solve_m(const Vector6d& b) const { return m_inv * b; }

  Vector6d eval_accel(double t, int j, const Vector6d& x, const Vector6d& xd) {
    evaluate_dynamics(plant, x, xd, spindle(t), data, anchor);
    return accel(t, j, xd);
  }

  // The plant's pose levels along its trajectory take their trig and joint angles from here
  // (KinematicsAnchor: to an ulp of libm's, three sincos and three atan2 less a tick).
  KinematicsAnchor anchor{};

  bool has_friction = false;
  // M^-1 of the last factorization (NaN before the first: a stage without one shows at once).
  Matrix6d m_inv = Matrix6d::Constant(std::numeric_limits<double>::quiet_NaN());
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
  {
    LoopModel lm;
    lm.actuator_lag_s = opt.imperfections.actuator_lag_s;
    lm.differentiated_velocity = opt.sensors.velocity == VelocityMeasurement::backward_difference;
    r.loop_check = sampled_loop_check(controller.config(), T, opt.computation_delay, lm);
  }
  if (opt.singularity_scan) {
    r.singularity = scan_path_singularity(plant, path, opt.singularity_scan_spacing, duration);
  }

  const PathSample ref0 = path.sample(0.0);
  Vector6d x = ref0.pose() + opt.initial_offset;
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
  tr.lag_true.reserve(n_rec);
  tr.tau_x.reserve(n_rec);
  tr.tau_qa.reserve(n_rec);
  tr.tau_gyro.reserve(n_rec);
  tr.sigma_min.reserve(n_rec);
  tr.spindle_speed.reserve(n_rec);

  PlantRhs rhs{plant, opt, PkmData{}};
  const PlantImperfections& im = opt.imperfections;
  rhs.has_friction = im.viscous_friction.any() || im.coulomb_friction.any();
  // The drive's own view of the machine: the pose from the joints by the model's kinematics.
  const Machine* sensor_model = im.sensor_model ? &*im.sensor_model : nullptr;
  // The model's pose level at the measured pose, computed by the FK in the control law's own
  // workspace, which the law then uses in place (ControlLaw::kinematics_workspace()). The FK
  // only writes it, and nothing reads it after the law in the same tick.
  PkmKinematics& model_kin = controller.kinematics_workspace();
  FkChord fk_chord;  // J at the last pose read, for the next read and the pose rates
  // Warm start of the forward kinematics: the last three measured poses extrapolated by the
  // parabola through them, about jerk dt^3 from the answer, so that the first chord step is
  // mostly within the 1e-12 m tolerance and ends the iteration (the line through the last two
  // is about a dt^2 ~ 4e-10 m away and needs a second step: on bench/short_verification.toml
  // 1.08 instead of 2.0 chord steps per reading, callgrind's call counts), or the pose itself
  // where that leaves the workspace. The start pose stands for the missing earlier ones.
  // With encoder noise or quantization the measured poses jump by J dq from tick to tick (up to
  // 1.3 urad of the platform's angles for the default campaign's 2 nm and 16 nrad, J^-1 being
  // badly conditioned), and the parabola through them
  // would carry about 4.4 times that: so it runs through the poses without their encoder error,
  // x_meas - J dq (smooth to O(dq^2)), and the guess adds this tick's J dq, which the simulation
  // knows. The guess decides how many chord steps the FK takes, and where it converges only
  // within the FK's 1e-12 tolerance (which, under quantization, can flip a count a few ticks
  // later: a 2 s run's max contour error moved by 6e-4 relative).
  Vector6d x_fk = x, x_fk_prev = x, x_fk_prev2 = x;
  std::mt19937_64 rng(opt.sensors.seed);
  std::normal_distribution<double> normal(0.0, 1.0);
  const SensorModel& sen = opt.sensors;
  const bool encoder_noise = sen.encoder_noise_theta > 0.0 || sen.encoder_noise_d > 0.0;
  const bool quantize = sen.encoder_resolution_theta > 0.0 || sen.encoder_resolution_d > 0.0;
  const bool encoder_error = quantize || encoder_noise;  // the readings are not q_a + offset
  // The encoder reading's error q_meas - q_a - joint_offset: noise, then the counts.
  const auto add_encoder_error = [&](Vector6d& q) {
    if (encoder_noise) {
      for (int i = 0; i < 6; ++i) {
        const double sd = i < 3 ? sen.encoder_noise_theta : sen.encoder_noise_d;
        if (sd > 0.0) q[i] += sd * normal(rng);
      }
    }
    for (int i = 0; i < 6; ++i) {
      const double res = i < 3 ? sen.encoder_resolution_theta : sen.encoder_resolution_d;
      if (res > 0.0) q[i] = res * std::round(q[i] / res);
    }
  };
  const bool noisy = sen.noise_position > 0.0 || sen.noise_angle > 0.0 ||
                     sen.noise_velocity > 0.0 || sen.noise_angular_velocity > 0.0;

  controller.reset();
  Vector6d tau_prev = Vector6d::Zero();
  Vector6d x_meas_prev = x;
  double t_closest = 0.0;
  double sum_sq = 0.0;
  std::size_t n_stats = 0;  // ticks whose contour error entered the statistics
  const double h = T / opt.substeps;
  const bool frozen = opt.integrator == PlantIntegrator::rk4_frozen_model;
  // The reference's and the closest-point tracking's path samples take their trig from anchors
  // along the run (PathAnchor: to an ulp of libm's, three sincos less a sample).
  PathAnchor reference_anchor, closest_anchor;
  const ReferenceTicks* ticks = opt.reference_ticks.get();
  if (ticks && !(ticks->servo_rate_hz == opt.servo_rate_hz && ticks->ticks.size() >= n_ticks &&
                 ticks->path.identical(path)))
    ticks = nullptr;
  PathSample ref_read;  // the sample read here when there is no table
  rhs.set_lag_decay(h, opt.substeps);

  std::size_t k = 0;
  try {
    for (; k < n_ticks; ++k) {
      const double t = static_cast<double>(k) * T;
      // 1. Plant at the tick start (RK4's first stage of the first substep).
      const SpindleState spin = opt.spindle.at(t);  // what the controller is told
      evaluate_dynamics(plant, x, xd, rhs.spindle(t), rhs.data, rhs.anchor);

      // 2. Sensors.
      Vector6d x_meas = x, xd_meas = xd;
      if (sensor_model) {
        // q_meas = q_a + offset (+ noise, quantization); x_meas = FK_model(q_meas), and the
        // velocity the model's Jacobian gives for the true joint rates.
        const Vector6d q_exact = rhs.data.kin.q_a + im.joint_offset;
        Vector6d q = q_exact;
        add_encoder_error(q);
        const Vector6d dq = q - q_exact;
        const Vector6d qd = rhs.data.kin.Jinv * xd;
        try {
          // model_kin: the model's pose level at x_meas, from the last Newton iteration.
          Vector6d guess = 3.0 * (x_fk - x_fk_prev) + x_fk_prev2;
          if (encoder_error && fk_chord.valid)
            guess.noalias() += fk_chord.J * dq;  // J at the last pose read
          x_meas =
              forward_kinematics(*sensor_model, q, guess, x_fk, FkOptions{}, model_kin, fk_chord).x;
        } catch (const std::exception& e) {  // NumericalError, or InputError (guess outside)
          r.status = SimulationStatus::controller_failed;
          r.message = fmt::format(
              "the drive's forward kinematics (controller's model) found no pose for the "
              "measured joints at t = {} s: {}",
              t, e.what());
          break;
        }
        x_fk_prev2 = x_fk_prev;
        x_fk_prev = x_fk;
        x_fk = x_meas;
        if (encoder_error && fk_chord.valid)
          x_fk.noalias() -= fk_chord.J * dq;  // J at x_meas (also on the first tick)
        xd_meas = fk_chord.valid
                      ? Vector6d(fk_chord.J * qd)
                      : Vector6d(Eigen::PartialPivLU<Matrix6d>(model_kin.Jinv).solve(qd));
      } else if (encoder_error) {
        Vector6d q = rhs.data.kin.q_a;
        add_encoder_error(q);
        const Vector6d dq = q - rhs.data.kin.q_a;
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
      const FrenetFrame* ref_frame = nullptr;
      if (ticks) {
        ref_frame = &ticks->ticks[k].frame;
      } else {
        ref_read = path.sample(t, reference_anchor);
      }
      const PathSample& ref = ticks ? ticks->ticks[k].sample : ref_read;
      // The drive has just evaluated the model's kinematics at x_meas (unless noise moved it):
      // the control law uses them if its model is that sensor model (it checks).
      ModelKinematicsAtPose known;
      if (sensor_model) known = {sensor_model, &model_kin, &fk_chord};
      const ControlOutput& out = controller.update(ref, x_meas, xd_meas, spin, T, known, ref_frame);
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

      // True contour error (from the previous closest parameter, advanced by one tick): Newton
      // from there when it converges inside the window (closest_point() ends the same way when
      // its best sample is that parameter, as it is tick after tick), else the windowed search.
      const Eigen::Vector3d p = x.head<3>();
      const double t_track = std::min(t_closest + T, duration);
      const std::optional<ClosestPoint> tracked =
          track_closest_point(path, p, t_track, opt.contour_search.window, 8, &closest_anchor);
      ClosestPoint cp = tracked ? *tracked : closest_point(path, p, t_track, opt.contour_search);
      if (cp.status == ClosestPointStatus::window_edge) {
        ++r.contour_search_retries;
        cp = closest_point(path, p, t);
        // Still at an edge: the distance is to a path point, an upper bound of the true
        // contour error; counted and reported, not taken silently.
        if (cp.status == ClosestPointStatus::window_edge) ++r.contour_search_failures;
      }
      t_closest = cp.t;
      const double c_true = cp.distance;
      const double lag_true = (ref.p - cp.point).norm();
      r.max_lag_error_true = std::max(r.max_lag_error_true, lag_true);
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
        tr.lag_true.push_back(lag_true);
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

      // 5. RK4 with the held command (through the drive's lag, if any).
      rhs.command = tau;
      if (k == 0) rhs.start = tau;  // the drives hold the machine on the path at t = 0
      for (int s = 0; s < opt.substeps; ++s) {
        const double ts = t + s * h;
        const Vector6d a1 = s == 0 ? rhs.accel(ts, 0, xd) : rhs.eval_accel(ts, 2 * s, x, xd);
        // rk4_frozen_model: the model's coefficients from the step's start at every stage, the
        // force's time course exact (see PlantIntegrator). j: the stage time in half-steps.
        const auto stage = [&](double ti, int j, const Vector6d& xi, const Vector6d& vi) {
          return frozen ? rhs.frozen_accel(ti, j, vi) : rhs.eval_accel(ti, j, xi, vi);
        };
        const Vector6d x2 = x + 0.5 * h * xd, v2 = xd + 0.5 * h * a1;
        const Vector6d a2 = stage(ts + 0.5 * h, 2 * s + 1, x2, v2);
        const Vector6d x3 = x + 0.5 * h * v2, v3 = xd + 0.5 * h * a2;
        const Vector6d a3 = stage(ts + 0.5 * h, 2 * s + 1, x3, v3);
        const Vector6d x4 = x + h * v3, v4 = xd + h * a3;
        const Vector6d a4 = stage(ts + h, 2 * s + 2, x4, v4);
        x += (h / 6.0) * (xd + 2.0 * v2 + 2.0 * v3 + v4);
        xd += (h / 6.0) * (a1 + 2.0 * a2 + 2.0 * a3 + a4);
      }
      rhs.start = rhs.applied(2 * opt.substeps);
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
