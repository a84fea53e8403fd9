// CARE / LQR timing: the 3-axis double integrator (6 states, 3 inputs) with Table-II-like
// weights (Q entries 4e12 ... 1e14 on positions, ~1e8 ... 2.5e9 on velocities, R = I).
#include <benchmark/benchmark.h>

#include <Eigen/Core>

#include "lqr/care.h"
#include "lqr/dare.h"
#include "lqr/lqr.h"

namespace {

struct Problem {
  Eigen::MatrixXd A, B, Q, R;
};

Problem table2_k1() {
  const Eigen::VectorXd kp{{2e6, 1e7, 1e7}};
  const Eigen::VectorXd kd{{1e4, 5e4, 5e4}};
  Problem p;
  p.A = Eigen::MatrixXd::Zero(6, 6);
  p.A.topRightCorner(3, 3).setIdentity();
  p.B = Eigen::MatrixXd::Zero(6, 3);
  p.B.bottomRows(3).setIdentity();
  Eigen::VectorXd q(6);
  q << kp.cwiseProduct(kp), kd.cwiseProduct(kd) - 2.0 * kp;
  p.Q = q.asDiagonal();
  p.R = Eigen::MatrixXd::Identity(3, 3);
  return p;
}

void BM_SolveCare6(benchmark::State& state) {
  const Problem p = table2_k1();
  for (auto _ : state) {
    ccs::CareSolution s = ccs::solve_care(p.A, p.B, p.Q, p.R);
    benchmark::DoNotOptimize(s.K.data());
  }
}
BENCHMARK(BM_SolveCare6)->Unit(benchmark::kMicrosecond);

void BM_SolveCare6Coupled(benchmark::State& state) {
  // Same weights with a coupled A (cross-axis stiffness), so the problem is not block diagonal.
  Problem p = table2_k1();
  p.A.bottomLeftCorner(3, 3) << -1e3, 2e2, 0, 2e2, -5e2, 1e2, 0, 1e2, -8e2;
  for (auto _ : state) {
    ccs::CareSolution s = ccs::solve_care(p.A, p.B, p.Q, p.R);
    benchmark::DoNotOptimize(s.K.data());
  }
}
BENCHMARK(BM_SolveCare6Coupled)->Unit(benchmark::kMicrosecond);

void BM_LqrSampled6(benchmark::State& state) {
  // The sampled-cost LQR (lqrd) of the same weights at 50 kHz: the cost integral by quadrature
  // (12 matrix exponentials) plus the DARE (SB02OD, Newton refinement, checks).
  const Problem p = table2_k1();
  for (auto _ : state) {
    ccs::DareSolution s = ccs::lqr_sampled(p.A, p.B, p.Q, p.R, Eigen::MatrixXd(), 2e-5);
    benchmark::DoNotOptimize(s.K.data());
  }
}
BENCHMARK(BM_LqrSampled6)->Unit(benchmark::kMicrosecond);

}  // namespace

BENCHMARK_MAIN();
