// Benchmarks of the 3-PPRS machine model (issue 3 targets: one full evaluation <= 2 us, forward
// kinematics <= 5 us, on one core). Run: build-*/bench_pkm --benchmark_min_time=1
#include <benchmark/benchmark.h>

#include <cmath>
#include <numbers>

#include "plant_models/pkm_dynamics.h"

namespace {

using namespace ccs;

// A point of the paper's hemisphere path (Eqs. 56-57), sigma = 45 + 10 sin(.) deg.
Vector6d pose_at(double t) {
  const double pi = std::numbers::pi;
  const double sigma = pi / 4 + pi / 18 * std::sin(1.5 * pi * t), omega = 0.1 * pi * t;
  Vector6d x;
  x << 0.03 * std::cos(sigma) * std::cos(omega), 0.03 * std::cos(sigma) * std::sin(omega),
      -0.08 + 0.03 * std::sin(sigma), omega, pi / 2 - sigma, 0.0;
  return x;
}

Vector6d velocity() {
  Vector6d xd;
  xd << 0.01, -0.02, 0.005, 0.3, 0.1, 0.0;
  return xd;
}

// IK, J^-1, J (Gauss-Jordan), conditioning + status, rates, M, h, g, tau_gyro, energies.
void BM_FullEvaluation(benchmark::State& state) {
  const Machine m;
  PkmData data;
  Vector6d x = pose_at(0.3);
  const Vector6d xd = velocity();
  const SpindleState sp{250000.0 * 2 * std::numbers::pi / 60, 0.0};
  double t = 0.3;
  for (auto _ : state) {
    t += 1e-5;  // a new pose every call (100 kHz servo tick along the path)
    x = pose_at(t);
    evaluate(m, x, xd, sp, data);
    benchmark::DoNotOptimize(data.h.data());
    benchmark::DoNotOptimize(data.kin.J.data());
  }
}
BENCHMARK(BM_FullEvaluation);

void BM_PoseOnly(benchmark::State& state) {  // cost of pose_at() included in the numbers above
  double t = 0.3;
  for (auto _ : state) {
    t += 1e-5;
    Vector6d x = pose_at(t);
    benchmark::DoNotOptimize(x.data());
  }
}
BENCHMARK(BM_PoseOnly);

void BM_InverseKinematics(benchmark::State& state) {
  const Machine m;
  PkmKinematics k;
  double t = 0.3;
  for (auto _ : state) {
    t += 1e-5;
    inverse_kinematics(m, pose_at(t), k);
    benchmark::DoNotOptimize(k.Jinv.data());
  }
}
BENCHMARK(BM_InverseKinematics);

// The stages of evaluate() on their own (fixed pose; each stage only reads the previous ones).
void BM_JacobianAndConditioning(benchmark::State& state) {
  const Machine m;
  PkmKinematics k;
  inverse_kinematics(m, pose_at(0.3), k);
  for (auto _ : state) {
    jacobian_and_conditioning(m, k);
    benchmark::DoNotOptimize(k.J.data());
  }
}
BENCHMARK(BM_JacobianAndConditioning);

void BM_KinematicRates(benchmark::State& state) {
  const Machine m;
  PkmKinematics k;
  inverse_kinematics(m, pose_at(0.3), k);
  const Vector6d xd = velocity();
  for (auto _ : state) {
    kinematic_rates(m, xd, k);
    benchmark::DoNotOptimize(k.qddot_bias.data());
  }
}
BENCHMARK(BM_KinematicRates);

// mass_matrix(): workspace check + the pose geometry + M (the M part of evaluate() plus a pose).
void BM_MassMatrix(benchmark::State& state) {
  const Machine m;
  const Vector6d x = pose_at(0.3);
  for (auto _ : state) {
    const Matrix6d M = mass_matrix(m, x);
    benchmark::DoNotOptimize(M.data());
  }
}
BENCHMARK(BM_MassMatrix);

// FK from the previous tick's pose (the servo use case: guess = last pose, 10 us earlier).
void BM_ForwardKinematics(benchmark::State& state) {
  const Machine m;
  PkmKinematics k;
  double t = 0.3;
  Vector6d guess = pose_at(t);
  long iterations = 0, calls = 0;
  for (auto _ : state) {
    state.PauseTiming();
    t += 1e-5;
    if (t > 0.85) {  // stay clear of the singularity at sigma = 35.25 deg (t ~ 0.95)
      t = 0.3;
      guess = pose_at(t - 1e-5);
    }
    const Vector6d x = pose_at(t);
    inverse_kinematics(m, x, k);
    state.ResumeTiming();
    const FkResult fk = forward_kinematics(m, k.q_a, guess);
    benchmark::DoNotOptimize(fk.x.data());
    guess = fk.x;
    iterations += fk.iterations;
    ++calls;
  }
  state.counters["newton_iterations"] = static_cast<double>(iterations) / std::max(calls, 1L);
}
BENCHMARK(BM_ForwardKinematics);

// Full Christoffel matrix (AD of M): not part of the servo tick.
void BM_ChristoffelMatrix(benchmark::State& state) {
  const Machine m;
  double t = 0.3;
  const Vector6d xd = velocity();
  for (auto _ : state) {
    t += 1e-5;
    const Matrix6d C = christoffel(m, pose_at(t), xd);
    benchmark::DoNotOptimize(C.data());
  }
}
BENCHMARK(BM_ChristoffelMatrix);

}  // namespace

BENCHMARK_MAIN();
