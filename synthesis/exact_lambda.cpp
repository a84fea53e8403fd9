// Exact-lambda optimization by Kelley's cutting-plane method (see exact_lambda.h).
#include "synthesis/exact_lambda.h"

#include <fmt/format.h>

#include <Eigen/Dense>
#include <algorithm>
#include <chrono>
#include <cmath>
#include <complex>
#include <limits>
#include <unsupported/Eigen/MatrixFunctions>

#include "lp/lambda_lp.h"
#include "plant_models/errors.h"
#include "plant_models/generalized_plant.h"
#include "plant_models/lyapunov.h"
#include "specs/measures.h"

namespace ccs {

namespace {

using cd = std::complex<double>;
using Eigen::Index;
using Eigen::MatrixXd;
using Eigen::VectorXd;

constexpr double kRelTol = 1e-10;  // the measures' own certificate, as in evaluate_spec

StateSpace mix_of(const std::vector<StateSpace>& sys, const VectorXd& lambda) {
  std::vector<const StateSpace*> p;
  for (const auto& s : sys) p.push_back(&s);
  return mixed_loop(p, lambda);
}

Eigen::MatrixXcd response(const StateSpace& s, double w) {
  if (std::isinf(w) || s.is_static()) return s.D.cast<cd>();
  return freq_response(s, w);
}

// One spec's value at lambda (certified upper bound) and its minorant c (c . lambda' <=
// phi(lambda') for every lambda' in the simplex, equality to the measure's accuracy at lambda).
struct Cut {
  double value = 0.0;
  VectorXd c;
};

Cut hinf_cut(const std::vector<StateSpace>& sel, const VectorXd& lambda) {
  const StateSpace mix = mix_of(sel, lambda);
  const HinfNorm r = hinf_norm(mix, kRelTol);
  Cut out;
  out.value = r.upper;
  out.c = VectorXd::Zero(static_cast<Index>(sel.size()));
  const Eigen::MatrixXcd M = response(mix, r.peak_frequency);
  if (M.size() == 0) return out;
  const Eigen::JacobiSVD<Eigen::MatrixXcd> svd(M, Eigen::ComputeThinU | Eigen::ComputeThinV);
  const Eigen::VectorXcd u = svd.matrixU().col(0), v = svd.matrixV().col(0);
  for (std::size_t j = 0; j < sel.size(); ++j)
    out.c(static_cast<Index>(j)) = (u.adjoint() * response(sel[j], r.peak_frequency) * v)(0).real();
  return out;
}

// The Gram matrix G_ij = <H_i, H_j> (H2 inner product) of strictly proper systems, from the
// controllability Gramian of their stacked (block-diagonal) realization.
MatrixXd h2_gram(const std::vector<StateSpace>& sel) {
  Index n = 0;
  for (const auto& s : sel) n += s.n_states();
  const Index m = sel.front().n_inputs();
  MatrixXd A = MatrixXd::Zero(n, n), B(n, m);
  std::vector<Index> off;
  Index o = 0;
  for (const auto& s : sel) {
    off.push_back(o);
    A.block(o, o, s.n_states(), s.n_states()) = s.A;
    B.middleRows(o, s.n_states()) = s.B;
    o += s.n_states();
  }
  const MatrixXd W = solve_lyapunov(A, B * B.transpose()).X;
  const auto k = static_cast<Index>(sel.size());
  MatrixXd G(k, k);
  for (Index i = 0; i < k; ++i)
    for (Index j = 0; j < k; ++j) {
      const auto& si = sel[static_cast<std::size_t>(i)];
      const auto& sj = sel[static_cast<std::size_t>(j)];
      G(i, j) = (si.C *
                 W.block(off[static_cast<std::size_t>(i)], off[static_cast<std::size_t>(j)],
                         si.n_states(), sj.n_states()) *
                 sj.C.transpose())
                    .trace();
    }
  return 0.5 * (G + G.transpose());
}

Cut h2_cut(const std::vector<StateSpace>& sel, const MatrixXd& G, const VectorXd& lambda) {
  Cut out;
  out.value = h2_norm(mix_of(sel, lambda));
  const double q = lambda.dot(G * lambda);
  out.c = q > 0.0 ? VectorXd(G * lambda / std::sqrt(q)) : VectorXd::Zero(lambda.size());
  return out;
}

Cut step_cut(const std::vector<StateSpace>& sel, const VectorXd& scale, const VectorXd& lambda) {
  const StateSpace mix = mix_of(sel, lambda);
  const StepPeak r = step_peak(mix, scale, kRelTol);
  Cut out;
  out.value = r.upper;
  const VectorXd u = scale.size() ? scale : VectorXd::Ones(mix.n_inputs());
  std::vector<VectorXd> y;
  VectorXd ymix = VectorXd::Zero(mix.n_outputs());
  for (std::size_t j = 0; j < sel.size(); ++j) {
    const StateSpace& s = sel[j];
    VectorXd yj = s.D * u;
    if (!s.is_static()) {
      const VectorXd z0 = s.A.partialPivLu().solve(s.B * u);
      yj -= s.C * z0;
      if (std::isfinite(r.time)) yj += s.C * ((s.A * r.time).exp() * z0);
    }
    ymix += lambda(static_cast<Index>(j)) * yj;
    y.push_back(std::move(yj));
  }
  out.c = VectorXd::Zero(static_cast<Index>(sel.size()));
  const double ny = ymix.norm();
  if (!(ny > 0.0)) return out;
  for (std::size_t j = 0; j < sel.size(); ++j) out.c(static_cast<Index>(j)) = ymix.dot(y[j]) / ny;
  return out;
}

Cut p2p_cut(const std::vector<StateSpace>& sel, const VectorXd& lambda) {
  const StateSpace mix = mix_of(sel, lambda);
  const PeakToPeak r = peak_to_peak(mix, kRelTol);
  Cut out;
  out.value = r.upper;
  const auto k = static_cast<Index>(sel.size());
  out.c = VectorXd::Zero(k);
  const Index row = r.output;
  // The grid: long enough for the slowest pole to decay by e^-40, fine enough for the fastest.
  double decay = std::numeric_limits<double>::infinity(), fast = 0.0;
  for (const auto& s : sel)
    if (!s.is_static()) {
      const Eigen::VectorXcd p = s.A.eigenvalues();
      for (Index i = 0; i < p.size(); ++i) {
        decay = std::min(decay, -p(i).real());
        fast = std::max(fast, std::abs(p(i)));
      }
    }
  const double horizon = std::isfinite(decay) && decay > 0.0 ? 40.0 / decay : 0.0;
  const Index steps =
      horizon > 0.0 ? std::clamp<Index>(static_cast<Index>(horizon * fast * 2.0), 2000, 200000) : 0;
  const double dt = steps > 0 ? horizon / static_cast<double>(steps) : 0.0;
  for (Index q = 0; q < mix.n_inputs(); ++q) {
    // Feedthrough: sign of the mixed D entry.
    double dmix = 0.0;
    for (Index j = 0; j < k; ++j) dmix += lambda(j) * sel[static_cast<std::size_t>(j)].D(row, q);
    const double sd = dmix > 0.0 ? 1.0 : (dmix < 0.0 ? -1.0 : 0.0);
    for (Index j = 0; j < k; ++j) out.c(j) += sd * sel[static_cast<std::size_t>(j)].D(row, q);
    if (steps == 0) continue;
    // Impulse responses h_j(t) = c_j e^{A_j t} b_j and the integrals of h_j over each grid
    // interval, r_j (x_j(b) - x_j(a)) with r_j = c_j A_j^-1 (exact: the step response).
    std::vector<MatrixXd> Phi;
    std::vector<VectorXd> x, rrow;
    std::vector<Eigen::RowVectorXd> crow;
    for (const auto& s : sel) {
      Phi.push_back((s.A * dt).exp());
      x.push_back(s.B.col(q));
      crow.push_back(s.C.row(row));
      rrow.push_back(s.A.transpose().partialPivLu().solve(s.C.row(row).transpose()));
    }
    VectorXd incr(k);
    std::vector<VectorXd> xn(static_cast<std::size_t>(k));
    for (Index t = 0; t < steps; ++t) {
      double h_mix = 0.0;
      for (Index j = 0; j < k; ++j) {
        const auto jj = static_cast<std::size_t>(j);
        xn[jj] = Phi[jj] * x[jj];
        incr(j) = rrow[jj].dot(xn[jj] - x[jj]);
        h_mix += lambda(j) * incr(j);
        x[jj].swap(xn[jj]);
      }
      // Any s with |s| <= 1 gives a minorant; the sign of the mixed interval integral makes it
      // tight where the mix keeps its sign over the interval.
      const double s = h_mix > 0.0 ? 1.0 : (h_mix < 0.0 ? -1.0 : 0.0);
      out.c += s * incr;
    }
  }
  return out;
}

}  // namespace

StateSpace mixed_loop(const std::vector<const StateSpace*>& loops, const VectorXd& lambda) {
  Index n = 0, m = -1, p = -1;
  for (std::size_t j = 0; j < loops.size(); ++j) {
    if (!loops[j] || !(lambda(static_cast<Index>(j)) > 0.0)) continue;
    n += loops[j]->n_states();
    m = loops[j]->n_inputs();
    p = loops[j]->n_outputs();
  }
  if (m < 0) throw InputError("mixed_loop: every weight is zero");
  StateSpace s{MatrixXd::Zero(n, n), MatrixXd::Zero(n, m), MatrixXd::Zero(p, n),
               MatrixXd::Zero(p, m)};
  Index o = 0;
  for (std::size_t j = 0; j < loops.size(); ++j) {
    const double l = lambda(static_cast<Index>(j));
    if (!loops[j] || !(l > 0.0)) continue;
    const StateSpace& h = *loops[j];
    const Index nj = h.n_states();
    s.A.block(o, o, nj, nj) = h.A;
    s.B.middleRows(o, nj) = h.B;
    s.C.middleCols(o, nj) = l * h.C;
    s.D += l * h.D;
    o += nj;
  }
  return s;
}

ExactLambdaResult optimize_exact_lambda(const SpecFile& spec,
                                        const std::vector<const StateSpace*>& loops,
                                        const VectorXd& lambda0) {
  const auto t_start = std::chrono::steady_clock::now();
  const std::size_t n_specs = spec.specs.size();
  std::vector<std::size_t> used;  // sample indices with a loop
  for (std::size_t j = 0; j < loops.size(); ++j)
    if (loops[j]) used.push_back(j);
  if (used.empty()) throw InputError("optimize_exact_lambda: no usable sample");
  const auto nu = static_cast<Index>(used.size());
  // Per spec, the samples' selected channels (balanced: the transfer functions are unchanged).
  std::vector<std::vector<StateSpace>> sel(n_specs), sel2(n_specs);
  std::vector<MatrixXd> gram(n_specs);
  for (std::size_t k = 0; k < n_specs; ++k) {
    const MeasureSpec& m = spec.specs[k];
    for (const std::size_t j : used) {
      if (m.measure == MeasureKind::kRobust) {
        sel[k].push_back(balanced(select_channels(*loops[j], m.inputs, m.effort_outputs)));
        sel2[k].push_back(balanced(select_channels(*loops[j], m.inputs, m.error_outputs)));
      } else {
        sel[k].push_back(balanced(select_channels(*loops[j], m.inputs, m.outputs)));
      }
    }
    if (m.measure == MeasureKind::kH2) gram[k] = h2_gram(sel[k]);
  }

  std::vector<VectorXd> cuts;  // normalized minorants over the used samples
  ExactLambdaResult out;
  out.best = std::numeric_limits<double>::infinity();
  out.lower_bound = -std::numeric_limits<double>::infinity();
  auto evaluate = [&](const VectorXd& lu) {
    double worst = 0.0;
    std::vector<double> values(n_specs);
    for (std::size_t k = 0; k < n_specs; ++k) {
      const MeasureSpec& m = spec.specs[k];
      Cut c;
      switch (m.measure) {
        case MeasureKind::kHinf:
          c = hinf_cut(sel[k], lu);
          break;
        case MeasureKind::kH2:
          c = h2_cut(sel[k], gram[k], lu);
          break;
        case MeasureKind::kStepPeak:
          c = step_cut(sel[k], m.input_scale, lu);
          break;
        case MeasureKind::kPeakToPeak:
          c = p2p_cut(sel[k], lu);
          break;
        case MeasureKind::kRobust: {
          const Cut a = hinf_cut(sel[k], lu), b = hinf_cut(sel2[k], lu);
          c.value = m.delta_D * a.value + m.delta_x * b.value;
          c.c = m.delta_D * a.c + m.delta_x * b.c;
          break;
        }
      }
      values[k] = c.value;
      worst = std::max(worst, c.value / m.max);
      cuts.push_back(c.c / m.max);
    }
    ++out.iterations;
    return std::pair{worst, values};
  };
  auto to_full = [&](const VectorXd& lu) {
    VectorXd l = VectorXd::Zero(static_cast<Index>(loops.size()));
    for (Index i = 0; i < nu; ++i) l(static_cast<Index>(used[static_cast<std::size_t>(i)])) = lu(i);
    return l;
  };

  VectorXd lu(nu);
  for (Index i = 0; i < nu; ++i) lu(i) = std::max(0.0, lambda0(static_cast<Index>(used[i])));
  lu /= lu.sum();
  {
    auto [f, v] = evaluate(lu);
    out.start = out.best = f;
    out.exact = v;
    out.lambda = to_full(lu);
  }
  while (out.iterations < kExactLambdaMaxIter) {
    // The master LP: min t over the simplex with t >= every cut, as the project's max-margin LP:
    // rows shifted to be >= 0 (on the simplex a shift moves every row alike) and one common
    // threshold twice the largest entry, so the master is "feasible" and no shortfall analysis
    // runs.
    const Index n_cuts = static_cast<Index>(cuts.size());
    MatrixXd phi(n_cuts, nu);
    for (Index r = 0; r < n_cuts; ++r) phi.row(r) = cuts[static_cast<std::size_t>(r)].transpose();
    const double shift = std::max(0.0, -phi.minCoeff());
    LambdaProblem master;
    master.phi = phi.array() + shift;
    const double scale = master.phi.maxCoeff() > 0.0 ? 2.0 * master.phi.maxCoeff() : 1.0;
    master.alpha = VectorXd::Constant(n_cuts, scale);
    master.objective = LpObjective::kMaxMargin;
    master.tie_break = LpTieBreak::kNone;
    const LambdaResult lp = solve_lambda_lp(master);
    // Certified: the dual bound of the master LP, no mix can be below it.
    out.lower_bound = std::max(out.lower_bound, lp.certificate_bound * scale - shift);
    if (out.best - out.lower_bound <= kExactLambdaTol * std::max(1.0, std::abs(out.best))) {
      out.converged = true;
      break;
    }
    VectorXd next = lp.lambda.cwiseMax(0.0);
    next /= next.sum();
    try {
      auto [f, v] = evaluate(next);
      if (f < out.best) {
        out.best = f;
        out.exact = v;
        out.lambda = to_full(next);
      }
    } catch (const NumericalError& e) {
      // A mix whose measure cannot be certified ends the search; the best point so far stands.
      out.seconds =
          std::chrono::duration<double>(std::chrono::steady_clock::now() - t_start).count();
      out.message = fmt::format(
          "stopped after {} evaluations: a spec could not be certified on a mixed loop ({}); "
          "worst normalized exact value {:.9g}, lower bound {:.9g}",
          out.iterations, e.what(), out.best, out.lower_bound);
      return out;
    }
  }
  out.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t_start).count();
  out.message =
      out.converged
          ? fmt::format(
                "converged: worst normalized exact value {:.9g}, lower bound {:.9g}, {} "
                "evaluations",
                out.best, out.lower_bound, out.iterations)
          : fmt::format(
                "stopped after {} evaluations: worst normalized exact value {:.9g}, lower "
                "bound {:.9g} (gap {:.3g})",
                out.iterations, out.best, out.lower_bound, out.best - out.lower_bound);
  return out;
}

}  // namespace ccs
