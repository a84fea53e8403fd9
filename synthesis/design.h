#pragma once
// The convex-combination design pipeline (paper Sec. 3.3, Eqs. 44-53):
//   1. the generalized plant P from the spec (Eq. 46);
//   2. sample controllers K_j (given gains, dynamic controllers, or LQR from weights);
//   3. closed loops H_j (Eq. 47) and the spec values phi_kj = phi_k(H_j) (Eq. 50);
//   4. the LP for lambda (Eqs. 49-51);
//   5. R_j = K_j (I - P_yu K_j)^-1 (Eq. 48), R* = sum lambda_j R_j (Eq. 52),
//      K* = (I + R* P_yu)^-1 R* (Eq. 53), reduced to a minimal realization;
//   6. the exact check: (P, K*) internally stable, H(P, K*) = sum lambda_j H_j, and every spec
//      evaluated exactly on H* (the verdict uses these exact values, not the LP bound).

#include <Eigen/Core>
#include <optional>
#include <string>
#include <utility>
#include <vector>

#include "lp/lambda_lp.h"
#include "plant_models/generalized_plant.h"
#include "plant_models/state_space.h"
#include "specs/hinf_norm.h"
#include "specs/spec_file.h"
#include "synthesis/exact_lambda.h"
#include "synthesis/progress.h"
#include "synthesis/sample_generation.h"
#include "synthesis/structured.h"
#include "verification/linearization.h"

