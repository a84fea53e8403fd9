// Timing of each closed-loop measure on 6- and 12-state closed loops of the paper's kind:
// the 3-axis double integrator e_ddot = -u + d under u = K_p e + K_d e_dot (Table II K1),
// optionally with a first-order actuator lag per axis and a measurement filter per axis.
#include <benchmark/benchmark.h>

#include <Eigen/Core>

#include "plant_models/state_space.h"
#include "specs/measures.h"

namespace {

// Map d -> e (3 x 3) of the closed loop; n_states = 6 or 12.
ccs::StateSpace paper_loop(int n_states) {
  const Eigen::Vector3d kp{2e6, 1e7, 1e7}, kd{1e4, 5e4, 5e4};
  ccs::StateSpace h;
  const int n = n_states;
  h.A = Eigen::MatrixXd::Zero(n, n);
  h.B = Eigen::MatrixXd::Zero(n, 3);
  h.C = Eigen::MatrixXd::Zero(3, n);
  h.D = Eigen::MatrixXd::Zero(3, 3);
  h.A.block(0, 3, 3, 3).setIdentity();
  h.B.block(3, 0, 3, 3).setIdentity();
  h.C.block(0, 0, 3, 3).setIdentity();
  if (n == 6) {
    h.A.block(3, 0, 3, 3) = -Eigen::Matrix3d(kp.asDiagonal());
    h.A.block(3, 3, 3, 3) = -Eigen::Matrix3d(kd.asDiagonal());
    h.A(4, 0) = h.A(5, 1) = -3e4;  // cross-axis coupling
  } else {
    // States [e, e_dot, u_act, e_filt]: actuator lag 1/(tau s + 1), filter w_f/(s + w_f).
    const double tau = 2e-4, wf = 2e4;
    h.A.block(3, 6, 3, 3) = -Eigen::Matrix3d::Identity();  // e_ddot = -u_act + d
    h.A.block(6, 9, 3, 3) = Eigen::Matrix3d(kp.asDiagonal()) / tau;
    h.A.block(6, 3, 3, 3) = Eigen::Matrix3d(kd.asDiagonal()) / tau;
    h.A.block(6, 6, 3, 3) = -Eigen::Matrix3d::Identity() / tau;
    h.A.block(9, 0, 3, 3) = wf * Eigen::Matrix3d::Identity();
    h.A.block(9, 9, 3, 3) = -wf * Eigen::Matrix3d::Identity();
    h.A(4, 0) = h.A(5, 1) = -3e4;
  }
  return h;
}

void BM_H2(benchmark::State& state) {
  const ccs::StateSpace h = paper_loop(static_cast<int>(state.range(0)));
  for (auto _ : state) benchmark::DoNotOptimize(ccs::h2_norm(h));
}
void BM_Hinf(benchmark::State& state) {
  const ccs::StateSpace h = paper_loop(static_cast<int>(state.range(0)));
  for (auto _ : state) {
    ccs::clear_hinf_memo();  // measure the computation, not the memo's lookup
    benchmark::DoNotOptimize(ccs::hinf_norm(h).upper);
  }
}
void BM_StepPeak(benchmark::State& state) {
  const ccs::StateSpace h = paper_loop(static_cast<int>(state.range(0)));
  for (auto _ : state) benchmark::DoNotOptimize(ccs::step_peak(h).peak);
}
void BM_PeakToPeak(benchmark::State& state) {
  const ccs::StateSpace h = paper_loop(static_cast<int>(state.range(0)));
  for (auto _ : state) benchmark::DoNotOptimize(ccs::peak_to_peak(h).norm);
}
void BM_Robust(benchmark::State& state) {
  const ccs::StateSpace h = paper_loop(static_cast<int>(state.range(0)));
  for (auto _ : state) {
    ccs::clear_hinf_memo();
    benchmark::DoNotOptimize(ccs::robust_measure(h, h, 0.1, 0.1).value);
  }
}
BENCHMARK(BM_H2)->Arg(6)->Arg(12)->Unit(benchmark::kMicrosecond);
BENCHMARK(BM_Hinf)->Arg(6)->Arg(12)->Unit(benchmark::kMicrosecond);
BENCHMARK(BM_StepPeak)->Arg(6)->Arg(12)->Unit(benchmark::kMicrosecond);
BENCHMARK(BM_PeakToPeak)->Arg(6)->Arg(12)->Unit(benchmark::kMicrosecond);
BENCHMARK(BM_Robust)->Arg(6)->Arg(12)->Unit(benchmark::kMicrosecond);

}  // namespace

BENCHMARK_MAIN();
