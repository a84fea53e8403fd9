#pragma once
// Monte-Carlo campaign of K* on the nonlinear machine (the spec's [campaign],
// specs/campaign_spec.h): each draw is a machine drawn from the stated tolerances, on which K*
// runs the [verification] path with the verification's control law, sensors and limits.
//
// Reproducibility: draw i's random numbers come from a generator seeded by (seed, i) alone
// (SplitMix64 of both, feeding std::mt19937_64), and the quantities are drawn in a fixed order,
// so draw i is the same whatever runs it: one thread or many, one process or many MPI ranks.
// Results are kept by index; the summary is computed from them in index order, so a campaign
// split any way gives the same numbers, bit for bit.

#include <Eigen/Core>
#include <cstdint>
#include <functional>
#include <memory>
#include <string>
#include <vector>

#include "control/control_law.h"
#include "specs/spec_file.h"
#include "synthesis/design.h"

namespace ccs {

/// One uncertain quantity of the campaign, in the fixed order of campaign_parameters().
struct CampaignParameter {
  std::string name;  ///< "m_platform", "spindle_rpm", "delay_ticks", ...
  std::string unit;  ///< "kg", "m", "rpm", "" (a count), ...
  double nominal = 0.0;
  bool varies = false;       ///< drawn (else every draw has the nominal value)
  std::string distribution;  ///< "uniform [lo, hi]", "Bernoulli p = 0.5", "fixed"
};

/// The campaign's quantities for `spec` (which must have [campaign] and [verification]), with
/// their nominal values and distributions. The values of a draw follow this order.
[[nodiscard]] std::vector<CampaignParameter> campaign_parameters(const SpecFile& spec);

/// The values of draw `index` (0-based), in the order of campaign_parameters(): a function of
/// (spec.campaign->seed, index) only.
[[nodiscard]] std::vector<double> campaign_draw_values(const SpecFile& spec, std::int64_t index);

/// The seed of draw `index`'s sensor noise ([verification] seed of its run): number 20 of the
/// draw's random stream, after the 20 quantities that existed when it was introduced and before
/// those appended later (the encoder noise), so that a campaign that does not use them draws
/// every noise sequence as before they existed. A function of (spec.campaign->seed, index) only.
[[nodiscard]] unsigned campaign_sensor_seed(const SpecFile& spec, std::int64_t index);

enum class CampaignOutcome : int {
  kPassed = 0,        ///< completed, limits met, sampled loop stable
  kFailedLimits = 1,  ///< completed, a [verification.limits] limit exceeded
  kUnstableLoop = 2,  ///< the sampled loop of this machine (delay, mismatch) is not stable
  kDiverged = 3,      ///< the run stopped: divergence or the pose left the workspace
  kControllerFailed = 4,
  /// The drawn machine is outside the Machine parameter ranges (plant_models/machine.h), e.g. a
  /// spread that takes a mass below 1e-6 kg or r_pf past r_base: not simulated, a failed draw.
  kInadmissible = 5,
};
inline constexpr int kCampaignOutcomes = 6;
[[nodiscard]] const char* to_string(CampaignOutcome o);
/// The draw has no max error over its run (it stopped or did not run): diverged, controller
/// failed, inadmissible. Such a draw ranks above every error in the statistics.
[[nodiscard]] bool stopped(CampaignOutcome o);

/// What one draw gave. Only numbers, so that MPI ranks can ship it (pack/unpack below).
struct CampaignDraw {
  std::int64_t index = 0;
  std::vector<double> values;  ///< campaign_draw_values(spec, index)
  CampaignOutcome outcome = CampaignOutcome::kPassed;
  bool near_singular = false;    ///< the path comes within the drawn machine's singularity margin
  double sigma_min = 0.0;        ///< smallest sigma_min of J^-1 along the path (drawn machine)
  double spectral_radius = 0.0;  ///< worst sampled-loop spectral radius along the path
  double max_contour_error_true = 0.0;   ///< m (at the stop if the run did not complete)
  double max_lag_error_true = 0.0;       ///< m
  double max_lag_error_estimated = 0.0;  ///< m
  double saturated_ticks = 0.0;
  double duration_s = 0.0;  ///< simulated machine time (t at the stop)
  /// The compared controllers on the same machine ([campaign] compare), 3 numbers each:
  /// outcome code, max true contour error (m), max true lag error (m).
  std::vector<double> compared;
  [[nodiscard]] bool passed() const { return outcome == CampaignOutcome::kPassed; }
};

/// Runs draw `index` with the controller `linear` (K* as it runs at the servo rate). A drawn
/// machine outside the parameter ranges is the outcome kInadmissible, not an error.
/// @throws InputError for settings the simulation rejects; NumericalError from the simulation.
[[nodiscard]] CampaignDraw run_campaign_draw(const SpecFile& spec, const DiscreteController& linear,
                                             std::int64_t index);
/// The same with several controllers on the same drawn machine: laws[0] (K*) gives the draw's
/// record, the others its `compared` entries (in order). `reference`: the path's ticks over
/// the draw's duration (tabulate_reference()), shared by the draws of a campaign; the same
/// bits with or without it.
[[nodiscard]] CampaignDraw run_campaign_draw(const SpecFile& spec,
                                             const std::vector<DiscreteController>& laws,
                                             std::int64_t index,
                                             std::shared_ptr<const ReferenceTicks> reference = {});

/// Runs the draws `indices` on `threads` threads (0: every core), each on its own index, and
/// returns them in the order of `indices` (with four or more, the path's ticks read once for
/// all of them: ~500 B a tick, 100 MB for draws of 200,000 ticks). `progress(done, total)` is
/// called from the calling thread after each completed draw (may be empty). After an exception of a
/// draw no new draw starts; once every thread has stopped, the exception of the first failed draw
/// in the order of `indices` is rethrown (also one thrown by `progress`).
[[nodiscard]] std::vector<CampaignDraw> run_campaign_draws(
    const SpecFile& spec, const DiscreteController& linear,
    const std::vector<std::int64_t>& indices, int threads,
    const std::function<void(std::size_t, std::size_t)>& progress = {});
[[nodiscard]] std::vector<CampaignDraw> run_campaign_draws(
    const SpecFile& spec, const std::vector<DiscreteController>& laws,
    const std::vector<std::int64_t>& indices, int threads,
    const std::function<void(std::size_t, std::size_t)>& progress = {});

/// A draw as doubles (MPI's unit of transfer) and back; unpack throws std::invalid_argument on a
/// buffer of the wrong length.
[[nodiscard]] std::vector<double> pack(const std::vector<CampaignDraw>& draws);
[[nodiscard]] std::vector<CampaignDraw> unpack(const std::vector<double>& buffer,
                                               std::size_t n_values, std::size_t n_compared = 0);

/// Clopper-Pearson ("exact") two-sided interval of a binomial proportion: k successes of n at
/// `confidence` (lower = 0 when k = 0, upper = 1 when k = n): the p where P(X >= k | p) and
/// P(X <= k | p) equal (1 - confidence) / 2, by bisection to 1e-13 on the tail sums in log form.
/// @throws std::invalid_argument if k > n, n == 0 or confidence is outside (0, kMaxConfidence].
struct Interval {
  double lower = 0.0, upper = 1.0;
};
[[nodiscard]] Interval clopper_pearson(std::int64_t k, std::int64_t n, double confidence);

/// Spearman's rank correlation (ties get their average rank; +inf ranks above every finite
/// value). NaN when either series is constant or shorter than 3.
[[nodiscard]] double spearman(const std::vector<double>& x, const std::vector<double>& y);

/// The q-quantile (0 <= q <= 1) by linear interpolation between order statistics (Hyndman-Fan
/// type 7, numpy's default); +inf values are ordered last. @throws std::invalid_argument on an
/// empty input.
[[nodiscard]] double quantile(std::vector<double> values, double q);

struct CampaignQuantiles {
  std::vector<double> q = {0.5, 0.9, 0.95, 0.99, 1.0};
  std::vector<double> contour, lag;  ///< m; +inf where the quantile falls on a stopped run
};

struct CampaignSensitivity {
  std::string parameter;
  double rho_contour = 0.0, rho_lag = 0.0;  ///< Spearman, over every draw
};

/// A compared controller's statistics over the same draws.
struct CampaignCompared {
  std::string name;
  std::int64_t passed = 0, stopped = 0;
  Interval pass_rate;
  CampaignQuantiles quantiles;
};

struct CampaignResult {
  CampaignSpec settings;  ///< as run (draws may come from --campaign N)
  std::vector<CampaignParameter> parameters;
  std::vector<CampaignDraw> draws;  ///< in index order 0..draws-1
  std::int64_t passed = 0;
  Interval pass_rate;               ///< Clopper-Pearson at settings.confidence
  bool meets_min_pass_rate = true;  ///< pass_rate.lower >= settings.min_pass_rate
  std::int64_t near_singular = 0, stopped = 0, unstable = 0;
  CampaignQuantiles quantiles;
  std::vector<CampaignSensitivity> sensitivity;  ///< varied parameters, by |rho_contour| desc.
  std::vector<std::int64_t> worst;  ///< indices of the (up to 5) largest max true contour errors
  std::string message;              ///< one sentence for the verdict
  std::vector<CampaignCompared> compared;  ///< [campaign] compare: the other controllers
};

/// The statistics of a complete set of draws (any order; sorted here by index);
/// `compared_names` names the draws' compared controllers, in order.
/// @throws std::invalid_argument if the indices are not exactly 0..n-1 or a draw's compared
/// entries do not match the names.
[[nodiscard]] CampaignResult summarize_campaign(
    const SpecFile& spec, std::vector<CampaignDraw> draws,
    const std::vector<std::string>& compared_names = {});

/// `synthesize --campaign N` and `ccsynth.synthesize(campaign=N)`: N draws of the spec's
/// [campaign], or of the defaults (specs/campaign_spec.h) when the spec has none.
/// @throws InputError naming the spec without [verification] (no path to run), or N outside
/// [1, kMaxCampaignDraws].
void set_campaign_draws(SpecFile& spec, int draws);

/// K* as it runs at the servo rate (the design's discrete K*, a static gain or a dynamic
/// controller). @throws InputError if the design has no K*.
[[nodiscard]] DiscreteController kstar_controller(const DesignResult& design);

/// The controllers a campaign runs: K* first, then with [campaign] compare the structured gain
/// (if the design has one) and every usable sample of the machine's 3 x 6 shape, each as it
/// runs at the servo rate. @throws InputError if the design has no K*.
struct CampaignController {
  std::string name;
  DiscreteController law;
};
[[nodiscard]] std::vector<CampaignController> campaign_controllers(const SpecFile& spec,
                                                                   const DesignResult& design);

/// The whole campaign in this process: draws 0..spec.campaign->draws-1 of K* on
/// spec.campaign->threads threads, summarized. Preconditions: [campaign] and [verification].
/// @throws as run_campaign_draws().
[[nodiscard]] CampaignResult run_campaign(
    const SpecFile& spec, const DesignResult& design,
    const std::function<void(std::size_t, std::size_t)>& progress = {});

}  // namespace ccs
