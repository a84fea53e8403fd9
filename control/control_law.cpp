#include "control/control_law.h"

#include <fmt/format.h>

#include <Eigen/LU>
#include <cmath>
#include <limits>

#include "plant_models/errors.h"
#include "plant_models/pkm_dynamics.h"
#include "support/hypot.h"
#include "trajectories/contour_error.h"

namespace ccs {

namespace {

void check_shape(const Eigen::MatrixXd& M, Eigen::Index rows, Eigen::Index cols,
                 const std::string& what, const char* name) {
  if (M.rows() != rows || M.cols() != cols) {
    throw InputError(
        fmt::format("{}: incompatible dimensions of {}; expected ({}, {}) but found "
                    "({}, {})",
                    what, name, rows, cols, M.rows(), M.cols()));
  }
  if (!M.allFinite()) throw InputError(fmt::format("{}: {} holds NaN or inf", what, name));
}

void check_gain_vector(const Eigen::Vector3d& v, const char* name) {
  for (int i = 0; i < 3; ++i) {
    if (!std::isfinite(v[i]) || v[i] < 0.0) {
      throw InputError(
          fmt::format("control law: {}[{}] must be a finite number >= 0, found {}", name, i, v[i]));
    }
  }
}

Eigen::MatrixXd from_row_major(const double* a, int rows, int cols) {
  Eigen::MatrixXd M(rows, cols);
  for (int i = 0; i < rows; ++i) {
    for (int j = 0; j < cols; ++j) M(i, j) = a[i * cols + j];
  }
  return M;
}

}  // namespace

Matrix36d table_ii_k1() {
  return diagonal_pd_gain(Eigen::Vector3d(2e6, 10e6, 10e6), Eigen::Vector3d(1e4, 5e4, 5e4));
}

Matrix36d diagonal_pd_gain(const Eigen::Vector3d& kp, const Eigen::Vector3d& kd) {
  Matrix36d K = Matrix36d::Zero();
  K.leftCols<3>() = kp.asDiagonal();
  K.rightCols<3>() = kd.asDiagonal();
  return K;
}

DiscreteController DiscreteController::static_gain(const Matrix36d& K) {
  DiscreteController c;
  c.Ad.resize(0, 0);
  c.Bd.resize(0, 6);
  c.Cd.resize(3, 0);
  c.Dd = K;
  c.sample_time = 0.0;
  return c;
}

DiscreteController DiscreteController::from_state_space(const StateSpace& discrete,
                                                        double sample_time) {
  DiscreteController c{discrete.A, discrete.B, discrete.C, discrete.D, sample_time};
  c.validate("control law: discrete K*");
  return c;
}

DiscreteController DiscreteController::from_arrays(int nx, int nu, int ny, const double* Ad,
                                                   const double* Bd, const double* Cd,
                                                   const double* Dd, double sample_time) {
  const std::string what = "control law: gains arrays";
  if (nu != 3 || ny != 6) {
    throw InputError(fmt::format(
        "{}: incompatible dimensions of K*; expected NU = 3, NY = 6 (u = K [eps; eps_dot]) but "
        "found NU = {}, NY = {}",
        what, nu, ny));
  }
  if (nx < 0) throw InputError(fmt::format("{}: NX must be >= 0, found {}", what, nx));
  if (Dd == nullptr) throw InputError(fmt::format("{}: Dd is null", what));
  if (nx > 0 && (Ad == nullptr || Bd == nullptr || Cd == nullptr)) {
    throw InputError(fmt::format("{}: NX = {} but Ad, Bd or Cd is null", what, nx));
  }
  DiscreteController c;
  c.Ad = nx > 0 ? from_row_major(Ad, nx, nx) : Eigen::MatrixXd(0, 0);
  c.Bd = nx > 0 ? from_row_major(Bd, nx, ny) : Eigen::MatrixXd(0, ny);
  c.Cd = nx > 0 ? from_row_major(Cd, nu, nx) : Eigen::MatrixXd(nu, 0);
  c.Dd = from_row_major(Dd, nu, ny);
  c.sample_time = sample_time;
  c.validate(what);
  return c;
}

void DiscreteController::validate(const std::string& what) const {
  const Eigen::Index n = Ad.rows();
  check_shape(Ad, n, n, what, "Ad");
  check_shape(Bd, n, 6, what, "Bd");
  check_shape(Cd, 3, n, what, "Cd");
  check_shape(Dd, 3, 6, what, "Dd");
  if (!std::isfinite(sample_time) || sample_time < 0.0) {
    throw InputError(
        fmt::format("{}: sample_time must be a finite number >= 0 s, found {}", what, sample_time));
  }
  if (n > 0 && sample_time == 0.0) {
    throw InputError(fmt::format(
        "{}: a dynamic controller ({} states) needs the sample time its discrete matrices were "
        "made for, found 0",
        what, n));
  }
}

const char* to_string(ControlMode m) {
  switch (m) {
    case ControlMode::contour_lag:
      return "contour_lag";
    case ControlMode::axial:
      return "axial";
  }
  return "unknown";
}

const char* to_string(ContourEstimate e) {
  switch (e) {
    case ContourEstimate::circular:
      return "circular";
    case ContourEstimate::frame_projection:
      return "frame_projection";
  }
  return "unknown";
}

const char* to_string(ControlStatus s) {
  switch (s) {
    case ControlStatus::ok:
      return "ok";
    case ControlStatus::near_singular:
      return "near_singular";
    case ControlStatus::singular:
      return "singular";
    case ControlStatus::invalid_measurement:
      return "invalid_measurement";
    case ControlStatus::outside_workspace:
      return "outside_workspace";
  }
  return "unknown";
}

void ControlLawConfig::validate() const {
  linear.validate();
  check_gain_vector(kp_orientation, "kp_orientation");
  check_gain_vector(kd_orientation, "kd_orientation");
  check_gain_vector(kp_axial, "kp_axial");
  check_gain_vector(kd_axial, "kd_axial");
}

ControlLaw::ControlLaw(const Machine& model, const ControlLawConfig& config)
    : model_(model), config_(config) {
  model_.validate("control law: model");
  config_.validate();
  Dd_ = config_.linear.Dd;
  xk_ = Eigen::VectorXd::Zero(config_.linear.n_states());
  xk_next_ = Eigen::VectorXd::Zero(config_.linear.n_states());
  reset();
}

ControlLaw::ControlLaw(const Machine& model, ControlLawConfig config, int nx, int nu, int ny,
                       const double* Ad, const double* Bd, const double* Cd, const double* Dd,
                       double sample_time)
    : ControlLaw(model, [&] {
        config.linear = DiscreteController::from_arrays(nx, nu, ny, Ad, Bd, Cd, Dd, sample_time);
        return config;
      }()) {}

void ControlLaw::reset() noexcept {
  xk_.setZero();
  xk_next_.setZero();
  out_ = ControlOutput{};
}

void ControlLaw::fail(ControlStatus s) noexcept {
  out_.status = s;
  out_.tau_qa.setZero();
}

const ControlOutput& ControlLaw::update(const PathSample& ref, const Vector6d& x,
                                        const Vector6d& xdot, const SpindleState& spindle,
                                        double dt) noexcept {
  return update(ref, x, xdot, spindle, dt, ModelKinematicsAtPose{});
}

const ControlOutput& ControlLaw::update(const PathSample& ref, const Vector6d& x,
                                        const Vector6d& xdot, const SpindleState& spindle,
                                        double dt, const ModelKinematicsAtPose& known,
                                        const FrenetFrame* ref_frame) noexcept {
  ControlOutput& o = out_;
  o.status = ControlStatus::ok;
  const DiscreteController& lin = config_.linear;
  o.timing_mismatch =
      !lin.is_static() && !(std::abs(dt - lin.sample_time) <= 1e-6 * lin.sample_time);
  if (!x.allFinite() || !xdot.allFinite() || !std::isfinite(spindle.xi_dot) ||
      !std::isfinite(spindle.xi_ddot) || !ref.p.allFinite() || !ref.v.allFinite() ||
      !ref.a.allFinite() || !ref.j.allFinite() || !ref.snap.allFinite() || !ref.euler.allFinite() ||
      !ref.euler_dot.allFinite() || !ref.euler_ddot.allFinite()) {
    fail(ControlStatus::invalid_measurement);
    return o;
  }
  // The model's pose level at x from the caller (its inverse kinematics succeeded there, so x
  // is inside the workspace), or computed here.
  const bool known_pose = known.model != nullptr && known.pose != nullptr &&
                          known.chord != nullptr && known.chord->valid && *known.model == model_ &&
                          known.pose->x == x;
  if (!known_pose && !check_pose(model_, x).ok()) {  // evaluate() would throw: report instead
    fail(ControlStatus::outside_workspace);
    return o;
  }

  // The controller's model's pose level at the measured pose (cannot throw after the checks
  // above); its dynamics come at the end, as inverse dynamics at the commanded acceleration.
  const ConditioningDetail detail =
      config_.conditioning_values ? ConditioningDetail::estimates : ConditioningDetail::status;
  if (known_pose) {
    if (known.pose != &data_.kin) data_.kin = *known.pose;  // kinematics_workspace(): in place
    if (config_.conditioning_check)
      conditioning_from_chord(model_, *known.chord, data_.kin, detail);
  } else {
    inverse_kinematics(model_, x, data_.kin);
    if (config_.conditioning_check) jacobian_and_conditioning(model_, data_.kin, detail);
  }
  if (config_.conditioning_check) {
    o.sigma_min = data_.kin.sigma_min;
    if (data_.kin.status == SingularityStatus::singular) {
      fail(ControlStatus::singular);
      return o;
    }
    if (data_.kin.status == SingularityStatus::near_singular)
      o.status = ControlStatus::near_singular;
  } else {
    o.sigma_min = std::numeric_limits<double>::quiet_NaN();
  }

  // Errors (Eq. 40) and the path frame of the reference sample (Eqs. 28-29, frenet.h).
  const Eigen::Vector3d p = x.head<3>();
  o.e = ref.p - p;
  o.e_dot = ref.v - xdot.head<3>();
  o.e_o = ref.euler - x.tail<3>();
  const Eigen::Vector3d e_o_dot = ref.euler_dot - xdot.tail<3>();
  FrenetFrame frame_read;
  if (!ref_frame) frame_read = frenet_frame(ref);
  const FrenetFrame& frame = ref_frame ? *ref_frame : frame_read;
  o.rho = frame.rho;
  o.frame_status = frame.status;
  // One frame F' = F R_theta for eps, eps_dot and the output (see the header).
  Eigen::Matrix3d R_theta = Eigen::Matrix3d::Identity();
  if (config_.estimate == ContourEstimate::circular) {
    const CircularContourError c = circular_contour_error(ref, frame, p);
    o.eps = c.eps;  // Eq. 36: F'^T e
    R_theta = c.R_theta;
  } else {
    o.eps.noalias() = frame.F.transpose() * o.e;
  }
  o.frame.noalias() = frame.F * R_theta;
  Eigen::Vector3d eps_dot_F = frame.F.transpose() * o.e_dot;  // Eq. 41, in F
  eps_dot_F.noalias() += frame.F_dot.transpose() * o.e;
  o.eps_dot.noalias() = R_theta.transpose() * eps_dot_F;  // F'^T e_dot + F'_dot^T e
  o.contour_estimate = hypot2(o.eps[1], o.eps[2]);        // Eq. 37
  o.lag_estimate = std::abs(o.eps[0]);

  Vector6d y;
  y << o.eps, o.eps_dot;
  const bool advance = config_.mode == ControlMode::contour_lag && !lin.is_static();
  if (config_.mode == ControlMode::contour_lag) {
    o.v.noalias() = Dd_ * y;
    if (advance) o.v.noalias() += lin.Cd * xk_;
    // Eq. 43 with the frame-rate terms: u_x,pos = F' (v + 2 F'_dot^T e_dot + F'_ddot^T e)
    // = F (R_theta v + 2 F_dot^T e_dot + F_ddot^T e).
    Eigen::Vector3d w = R_theta * o.v;
    w.noalias() += 2.0 * (frame.F_dot.transpose() * o.e_dot);
    w.noalias() += frame.F_ddot.transpose() * o.e;
    o.u_x.head<3>().noalias() = frame.F * w;
  } else {
    o.v.setZero();
    o.u_x.head<3>() = config_.kp_axial.cwiseProduct(o.e) + config_.kd_axial.cwiseProduct(o.e_dot);
  }
  o.u_x.tail<3>() =
      config_.kp_orientation.cwiseProduct(o.e_o) + config_.kd_orientation.cwiseProduct(e_o_dot);

  // Eq. 39: tau_x = M (x_ddot_ref + u_x) + C x_dot + g + tau_C.
  o.x_ddot_cmd.head<3>() = ref.a + o.u_x.head<3>();
  o.x_ddot_cmd.tail<3>() = ref.euler_ddot + o.u_x.tail<3>();
  // M x_ddot_cmd + C x_dot + g by inverse dynamics (M is not formed; x_dot and the spindle
  // state were checked above, so it cannot throw).
  o.tau_x = inverse_dynamics_at_pose(model_, xdot, o.x_ddot_cmd, spindle, data_);
  o.tau_gyro = data_.tau_gyro;
  if (config_.gyro_compensation) o.tau_x += data_.tau_gyro;

  // J^-T tau_qa = tau_x (the model's convention): tau_qa = J^T tau_x, with the J the
  // conditioning check has just computed (not singular there), else by an LU of J^-T.
  if (config_.conditioning_check)
    o.tau_qa.noalias() = data_.kin.J.transpose() * o.tau_x;
  else
    o.tau_qa = Eigen::PartialPivLU<Matrix6d>(data_.kin.Jinv.transpose()).solve(o.tau_x);
  if (!o.tau_qa.allFinite()) {
    fail(ControlStatus::singular);
    return o;
  }
  if (advance) {  // only after a usable tick, so a failed tick leaves the state as it was
    xk_next_.noalias() = lin.Ad * xk_;
    xk_next_.noalias() += lin.Bd * y;
    xk_.swap(xk_next_);
  }
  return o;
}

}  // namespace ccs
