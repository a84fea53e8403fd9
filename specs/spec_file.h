#pragma once
// The design spec file (TOML): schema and loading. Every value is checked when it is read;
// an error is an InputError "file:line:col: key.path: message". The schema, section by
// section (see examples/ for complete files):
//
//   [design]      name, servo_rate_hz (> 0), description (optional),
//                 domain = "continuous" (default) | "sampled": where the samples, the spec
//                 values, the LP, K* and the verdict live. "continuous" is the paper's method
//                 (K* designed in continuous time, then discretized by ZOH for the servo, its
//                 sampled values reported beside); "sampled" designs at the servo period T on
//                 the loop that runs (synthesis/design.h), so the verdict is that loop's.
//   [plant]       kind = "frenet_error" (m_eff kg, noise_eps m, noise_eps_dot m/s)
//                 or "pkm_linearized" (the same keys plus linearize_at_s = [s...], mass_scale;
//                 needs a [verification] table for the path) or "state_space" (A, B_w, B_u, C_z,
//                 D_zw, D_zu, C_y, D_yw, D_yu matrices as lists of rows; w, u, z, y channel-name
//                 lists; z_units optional; D_* default to 0)
//   [[controllers]] name and exactly one of
//                 gain = [[...]]                       (static u = K y, n_u x n_y)
//                 lqr = { q = ..., r = ... }           (diagonal as a list or full as rows;
//                                                      needs C_y invertible and D_yu = 0)
//                 lqg = { q, r, w, v }                 (output feedback, lqr/lqg.h: LQR on
//                                                      a Kalman filter; w the process-noise
//                                                      intensity on the plant's w, default I;
//                                                      v the measurement-noise intensity on y;
//                                                      in the sampled domain by ZOH)
//                 state_space = { A, B, C, D }         (dynamic u = K y)
//   [[specs]]     name, measure ("h2" | "hinf" | "step_peak" | "peak_to_peak" | "robust"),
//                 inputs (w names), outputs (z names), max (> 0 threshold, the paper's alpha_k),
//                 unit (optional), input_scale (step_peak only), and for robust:
//                 effort_outputs, error_outputs, delta_D, delta_x (instead of outputs)
//   [lp]          objective = "max_margin" (default) | "feasibility";
//                 tie_break = "leximin" (default) | "none" (see lp/lambda_lp.h);
//                 exact_lambda = false (default) | true: after the LP, minimize the worst
//                 normalized *exact* spec value over lambda (synthesis/exact_lambda.h, in
//                 the design's domain), and design K* with that lambda when it is better
//   [samples]     optional: generate = false (default) | true: add LQR samples made from the
//                 plant and the specs alone (synthesis/sample_generation.h): each new sample's
//                 diagonal Q (log scale; R from the first LQR sample, else I) is searched by
//                 NLopt's Subplex to minimize the specs weighted by the LP's dual prices, until
//                 the LP bound has target_margin (default 0.05: every spec <= 0.95 of its
//                 threshold), no LQR sample can improve it, or budget (default 4) samples are
//                 made; evaluations (default 150) caps each search. Needs what LQR samples
//                 need (C_y invertible, D_yu = 0).
//   [structured]  optional: form = "static" | "diagonal_pd": a gain of that structure (u = K y;
//                 diagonal_pd needs y = [e; e_dot] with n_y = 2 n_u, K = [diag(k_p) diag(k_d)])
//                 that minimizes the worst normalized spec value, found by NLopt's COBYLA on
//                 the epigraph from K*'s DC gain and the best sample, then certified by the
//                 same exact measures on both loops (synthesis/structured.h); evaluations
//                 (default 400) caps the search. Reported next to K*, exported as a second
//                 controller in gains.json and gains.h.
//   [outputs]     directory (default "out/<design name>"), figures (default true),
//                 paper_comparison (default false): the report's comparison with the paper's
//                 Table III; needs the frenet_error plant and exactly the five Table II samples,
//                 in the order K1..K5 (each spec's Table III column is read from its measure and
//                 outputs, never from names)
//   [machine]     optional: the 3-PPRS machine parameters (see specs/machine_table.h)
//   [verification] optional: nonlinear verification of K* (see specs/verification_spec.h)
//   [campaign]    optional, with [verification]: a Monte-Carlo campaign of K* over drawn machines
//                 (see specs/campaign_spec.h; `synthesize --campaign N` sets the draws)

#include <Eigen/Core>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "plant_models/generalized_plant.h"
#include "plant_models/machine.h"
#include "plant_models/state_space.h"
#include "specs/campaign_spec.h"
#include "specs/verification_spec.h"

