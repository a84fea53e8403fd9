#pragma once
// The linear program for the convex weights lambda of the convex-combination design
// (paper Sec. 3.3, Eqs. 49-51).
//
// Conventions, stated once:
// - phi(k, j) >= 0 is spec k evaluated on the closed loop of sample controller K_j, in that
//   spec's own SI unit (N, m, m/s, or dimensionless for phi_ROBUST). alpha(k) > 0 is spec k's
//   threshold in the same unit. A spec is met when phi <= alpha.
// - Because every spec is convex in the closed loop H (paper Sec. 4.1) and H* = sum_j lambda_j H_j
//   (Eq. 52), the "LP bound" bound(k) = sum_j lambda_j phi(k, j) is an upper bound on spec k of
//   the combined closed loop. The LP chooses lambda so that this bound meets every threshold.
// - Each spec row is divided by alpha(k) before it reaches the solver ("normalized"): a contour
//   error of 1e-7 m and an actuation effort of 3.46 N never meet unscaled in one matrix, and
//   every normalized row reads "1 = exactly on the threshold".
//
// Solver: COIN-OR Clp (Debian coinor-libclp-dev), the simplex code of COIN-OR. It was chosen over
// GLPK because it is robust on small dense LPs, returns the row duals that the infeasibility
// certificate below is built from, and is packaged in Debian. Each call builds its own ClpSimplex
// model (no state kept between calls). Clp's own printing is silenced (log level 0).

#include <Eigen/Core>
#include <string>
#include <string_view>
#include <vector>

namespace ccs {

/// What the LP optimizes. Spec-file strings: "feasibility", "max_margin" (the default).
enum class LpObjective {
  /// Any lambda in the simplex with every normalized bound <= 1. Returns a vertex of the feasible
  /// set (often one on its boundary, i.e. no margin). If Clp finds none, or its point is over 1
  /// by more than kLpFeasibilityTolerance once recomputed, the max-margin problem is solved and
  /// decides the status (and explains an infeasible one). The status is always the recomputed
  /// worst_normalized compared with 1, never Clp's verdict alone.
  kFeasibility,
  /// minimize t  s.t.  sum_j lambda_j phi(k, j) / alpha(k) <= t for every spec k,
  /// sum_j lambda_j = 1, lambda >= 0. Always feasible; t* <= 1 iff the specs can be met.
  kMaxMargin,
};

/// How the max-margin optimum is chosen when it is not unique (many lambda reach the same t*).
/// Spec-file strings: "none", "leximin" (the default).
enum class LpTieBreak {
  /// Clp's optimal vertex as it comes. Deterministic for identical input (one fresh model per
  /// call, no warm start; tested bit for bit), but arbitrary among the optimal lambdas.
  kNone,
  /// Lexicographic max-margin: after minimizing the worst normalized bound, the specs whose
  /// dual multiplier is positive (they cannot improve without another spec getting worse, by
  /// complementary slackness) are frozen at their level and the worst of the remaining specs
  /// is minimized, and so on until every spec is frozen (at most n_specs LPs). The sorted
  /// vector of normalized bounds is then unique; lambda itself is unique unless samples are
  /// redundant (e.g. identical columns of phi), where Clp's vertex is returned as above.
  /// Why: the LP bound is conservative, so margin left on non-binding specs is margin the
  /// combined controller K* keeps for free.
  kLeximin,
};

/// Outcome of the LP. Both are legitimate results, not errors.
enum class LpStatus {
  kFeasible,    ///< worst_normalized <= 1 + kLpFeasibilityTolerance: every spec bound is met.
  kInfeasible,  ///< No convex combination of the usable samples meets every spec bound.
};

/// "Feasible" means worst_normalized <= 1 + kLpFeasibilityTolerance. worst_normalized is
/// recomputed in double precision from the returned lambda, so the tolerance only has to absorb
/// the rounding of Clp's vertex (basis condition up to ~1e6 times machine epsilon) and Clp's
/// primal tolerance (set to 1e-11). It is five orders of magnitude below the resolution of the
/// spec values themselves (3-4 significant digits, paper Table III), so it cannot turn a
/// physically violated spec into a met one.
inline constexpr double kLpFeasibilityTolerance = 1e-9;

/// Largest accepted duality gap worst_normalized - certificate_bound, relative to
/// max(1, worst_normalized). A larger gap means Clp's answer is not optimal and is reported as
/// NumericalError.
inline constexpr double kLpOptimalityTolerance = 1e-9;

/// The LP data. Sizes: n_specs = phi.rows() = alpha.size(), n_samples = phi.cols().
struct LambdaProblem {
  /// n_specs x n_samples; phi(k, j) = spec k on sample j's closed loop, in spec k's unit.
  /// Entries of usable samples must be finite and >= 0; entries of unusable samples are ignored
  /// (they may be +inf or NaN, e.g. an H2 norm of an unstable loop).
  Eigen::MatrixXd phi;
  /// n_specs thresholds, finite and > 0, same units as the rows of phi (Eq. 49).
  Eigen::VectorXd alpha;
  /// Optional (empty = all usable), else n_samples flags. Unusable samples get lambda_j = 0,
  /// e.g. a sample whose closed loop is unstable. At least one sample must be usable.
  std::vector<bool> usable;
  /// Optional (empty = "spec k"), else n_specs names used in messages.
  std::vector<std::string> spec_names;
  LpObjective objective = LpObjective::kMaxMargin;
  LpTieBreak tie_break = LpTieBreak::kLeximin;
};

/// The LP answer. Every number here was recomputed or checked by solve_lambda_lp, not copied
/// from Clp unverified.
struct LambdaResult {
  /// One thing a designer can act on for each way a sample fails a binding spec.
  struct Shortfall {
    int sample;    ///< Sample index j (column of phi).
    int spec;      ///< Binding spec index k that sample j fails on its own (phi > alpha).
    double value;  ///< phi(k, j), spec k's unit.
    /// Largest value of phi(k, j), spec k's unit, that would make the LP feasible with every
    /// other entry of phi unchanged (exact, from a linear-fractional LP). -infinity if no
    /// value >= 0 would: the other specs block it, so improving this entry alone cannot help.
    double needed;
  };

