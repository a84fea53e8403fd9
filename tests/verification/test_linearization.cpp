#include <catch2/catch.hpp>

#include <numbers>

#include "plant_models/errors.h"
#include "verification/linearization.h"
#include "verification/simulation.h"

using namespace ccs;

namespace {
// The hemisphere path with a stated margin from the parallel singularity near sigma = 35.25 deg.
ReferencePath margin_path() {
  HemispherePathParams p;
  p.sigma_centre = 46.0 * std::numbers::pi / 180.0;
  p.sigma_amplitude = 7.0 * std::numbers::pi / 180.0;
  return ReferencePath(p);
}
}  // namespace

TEST_CASE(
    "with an exact controller model the linearized PKM error dynamics is the ideal frenet_error "
    "plant to 1e-9") {
  const Machine m = table_iv_machine();
  LinearizationOptions o;
  o.spindle_rpm = 200000.0;
  const auto pts = linearize_error_dynamics(m, margin_path(), {0.0, 0.37, 1.1, 7.5}, o);
  REQUIRE(pts.size() == 4);
  for (const auto& p : pts) {
    INFO("t = " << p.t);
    CHECK(p.deviation <= 1e-9);
    CHECK((p.B_u + Eigen::Matrix3d::Identity()).cwiseAbs().maxCoeff() <= 1e-9);
    CHECK(p.input_perturbation <= 1e-9);
  }
  const GeneralizedPlant lin = linearized_error_plant({2.0, 0.0, 0.0}, pts[1]);
  const GeneralizedPlant ideal = frenet_error_plant({2.0, 0.0, 0.0});
  CHECK((lin.A - ideal.A).cwiseAbs().maxCoeff() <= 1e-9 * 1e6);  // A_eps in 1/s^2 (scale w0^2)
  CHECK((lin.B_u - ideal.B_u).cwiseAbs().maxCoeff() <= 1e-9);
  CHECK(lin.z_names == ideal.z_names);
}

TEST_CASE(
    "a plant heavier than the controller's model shows up as an input-matrix perturbation of about "
    "the mass error") {
  const Machine m = table_iv_machine();
  LinearizationOptions o;
  o.mass_scale = 1.1;  // plant 10 % heavier: eps_ddot = -(M^-1 M_hat) v ~ -v / 1.1
  const auto pts = linearize_error_dynamics(m, margin_path(), {0.5, 3.0}, o);
  for (const auto& p : pts) {
    INFO("t = " << p.t);
    // every mass scaled by 1.1 scales M by 1.1 exactly: B_u = -I / 1.1
    CHECK((p.B_u + Eigen::Matrix3d::Identity() / 1.1).cwiseAbs().maxCoeff() <= 1e-8);
    CHECK(p.input_perturbation == Approx(1.0 - 1.0 / 1.1).epsilon(1e-6));
    // gravity and h are also mis-compensated, so the state matrix is no longer ideal either
    CHECK(p.deviation > 1e-3);
  }
}

TEST_CASE("linearization rejects times outside the path and bad mass scales") {
  const Machine m = table_iv_machine();
  CHECK_THROWS_AS(linearize_error_dynamics(m, margin_path(), {-1.0}, {}), InputError);
  CHECK_THROWS_AS(linearize_error_dynamics(m, margin_path(), {25.0}, {}), InputError);
  LinearizationOptions o;
  o.mass_scale = 0.0;
  CHECK_THROWS_AS(linearize_error_dynamics(m, margin_path(), {1.0}, o), InputError);
}

TEST_CASE("a spindle ramp reaches its set speed at ramp_end and holds it") {
  SpindleProfile p;
  p.xi_dot0 = 0.0;
  p.xi_ddot = 1000.0;
  p.ramp_end = 2.0;
  CHECK(p.at(1.0).xi_dot == 1000.0);
  CHECK(p.at(1.0).xi_ddot == 1000.0);
  CHECK(p.at(2.0).xi_dot == 2000.0);
  CHECK(p.at(5.0).xi_dot == 2000.0);
  CHECK(p.at(5.0).xi_ddot == 0.0);
  const SpindleProfile constant{300.0, 0.0};
  CHECK(constant.at(1e6).xi_dot == 300.0);
}
