// Per-tick cost of the reference path, the Frenet frame and the circular-approximation contour
// error (the servo-tick path at 10 kHz), and of the true-contour-error search (verification).
// Run: build/bench/bench_trajectories --benchmark_min_time=0.5

#include <benchmark/benchmark.h>

#include <Eigen/Core>

#include "trajectories/contour_error.h"
#include "trajectories/frenet.h"
#include "trajectories/reference_path.h"

namespace {

constexpr double kTick = 1e-4;  // s, 10 kHz

const ccs::ReferencePath& hemisphere() {
  static const ccs::ReferencePath path(ccs::HemispherePathParams{});
  return path;
}

// A tool tip a few um off the path, lagging by ~1 ms of motion.
Eigen::Vector3d tool_tip(const ccs::ReferencePath& path, double t) {
  const ccs::PathSample s = path.sample(t - 1e-3);
  return s.p + Eigen::Vector3d(3e-6, -2e-6, 1e-6);
}

void BM_HemisphereSample(benchmark::State& state) {
  const ccs::ReferencePath& path = hemisphere();
  double t = 0.0;
  for (auto _ : state) {
    benchmark::DoNotOptimize(path.sample(t));
    t += kTick;
    if (t > 20.0) t = 0.0;
  }
}
BENCHMARK(BM_HemisphereSample);

void BM_FrenetFrame(benchmark::State& state) {
  const ccs::PathSample s = hemisphere().sample(3.3);
  for (auto _ : state) {
    benchmark::DoNotOptimize(ccs::frenet_frame(s));
  }
}
BENCHMARK(BM_FrenetFrame);

void BM_CircularContourError(benchmark::State& state) {
  const ccs::PathSample s = hemisphere().sample(3.3);
  const ccs::FrenetFrame f = ccs::frenet_frame(s);
  const Eigen::Vector3d x = tool_tip(hemisphere(), 3.3);
  for (auto _ : state) {
    benchmark::DoNotOptimize(ccs::circular_contour_error(s, f, x));
  }
}
BENCHMARK(BM_CircularContourError);

// What the control law does every servo tick: sample, frame, circular approximation.
void BM_TickSampleFrameContour(benchmark::State& state) {
  const ccs::ReferencePath& path = hemisphere();
  double t = 0.0;
  Eigen::Vector3d x = tool_tip(path, 0.0);
  for (auto _ : state) {
    const ccs::PathSample s = path.sample(t);
    const ccs::FrenetFrame f = ccs::frenet_frame(s);
    const ccs::CircularContourError c = ccs::circular_contour_error(s, f, x);
    benchmark::DoNotOptimize(c);
    x += Eigen::Vector3d(1e-9, -1e-9, 0.0);  // keep the inputs changing
    t += kTick;
    if (t > 20.0) t = 0.0;
  }
}
BENCHMARK(BM_TickSampleFrameContour);

// True contour error by the closest-point search, window 0.05 s, arg = scan samples.
void BM_ClosestPoint(benchmark::State& state) {
  const ccs::ReferencePath& path = hemisphere();
  ccs::ClosestPointOptions options;
  options.samples = static_cast<int>(state.range(0));
  double t = 0.1;
  int evaluations = 0;
  long calls = 0;
  for (auto _ : state) {
    const ccs::ClosestPoint cp = ccs::closest_point(path, tool_tip(path, t), t, options);
    benchmark::DoNotOptimize(cp);
    evaluations += cp.evaluations;
    ++calls;
    t += kTick;
    if (t > 19.9) t = 0.1;
  }
  state.counters["path_samples"] = static_cast<double>(evaluations) / static_cast<double>(calls);
}
BENCHMARK(BM_ClosestPoint)->Arg(9)->Arg(17)->Arg(33);

// The verification's reference read once (tabulate_reference): 200,000 ticks of 4 s at 50 kHz,
// ~100 MB written, each iteration into fresh memory (on huge pages where the system allows them).
void BM_TabulateReference4s_50kHz(benchmark::State& state) {
  const ccs::ReferencePath& path = hemisphere();
  for (auto _ : state) {
    const ccs::ReferenceTicks table = ccs::tabulate_reference(path, 50000.0, 200000);
    benchmark::DoNotOptimize(table.ticks.back().frame.rho);
  }
}
BENCHMARK(BM_TabulateReference4s_50kHz)->Unit(benchmark::kMillisecond)->Iterations(5);

}  // namespace

BENCHMARK_MAIN();