namespace ccs {

enum class ControllerKind { kGain, kLqr, kLqg, kStateSpace };
enum class MeasureKind { kH2, kHinf, kStepPeak, kPeakToPeak, kRobust };
enum class LpObjectiveName { kFeasibility, kMaxMargin };
enum class LpTieBreakName { kNone, kLeximin };
enum class DesignDomain { kContinuous, kSampled };

[[nodiscard]] const char* to_string(ControllerKind k);
[[nodiscard]] const char* to_string(MeasureKind k);
[[nodiscard]] const char* to_string(DesignDomain d);  // "continuous" | "sampled"

struct ControllerSpec {
  std::string name;
  std::string key_path;  // "controllers[2]", for messages
  ControllerKind kind;
  Eigen::MatrixXd gain;  // kGain: n_u x n_y
  Eigen::MatrixXd q, r;  // kLqr, kLqg: n_x x n_x and n_u x n_u (symmetric; r positive definite)
  // kLqg (lqr/lqg.h): the Kalman filter's process-noise intensity on the plant's w (n_w x n_w,
  // PSD; default I) and measurement-noise intensity (n_y x n_y, positive definite)
  Eigen::MatrixXd w_noise, v_noise;
  StateSpace dynamic;  // kStateSpace
};

struct MeasureSpec {
  std::string name;
  std::string key_path;  // "specs[3]"
  MeasureKind measure;
  std::vector<int> inputs;   // indices into plant.w_names
  std::vector<int> outputs;  // indices into plant.z_names (not used by robust)
  std::vector<std::string> input_names, output_names;
  double max = 0.0;  // alpha_k, threshold; the spec is met when value <= max
  std::string unit;
  Eigen::VectorXd input_scale;  // step_peak: step amplitude per input (default ones)
  // robust: phi = delta_D ||T_(effort <- w)||_inf + delta_x ||T_(error <- w)||_inf
  std::vector<int> effort_outputs, error_outputs;
  std::vector<std::string> effort_output_names, error_output_names;
  double delta_D = 0.0, delta_x = 0.0;
};

struct SpecSource;  // the parsed TOML document (spec_file.cpp)

struct SpecFile {
  std::string path;  // as given on the command line
  std::string text;  // the file's bytes (for hashing and the report)
  std::string design_name;
  std::string description;
  double servo_rate_hz = 0.0;  // Hz
  DesignDomain domain = DesignDomain::kContinuous;
  GeneralizedPlant plant;
  FrenetErrorParams frenet;  // when plant.kind is "frenet_error" or "pkm_linearized"
  // plant.kind == "pkm_linearized": the design plant is the PKM's feedback-linearized error
  // dynamics linearized at linearize_at_s[0] on the [verification] path (synthesis builds it;
  // until then `plant` holds the ideal frenet_error plant with the same channels).
  std::vector<double> linearize_at_s;
  double linearize_mass_scale = 1.0;  // plant masses / controller-model masses
  std::vector<ControllerSpec> controllers;
  std::vector<MeasureSpec> specs;
  LpObjectiveName objective = LpObjectiveName::kMaxMargin;
  LpTieBreakName tie_break = LpTieBreakName::kLeximin;
  bool exact_lambda = false;  // [lp] exact_lambda
  struct SampleGeneration {
    bool enabled = false;         // [samples] generate
    int budget = 4;               // at most this many generated samples
    double target_margin = 0.05;  // stop once the LP bound is <= (1 - target_margin) alpha
    int evaluations = 150;        // spec evaluations per sample search
  } generation;
  struct Structured {
    bool enabled = false;      // a [structured] table was given
    bool diagonal_pd = false;  // form = "diagonal_pd" (else "static")
    int evaluations = 400;     // spec-set evaluations of the search
  } structured;
  std::string output_directory;  // "" = not set in the file
  bool figures = true;
  bool paper_comparison = false;                 // [outputs] paper_comparison
  Machine machine;                               // [machine], Table IV defaults when absent
  bool has_machine = false;                      // a [machine] table was given
  std::optional<VerificationSpec> verification;  // [verification], when given
  std::optional<CampaignSpec> campaign;          // [campaign], when given (needs [verification])
  /// The parsed file, kept for where(), which finds a key path's line and column in it when a
  /// message needs them (null for a SpecFile built in code).
  std::shared_ptr<const SpecSource> source;

  /// "file:line:col: key.path" for a message about `key_path`, located at the key itself or,
  /// if it is not in the file (a default), at its nearest parent that is; "file: key.path"
  /// if none is.
  [[nodiscard]] std::string where(const std::string& key_path) const;
};

/// Reads and validates a spec file. Throws InputError (file:line:col: key: message) for
/// syntax errors, unknown keys, wrong types, missing keys, NaN/inf, wrong matrix sizes,
/// unknown channel names, negative thresholds, duplicated names, R not positive definite.
[[nodiscard]] SpecFile load_spec_file(const std::string& path);

/// The same from text already in memory; `path` is used in messages only.
[[nodiscard]] SpecFile parse_spec(const std::string& text, const std::string& path);

}  // namespace ccs
