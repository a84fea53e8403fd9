#include "lp/lambda_lp.h"

#include <fmt/format.h>
#include <ClpSimplex.hpp>
#include <CoinFinite.hpp>

#include <algorithm>
#include <cmath>
#include <limits>
#include <numeric>
#include <optional>

#include "plant_models/errors.h"

namespace ccs {
namespace {

// Clp works on the normalized problem (entries O(1)), so absolute tolerances are meaningful.
// Tighter than Clp's defaults (1e-7) because the answer is judged against 1 + 1e-9.
constexpr double kClpPrimalTolerance = 1e-11;
constexpr double kClpDualTolerance = 1e-11;
// Checks on Clp's raw lambda before it is clipped onto the simplex.
constexpr double kSimplexTolerance = 1e-9;
// A dual multiplier above this counts as positive (multipliers sum to 1).
constexpr double kDualPositive = 1e-9;
constexpr double kInf = std::numeric_limits<double>::infinity();

// Dense LP  min c'x  s.t.  row_lower <= M x <= row_upper,  col_lower <= x <= col_upper.
struct DenseLp {
  Eigen::MatrixXd m;
  Eigen::VectorXd c, col_lower, col_upper, row_lower, row_upper;
};

struct ClpAnswer {
  int status = -1;         // Clp's problemStatus(): 0 optimal, 1 primal infeasible, ...
  Eigen::VectorXd x;       // Column solution.
  Eigen::VectorXd y;       // Row duals, Clp's sign: d(objective)/d(rhs), <= 0 on binding "<=" rows.
  double objective = 0.0;  // Clp's objective value.
  int iterations = 0;
};

std::string_view clp_status_words(int status) {
  switch (status) {
    case 0:
      return "optimal";
    case 1:
      return "primal infeasible";
    case 2:
      return "dual infeasible (unbounded)";
    case 3:
      return "stopped on the iteration limit";
    case 4:
      return "stopped on numerical difficulties";
    default:
      return "unknown status";
  }
}

// Runs Clp's dual simplex on the LP as given. Statuses other than optimal / primal
// infeasible are failures.
ClpAnswer run_clp_raw(const DenseLp& lp, std::string_view what, bool clp_scaling,
                      bool primal = false) {
  const int n_rows = static_cast<int>(lp.m.rows());
  const int n_cols = static_cast<int>(lp.m.cols());
  std::vector<CoinBigIndex> start(n_cols + 1, 0);
  std::vector<int> index;
  std::vector<double> value;
  for (int j = 0; j < n_cols; ++j) {
    for (int i = 0; i < n_rows; ++i) {
      if (lp.m(i, j) != 0.0) {
        index.push_back(i);
        value.push_back(lp.m(i, j));
      }
    }
    start[j + 1] = static_cast<CoinBigIndex>(index.size());
  }
  // Clp's infinity is COIN_DBL_MAX, not IEEE inf.
  auto clp_bounds = [](const Eigen::VectorXd& v) {
    std::vector<double> out(v.size());
    for (Eigen::Index i = 0; i < v.size(); ++i) {
      out[i] = std::isinf(v(i)) ? std::copysign(COIN_DBL_MAX, v(i)) : v(i);
    }
    return out;
  };
  const auto cl = clp_bounds(lp.col_lower), cu = clp_bounds(lp.col_upper);
  const auto rl = clp_bounds(lp.row_lower), ru = clp_bounds(lp.row_upper);

  // Clp asserts (aborting the process) on coefficients beyond ~1e25: refuse such data here,
  // as a strategy failure the caller can recover from.
  auto too_big = [](const Eigen::VectorXd& v) {
    for (Eigen::Index i = 0; i < v.size(); ++i)
      if (std::isfinite(v(i)) && std::abs(v(i)) > 1e20) return true;
    return false;
  };
  if (!lp.m.allFinite() || (lp.m.size() > 0 && lp.m.cwiseAbs().maxCoeff() > 1e20) ||
      too_big(lp.c) || too_big(lp.col_lower) || too_big(lp.col_upper) || too_big(lp.row_lower) ||
      too_big(lp.row_upper))
    throw NumericalError(fmt::format(
        "solve_lambda_lp: the {} LP has coefficients beyond 1e20, outside Clp's range", what));
  ClpSimplex model;
  model.setLogLevel(0);
  model.messageHandler()->setLogLevel(0);
  model.loadProblem(n_cols, n_rows, start.data(), index.data(), value.data(), cl.data(), cu.data(),
                    lp.c.data(), rl.data(), ru.data());
  model.setOptimizationDirection(1.0);
  model.setPrimalTolerance(kClpPrimalTolerance);
  model.setDualTolerance(kClpDualTolerance);
  model.setMaximumIterations(1000 + 100 * (n_rows + n_cols));
  model.scaling(clp_scaling ? 3 : 0);
  if (primal)
    model.primal();
  else
    model.dual();

  ClpAnswer answer;
  answer.status = model.status();
  answer.iterations = model.numberIterations();
  if (answer.status != 0 && answer.status != 1) {
    throw NumericalError(fmt::format(
        "solve_lambda_lp: Clp's dual simplex {} on the {} LP ({} rows x {} columns, status {}, "
        "secondary status {}, {} iterations)",
        clp_status_words(answer.status), what, n_rows, n_cols, answer.status,
        model.secondaryStatus(), answer.iterations));
  }
  answer.x = Eigen::Map<const Eigen::VectorXd>(model.primalColumnSolution(), n_cols);
  answer.y = Eigen::Map<const Eigen::VectorXd>(model.dualRowSolution(), n_rows);
  answer.objective = model.objectiveValue();
  if (!answer.x.allFinite() || !answer.y.allFinite()) {
    throw NumericalError(
        fmt::format("solve_lambda_lp: Clp returned a non-finite solution on the {} LP", what));
  }
  return answer;
}

// Ruiz equilibration by powers of two (exact): rows and columns of the constraint matrix are
// scaled until every row and column has its largest entry within a factor 2 of 1. Normalized
// spec values spanning 1e-26..1e15 (thresholds 1e-12..1e12, values 1e-14..1e3) otherwise
// meet Clp's absolute tolerances on the wrong scale.
struct Equilibrated {
  DenseLp lp;
  Eigen::VectorXd row, col;  // scaled = diag(row) m diag(col); x = col .* x_scaled
};

Equilibrated equilibrate(const DenseLp& in) {
  Equilibrated e{in, Eigen::VectorXd::Ones(in.m.rows()), Eigen::VectorXd::Ones(in.m.cols())};
  auto pow2_inv_sqrt = [](double v) {
    return v > 0.0 && std::isfinite(v) ? std::ldexp(1.0, -std::ilogb(v) / 2) : 1.0;
  };
  for (int it = 0; it < 20; ++it) {
    bool changed = false;
    for (Eigen::Index i = 0; i < e.lp.m.rows(); ++i) {
      const double f = pow2_inv_sqrt(e.lp.m.row(i).cwiseAbs().maxCoeff());
      if (f != 1.0) e.lp.m.row(i) *= f, e.row(i) *= f, changed = true;
    }
    for (Eigen::Index j = 0; j < e.lp.m.cols(); ++j) {
      const double f = pow2_inv_sqrt(e.lp.m.col(j).cwiseAbs().maxCoeff());
      if (f != 1.0) e.lp.m.col(j) *= f, e.col(j) *= f, changed = true;
    }
    if (!changed) break;
  }
  // Row bounds scale with the rows, column bounds and costs with the columns (x = col .* xs).
  e.lp.row_lower = in.row_lower.cwiseProduct(e.row);
  e.lp.row_upper = in.row_upper.cwiseProduct(e.row);
  e.lp.col_lower = in.col_lower.cwiseQuotient(e.col);
  e.lp.col_upper = in.col_upper.cwiseQuotient(e.col);
  e.lp.c = in.c.cwiseProduct(e.col);
  return e;
}

// Solves the LP by one of four strategies (0: equilibrated, dual simplex; 1: as given with
// Clp's own scaling, dual; 2 and 3: the same with the primal simplex) and maps the answer back
// to the original variables: x = col .* xs, y = row .* ys (row duals), objective unchanged.
constexpr int kClpStrategies = 4;

ClpAnswer run_clp(const DenseLp& lp, std::string_view what, int strategy = 0) {
  const bool primal = strategy >= 2;
  if (strategy % 2 == 1) return run_clp_raw(lp, what, true, primal);
  const Equilibrated e = equilibrate(lp);
  ClpAnswer a = run_clp_raw(e.lp, what, false, primal);
  a.x = a.x.cwiseProduct(e.col);
  a.y = a.y.cwiseProduct(e.row);
  return a;
}

// The problem after validation: usable columns only, rows divided by alpha.
struct Normalized {
  Eigen::MatrixXd a;         // n_specs x n_usable, a(k, c) = phi(k, columns[c]) / alpha(k).
  std::vector<int> columns;  // Sample index of each usable column.
  Eigen::Index n_samples = 0;
};

std::string spec_label(const LambdaProblem& p, int k) {
  if (p.spec_names.empty()) return fmt::format("spec {}", k);
  return fmt::format("spec {} ({})", k, p.spec_names[k]);
}

Normalized validate_and_normalize(const LambdaProblem& p) {
  const Eigen::Index n_specs = p.phi.rows(), n_samples = p.phi.cols();
  if (n_specs == 0 || n_samples == 0) {
    throw InputError(fmt::format(
        "solve_lambda_lp: phi must have at least one spec row and one sample column; found ({}, "
        "{})",
        n_specs, n_samples));
  }
  if (p.alpha.size() != n_specs) {
    throw InputError(fmt::format(
        "solve_lambda_lp: incompatible dimensions of alpha; expected ({},) to match phi of shape "
        "({}, {}) but found ({},)",
        n_specs, n_specs, n_samples, p.alpha.size()));
  }
  if (!p.usable.empty() && static_cast<Eigen::Index>(p.usable.size()) != n_samples) {
    throw InputError(fmt::format(
        "solve_lambda_lp: incompatible dimensions of usable; expected ({},) to match phi of shape "
        "({}, {}) but found ({},)",
        n_samples, n_specs, n_samples, p.usable.size()));
  }
  if (!p.spec_names.empty() && static_cast<Eigen::Index>(p.spec_names.size()) != n_specs) {
    throw InputError(fmt::format(
        "solve_lambda_lp: incompatible dimensions of spec_names; expected ({},) to match phi of "
        "shape ({}, {}) but found ({},)",
        n_specs, n_specs, n_samples, p.spec_names.size()));
  }
  for (Eigen::Index k = 0; k < n_specs; ++k) {
    if (!std::isfinite(p.alpha(k)) || !(p.alpha(k) > 0.0)) {
      throw InputError(fmt::format(
          "solve_lambda_lp: alpha({}) = {} for {}; every threshold must be finite and > 0", k,
          p.alpha(k), spec_label(p, static_cast<int>(k))));
    }
  }
  Normalized out;
  out.n_samples = n_samples;
  for (Eigen::Index j = 0; j < n_samples; ++j) {
    if (!p.usable.empty() && !p.usable[j]) continue;
    for (Eigen::Index k = 0; k < n_specs; ++k) {
      if (!std::isfinite(p.phi(k, j)) || p.phi(k, j) < 0.0) {
        throw InputError(fmt::format(
            "solve_lambda_lp: phi({}, {}) = {} ({} on sample {}); spec values of usable samples "
            "must be finite and >= 0 (mark the sample unusable if its closed loop is unstable)",
            k, j, p.phi(k, j), spec_label(p, static_cast<int>(k)), j));
      }
    }
    out.columns.push_back(static_cast<int>(j));
  }
  if (out.columns.empty()) {
    throw InputError(fmt::format(
        "solve_lambda_lp: none of the {} samples is usable; at least one sample controller must "
        "give a usable (stable) closed loop",
        n_samples));
  }
  const auto n_usable = static_cast<Eigen::Index>(out.columns.size());
  out.a.resize(n_specs, n_usable);
  for (Eigen::Index c = 0; c < n_usable; ++c) {
    out.a.col(c) = p.phi.col(out.columns[c]).cwiseQuotient(p.alpha);
  }
  return out;
}

// Checks Clp's raw weights of the usable columns and clips them onto the simplex.
// Clp works on the equilibrated problem, where its tolerances sit; a weight of -1e-7 can then
// be a tolerance-sized entry times a large column scale. The clipped, renormalized weights are
// what is used, and their quality is judged by the recomputed bounds and the duality gap, so
// only weights far off the simplex are refused here.
constexpr double kWeightSanity = 1e-5;

Eigen::VectorXd checked_weights(const Eigen::VectorXd& raw, std::string_view what) {
  const double min = raw.minCoeff(), sum = raw.sum();
  if (min < -kWeightSanity || std::abs(sum - 1.0) > kWeightSanity) {
    throw NumericalError(fmt::format(
        "solve_lambda_lp: Clp's {} LP returned weights off the simplex (min {:.3g}, sum - 1 = "
        "{:.3g}; accepted {:.0e})",
        what, min, sum - 1.0, kWeightSanity));
  }
  Eigen::VectorXd w = raw.cwiseMax(0.0);
  return w / w.sum();
}

// Expands the usable-column weights to all n_samples (0 for unusable samples).
Eigen::VectorXd expand(const Normalized& n, const Eigen::VectorXd& w) {
  Eigen::VectorXd lambda = Eigen::VectorXd::Zero(n.n_samples);
  for (std::size_t c = 0; c < n.columns.size(); ++c) lambda(n.columns[c]) = w(c);
  return lambda;
}

// min s  s.t.  a_k w - s <= 0 (free k),  a_k w <= level_k (frozen k),  sum w = 1,  w >= 0.
DenseLp margin_lp(const Eigen::MatrixXd& a, const std::vector<bool>& frozen,
                  const Eigen::VectorXd& level) {
  const Eigen::Index m = a.rows(), n = a.cols();
  DenseLp lp;
  lp.m = Eigen::MatrixXd::Zero(m + 1, n + 1);
  lp.m.topLeftCorner(m, n) = a;
  lp.m.row(m).head(n).setOnes();
  lp.row_lower = Eigen::VectorXd::Constant(m + 1, -kInf);
  lp.row_upper = Eigen::VectorXd::Zero(m + 1);
  for (Eigen::Index k = 0; k < m; ++k) {
    if (frozen[k]) {
      lp.row_upper(k) = level(k);
    } else {
      lp.m(k, n) = -1.0;
    }
  }
  lp.row_lower(m) = lp.row_upper(m) = 1.0;
  lp.c = Eigen::VectorXd::Zero(n + 1);
  lp.c(n) = 1.0;
  lp.col_lower = Eigen::VectorXd::Zero(n + 1);
  lp.col_upper = Eigen::VectorXd::Constant(n + 1, kInf);
  lp.col_lower(n) = -kInf;
  return lp;
}

struct MarginSolution {
  Eigen::VectorXd w;         // Usable-column weights on the simplex.
  Eigen::VectorXd y;         // Spec weights (stage 1 duals), >= 0, sum 1.
  double worst = 0.0;        // max_k (a w)_k, recomputed.
  double certificate = 0.0;  // min_c (a' y)_c.
  int iterations = 0;
  bool proven = true;  // certificate within kLpOptimalityTolerance of worst
  std::string note;    // why not, when not proven
};

// The level a frozen spec row may not exceed in the next leximin stage: the stage's optimum
// (Clp's primal tolerance keeps the previous optimum feasible; a stage it still refuses ends
// the tie-break).
double frozen_level(double stage_level) { return stage_level; }

// Stage 1 (the max-margin LP), checked by weak duality, then the leximin stages if asked.
MarginSolution solve_margin(const Normalized& n, LpTieBreak tie_break) {
  const Eigen::Index m = n.a.rows(), nc = n.a.cols();
  std::vector<bool> frozen(m, false);
  Eigen::VectorXd level = Eigen::VectorXd::Zero(m);

  // Each strategy's answer is judged by its own recomputed worst bound and dual certificate;
  // the first that proves optimality is used.
  MarginSolution sol;
  std::optional<MarginSolution> best_unproven;
  ClpAnswer first;
  std::string failure;
  double gap_scale = 1.0;
  bool solved = false;
  // What Clp sees: columns that exceed the best pure sample's worst bound U by 1e12 on some
  // spec are left out: an optimal mix gives such a column weight w <= t*/(1e12 U) <= 1e-12,
  // and dropping it and renormalizing raises every bound by a factor 1/(1 - w), so the
  // optimum over the kept columns is within 1e-12 relative (per column) of the true one.
  const Eigen::VectorXd col_max = n.a.colwise().maxCoeff().transpose();
  const double U = col_max.minCoeff();
  std::vector<Eigen::Index> keep;
  for (Eigen::Index c = 0; c < nc; ++c)
    if (col_max(c) <= 1e12 * U) keep.push_back(c);
  Eigen::MatrixXd a_lp(m, static_cast<Eigen::Index>(keep.size()));
  for (std::size_t c = 0; c < keep.size(); ++c)
    a_lp.col(static_cast<Eigen::Index>(c)) = n.a.col(keep[c]);
  // Divided by U, the optimum lies in [0, 1] whatever the thresholds' scale (1e-50 or 1e12):
  // the weights and duals are unchanged, objectives and certificates scale by U.
  const double lp_scale = U > 0.0 ? U : 1.0;
  a_lp /= lp_scale;
  const Eigen::MatrixXd a_scaled = n.a / lp_scale;  // for the leximin stages
  auto expand_kept = [&](const Eigen::VectorXd& v) {
    Eigen::VectorXd full = Eigen::VectorXd::Zero(nc);
    for (std::size_t c = 0; c < keep.size(); ++c) full(keep[c]) = v(static_cast<Eigen::Index>(c));
    return full;
  };
  // Rows whose largest entry is below 1e-6 of L = max_k min_j a_kj <= t* can never bind:
  // left out of the first stage (their multiplier is 0 in every optimal dual).
  {
    const double L = a_lp.rowwise().minCoeff().maxCoeff();
    for (Eigen::Index k = 0; k < m; ++k)
      if (a_lp.row(k).maxCoeff() < 1e-6 * L) a_lp.row(k).setZero();
  }
  const Eigen::Index nk = a_lp.cols();
  for (int strategy = 0; strategy < kClpStrategies && !solved; ++strategy) {
    try {
      first = run_clp(margin_lp(a_lp, frozen, level), "max-margin", strategy);
    } catch (const NumericalError& e) {
      failure = e.what();
      continue;
    }
    sol.iterations += first.iterations;
    if (first.status != 0) {
      failure =
          "solve_lambda_lp: Clp reports the max-margin LP infeasible, but it is feasible by "
          "construction (any vertex of the simplex with t large enough)";
      continue;
    }
    try {
      sol.w = expand_kept(checked_weights(first.x.head(nk), "max-margin"));
    } catch (const NumericalError& e) {
      failure = e.what();
      continue;
    }
    sol.worst = (n.a * sol.w).maxCoeff();
    // Clp's dual of a binding "<=" row of a minimization is <= 0; the spec weights are its
    // negative, normalized onto the simplex (any such y gives a valid lower bound).
    Eigen::VectorXd y = (-first.y.head(m)).cwiseMax(0.0);
    if (!(y.sum() > 0.0) || !y.allFinite()) {
      failure = "solve_lambda_lp: the spec-row duals of the max-margin LP are all zero";
      continue;
    }
    sol.y = y / y.sum();
    // Over the kept columns; a left-out column could lower the optimum by at most 1e-12
    // relative each (see above), which the certificate gives away.
    sol.certificate = (a_lp.transpose() * sol.y).minCoeff() * lp_scale *
                      (1.0 - 1e-12 * static_cast<double>(nc - nk));
    const double gap = sol.worst - sol.certificate;
    gap_scale = std::max(1.0, std::abs(sol.worst));
    if (gap > kLpOptimalityTolerance * gap_scale) {
      failure = fmt::format(
          "Clp's answer is not proven optimal: worst normalized bound {:.12g}, dual certificate "
          "{:.12g} (gap {:.3g} > {:.0e})",
          sol.worst, sol.certificate, gap, kLpOptimalityTolerance * gap_scale);
      if (!best_unproven || sol.worst < best_unproven->worst) best_unproven = sol;
      continue;
    }
    solved = true;
  }
  if (!solved) {
    // No strategy proved optimality (the matrix spans too many decades for Clp's tolerances):
    // a legitimate, weaker result. The mix with the lowest recomputed bound is used (or the
    // best single sample), its status is decided by that recomputed bound, and the gap to the
    // best proven lower bound is reported.
    if (!best_unproven) {
      MarginSolution pure;
      Eigen::Index jb = 0;
      pure.worst = n.a.colwise().maxCoeff().minCoeff(&jb);
      pure.w = Eigen::VectorXd::Unit(nc, jb);
      pure.y = Eigen::VectorXd::Zero(m);
      Eigen::Index kb = 0;
      pure.certificate = n.a.rowwise().minCoeff().maxCoeff(&kb);  // max_k min_j a_kj <= t*
      pure.y(kb) = 1.0;
      best_unproven = pure;
    }
    sol = *best_unproven;
    sol.iterations = 0;
    sol.proven = false;
    sol.note = fmt::format(
        "optimality not proven after {} solver strategies ({}); the mix used has worst "
        "normalized bound {:.12g}, no mix is below {:.12g}",
        kClpStrategies, failure, sol.worst, sol.certificate);
    return sol;
  }
  if (tie_break == LpTieBreak::kNone) return sol;

  // Leximin stages. Duals > 0 mark rows that are tight in every optimum (complementary
  // slackness), so freezing them at the stage's level loses nothing.
  Eigen::VectorXd stage_y = sol.y;
  double stage_level = first.objective;
  Eigen::VectorXd w = sol.w;
  for (int stage = 2;; ++stage) {
    int n_frozen_now = 0;
    Eigen::Index best = -1;
    for (Eigen::Index k = 0; k < m; ++k) {
      if (frozen[k]) continue;
      if (best < 0 || stage_y(k) > stage_y(best)) best = k;
      if (stage_y(k) > kDualPositive) {
        frozen[k] = true;
        level(k) = frozen_level(stage_level);
        ++n_frozen_now;
      }
    }
    if (n_frozen_now == 0 && best >= 0) {  // Cannot happen with exact duals (they sum to 1).
      frozen[best] = true;
      level(best) = frozen_level(stage_level);
    }
    if (std::all_of(frozen.begin(), frozen.end(), [](bool f) { return f; })) break;

    // A stage only breaks ties among optimal mixes: if Clp cannot solve it (a frozen level
    // within rounding of infeasible), the previous stage's optimal mix is kept.
    ClpAnswer next;
    try {
      next = run_clp(margin_lp(a_scaled, frozen, level), "leximin stage");
    } catch (const NumericalError&) {
      break;
    }
    sol.iterations += next.iterations;
    if (next.status != 0) break;
    const Eigen::VectorXd raw = next.x.head(nc);
    if (raw.minCoeff() < -kSimplexTolerance || std::abs(raw.sum() - 1.0) > kSimplexTolerance) break;
    const Eigen::VectorXd wn = checked_weights(raw, "leximin stage");
    if ((n.a * wn).maxCoeff() > sol.worst + kLpOptimalityTolerance * gap_scale) break;
    w = wn;
    stage_level = next.objective;
    stage_y = -next.y.head(m);
  }
  const double worst = (n.a * w).maxCoeff();
  if (worst > sol.worst + kLpOptimalityTolerance * gap_scale) {
    throw NumericalError(fmt::format(
        "solve_lambda_lp: the leximin tie-break raised the worst normalized bound from {:.12g} "
        "to {:.12g}",
        sol.worst, worst));
  }
  sol.w = w;
  sol.worst = worst;
  return sol;
}

// Largest normalized a(k, c) with which the LP becomes feasible, all else unchanged:
//   max over the simplex of (1 - sum_{i != c} a_ki w_i) / w_c  s.t.  a_r w <= 1 (r != k),
// a linear-fractional program, made linear by Charnes-Cooper: z = w / w_c, s = 1 / w_c.
// Returns -inf if no value >= 0 works.
double needed_value(const Normalized& n, int k, int c, int& iterations) {
  const Eigen::Index m = n.a.rows(), nc = n.a.cols();
  DenseLp lp;
  lp.m = Eigen::MatrixXd::Zero(m, nc + 1);  // Rows r != k, then sum z - s = 0 in row k's place.
  lp.row_lower = Eigen::VectorXd::Constant(m, -kInf);
  lp.row_upper = Eigen::VectorXd::Zero(m);
  for (Eigen::Index r = 0; r < m; ++r) {
    if (r == k) {
      lp.m.row(r).head(nc).setOnes();
      lp.row_lower(r) = 0.0;
    } else {
      lp.m.row(r).head(nc) = n.a.row(r);
    }
    lp.m(r, nc) = -1.0;
  }
  lp.c = Eigen::VectorXd::Zero(nc + 1);  // min -(s - sum_{i != c} a_ki z_i)
  lp.c.head(nc) = n.a.row(k).transpose();
  lp.c(c) = 0.0;
  lp.c(nc) = -1.0;
  lp.col_lower = Eigen::VectorXd::Zero(nc + 1);
  lp.col_upper = Eigen::VectorXd::Constant(nc + 1, kInf);
  lp.col_lower(c) = lp.col_upper(c) = 1.0;

  const ClpAnswer ans = run_clp(lp, "shortfall");
  iterations += ans.iterations;
  if (ans.status == 1) return -kInf;  // The other specs cannot be met with sample c in the mix.
  const double s = ans.x(nc);
  if (!(s >= 1.0 - kSimplexTolerance)) {
    throw NumericalError(fmt::format(
        "solve_lambda_lp: the shortfall LP for spec {} of sample {} returned 1 / lambda_j = {:.6g} "
        "< 1",
        k, n.columns[c], s));
  }
  const Eigen::VectorXd w = checked_weights(ans.x.head(nc) / s, "shortfall");
  // Verify the claimed value is attainable: with a(k, c) replaced by it, the mix w meets all rows.
  const double claimed = -ans.objective;
  const double scale = std::max(1.0, std::abs(claimed));
  Eigen::VectorXd rows = n.a * w;
  rows(k) += (claimed - n.a(k, c)) * w(c);
  if (rows.maxCoeff() > 1.0 + kLpFeasibilityTolerance * scale ||
      claimed > n.a(k, c) + kLpOptimalityTolerance * scale) {
    throw NumericalError(fmt::format(
        "solve_lambda_lp: the shortfall LP for spec {} of sample {} failed its check (claimed "
        "normalized value {:.12g}, current {:.12g}, max normalized bound with it {:.12g})",
        k, n.columns[c], claimed, n.a(k, c), rows.maxCoeff()));
  }
  if (claimed < -kLpOptimalityTolerance) return -kInf;
  return std::max(claimed, 0.0);
}

std::string format_vector(const Eigen::VectorXd& v) {
  std::string s = "(";
  for (Eigen::Index i = 0; i < v.size(); ++i) {
    s += fmt::format("{}{:.4g}", i ? ", " : "", v(i) + 0.0);  // + 0.0: no "-0"
  }
  return s + ")";
}

void fill_bounds(const LambdaProblem& p, const Normalized& n, const Eigen::VectorXd& w,
                 LambdaResult& r) {
  r.lambda = expand(n, w);
  // Unusable columns may hold inf/NaN, so multiply only the usable ones.
  r.bound = Eigen::VectorXd::Zero(p.phi.rows());
  for (std::size_t c = 0; c < n.columns.size(); ++c) r.bound += w(c) * p.phi.col(n.columns[c]);
  r.worst_normalized = r.bound.cwiseQuotient(p.alpha).maxCoeff();
}

}  // namespace

LambdaResult solve_lambda_lp(const LambdaProblem& problem) {
  const Normalized n = validate_and_normalize(problem);
  const Eigen::Index m = n.a.rows(), nc = n.a.cols();
  LambdaResult r;
  {
    double lo = kInf, hi = 0.0;
    for (Eigen::Index i = 0; i < n.a.size(); ++i)
      if (n.a.data()[i] > 0.0) lo = std::min(lo, n.a.data()[i]), hi = std::max(hi, n.a.data()[i]);
    r.conditioning = hi > 0.0 ? hi / lo : 1.0;
  }
  r.certificate_bound = std::numeric_limits<double>::quiet_NaN();

  if (problem.objective == LpObjective::kFeasibility) {
    DenseLp lp;
    lp.m = Eigen::MatrixXd::Zero(m + 1, nc);
    lp.m.topRows(m) = n.a;
    lp.m.row(m).setOnes();
    lp.row_lower = Eigen::VectorXd::Constant(m + 1, -kInf);
    lp.row_upper = Eigen::VectorXd::Ones(m + 1);
    lp.row_lower(m) = 1.0;
    lp.c = Eigen::VectorXd::Zero(nc);
    lp.col_lower = Eigen::VectorXd::Zero(nc);
    lp.col_upper = Eigen::VectorXd::Constant(nc, kInf);
    // Any trouble here is not fatal: the max-margin problem below decides (and explains).
    ClpAnswer ans;
    try {
      ans = run_clp(lp, "feasibility");
    } catch (const NumericalError&) {
      ans.status = -1;
    }
    r.iterations += ans.iterations;
    Eigen::VectorXd wf;
    if (ans.status == 0) {
      try {
        wf = checked_weights(ans.x, "feasibility");
      } catch (const NumericalError&) {
        ans.status = -1;
      }
    }
    if (ans.status == 0) {
      fill_bounds(problem, n, wf, r);
      // Clp's own primal tolerance could let a hair over 1 through; then decide by max-margin.
      if (r.worst_normalized <= 1.0 + kLpFeasibilityTolerance) {
        r.status = LpStatus::kFeasible;
        r.message = fmt::format(
            "feasible: a convex combination of the {} usable samples meets every spec bound "
            "(worst normalized bound {:.6g}; objective \"feasibility\" returns a vertex, use "
            "\"max_margin\" for the largest margin)",
            nc, r.worst_normalized);
        return r;
      }
    }
    // Infeasible (or a hair over): the max-margin problem explains it.
  }

  const MarginSolution sol = solve_margin(n, problem.tie_break);
  r.iterations += sol.iterations;
  fill_bounds(problem, n, sol.w, r);
  r.spec_weights = sol.y;
  r.certificate_bound = sol.certificate;
  r.optimality_proven = sol.proven;
  // The worst bound recomputed in spec units may differ from sol.worst in the last bits only.
  const double tol = kLpOptimalityTolerance * std::max(1.0, std::abs(r.worst_normalized));
  const Eigen::VectorXd normalized = r.bound.cwiseQuotient(problem.alpha);
  for (Eigen::Index k = 0; k < m; ++k) {
    if (normalized(k) >= r.worst_normalized - tol && sol.y(k) > kDualPositive) {
      r.binding_specs.push_back(static_cast<int>(k));
    }
  }
  std::string binding_words;
  for (int k : r.binding_specs) {
    binding_words += fmt::format("{}{} at {:.6g} x threshold", binding_words.empty() ? "" : ", ",
                                 spec_label(problem, k), normalized(k));
  }

  if (r.worst_normalized <= 1.0 + kLpFeasibilityTolerance) {
    r.status = LpStatus::kFeasible;
    // Within the feasibility tolerance of 1 the bound sits on the threshold: a "margin" of
    // -2e-14 % would only print rounding noise.
    const double margin = 1.0 - r.worst_normalized;
    const std::string margin_words = std::abs(margin) <= kLpFeasibilityTolerance
                                         ? std::string("on the threshold, no margin")
                                         : fmt::format("{:.3g} % margin", 100.0 * margin);
    r.message = fmt::format(
        "feasible: the max-margin mix of the {} usable samples meets every spec bound with "
        "worst normalized bound {:.6g} ({}); limited by {}",
        nc, r.worst_normalized, margin_words, binding_words);
    if (!sol.proven) r.message += "; " + sol.note;
    return r;
  }

  r.status = LpStatus::kInfeasible;
  for (Eigen::Index c = 0; c < nc; ++c) {
    for (int k : r.binding_specs) {
      if (n.a(k, c) <= 1.0) continue;
      // The shortfall is an explanation, not part of the answer: one that Clp cannot solve
      // to its check is left out (NaN: "not computed") instead of failing the design.
      double x = std::numeric_limits<double>::quiet_NaN();
      try {
        x = needed_value(n, k, static_cast<int>(c), r.iterations);
      } catch (const NumericalError&) {
      }
      r.shortfalls.push_back({n.columns[c], k, problem.phi(k, n.columns[c]),
                              std::isfinite(x) ? x * problem.alpha(k) : x});
    }
  }
  std::string fixes;
  for (const auto& s : r.shortfalls) {
    if (!std::isfinite(s.needed)) continue;
    fixes += fmt::format("{}sample {} on {} from {:.4g} to <= {:.4g}", fixes.empty() ? "" : "; ",
                         s.sample, spec_label(problem, s.spec), s.value, s.needed);
  }
  if (r.certificate_bound > 1.0) {
    r.message = fmt::format(
        "infeasible: no convex combination of the {} usable samples meets every spec bound; "
        "the best mix reaches worst normalized bound {:.6g}, limited by {}. Certificate: with "
        "spec weights {}, every usable sample scores >= {:.6g} > 1, so no mix can work. Improve "
        "a sample on the binding specs{} or add a sample controller that does better on them",
        nc, r.worst_normalized, binding_words, format_vector(r.spec_weights), r.certificate_bound,
        fixes.empty() ? "" : " (any one of: " + fixes + ")");
  } else {
    r.message = fmt::format(
        "infeasible as far as the solver could tell: the best mix found of the {} usable "
        "samples reaches worst normalized bound {:.6g}, limited by {}; {}",
        nc, r.worst_normalized, binding_words, sol.note);
  }
  if (!sol.proven && r.certificate_bound > 1.0) r.message += "; " + sol.note;
  return r;
}

LpObjective parse_lp_objective(std::string_view text) {
  if (text == "feasibility") return LpObjective::kFeasibility;
  if (text == "max_margin") return LpObjective::kMaxMargin;
  throw InputError(
      fmt::format("unknown LP objective \"{}\"; expected \"feasibility\" or \"max_margin\"", text));
}

LpTieBreak parse_lp_tie_break(std::string_view text) {
  if (text == "none") return LpTieBreak::kNone;
  if (text == "leximin") return LpTieBreak::kLeximin;
  throw InputError(
      fmt::format("unknown LP tie-break \"{}\"; expected \"none\" or \"leximin\"", text));
}

std::string_view to_string(LpObjective objective) {
  return objective == LpObjective::kFeasibility ? "feasibility" : "max_margin";
}

std::string_view to_string(LpTieBreak tie_break) {
  return tie_break == LpTieBreak::kNone ? "none" : "leximin";
}

std::string_view to_string(LpStatus status) {
  return status == LpStatus::kFeasible ? "feasible" : "infeasible";
}

}  // namespace ccs
