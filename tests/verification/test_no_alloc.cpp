// No heap allocation inside the simulation's tick loop: with a counting global operator new
// (this test executable only), a run allocates the same number of blocks whatever its length
// (all buffers are allocated before the loop).
#include <catch2/catch.hpp>

#include "tests/common/allocation_counter.h"

#include <atomic>
#include <cstdlib>
#include <new>
#include <numbers>

#include "verification/simulation.h"

using namespace ccs;

TEST_CASE("simulate allocates only before its tick loop (count independent of the run length)") {
  HemispherePathParams hp;
  hp.sigma_centre = std::numbers::pi / 4 + 3 * std::numbers::pi / 180;
  hp.sigma_amplitude = 7 * std::numbers::pi / 180;
  const ReferencePath path(hp);
  const Machine m;
  ControlLawConfig cfg;
  cfg.linear = DiscreteController::static_gain(
      diagonal_pd_gain({0.3e6, 1.21e6, 1.21e6}, {4.5e3, 10.5e3, 10.5e3}));
  ControlLaw law(m, cfg);
  auto count = [&](double duration) {
    SimulationOptions o;
    o.duration = duration;
    o.sensors.noise_position = 1e-10;
    o.sensors.encoder_resolution_d = 1e-9;
    o.spindle.xi_dot0 = 1e4;
    o.computation_delay = true;
    const long before = ccs_test::allocation_count();
    const SimulationResult r = simulate(scaled_masses(m, 1.05), law, path, o);
    const long n = ccs_test::allocation_count() - before;
    CHECK(r.status == SimulationStatus::completed);
    CHECK(r.ticks == static_cast<std::size_t>(std::llround(duration * 1e4)));
    return n;
  };
  const long short_run = count(0.05);
  const long long_run = count(0.4);
  CHECK(short_run == long_run);
  // Setup only: the result's vectors, the singularity scan and the sampled-loop check's dense
  // matrices (84 allocations measured); nothing per tick (the equality above).
  CHECK(short_run < 128);
}

TEST_CASE(
    "a mismatched plant (forward-kinematics measurement, friction, drive lag, payload) "
    "allocates only before its tick loop too") {
  HemispherePathParams hp;
  hp.sigma_centre = std::numbers::pi / 4 + 3 * std::numbers::pi / 180;
  hp.sigma_amplitude = 7 * std::numbers::pi / 180;
  const ReferencePath path(hp);
  const Machine m;
  Machine plant = scaled_masses(m, 1.05);
  plant.l_link *= 1.0000013;
  ControlLawConfig cfg;
  cfg.linear = DiscreteController::static_gain(
      diagonal_pd_gain({0.3e6, 1.21e6, 1.21e6}, {4.5e3, 10.5e3, 10.5e3}));
  ControlLaw law(m, cfg);
  auto count = [&](double duration) {
    SimulationOptions o;
    o.duration = duration;
    o.sensors.velocity = VelocityMeasurement::backward_difference;
    o.sensors.encoder_resolution_d = 1e-9;
    PlantImperfections& im = o.imperfections;
    im.joint_offset << 1e-6, -1e-6, 1e-6, 2e-7, -2e-7, 2e-7;
    im.spindle_speed_factor = 1.02;
    im.viscous_friction.setConstant(0.05);
    im.coulomb_friction.setConstant(0.01);
    im.actuator_lag_s = 5e-5;
    im.payload_kg = 0.005;
    im.sensor_model = m;
    const long before = ccs_test::allocation_count();
    const SimulationResult r = simulate(plant, law, path, o);
    const long n = ccs_test::allocation_count() - before;
    CHECK(r.status == SimulationStatus::completed);
    return n;
  };
  CHECK(count(0.05) == count(0.4));
}
