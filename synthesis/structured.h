#pragma once
// A structured controller ([structured], specs/spec_file.h): the static gain u = K y of a
// given structure that minimizes the worst normalized spec value
//   F(K) = max_k phi_k(H(K)) / alpha_k,
// for drives that accept only a static gain or decoupled PD gains (the paper prints K* as a
// static [K_p K_d], Eq. 55, although its K* is dynamic).
//
// Unlike the mix of samples this problem is not convex in K. The search: NLopt's COBYLA
// (derivative-free, handles the nonsmooth max as the epigraph "minimize t subject to
// phi_k / alpha_k <= t") over scaled coordinates K = K0 + S theta (S = |K0| entrywise, or
// the row's scale where K0 is 0), from two starts: K*'s DC gain and the best usable sample's
// static (or DC) gain, each projected onto the structure, searched side by side (on the worker
// pool, or on threads of their own when it is busy); the better end wins (the earlier start on
// a tie, as in a serial run). The values
// scored in the search are those of the generated samples (synthesis/sample_generation.h:
// search_values; both loops must be stable) to a relative gap of 1e-6, their H-infinity parts
// estimated, not certified (specs/hinf_norm.h HinfMode::kEstimate). The answer
// is then certified like K*: every spec on the continuous loop and on the sampled loop at the
// servo rate (a static gain runs unchanged), to 1e-10, with the project's stability rules.
//
// Forms: "static" (every entry free, n_u x n_y) and "diagonal_pd" (y = [e; e_dot], n_y = 2 n_u,
// K = [diag(k_p) diag(k_d)], 2 n_u parameters).

#include <Eigen/Core>
#include <string>
#include <vector>

#include "plant_models/generalized_plant.h"
#include "specs/hinf_norm.h"
#include "specs/spec_file.h"
#include "synthesis/progress.h"

namespace ccs {

struct StructuredResult {
  std::string form;             // "static" | "diagonal_pd"
  Eigen::MatrixXd K;            // n_u x n_y, u = K y (continuous and at the servo rate)
  std::string start;            // the start the answer came from
  double start_value = 0.0;     // F at that start, search values, certified (+inf if
                                // unusable)
  double search_value = 0.0;    // F at the answer, search values (H-infinity estimated)
  bool stable = false;          // continuous loop (project rule)
  bool sampled_stable = false;  // sampled loop at the servo rate
  double sampled_spectral_radius = 0.0;
  std::vector<double> continuous, sampled;  // certified upper bounds (NaN: not evaluated)
  std::vector<bool> meets, sampled_meets;   // in that domain
  bool meets_all = false;                   // in the design's domain
  bool sampled_meets_all = false;
  double worst_normalized = 0.0;  // max_k value / alpha_k in the design's domain
  int evaluations = 0;
  double seconds = 0.0;
  std::string message;  // why a value is missing, or what the search reported
};

/// Finds and certifies the structured gain as described above. starts: candidate gains
/// (n_u x n_y, any structure; projected) with names. @throws NumericalError if NLopt cannot
/// be set up; a search that finds no stable gain is a result (message), not an error.
/// `progress` is told the share of the evaluation budget spent. search_hinf: how the search
/// scores its candidates' H-infinity values (kEstimate: estimates, and the search runs again on
/// certified values if its answer has a value that cannot be certified; kCertified: every
/// candidate certified, the slower search the estimates reproduce).
[[nodiscard]] StructuredResult structured_gain(
    const SpecFile& spec, const GeneralizedPlant& P,
    const std::vector<std::pair<std::string, Eigen::MatrixXd>>& starts,
    const ProgressFn& progress = {}, HinfMode search_hinf = HinfMode::kEstimate);

}  // namespace ccs
