#include "verification/linearization.h"

#include <fmt/format.h>

#include <Eigen/Cholesky>
#include <Eigen/SVD>
#include <cmath>
#include <numbers>

#include "plant_models/errors.h"
#include "plant_models/pkm_dynamics.h"
#include "trajectories/frenet.h"
#include "verification/simulation.h"

namespace ccs {

namespace {

struct ErrorMap {
  const Machine& model;
  const Machine plant;
  SpindleState spindle;
  bool gyro;
  PathSample ref;
  FrenetFrame frame;
  PkmData model_data, plant_data;

  // eps_ddot for given Frenet-frame errors and correction v (see the header).
  Eigen::Vector3d operator()(const Eigen::Vector3d& eps, const Eigen::Vector3d& eps_dot,
                             const Eigen::Vector3d& v) {
    const Eigen::Matrix3d& F = frame.F;
    const Eigen::Vector3d e = F * eps;  // F orthonormal
    const Eigen::Vector3d e_dot = F * (eps_dot - frame.F_dot.transpose() * e);
    Vector6d x = ref.pose(), x_dot = ref.pose_dot();
    x.head<3>() -= e;
    x_dot.head<3>() -= e_dot;
    const Vector6d x_ddot_ref = ref.pose_ddot();
    evaluate(model, x, x_dot, spindle, model_data);
    evaluate(plant, x, x_dot, spindle, plant_data);
    Vector6d u = Vector6d::Zero();
    u.head<3>() = F * (v + 2.0 * frame.F_dot.transpose() * e_dot + frame.F_ddot.transpose() * e);
    Vector6d tau = model_data.M * (x_ddot_ref + u) + model_data.h + model_data.g;
    if (gyro) tau += model_data.tau_gyro;
    const Eigen::LLT<Matrix6d> llt(plant_data.M);
    if (llt.info() != Eigen::Success)
      throw NumericalError(
          "linearize_error_dynamics: the plant mass matrix is not positive definite");
    const Vector6d x_ddot = llt.solve(tau - plant_data.h - plant_data.g - plant_data.tau_gyro);
    const Eigen::Vector3d e_ddot = ref.a - x_ddot.head<3>();
    return F.transpose() * e_ddot + 2.0 * frame.F_dot.transpose() * e_dot +
           frame.F_ddot.transpose() * e;
  }
};

}  // namespace

std::vector<LinearizationPoint> linearize_error_dynamics(const Machine& model,
                                                         const ReferencePath& path,
                                                         const std::vector<double>& times,
                                                         const LinearizationOptions& options) {
  ErrorMap map{model,
               scaled_masses(model, options.mass_scale),
               SpindleState{options.spindle_rpm * 2.0 * std::numbers::pi / 60.0, 0.0},
               options.gyro_compensation,
               {},
               {},
               {},
               {}};
  constexpr double kW0 = 1e3;  // rad/s: scale between position and velocity perturbations
  std::vector<LinearizationPoint> out;
  for (double t : times) {
    if (!(t >= 0.0) || t > path.duration())
      throw InputError(
          fmt::format("linearization time {} s is outside the path [0, {}] s", t, path.duration()));
    map.ref = path.sample(t);
    map.frame = frenet_frame(map.ref);
    LinearizationPoint p;
    p.t = t;
    const Eigen::Vector3d z = Eigen::Vector3d::Zero();
    const double h_eps = options.step_eps, h_vel = options.step_eps * kW0, h_v = 1.0;
    for (int k = 0; k < 3; ++k) {
      const Eigen::Vector3d d = Eigen::Vector3d::Unit(k);
      // eps_ddot is affine in v, so the v-difference is exact up to rounding for any step.
      p.A_eps.col(k) = (map(h_eps * d, z, z) - map(-h_eps * d, z, z)) / (2.0 * h_eps);
      p.A_eps_dot.col(k) = (map(z, h_vel * d, z) - map(z, -h_vel * d, z)) / (2.0 * h_vel);
      p.B_u.col(k) = (map(z, z, h_v * d) - map(z, z, -h_v * d)) / (2.0 * h_v);
    }
    p.deviation = std::max({(p.A_eps / (kW0 * kW0)).cwiseAbs().maxCoeff(),
                            (p.A_eps_dot / kW0).cwiseAbs().maxCoeff(),
                            (p.B_u + Eigen::Matrix3d::Identity()).cwiseAbs().maxCoeff()});
    p.input_perturbation =
        Eigen::JacobiSVD<Eigen::Matrix3d>(-p.B_u - Eigen::Matrix3d::Identity()).singularValues()(0);
    out.push_back(p);
  }
  return out;
}

GeneralizedPlant linearized_error_plant(const FrenetErrorParams& params,
                                        const LinearizationPoint& point) {
  GeneralizedPlant g = frenet_error_plant(params);
  g.kind = "pkm_linearized";
  g.A.bottomLeftCorner(3, 3) = point.A_eps;
  g.A.bottomRightCorner(3, 3) = point.A_eps_dot;
  g.B_u.bottomRows(3) = point.B_u;
  g.validate();
  return g;
}

}  // namespace ccs
