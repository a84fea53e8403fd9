// One servo tick of the deployable control law (issue 4 target: <= 5 us): reference frame and
// derivatives, errors, circular contour estimate, model (M, h, g, tau_gyro, J^-1 [+ J and the
// conditioning check]), linear controller (static or a K* state update), force mapping.
// Run: build-*/bench/bench_control --benchmark_min_time=1
#include <benchmark/benchmark.h>

#include <numbers>
#include <vector>

#include "control/control_law.h"

namespace {

using namespace ccs;

ReferencePath margin_path() {
  HemispherePathParams hp;
  hp.sigma_centre = std::numbers::pi / 4 + 3 * std::numbers::pi / 180;
  hp.sigma_amplitude = 7 * std::numbers::pi / 180;
  return ReferencePath(hp);
}

// A K* with n states (stable, dense), the size the combination of a few samples produces.
DiscreteController dense_kstar(int n) {
  DiscreteController dc;
  dc.Ad = 0.9 * Eigen::MatrixXd::Identity(n, n) + 0.001 * Eigen::MatrixXd::Ones(n, n);
  dc.Bd = Eigen::MatrixXd::Constant(n, 6, 1e-3);
  dc.Cd = Eigen::MatrixXd::Constant(3, n, 1e-3);
  dc.Dd = table_ii_k1();
  dc.sample_time = 1e-4;
  return dc;
}

void run(benchmark::State& state, const ControlLawConfig& cfg) {
  // The inputs of 2000 consecutive ticks are prepared beforehand (the reference sample and the
  // measurement are inputs of the tick, not part of it), then cycled.
  const ReferencePath path = margin_path();
  constexpr int kTicks = 2000;
  std::vector<PathSample> refs(kTicks);
  std::vector<Vector6d> xs(kTicks), xds(kTicks);
  for (int k = 0; k < kTicks; ++k) {
    refs[k] = path.sample(1e-4 * k);
    xs[k] = refs[k].pose();
    xs[k][0] += 1e-7;
    xds[k] = refs[k].pose_dot();
  }
  const Machine m;
  ControlLaw law(m, cfg);
  const SpindleState spin{2.6e4, 0.0};
  int k = 0;
  for (auto _ : state) {
    const ControlOutput& o = law.update(refs[k], xs[k], xds[k], spin, 1e-4);
    benchmark::DoNotOptimize(o.tau_qa.data());
    if (++k == kTicks) k = 0;
  }
}

void BM_ControlCycle_StaticK1_ConditioningCheck(benchmark::State& state) {
  run(state, ControlLawConfig{});
}
BENCHMARK(BM_ControlCycle_StaticK1_ConditioningCheck);

void BM_ControlCycle_StaticK1_NoConditioningCheck(benchmark::State& state) {
  ControlLawConfig cfg;
  cfg.conditioning_check = false;
  run(state, cfg);
}
BENCHMARK(BM_ControlCycle_StaticK1_NoConditioningCheck);

void BM_ControlCycle_DynamicKstar(benchmark::State& state) {
  ControlLawConfig cfg;
  cfg.linear = dense_kstar(static_cast<int>(state.range(0)));
  run(state, cfg);
}
BENCHMARK(BM_ControlCycle_DynamicKstar)->Arg(6)->Arg(24);

}  // namespace

BENCHMARK_MAIN();