  LpStatus status = LpStatus::kInfeasible;
  std::string message;  ///< Plain words: what was found and, if infeasible, what to change.
  /// n_samples weights, >= 0, summing to 1 (to rounding); 0 for unusable samples. Also given
  /// when infeasible: then it is the max-margin point (the best achievable mix).
  Eigen::VectorXd lambda;
  double worst_normalized = 0.0;  ///< max_k bound(k) / alpha(k), dimensionless.
  Eigen::VectorXd bound;          ///< n_specs, phi * lambda (Eq. 52 applied to phi), spec units.
  /// n_specs dual multipliers y of the spec rows at the max-margin optimum: y >= 0, sum 1.
  /// Empty when the max-margin problem was not solved (kFeasibility and feasible).
  Eigen::VectorXd spec_weights;
  /// Dual (lower) bound min_j sum_k y_k phi(k, j) / alpha(k) over usable samples j: no mix can
  /// have worst_normalized below it. It equals worst_normalized within kLpOptimalityTolerance,
  /// which proves optimality; when it is > 1 it is the infeasibility certificate (every usable
  /// sample, and hence every mix, scores above 1 under the weights y). NaN when spec_weights is
  /// empty.
  double certificate_bound = 0.0;
  /// Specs whose normalized bound equals worst_normalized (within kLpOptimalityTolerance
  /// relative) and whose dual multiplier is positive: these limit the design. Empty when
  /// spec_weights is empty.
  std::vector<int> binding_specs;
  /// Only when infeasible: for each usable sample, each binding spec it fails on its own.
  std::vector<Shortfall> shortfalls;
  int iterations =
      0;  ///< Simplex iterations over all LPs solved (feasibility, stages, shortfalls).
  /// False when no solver strategy proved optimality to kLpOptimalityTolerance (a matrix
  /// spanning more decades than Clp's tolerances resolve): lambda is then the best mix found,
  /// the status is still decided by its recomputed bound, and certificate_bound is a valid but
  /// weaker lower bound. `message` says so.
  bool optimality_proven = true;
  /// Spread of the normalized spec matrix phi(k, j) / alpha(k) over the usable samples: the
  /// largest nonzero entry over the smallest (1 = perfectly scaled). Reported with the LP.
  double conditioning = 1.0;

  [[nodiscard]] bool is_feasible() const { return status == LpStatus::kFeasible; }
};

/// Solves the LP for the convex weights lambda (paper Eqs. 49-51) as set by problem.objective
/// and problem.tie_break; see LpObjective and LpTieBreak for the formulations.
///
/// Scaling (the normalized entries of one problem can span 1e-26..1e15): Clp solves the LP
/// after an exact Ruiz equilibration by powers of two; samples more than 1e12 times over the
/// best single sample's worst bound on some spec are left out of the first stage (their weight
/// in any optimal mix is below 1e-12, which the certificate accounts for); specs that can never
/// bind are left out of the first stage; if Clp's answer fails the checks below, three more
/// strategies are tried (Clp's own scaling, the primal simplex). A leximin stage that Clp
/// cannot solve ends the tie-break with the previous stage's optimal mix.
///
/// Every Clp answer is checked before it is used: lambda >= -1e-9 and |sum - 1| <= 1e-9 (then
/// clipped to the simplex), bound = phi * lambda recomputed here, worst_normalized recomputed
/// from it, and optimality proven by weak duality (worst_normalized - certificate_bound within
/// kLpOptimalityTolerance).
///
/// @throws InputError if phi, alpha, usable or spec_names have inconsistent shapes, phi is
///   empty, alpha has an entry that is not finite and > 0, a usable sample has an entry of phi
///   that is not finite and >= 0, or no sample is usable. Messages name the shapes.
/// @throws NumericalError if Clp stops without an answer (iteration limit, numerical trouble,
///   an unexpected status) or its answer fails one of the checks above.
[[nodiscard]] LambdaResult solve_lambda_lp(const LambdaProblem& problem);

/// Parses "feasibility" / "max_margin". @throws InputError naming the accepted strings.
[[nodiscard]] LpObjective parse_lp_objective(std::string_view text);
/// Parses "none" / "leximin". @throws InputError naming the accepted strings.
[[nodiscard]] LpTieBreak parse_lp_tie_break(std::string_view text);
/// The spec-file strings of the enums above, and "feasible" / "infeasible" for LpStatus.
[[nodiscard]] std::string_view to_string(LpObjective objective);
[[nodiscard]] std::string_view to_string(LpTieBreak tie_break);
[[nodiscard]] std::string_view to_string(LpStatus status);

}  // namespace ccs
