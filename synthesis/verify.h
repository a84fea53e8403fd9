#pragma once
// Nonlinear verification of a design (issue: "verify K* in a simulation of the full nonlinear
// 3-PPRS model, with the same control-law code a user would link into the servo loop"):
// the path is checked for singularity proximity first, then K* (and, for comparison, the
// samples) run in the sampled-data simulation of verification/simulation.h, then the paper's
// studies (Figs. 6-11) as the spec asks. Everything here is a result; the caller decides the
// exit code from VerificationReport::passed.

#include <functional>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "specs/spec_file.h"
#include "synthesis/campaign.h"
#include "synthesis/design.h"
#include "verification/simulation.h"

namespace ccs {

enum class VerificationStatus {
  kPassed,            // every limit of [verification.limits] met
  kFailedLimits,      // a limit is exceeded (named in `limits`)
  kRefusedSingular,   // the path comes near a parallel singularity and singularity = "refuse"
  kSimulationFailed,  // the K* run diverged or the controller failed
  kNotSimulated,      // the design has no K* (no sample stabilizes the plant)
  kUnstableLoop,      // the sampled loop as simulated (servo rate, delay, drive lag, plant
                      // mismatch along the path) is unstable or marginal, whatever the limits
};
[[nodiscard]] const char* to_string(VerificationStatus s);

struct LimitCheck {
  std::string name;  // "max_contour_error_m", ...
  double value = 0.0, limit = 0.0;
  bool ok = true;
};

struct NamedRun {
  std::string name;
  SimulationResult result;
};

/// One simulated machine: the controller's model changed as [verification.plant] says.
struct PlantVariant {
  std::string name;         // "plant" or "mirrored plant"
  std::string description;  // what differs from the model, e.g. "m_platform x 1.1, ..."
  Machine machine;
  PlantImperfections imperfections;
};

/// The machines the verification simulates: the plant of [verification.plant] (with
/// plant_mass_scale) and, with both_directions and a mismatch to mirror, its mirror image
/// (factors f -> 1/f, offsets and the spindle speed error negated). @throws InputError located
/// at verification.plant when a scaled machine is not admissible.
[[nodiscard]] std::vector<PlantVariant> plant_variants(const SpecFile& spec);

/// The sampled loop of `cfg` at the servo period with the delay, the drive lag and each
/// variant's mass and friction mismatch frozen at `samples` poses along the path (LoopModel of
/// verification/simulation.h): the worst (largest spectral radius) over poses and variants.
struct LoopVerdict {
  SampledLoopCheck worst;
  double t_worst = 0.0;  // s, the pose of the worst check
  std::string variant;   // its plant
  int poses = 0;         // poses checked (over all variants); 0: not checked, counted as not stable
};
[[nodiscard]] LoopVerdict sampled_loop_verdict(const SpecFile& spec, const ControlLawConfig& cfg,
                                               const std::vector<PlantVariant>& variants,
                                               int samples = 41);

/// The structured gain ([structured], synthesis/structured.h) on the nonlinear machine: the
/// same path, machines, loop check and limits as K*.
struct StructuredVerification {
  bool simulated = false;      // every run completed
  bool passed = false;         // limits met and the sampled loop as simulated stable
  std::vector<NamedRun> runs;  // one per simulated machine (statistics only, no traces)
  LoopVerdict loop;
  std::vector<LimitCheck> limits;
  double max_contour_error_true = 0.0;  // m, worst over the machines
  double max_lag_error_true = 0.0;      // m
  std::string message;
};

/// Simulates the static gain K (3 x 6, u = K [eps; eps_dot] in the Frenet frame, the control
/// law of K*) on each machine of `variants` as verify_design does K*. Precondition:
/// spec.verification is set. A gain of another shape is a result (not simulated, message).
/// @throws InputError for settings the simulation rejects; NumericalError from the simulation.
[[nodiscard]] StructuredVerification verify_structured_gain(
    const SpecFile& spec, const Eigen::MatrixXd& K, const std::vector<PlantVariant>& variants);

/// One run of the verification's path (spec.verification) with the control law `linear`
/// (u = K [eps; eps_dot] in the Frenet frame, at the servo rate: a static gain or a dynamic
/// discrete controller, as K* runs) on the simulated machine `variant` of plant_variants(spec)
/// (0: the plant), for duration_s of machine time (<= 0: the path's duration), with the
/// verification's sensors, delay, limits, spindle and gyroscopic compensation. The trace is
/// recorded at 1 kHz. Precondition: spec.verification is set.
/// @throws InputError for settings the simulation rejects or a variant out of range;
///         NumericalError from the simulation.
[[nodiscard]] SimulationResult simulate_design_path(const SpecFile& spec,
                                                    const DiscreteController& linear,
                                                    double duration_s = 0.0,
                                                    std::size_t variant = 0);

struct VerificationReport {
  VerificationStatus status = VerificationStatus::kPassed;
  bool passed = false;
  std::string message;
  std::vector<std::string> warnings;
  std::string conditions;  // one sentence: what the runs simulate (mismatch, spindle, ...)
  // the path (Fig. 6)
  std::string path_kind;
  double path_duration_s = 0.0;
  SpeedRange speed;
  PathExtremum min_radius;
  SingularityScan singularity;
  std::vector<PlantVariant> plants;  // the simulated machines (first: `kstar`)
  LoopVerdict loop;                  // decides with the limits
  // the K* run and its step-halving twin
  SimulationResult kstar;
  std::vector<NamedRun> kstar_other_plants;  // K* on the other variants (the mirrored plant)
  double step_halving_change = 0.0;     // |max_e(h/2) - max_e(h)| / max_e(h) on the disturbed run
  double step_halving_max_error = 0.0;  // m, the disturbed run's max true contour error
  std::vector<NamedRun> samples;        // compare_samples
  std::optional<StructuredVerification> structured;  // the structured gain, when the design has one
  std::optional<CampaignResult> campaign;            // [campaign]: set by the caller (run_campaign)
  std::vector<LimitCheck> limits;
  // studies
  std::vector<double> sweep_rpm, sweep_max_contour, sweep_max_lag;  // Fig. 8, compensation off
  SimulationResult gyro_uncompensated;                              // Fig. 7 companion
  std::vector<NamedRun> contour_vs_axial;                           // Fig. 10
  double contour_vs_axial_kp_norm = 0.0, contour_vs_axial_kd_norm = 0.0;
  std::vector<NamedRun> table_v;  // Fig. 11
  std::string study_disturbance;  // what drives the comparison studies
  // [verification.studies] path, gyro, circular_vs_true: which figures and sections the
  // report shows (the runs behind them also serve the K* checks, so they always run)
  bool show_path = true, show_gyro = true, show_circular_vs_true = true;
};

/// Largest simulated length of one verification run: servo ticks, and recorded trace samples
/// (~300 bytes each).
inline constexpr double kMaxVerificationTicks = 2e8;
inline constexpr double kMaxVerificationRecords = 4e6;

/// Throws InputError (located at [verification]) if the verification the spec describes
/// would exceed those bounds or its plant mismatch gives an inadmissible machine; nothing when
/// the spec has no [verification].
void check_verification_budget(const SpecFile& spec);

/// The reference of the verification's runs, read once (tabulate_reference() at the servo
/// rate over the path's duration), for a caller that reads it while the design runs and hands
/// it to verify_design(). Null without a [verification], where the ticks would take more than
/// 256 MB, or where that memory cannot be had (the runs then read the path themselves). ~500 B a
/// tick: 100 MB, 20-170 ms for the default spec's 200,000 (most of it the first touch of the
/// memory).
[[nodiscard]] std::shared_ptr<const ReferenceTicks> verification_reference(const SpecFile& spec);

/// Runs the verification that `spec.verification` describes on `design` (its K*).
/// `progress(fraction, what)` (may be empty) is called after the scans and after each run; the
/// runs share all cores, so it is called from their threads, one call at a time. `reference`:
/// verification_reference(spec), if the caller has it; else it is read here. The results are
/// the same bits with or without it.
/// Preconditions: spec.verification is set; design has a K*.
/// @throws InputError for settings the simulation rejects; NumericalError from the simulation.
[[nodiscard]] VerificationReport verify_design(
    const SpecFile& spec, const DesignResult& design,
    const std::function<void(double, const std::string&)>& progress = {},
    std::shared_ptr<const ReferenceTicks> reference = {});

/// Whether the spec's [campaign] runs after this verification: only when the verification
/// simulated K* (not after a path refused near a singularity, nor without a K*).
[[nodiscard]] bool campaign_follows(const SpecFile& spec, const VerificationReport& v);

/// The paper's Table V controllers (K_p, K_d diagonal): 1 = (1e6, 9e3) on every axis, 2 =
/// (0.6e6, 1.15e6, 1.15e6; 6.5e3, 10e3, 10e3), 3 = (0.3e6, 1.21e6, 1.21e6; 4.5e3, 10.5e3, 10.5e3).
/// K_p2 is illegible in the text; ours matches its printed Frobenius norm 1.734e6.
[[nodiscard]] std::vector<std::pair<std::string, Matrix36d>> table_v_controllers();

}  // namespace ccs
