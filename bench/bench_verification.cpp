// 20 s of machine time at a 10 kHz servo rate with the full nonlinear model (issue 4 target:
// <= 1.0 s on one core): per tick one control-law cycle, 4 model evaluations (one RK4 step),
// the true contour error by a closest-point search, statistics; time series every 10 ticks.
// Run: build-*/bench/bench_verification --benchmark_repetitions=3
#include <benchmark/benchmark.h>

#include <numbers>
#include <string>

#include "verification/simulation.h"

namespace {

using namespace ccs;

void run(benchmark::State& state, bool conditioning_check, int substeps, int record_every,
         bool mismatch = false) {
  HemispherePathParams hp;
  hp.sigma_centre = std::numbers::pi / 4 + 3 * std::numbers::pi / 180;
  hp.sigma_amplitude = 7 * std::numbers::pi / 180;
  const ReferencePath path(hp);
  const Machine model;
  Machine plant = scaled_masses(model, 1.05);
  ControlLawConfig cfg;
  cfg.linear = DiscreteController::static_gain(
      diagonal_pd_gain({0.3e6, 1.21e6, 1.21e6}, {4.5e3, 10.5e3, 10.5e3}));  // Table V K3
  cfg.conditioning_check = conditioning_check;
  ControlLaw law(model, cfg);
  SimulationOptions o;
  o.duration = 20.0;
  o.substeps = substeps;
  o.record_every = record_every;
  o.spindle.xi_dot0 = rpm_to_rad_per_s(200000.0);
  if (mismatch) {
    // The default spec's [verification.plant]: the drive measures through the model's forward
    // kinematics (Newton, warm-started), friction, drive lag, payload.
    plant.m_platform *= 1.10;
    plant.l_link *= 1.0000013;
    plant.r_base *= 0.9999992;
    PlantImperfections& im = o.imperfections;
    im.joint_offset << 1e-7, -1e-7, 1e-7, 2e-8, -2e-8, 2e-8;
    im.spindle_speed_factor = 1.02;
    im.viscous_friction << 0.05, 0.05, 0.05, 20.0, 20.0, 20.0;
    im.coulomb_friction << 0.01, 0.01, 0.01, 0.5, 0.5, 0.5;
    im.actuator_lag_s = 5e-5;
    im.payload_kg = 0.005;
    im.sensor_model = model;
  }
  double err = 0.0;
  for (auto _ : state) {
    const SimulationResult r = simulate(plant, law, path, o);
    if (r.status != SimulationStatus::completed) state.SkipWithError(r.message.c_str());
    err = r.max_contour_error_true;
    // err is used in the label below; benchmark 1.7's DoNotOptimize(double&) garbled it (GCC 12).
  }
  state.SetLabel("max true contour error " + std::to_string(err * 1e9) + " nm");
  state.counters["us_per_tick"] =
      benchmark::Counter(200000.0 * static_cast<double>(state.iterations()),
                         benchmark::Counter::kIsRate | benchmark::Counter::kInvert);
}

void BM_Simulate20s_10kHz(benchmark::State& state) { run(state, false, 1, 10); }
BENCHMARK(BM_Simulate20s_10kHz)->Unit(benchmark::kMillisecond)->Iterations(1);

void BM_Simulate20s_10kHz_ConditioningCheck(benchmark::State& state) { run(state, true, 1, 10); }
BENCHMARK(BM_Simulate20s_10kHz_ConditioningCheck)->Unit(benchmark::kMillisecond)->Iterations(1);

void BM_Simulate20s_10kHz_RecordEveryTick(benchmark::State& state) { run(state, false, 1, 1); }
BENCHMARK(BM_Simulate20s_10kHz_RecordEveryTick)->Unit(benchmark::kMillisecond)->Iterations(1);

void BM_Simulate20s_10kHz_TwoSubsteps(benchmark::State& state) { run(state, false, 2, 10); }
BENCHMARK(BM_Simulate20s_10kHz_TwoSubsteps)->Unit(benchmark::kMillisecond)->Iterations(1);

void BM_Simulate20s_10kHz_PlantMismatch(benchmark::State& state) { run(state, false, 1, 10, true); }
BENCHMARK(BM_Simulate20s_10kHz_PlantMismatch)->Unit(benchmark::kMillisecond)->Iterations(1);

}  // namespace

BENCHMARK_MAIN();
