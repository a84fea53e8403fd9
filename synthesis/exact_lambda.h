#pragma once
// Exact-lambda optimization (issue 9, stage 1): beyond the LP bound.
//
// The closed loop of the combined controller is affine in lambda, H(lambda) = sum_j lambda_j H_j
// (Eq. 52, checked exactly for every K*), and every spec is a norm-like convex function of H, so
// F(lambda) = max_k phi_k(H(lambda)) / alpha_k is convex on the simplex. The LP minimizes an upper
// bound of F (sum_j lambda_j phi_kj); this minimizes F itself by Kelley's cutting-plane method,
// warm-started at the LP's lambda:
//   - each evaluation computes every spec exactly on the mixed loop (the block-diagonal
//     realization of sum_j lambda_j H_j, certified upper bounds) and, for each spec, a linear
//     minorant c . lambda' <= phi_k(H(lambda')) valid on the whole simplex and tight at lambda:
//       hinf:         Re(u^H H_j(j w*) v), u, v the top singular vectors of H(lambda) at its peak;
//       h2:           (G lambda)_j / sqrt(lambda' G lambda), G_ij = <H_i, H_j> (Cauchy-Schwarz);
//       step_peak:    e' y_j(t*), e the unit direction of the mixed step response at its peak;
//       peak_to_peak: sum over the peak row's inputs of int s(t) h_j(t) dt, s the sign of the
//                     mixed impulse response on a grid (any |s| <= 1 gives a minorant);
//       robust:       delta_D and delta_x times the two H-infinity minorants;
//   - the master problem, min over the simplex of the largest minorant, is an LP solved by the
//     project's LP solver (lp/lambda_lp.h); its value is a certified lower bound on min F.
// It stops when the best evaluated F and the lower bound agree to kExactLambdaTol (relative),
// when the master LP proposes a point already evaluated (stalled: no new cut can arise, and the
// gap left is what the cuts at that point leave: the measures' certification gap plus the
// minorants' slack there), or after kExactLambdaMaxIter evaluations. The answer is never worse than
// the LP's lambda (that is the first point evaluated).

#include <Eigen/Core>
#include <string>
#include <vector>

#include "plant_models/generalized_plant.h"
#include "plant_models/state_space.h"
#include "specs/spec_file.h"

namespace ccs {

inline constexpr double kExactLambdaTol = 1e-6;
inline constexpr int kExactLambdaMaxIter = 80;

struct ExactLambdaResult {
  bool converged = false;     // best - lower_bound <= kExactLambdaTol max(1, best)
  bool stalled = false;       // stopped because the master LP proposed a point already
                              // evaluated (no new cut can arise; see above)
  Eigen::VectorXd lambda;     // n_samples weights (0 for unusable samples), the best point
  double best = 0.0;          // F(lambda): worst normalized exact spec value, certified upper
  double lower_bound = 0.0;   // no lambda in the simplex has F below it (master LP value)
  double start = 0.0;         // F at the starting (LP) lambda
  std::vector<double> exact;  // phi_k(H(lambda)) at the best point, spec units
  int iterations = 0;         // evaluations of F
  double seconds = 0.0;       // wall time
  std::string message;
};

/// Minimizes F(lambda) over the simplex of the samples with loops[j] != nullptr (continuous
/// closed loops H_j, all stable, w -> z of the same plant), starting at lambda0 (>= 0, sum 1, 0 on
/// unusable samples). @throws NumericalError if a measure or the master LP fails its own check.
[[nodiscard]] ExactLambdaResult optimize_exact_lambda(const SpecFile& spec,
                                                      const std::vector<const StateSpace*>& loops,
                                                      const Eigen::VectorXd& lambda0);

/// The same in the sampled domain: loops[j] the samples' sampled-data loops at the servo period
/// (plant_models/generalized_plant.h; the same plant and T), the sampled measures
/// (specs/measures_sampled.h) with their discrete minorants (H-infinity on the unit circle, the
/// discrete H2 Gram matrix, the inter-sample step peak's direction, the pulse response's signs).
[[nodiscard]] ExactLambdaResult optimize_exact_lambda_sampled(
    const SpecFile& spec, const std::vector<const SampledLoop*>& loops,
    const Eigen::VectorXd& lambda0);

/// The sampled-data loop of sum_j lambda_j K_j's loops: w -> z and the held vector p mixed (both
/// are affine in lambda), the plant part shared.
[[nodiscard]] SampledLoop mixed_sampled_loop(const std::vector<const SampledLoop*>& loops,
                                             const Eigen::VectorXd& lambda);

/// The block-diagonal realization of sum_j lambda_j H_j over the j with lambda_j > 0.
[[nodiscard]] StateSpace mixed_loop(const std::vector<const StateSpace*>& loops,
                                    const Eigen::VectorXd& lambda);

}  // namespace ccs