namespace ccs {

struct SampleResult {
  std::string name;
  ControllerKind kind;
  StateSpace K;           // continuous form, u = K y (static: n_x = 0, D = gain); for LQR
                          // samples the continuous LQR of the spec's weights
  StateSpace K_discrete;  // what runs at the servo rate, u[k] = K_d y[k]: the ZOH of K in
                          // the continuous domain; in the sampled domain static gains as
                          // given, dynamic samples by ZOH, LQR by the sampled-cost DARE
  ClosedLoop loop;        // H_j (continuous, with K) and its stability
  double sampled_spectral_radius = 0.0;  // of the sampled loop with K_discrete
  bool sampled_stable = false;           // that loop is stable (discrete rule)
  bool usable = false;                   // stable and every spec certified in the design's domain
  std::string message;                   // why not usable
  // The controller was made: false where its design (the LQR or LQG Riccati equation, the
  // sampled-cost DARE, the hold) failed its solver's own check; K and K_discrete are then empty
  // (0 x 0), the sample is not usable and `message` says why.
  bool designed = true;
  bool generated = false;            // made by [samples] generate (result.generation)
  Eigen::MatrixXd q, r;              // LQR and LQG samples: the weights
  Eigen::MatrixXd w_noise, v_noise;  // LQG samples: the filter's noise intensities
  double care_residual = 0.0;        // LQR samples: relative CARE residual
  double dare_residual = 0.0;        // LQR samples in the sampled domain: relative DARE residual
  std::vector<double> values;  // phi_k(H_j) in the design's domain, certified upper bound, one
                               // per spec (inf: not usable; NaN: the measure could not be
                               // certified); the LP's matrix phi (Eq. 50)
  std::vector<double> lower;   // attained values of the same (NaN when not evaluated)
  std::vector<bool> meets;     // values[k] <= specs[k].max
  // Both columns, whatever the domain (one of them equals `values`): the continuous loop with K
  // and the sampled loop with K_discrete; NaN where that loop is not stable or the measure could
  // not be certified there.
  std::vector<double> continuous, sampled;
  // The other domain's column (sampled in the continuous domain, continuous in the sampled
  // one) by the verdict rule spec_met, with its attained values; false where not evaluated.
  std::vector<bool> meets_other;
};

/// K* (continuous) discretized by ZOH at another servo rate, with its sampled spec values.
struct ServoSweepPoint {
  double rate_hz = 0.0;
  double spectral_radius = 0.0;  // of the sampled loop
  bool stable = false;
  std::vector<double> sampled;  // certified upper bounds, NaN where unstable or not certified
  std::vector<bool> meets;
};

struct CombinedResult {
  DesignDomain domain = DesignDomain::kContinuous;
  Eigen::VectorXd lambda;           // convex weights, one per sample
  std::vector<double> bound;        // sum_j lambda_j phi_kj (the LP bound, Eq. 44)
  std::vector<double> exact;        // phi_k(H*) on the closed loop with K*, certified upper bound
                                    // (NaN: could not be certified, counts as not met)
  std::vector<double> exact_lower;  // attained values of the same
  std::vector<bool> meets;          // exact[k] <= max_k
  bool meets_all = false;
  // K* in continuous time, its minimal realization (or its recovered one, recovered_realization
  // below, in the continuous domain). In the sampled domain this is the continuous
  // counterpart (the same lambda on the samples' continuous forms, for the continuous column;
  // empty with has_continuous = false when one of their loops is not stable); the designed K*
  // is then K_star_discrete.
  StateSpace K_star;
  bool has_continuous = true;
  Eigen::Index order_before_reduction = 0;
  // K* as designed is its recovered realization, balanced exactly, not the staircase's minimal
  // one: that one's loop was unstable, failed the exact check, or certified fewer specs.
  bool recovered_realization = false;
  bool is_static = false;                  // K* reduced to a static gain (order 0)
  Eigen::VectorXcd poles;                  // poles of K*
  std::optional<Eigen::MatrixXd> dc_gain;  // absent when K* has a pole at s = 0
  ClosedLoop loop;                         // (P, K*)
  // K* met the exact check H(P, K*) = sum lambda_j H_j (kCombinationTol, in the design's
  // domain) on a stable loop. False where the R-parameterization round trip lost more than
  // that on a badly conditioned mix, or gave an unstable loop: K* is then the realization it
  // gave (the closer of the two in the sampled domain), with its own values where its loop is
  // stable, DesignResult::meets_all is false and recovery_message says why.
  bool recovered_exactly = true;
  std::string recovery_message;
  double combination_error = 0.0;  // ||H(P,K*) - sum lambda_j H_j||_2 / ||sum lambda_j H_j||_2
  double feedthrough_error = 0.0;  // the same for the D terms (max abs entry, relative)
  // K* as it runs at the servo rate: the ZOH discretization of K_star (continuous domain), or
  // K* designed at the servo period (sampled domain, Eqs. 48-53 in discrete time).
  StateSpace K_star_discrete;
  // Sampled domain: ||H_d(P, K*) - sum lambda_j H_dj|| on the unit circle (w -> z and the held
  // vector p = [x; w; u]), relative, as combination_error; 0 in the continuous domain.
  double sampled_combination_error = 0.0;
  double sample_time = 0.0;  // s
  // Spectral radius of the sampled loop: the plant discretized by ZOH at the servo rate, closed
  // by K_star_discrete. >= 1 means the exported gains would not be stable on the servo.
  double sampled_spectral_radius = 0.0;
  bool sampled_stable = false;  // that loop is stable by the project's discrete rule
  // Every spec on the sampled loop that runs (the plant with w and u held over T, closed by
  // K_star_discrete; specs/measures_sampled.h), next to `exact`: certified upper bound and
  // attained value, NaN where it could not be certified or the sampled loop is not stable.
  std::vector<double> sampled;
  std::vector<double> sampled_lower;
  std::vector<bool> sampled_meets;
  bool sampled_meets_all = false;
  // The servo rate as a design variable: K* at kServoSweepFactors x the spec's servo rate, and
  // the lowest rate at which its sampled loop is stable (bisection on the spectral radius to
  // 0.1 %, within 1e-3..4 x the servo rate; NaN if it is stable over all of that range, +inf if
  // it is stable nowhere in it).
  std::vector<ServoSweepPoint> servo_sweep;
  double min_stable_rate_hz = 0.0;
};

/// Multiples of [design].servo_rate_hz at which K* is evaluated (10, 20, 25, 50, 100 kHz for
/// the default 50 kHz).
inline constexpr double kServoSweepFactors[] = {0.2, 0.4, 0.5, 1.0, 2.0};

struct LinearizationReport {
  std::vector<LinearizationPoint> points;  // at plant.linearize_at_s; points[0] is the design plant
  double mass_scale = 1.0;
  double max_input_perturbation = 0.0;  // over the points: ||(-B_u) - I||_2
  double max_deviation = 0.0;
  double delta_D = -1.0;  // of the first robust spec, -1 if none
};

/// With [samples] generate: the answer of the given samples alone, before any sample is
/// generated (the report's first of the answers side by side). The LP on their values in the
/// design's domain (its dual certificate says no mix of them does better), and with
/// [lp] exact_lambda the exact optimum over their mixes and its certified lower bound.
struct GivenSamplesAnswer {
  std::size_t n_samples = 0;                      // the first n_samples of DesignResult::samples
  LambdaResult lp;                                // on those samples
  std::optional<ExactLambdaResult> exact_lambda;  // on those samples
  Eigen::VectorXd lambda;                         // the better of the two (n_samples weights)
  // max_k phi_k / alpha_k at `lambda` in the design's domain: the exact value when the
  // exact-lambda optimization ran, otherwise the LP bound (an upper bound of it)
  double worst_normalized = 0.0;
  bool exact = false;  // worst_normalized is an exact evaluation (not the LP bound)
};

struct DesignResult {
  GeneralizedPlant plant;  // the plant designed for (the linearized one for pkm_linearized)
  std::optional<LinearizationReport> linearization;
  std::vector<SampleResult> samples;
  LambdaResult lp;
  // [lp] exact_lambda: the cutting-plane optimum of the exact specs over lambda, when run. K* uses
  // its lambda when it is better than the LP's (combined.lambda says which was used).
  std::optional<ExactLambdaResult> exact_lambda;
  std::optional<SampleGenerationResult> generation;  // [samples] generate
  std::optional<GivenSamplesAnswer> given;           // [samples] generate: before it
  std::optional<StructuredResult> structured;        // [structured]: reported beside K*
  CombinedResult combined;
  bool meets_all = false;          // the design (K*) meets every spec, exactly evaluated
  std::string verdict;             // one plain sentence
  std::vector<std::string> notes;  // warnings a designer should read
};

/// A spec's upper bound meets it when value <= max (1 + kSpecTolerance) (spec_met() below has
/// the whole rule). The measures are accurate to ~1e-10 relative, so a finer comparison would
/// judge rounding noise (1/1e7 evaluates to 1.0000000000000001e-07 against a threshold of
/// 1e-07); it equals the LP's feasibility tolerance (lp/lambda_lp.h), so the bound and the exact
/// verdict use one rule.
inline constexpr double kSpecTolerance = 1e-9;

/// A value attained (a frequency, a time, a sum of the response: the `lower` of a measure's
/// interval) more than this far above the threshold is a witness that the spec is violated:
/// the spec is then not met, though its upper bound be within kSpecTolerance (a review set two
/// thresholds 6e-10 below K*'s attained values and got "meets every spec"). The H-infinity and
/// step-peak witnesses are single evaluations at a frequency or a time, accurate to rounding
/// (~1e-13 relative), and peak_to_peak's is a sum of exactly integrated pieces, a lower bound up
/// to rounding; H2 has no interval, so for it the rule asks value <= max (1 + 1e-10).
inline constexpr double kWitnessTolerance = 1e-10;

/// The verdict rule for one spec of maximum `max`: upper <= max (1 + kSpecTolerance) and not
/// attained > max (1 + kWitnessTolerance). A NaN upper (not certified) is not met; a NaN
/// attained value (none evaluated) does not count against it.
[[nodiscard]] inline bool spec_met(double upper, double attained, double max) {
  return upper <= max * (1.0 + kSpecTolerance) && !(attained > max * (1.0 + kWitnessTolerance));
}

/// Convex weights below this are negligible: a weight of 1e-5 moves no spec by more than 1e-5
/// of a sample's value but makes K* carry that sample's states. They are pruned and the LP
/// re-solved without those samples; the pruned answer is kept only if it is as good (feasible
/// when the original was, worst normalized bound within kLambdaPrune of the original's), and
/// K* is then checked exactly as always.
inline constexpr double kLambdaPrune = 1e-4;

/// Tolerance for the identity H(P, K*) = sum lambda_j H_j (relative H2 norm of the difference).
inline constexpr double kCombinationTol = 1e-9;

struct CombinationError {
  double h2_relative = 0.0;  // ||H - sum l_j H_j||_2 / ||sum l_j H_j||_2 (strictly proper parts)
  double d_relative = 0.0;   // max |D - sum l_j D_j| / max |sum l_j D_j|
};

/// How far H is from the convex mix sum_j l_j H_j (all stable), in the H2 norm, computed by
/// quadrature of each system's own frequency response (no cancellation inside a stacked
/// realization, so differences down to ~1e-14 relative are measurable). A mix of one system at
/// weight exactly 1 in H's own realization (every matrix equal, entry for entry: K* at a vertex
/// of the simplex is that sample) differs from H by nothing: both errors are exactly 0, without
/// a quadrature.
[[nodiscard]] CombinationError combination_error(
    const StateSpace& H, const std::vector<std::pair<double, const StateSpace*>>& mix);

/// The same for discrete systems on the unit circle (z = e^{j theta}, theta in [0, pi]).
[[nodiscard]] CombinationError combination_error_discrete(
    const StateSpace& H, const std::vector<std::pair<double, const StateSpace*>>& mix);

/// The discrete plant of the sampled-data loop as a GeneralizedPlant: (A, B_w, B_u) by one ZOH
/// exponential with w and u held (plant_models/generalized_plant.h), C and D unchanged. The
/// loop algebra (closed_loop, combined_controller, r_parameterization) then holds in discrete
/// time unchanged; its stability must be judged on the unit circle.
[[nodiscard]] GeneralizedPlant discretized_plant(const GeneralizedPlant& plant, double T);

/// A spec's value on one closed loop: a certified interval [lower, value].
struct SpecValue {
  double value = 0.0;     // certified upper bound; the verdict and the LP use this
  double lower = 0.0;     // attained value (a witness: sigma_max at a frequency, y at a time)
  bool certified = true;  // false: an H-infinity estimate inside a search (HinfMode::kEstimate)
};

/// Evaluates one spec on a closed loop H (w -> z of the plant), certified to the relative gap
/// rel_tol (1e-10 for every reported value; a search may ask for less). With need_lower =
/// false the caller uses `value` alone (a search): it is the same number, and `lower` is then
/// a cruder witness where polishing it costs work (the step peak's at its best sample, not at
/// the local maximum; specs/measures.h). hinf: HinfMode::kEstimate for a search that certifies
/// what it keeps; the H-infinity and robust values are then not proven (certified = false;
/// specs/hinf_norm.h). Throws InputError if H is not stable (the measures are defined for
/// stable H only), NumericalError if the measure cannot certify its value.
[[nodiscard]] SpecValue evaluate_spec(const MeasureSpec& spec, const StateSpace& H,
                                      double rel_tol = 1e-10, bool need_lower = true,
                                      HinfMode hinf = HinfMode::kCertified);

/// The same spec on a sampled-data loop (specs/measures_sampled.h), in the same unit. Throws
/// InputError if the loop is not stable, NumericalError if the measure cannot certify.
[[nodiscard]] SpecValue evaluate_spec_sampled(const MeasureSpec& spec, const SampledLoop& loop,
                                              double rel_tol = 1e-10,
                                              HinfMode hinf = HinfMode::kCertified);

/// The sample controller of a spec entry as a state space u = K y. LQR samples are computed
/// here (see the sign convention in plant_models/generalized_plant.h).
/// @throws InputError if the LQR problem is not solvable (naming the controller).
[[nodiscard]] StateSpace sample_controller(const SpecFile& spec, const GeneralizedPlant& plant,
                                           const ControllerSpec& c,
                                           double* care_residual = nullptr);

/// The sample controller as it runs at the servo period T, u[k] = K_d y[k]: in the continuous
/// domain the ZOH of `K` (sample_controller's result); in the sampled domain a static gain as
/// given, a dynamic sample by ZOH, an LQR sample by the sampled-cost discrete LQR of the same
/// weights (lqr/dare.h: lqr_sampled, residual-checked). @throws as sample_controller.
[[nodiscard]] StateSpace sample_controller_discrete(const SpecFile& spec,
                                                    const GeneralizedPlant& plant,
                                                    const ControllerSpec& c, const StateSpace& K,
                                                    double* dare_residual = nullptr);

/// R = K (I - P_yu K)^-1 (Eq. 48) as a state space (y-sized input, u-sized output).
[[nodiscard]] StateSpace r_parameterization(const GeneralizedPlant& plant, const StateSpace& K);

/// K = (I + R P_yu)^-1 R (Eq. 53), the inverse map of r_parameterization, as a state space
/// (generic route: realizes the loop literally, so it carries P_yu's poles as states that
/// only a minimal realization removes).
[[nodiscard]] StateSpace controller_from_r(const GeneralizedPlant& plant, const StateSpace& R);

/// K* = (I + R* P_yu)^-1 R* for R* = sum_j lambda_j R_j (Eqs. 52-53), realized without
/// numerical pole-zero cancellation: in the coordinates xi_j = x_j - x_p (each R_j's copy of
/// the plant state minus K*'s internal plant model) the internal plant model is exactly
/// unobservable, and sum_j lambda_j xi_j = 0 is an exactly invariant (uncontrollable) subspace,
/// so both are dropped by construction. Order: sum_j (n_x + n_Kj) - n_x over lambda_j > 0.
/// With D_yu != 0 the same realization is formed for the strictly proper measurement
/// y' = y - D_yu u (R_j, hence R* and K*, are unchanged by that shift) and shifted back:
/// K* = (I + K'* D_yu)^-1 K'*. lambda >= 0, sum 1.
/// @throws InputError on a weight count that does not match, all weights zero, or a weighted
/// sample whose own loop is ill-posed; NumericalError "K* ... is improper" where
/// I + D_R* D_yu is singular to working precision (Eigen's FullPivLU rank test: no controller
/// in double precision realizes the combination; controller_from_r is then ill-posed as well).
[[nodiscard]] StateSpace combined_controller(const GeneralizedPlant& plant,
                                             const std::vector<StateSpace>& samples,
                                             const Eigen::VectorXd& lambda);

/// Stability of the sampled-data loop: plant (A, B_u, C_y, D_yu) discretized by ZOH with
/// sample time T, closed by the discrete controller Kd (u[k] = C_d x_k + D_d y[k]), judged by
/// the project's rule (plant_models/stability.h; abscissa = spectral radius).
/// @throws NumericalError if the loop is ill-posed.
[[nodiscard]] Stability sampled_loop_stability(const GeneralizedPlant& plant, const StateSpace& Kd,
                                               double T);

/// Spectral radius of the same sampled loop.
[[nodiscard]] double sampled_spectral_radius(const GeneralizedPlant& plant, const StateSpace& Kd,
                                             double T);

/// Every check that depends on the spec alone, so that `synthesize --check` finds it: the
/// sample controllers can be formed (LQR solvable), each closes a well-posed loop with finite
/// matrices, no H2 spec sits on a map with a direct feedthrough for any sample, and the
/// verification fits its size bounds. Messages are "file:line:col: key.path: ...".
/// @throws InputError for any of these; NumericalError if a Riccati solver fails its check.
void validate_design_inputs(const SpecFile& spec);

/// Runs the whole pipeline. Legitimate outcomes (infeasible LP, unmet specs, unstable
/// samples) are in the result; throws InputError / NumericalError otherwise. `progress`
/// (synthesis/progress.h) reports the searches of [samples] generate and [structured].
[[nodiscard]] DesignResult run_design(const SpecFile& spec, const ProgressFn& progress = {});

/// Starts now the worker threads that the design's and the verification's parallel parts share
/// (hardware_concurrency() - 1 of them; otherwise started at the first parallel part). Call it
/// before another thread loads a shared library: creating a thread waits for the dynamic
/// loader's lock, which dlopen() holds while it loads. Idempotent; the workers take no SIGINT,
/// SIGTERM, SIGHUP or SIGQUIT. Without threads (none could be started) the parts run as before.
void start_worker_threads() noexcept;

}  // namespace ccs
