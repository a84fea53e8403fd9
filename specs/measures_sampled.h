#pragma once
// The measures of Table I on the sampled-data loop that runs on the servo (plant_models/
// generalized_plant.h: SampledLoop, w and u held over each period T). Each is the discrete
// counterpart of the continuous measure in specs/measures.h, in the same unit, so the two can
// stand side by side in a report:
//
//   h2            sqrt(sum_k ||h[k]||_F^2 / T) for the pulse response h[k] of w[k] -> z[k]. A
//                 held white sequence of variance 1/T has the low-frequency spectral density
//                 of unit white noise, so this is the continuous H2 norm's unit (m/N/sqrt(s))
//                 and tends to it as T -> 0.
//   hinf          the discrete H-infinity norm on the unit circle (certified, specs/hinf_norm.h),
//                 at the sampling instants.
//   step_peak     sup over t >= 0 of ||z(t)|| for a step in w at t = 0, between the samples
//                 too: the continuous plant state is propagated exactly inside each period.
//   peak_to_peak  the l1 norm of the pulse response, max_i sum_j (sum_k |h_ij[k]|), the
//                 l-infinity-induced norm at the sampling instants.
//   robust        delta_D ||T_uw||_inf + delta_x ||T_ew||_inf with the discrete norms.
//
// Every measure is a certified interval [attained, upper] as in specs/measures.h; the upper
// bound is what verdicts use. Preconditions: the loop is stable (SampledLoop::stable) and the
// channel indices are in range; otherwise InputError.

#include <Eigen/Core>
#include <vector>

#include "plant_models/generalized_plant.h"
#include "specs/measures.h"

namespace ccs {

/// H2 norm of the sampled loop from the w channels `inputs` to the z channels `outputs`, as
/// described above: both discrete Gramians (SLICOT SB03MD, residual-checked) must give the same
/// trace to 1e-8 relative, each formed and refined as in h2_norm (1e-11 of a
/// quadruple-precision solve in the same test). Finite also when D != 0 (a held sequence has
/// finite power).
/// @throws InputError if the loop is not stable; NumericalError if the Gramians disagree or
///         their refinement stalls above 1e-10 of the trace.
[[nodiscard]] double h2_norm_sampled(const SampledLoop& loop, const std::vector<int>& inputs,
                                     const std::vector<int>& outputs);

/// Discrete H-infinity norm of w[k] -> z[k] on the unit circle (hinf_norm_discrete; the peak
/// frequency in rad/s, at most pi / T; mode as there).
[[nodiscard]] HinfNorm hinf_norm_sampled(const SampledLoop& loop, const std::vector<int>& inputs,
                                         const std::vector<int>& outputs, double rel_tol = 1e-10,
                                         HinfMode mode = HinfMode::kCertified);

/// Peak of ||z(t)||_2 over all t >= 0 (between samples included) for the step w(t) =
/// input_scale (empty = ones) applied from t = 0. Method: the discrete loop is marched sample
/// by sample; inside each period z(kT + tau) is evaluated at N + 1 points tau_i = i T / N from
/// the held vector p[k], and between two points the deviation from the chord is at most
/// (T/N)^2 / 8 sup ||z''||, sup ||z''|| <= ||C_z A|| G ||A x[k] + B v[k]||, G >= sup over the
/// period of ||e^{A s}||: e^{mu(A) T} (mu: the logarithmic norm, at most ||A||), or where that
/// is above 1.05, the largest ||e^{A s_k}|| on a grid of 64 steps times e^{mu(A) T / 64} (a plant
/// far from normal has mu(A) T far above its decay). Periods whose bound exceeds the best attained value are
/// re-evaluated with N doubled (up to 2^16), their rounding bounded with the held inputs scaled
/// to move x by O(1) per period, so that the interval does not depend on the inputs' units
/// (tested with B_u times up to 1e7); the refined bound is kept only where it is lower. The march
/// stops when the Lyapunov envelope of the remaining response (A'PA - r^2 P = -r^2 I, r =
/// sqrt(rho(A)), checked) is below the best value. The rounding of the march is bounded to first
/// order and added; on lightly damped loops (spectral radius near 1, P badly conditioned) that
/// bound, not rel_tol, sets the gap upper / peak - 1 (up to ~1e-7 on the randomized tests; a
/// review's 200 harder loops had the attained peak up to 8.5e-6 below a brute-force simulation
/// on 3 of them, the upper bound holding), which is reported as it is. `time` is where the peak is
/// attained or approached, t = kT + tau in s (+inf if it is the final value); at a sampling
/// instant the peak may be the left limit there (the value just before u changes), which the sup
/// includes.
/// @throws NumericalError if the metric fails its check or more than 5e6 periods are needed.
[[nodiscard]] StepPeak step_peak_sampled(const SampledLoop& loop, const std::vector<int>& inputs,
                                         const std::vector<int>& outputs,
                                         const Eigen::VectorXd& input_scale = Eigen::VectorXd(),
                                         double rel_tol = 1e-10);

/// l1 norm of the pulse response of w[k] -> z[k]: max over outputs i of
/// sum_j (|D_ij| + sum_{k >= 1} |C_i A^{k-1} B_j|), the tail after the last sample bounded by
/// kappa_i (||x_K||_P + acc) / (1 - rho_P) in the Lyapunov metric above (acc the march's
/// first-order rounding bound). The march ends when the state's share of that tail is below
/// rel_tol / 4 of the value: the rounding's share decays only at rho_P and is part of the
/// interval either way. The interval is rel_tol wide plus the rounding bound (up to ~1e-5
/// relative on very lightly damped loops in the randomized tests).
/// @throws NumericalError as step_peak_sampled.
[[nodiscard]] PeakToPeak peak_to_peak_sampled(const SampledLoop& loop,
                                              const std::vector<int>& inputs,
                                              const std::vector<int>& outputs,
                                              double rel_tol = 1e-10);

/// phi_ROBUST on the sampled loop (discrete H-infinity norms of w -> effort and w -> error;
/// mode as in robust_measure).
[[nodiscard]] RobustMeasure robust_measure_sampled(
    const SampledLoop& loop, const std::vector<int>& inputs, const std::vector<int>& effort_outputs,
    const std::vector<int>& error_outputs, double delta_D, double delta_x, double rel_tol = 1e-10,
    HinfMode mode = HinfMode::kCertified);

}  // namespace ccs
