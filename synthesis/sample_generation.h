#pragma once
// Generated samples ([samples] generate, specs/spec_file.h): LQR sample controllers made from
// the plant and the specs alone, by column generation on the lambda LP (lp/lambda_lp.h). Where
// the plant does not measure its whole state (C_y not square and invertible, or D_yu != 0) the
// samples are output-feedback LQG controllers instead (lqr/lqg.h): the same search over
// log10 diag Q, and beside it over log10 diag V, the measurement-noise intensity of the
// Kalman filter (+- 4 decades: the filter's bandwidth moves with its fourth root), with W and R
// fixed (the first LQG sample's, else I). V starts at the measurement noise the plant models
// through D_yw (diag(D_yw W D_yw^T)), or at a given LQG sample's V.
//
// Why column generation: at the LP's max-margin optimum t the dual prices y (y >= 0, sum 1;
// LambdaResult::spec_weights) certify that no mix of the current samples does better than t,
// because every sample j scores sum_k y_k phi_kj / alpha_k >= t. A new sample improves the
// LP bound only if it scores below t under the same prices, and then it always does (adding
// a column whose reduced cost is negative). So each new sample minimizes the priced sum
//   f(Q) = sum_k y_k phi_k(H(K_lqr(Q, R))) / alpha_k
// over the LQR family: a weighted scalarization of the specs that the LP itself chose, not
// one spec at a time (one spec alone drives the gain to the search box's edge, e.g. infinite
// stiffness for a position spec, which no mix can use).
//
// The search: Q = diag(10^theta), theta in R^{n_x}, R fixed (the first LQR sample's R, else
// I: scaling Q and R together does not change the gain), by NLopt's Subplex (LN_SBPLX, a
// derivative-free local method: the spec values are certified numbers, not smooth functions
// with gradients), within 2 decades of the start, from the given sample that scores best
// under y (an LQR sample's own Q; for any other sample diag(C_y' K' R K C_y), the weights
// under which its own gain costs what an LQR gain of that size would). An unstable candidate
// scores +inf. Spec values in the search have a relative gap of 1e-3, their H-infinity parts
// estimated (specs/hinf_norm.h HinfMode::kEstimate: the certificate proves the same number
// whenever its first try holds; on the default spec the searches' certificates were a third
// of the design's CPU time), and the search's best candidate is certified to that gap before
// it joins the pool (the reported values, by run_design, to 1e-10); where it cannot be
// certified, the search runs again on certified values, in which an uncertifiable candidate
// scores +inf. Where a candidate on the way cannot be certified, its estimate stands where a
// certified search scores +inf, and the search may end elsewhere (1 of 265 random cases,
// tests/synthesis/test_search_random.cpp). The search prices are the LP's with 10 % spread
// evenly (see sample_generation.cpp); acceptance uses the LP's own.
//
// Stops when the LP bound is <= 1 - target_margin on every spec, when the best sample found
// does not score below t (reported; the search is local, so this is not a proof that no LQR
// sample would), or after `budget` samples. In the sampled domain the samples are lqrd gains of the
// weights.

#include <Eigen/Core>
#include <string>
#include <vector>

#include "specs/hinf_norm.h"
#include "specs/spec_file.h"
#include "synthesis/progress.h"

namespace ccs {

struct GeneratedSample {
  ControllerSpec controller;  // kind kLqr, name "gen<i>", q = diag(10^theta), r
  Eigen::VectorXd prices;     // the LP dual prices y it was searched under (n_specs)
  int target_spec = -1;       // the spec with the largest price ("generated for")
  double priced = 0.0;        // its score sum_k y_k phi_k / alpha_k
  double lp_before = 0.0;     // LP bound (worst normalized) before adding it
  double lp_after = 0.0;      // and after
  int evaluations = 0;        // spec-set evaluations of its search
};

struct SampleGenerationResult {
  std::vector<GeneratedSample> samples;
  double lp_start = 0.0;  // LP bound on the given samples (+inf if none is usable)
  double lp_end = 0.0;    // LP bound with the generated samples
  int evaluations = 0;    // all searches together
  double seconds = 0.0;   // wall time
  std::string stop_reason;
};

/// What a generated sample is scored with (values certified to the gap rel_tol), or an empty
/// vector if its continuous or its sampled loop at the servo rate is unstable. In the sampled
/// domain: the sampled values. In the continuous domain: for H-infinity, robust and H2 specs
/// the worse of the continuous and the sampled value, for step peak and peak-to-peak the
/// continuous one. Why: the gain runs sampled, and in continuous time every spec but the
/// effort improves with stiffness, so a search on the continuous values alone drives the gains
/// past what the servo can hold (measured on the default spec: K_p ~ 1e9, a sampled spectral
/// radius of 571); the frequency-domain sampled values are cheap (the unit circle) and feel the
/// hold's delay, while the sampled step peak marches period by period (a candidate with a
/// 0.2 rad/s mode took 1.7 s and exceeded its limit), and for loops the servo holds it is
/// within 0.01 % of the continuous one on the default spec.
/// @throws InputError if the LQR problem of `c` is not solvable, NumericalError if a value
///         cannot be certified.
[[nodiscard]] std::vector<double> sample_spec_values(const SpecFile& spec,
                                                     const GeneralizedPlant& P,
                                                     const ControllerSpec& c, double rel_tol);

/// The same values for a controller given as its continuous form K and the form Kd that runs
/// at the servo period (a static gain: both the same). With prices, the evaluation goes
/// frequency-domain specs first and stops once the priced partial sum exceeds abandon_above
/// (the remaining values are +inf, the partial sum in *partial): the searches' shortcut past
/// candidates already worse than their best. The frequency-domain values are computed side by
/// side on the worker pool (one after the other on this thread when the pool is busy, e.g.
/// inside a pool task, or cannot be used); the values, the abandoned specs and the partial sum
/// are those of the serial evaluation. Of a spec whose two values both fail, the sampled one's
/// exception is thrown. hinf: HinfMode::kEstimate inside a search (the H-infinity and robust
/// values AB13DD's estimates, not proven: specs/hinf_norm.h), whose caller certifies what it
/// keeps.
/// @throws NumericalError if a value cannot be certified.
[[nodiscard]] std::vector<double> search_values(
    const SpecFile& spec, const GeneralizedPlant& P, const StateSpace& K, const StateSpace& Kd,
    double rel_tol, const Eigen::VectorXd* prices = nullptr, double abandon_above = 1e300,
    double* partial = nullptr, HinfMode hinf = HinfMode::kCertified);

/// Generates LQR samples as described above. phi: n_specs x n_given values of the given
/// samples in the design's domain, usable: which of them the LP may use. The names avoid
/// those of spec.controllers. `progress` is told the share of the evaluation budget spent.
/// search_hinf: how the searches score their candidates' H-infinity values (kEstimate: see
/// above; kCertified: every candidate certified, the slower search the estimates reproduce).
/// @throws NumericalError if the LP fails its own check.
[[nodiscard]] SampleGenerationResult generate_samples(const SpecFile& spec,
                                                      const GeneralizedPlant& P,
                                                      const Eigen::MatrixXd& phi,
                                                      const std::vector<bool>& usable,
                                                      const ProgressFn& progress = {},
                                                      HinfMode search_hinf = HinfMode::kEstimate);

}  // namespace ccs
