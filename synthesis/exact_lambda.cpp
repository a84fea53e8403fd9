// Exact-lambda optimization by Kelley's cutting-plane method (see exact_lambda.h).
#include "synthesis/exact_lambda.h"

#include <fmt/format.h>

#include <Eigen/Dense>
#include <algorithm>
#include <chrono>
#include <cmath>
#include <complex>
#include <functional>
#include <limits>
#include <optional>
#include <unsupported/Eigen/MatrixFunctions>

#include "lp/lambda_lp.h"
#include "plant_models/errors.h"
#include "plant_models/frequency_response.h"
#include "plant_models/generalized_plant.h"
#include "plant_models/lyapunov.h"
#include "specs/measures.h"
#include "specs/measures_sampled.h"
#include "synthesis/detail/parallel.h"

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
// The H2 cuts come from a Gram matrix (one Lyapunov solve of the stacked loops), the H2 values
// from h2_norm's own Gramians, which only have to agree to 1e-8 (specs/measures.h): a cut as
// computed can sit that far above the measure and the lower bound above the best value (random
// trial 266, 1.3e-9). Scaled down by that accuracy the cut is a minorant again; the bound gives
// away 1e-8 of an H2 value, far inside kExactLambdaTol.
constexpr double kH2CutAccuracy = 1e-8;

struct Cut {
  double value = 0.0;
  VectorXd c;
};

// c_j = Re(u^H G_j v), u, v the top singular vectors of the mixed response M: the minorant of
// sigma_max at one frequency (sigma_max(sum l_j G_j) >= Re(u^H (sum l_j G_j) v) for every l).
VectorXd singular_projection(const Eigen::MatrixXcd& M, const std::vector<Eigen::MatrixXcd>& Gj) {
  VectorXd c = VectorXd::Zero(static_cast<Index>(Gj.size()));
  if (M.size() == 0) return c;
  const Eigen::JacobiSVD<Eigen::MatrixXcd> svd(M, Eigen::ComputeThinU | Eigen::ComputeThinV);
  const Eigen::VectorXcd u = svd.matrixU().col(0), v = svd.matrixV().col(0);
  for (std::size_t j = 0; j < Gj.size(); ++j)
    c(static_cast<Index>(j)) = (u.adjoint() * Gj[j] * v)(0).real();
  return c;
}

Cut hinf_cut(const std::vector<StateSpace>& sel, const VectorXd& lambda) {
  const StateSpace mix = mix_of(sel, lambda);
  const HinfNorm r = hinf_norm(mix, kRelTol);
  std::vector<Eigen::MatrixXcd> Gj;
  for (const auto& g : sel) Gj.push_back(response(g, r.peak_frequency));
  return {r.upper, singular_projection(response(mix, r.peak_frequency), Gj)};
}

// The Gram matrix G_ij = <H_i, H_j> of the H2 inner product, from the controllability Gramian W
// of the stacked (block-diagonal) realization. Continuous (strictly proper): tr(C_i W_ij C_j').
// Discrete (T > 0): (tr(D_i D_j') + tr(C_i W_ij C_j')) / T, W the discrete Gramian, the inner
// product of sqrt(sum_k ||h[k]||^2 / T) (specs/measures_sampled.h).
MatrixXd h2_gram(const std::vector<StateSpace>& sel_raw, double T = 0.0) {
  const bool discrete = T > 0.0;
  // Each loop state-balanced first (a diagonal similarity: the inner products do not change):
  // on a badly scaled loop the stacked Lyapunov solve was 7.9e-8 off the measure's own norm,
  // and a cut that high is not a minorant (tests/synthesis/test_search_random.cpp, trial 107).
  std::vector<StateSpace> sel;
  for (const auto& s : sel_raw) sel.push_back(balanced(s));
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
  const MatrixXd BB = B * B.transpose();
  const MatrixXd W = discrete ? solve_discrete_lyapunov(A, BB).X : solve_lyapunov(A, BB).X;
  const auto k = static_cast<Index>(sel.size());
  MatrixXd G(k, k);
  for (Index i = 0; i < k; ++i)
    for (Index j = 0; j < k; ++j) {
      const auto& si = sel[static_cast<std::size_t>(i)];
      const auto& sj = sel[static_cast<std::size_t>(j)];
      const double states =
          (si.C *
           W.block(off[static_cast<std::size_t>(i)], off[static_cast<std::size_t>(j)],
                   si.n_states(), sj.n_states()) *
           sj.C.transpose())
              .trace();
      G(i, j) = discrete ? ((si.D * sj.D.transpose()).trace() + states) / T : states;
    }
  return 0.5 * (G + G.transpose());
}

Cut h2_cut(const std::vector<StateSpace>& sel, const MatrixXd& G, const VectorXd& lambda) {
  Cut out;
  out.value = h2_norm(mix_of(sel, lambda));
  const double q = lambda.dot(G * lambda);
  out.c = q > 0.0 ? VectorXd(G * lambda / std::sqrt(q)) : VectorXd::Zero(lambda.size());
  out.c *= 1.0 - kH2CutAccuracy;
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

namespace {

// Kelley's method over the simplex of `used` (indices into n_total samples); cut(k, lu) gives
// spec k's certified value and minorant at the weights lu over the used samples.
// `cut(k, lu)` is called for every spec k of an evaluation at once, on all cores (the specs of a
// mix are independent), after `prepare(lu)` (if set) has made what they share.
ExactLambdaResult kelley(const SpecFile& spec, std::size_t n_total,
                         const std::vector<std::size_t>& used, const VectorXd& lambda0,
                         const std::function<Cut(std::size_t, const VectorXd&)>& cut,
                         const std::function<void(const VectorXd&)>& prepare = {}) {
  const auto t_start = std::chrono::steady_clock::now();
  const std::size_t n_specs = spec.specs.size();
  const auto nu = static_cast<Index>(used.size());
  std::vector<VectorXd> cuts;  // normalized minorants over the used samples
  ExactLambdaResult out;
  out.best = std::numeric_limits<double>::infinity();
  out.lower_bound = -std::numeric_limits<double>::infinity();
  auto evaluate = [&](const VectorXd& lu) {
    double worst = 0.0;
    std::vector<double> values(n_specs);
    if (prepare) prepare(lu);
    std::vector<Cut> spec_cuts(n_specs);
    synthesis_detail::for_each_index_parallel(n_specs,
                                              [&](std::size_t k) { spec_cuts[k] = cut(k, lu); });
    for (std::size_t k = 0; k < n_specs; ++k) {
      const MeasureSpec& m = spec.specs[k];
      const Cut& c = spec_cuts[k];
      if (!std::isfinite(c.value) || !c.c.allFinite())
        throw NumericalError(fmt::format(
            "exact lambda: spec '{}' gave a non-finite value or minorant on a mixed loop", m.name));
      values[k] = c.value;
      worst = std::max(worst, c.value / m.max);
      cuts.push_back(c.c / m.max);
    }
    ++out.iterations;
    return std::pair{worst, values};
  };
  auto to_full = [&](const VectorXd& lu) {
    VectorXd l = VectorXd::Zero(static_cast<Index>(n_total));
    for (Index i = 0; i < nu; ++i) l(static_cast<Index>(used[static_cast<std::size_t>(i)])) = lu(i);
    return l;
  };

  VectorXd lu(nu);
  for (Index i = 0; i < nu; ++i) lu(i) = std::max(0.0, lambda0(static_cast<Index>(used[i])));
  if (!(lu.sum() > 0.0)) throw InputError("optimize_exact_lambda: the start weights sum to 0");
  lu /= lu.sum();
  std::vector<VectorXd> evaluated{lu};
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
    // The master proposes a point already evaluated: its cuts are in the master already, so
    // every further iteration would return this point again. What is left of the gap is what
    // the cuts there leave: the measures' certification gap (a cut is tight at most at the
    // attained value, the best is the certified upper value) plus the minorants' slack.
    const bool seen = std::any_of(evaluated.begin(), evaluated.end(), [&](const VectorXd& p) {
      return (p - next).cwiseAbs().maxCoeff() <= 1e-12;
    });
    if (seen) {
      out.stalled = true;
      break;
    }
    evaluated.push_back(next);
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
      out.converged ? fmt::format(
                          "converged: worst normalized exact value {:.9g}, lower bound {:.9g}, {} "
                          "evaluations",
                          out.best, out.lower_bound, out.iterations)
      : out.stalled
          ? fmt::format(
                "stopped after {} evaluations: the master LP proposes a point already "
                "evaluated, so no new cut can arise; worst normalized exact value "
                "{:.9g}, lower bound {:.9g} (gap {:.3g})",
                out.iterations, out.best, out.lower_bound, out.best - out.lower_bound)
          : fmt::format(
                "stopped after {} evaluations: worst normalized exact value {:.9g}, lower "
                "bound {:.9g} (gap {:.3g})",
                out.iterations, out.best, out.lower_bound, out.best - out.lower_bound);
  return out;
}

}  // namespace

ExactLambdaResult optimize_exact_lambda(const SpecFile& spec,
                                        const std::vector<const StateSpace*>& loops,
                                        const VectorXd& lambda0) {
  const std::size_t n_specs = spec.specs.size();
  std::vector<std::size_t> used;  // sample indices with a loop
  for (std::size_t j = 0; j < loops.size(); ++j)
    if (loops[j]) used.push_back(j);
  if (used.empty()) throw InputError("optimize_exact_lambda: no usable sample");
  // Per spec, the samples' selected channels (balanced: the transfer functions are unchanged).
  std::vector<std::vector<StateSpace>> sel(n_specs), sel2(n_specs);
  std::vector<MatrixXd> gram(n_specs);
  synthesis_detail::for_each_index_parallel(n_specs, [&](std::size_t k) {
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
  });
  return kelley(spec, loops.size(), used, lambda0, [&](std::size_t k, const VectorXd& lu) {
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
    return c;
  });
}

namespace {

// C (zI - A)^-1 B + D at z = e^{j theta} of a discrete system.
Eigen::MatrixXcd response_discrete(const StateSpace& s, double theta) {
  return FrequencyResponse(s).at(std::polar(1.0, theta));
}

Cut hinf_cut_sampled(const SampledLoop& mix, const std::vector<StateSpace>& sel,
                     const std::vector<int>& in, const std::vector<int>& out_ch) {
  const HinfNorm r = hinf_norm_sampled(mix, in, out_ch, kRelTol);
  const double theta = std::isfinite(r.peak_frequency) ? r.peak_frequency * mix.T : 0.0;
  std::vector<Eigen::MatrixXcd> Gj;
  for (const auto& g : sel) Gj.push_back(response_discrete(g, theta));
  const Eigen::MatrixXcd M = response_discrete(select_channels(mix.H, in, out_ch), theta);
  return {r.upper, singular_projection(M, Gj)};
}

// z(kT + tau) of loop l's step response (step `u` on the inputs `in`), outputs `out_ch`.
VectorXd sampled_step_output(const SampledLoop& l, const std::vector<int>& in,
                             const std::vector<int>& out_ch, const VectorXd& u, long k,
                             double tau) {
  const StateSpace hold = select_channels(l.hold, in, [&] {
    std::vector<int> all(static_cast<std::size_t>(l.hold.n_outputs()));
    for (std::size_t i = 0; i < all.size(); ++i) all[i] = static_cast<int>(i);
    return all;
  }());
  VectorXd x = VectorXd::Zero(hold.n_states());
  const VectorXd Bu = hold.B * u;
  for (long i = 0; i < k; ++i) x = hold.A * x + Bu;
  const VectorXd p = hold.C * x + hold.D * u;
  const Index nq = l.A.rows() + l.B.cols();
  MatrixXd M = MatrixXd::Zero(nq, nq);
  M.topLeftCorner(l.A.rows(), l.A.cols()) = l.A * tau;
  M.topRightCorner(l.A.rows(), l.B.cols()) = l.B * tau;
  const VectorXd q = M.exp() * p;
  MatrixXd CD(l.C_z.rows(), nq);
  CD << l.C_z, l.D_z;
  VectorXd z(static_cast<Index>(out_ch.size()));
  for (std::size_t i = 0; i < out_ch.size(); ++i)
    z(static_cast<Index>(i)) = CD.row(out_ch[i]).dot(q);
  return z;
}

Cut step_cut_sampled(const SampledLoop& mix, const std::vector<const SampledLoop*>& loops,
                     const MeasureSpec& m, const VectorXd& lu) {
  const StepPeak r = step_peak_sampled(mix, m.inputs, m.outputs, m.input_scale, kRelTol);
  Cut out;
  out.value = r.upper;
  const VectorXd u =
      m.input_scale.size() ? m.input_scale : VectorXd::Ones(static_cast<Index>(m.inputs.size()));
  const auto k = static_cast<Index>(loops.size());
  out.c = VectorXd::Zero(k);
  std::vector<VectorXd> y(loops.size());
  if (!std::isfinite(r.time)) {
    // The final value: the discrete DC gain D + C (I - A)^-1 B of each selected loop.
    for (std::size_t j = 0; j < loops.size(); ++j) {
      const StateSpace g = select_channels(loops[j]->H, m.inputs, m.outputs);
      VectorXd v = g.D * u;
      if (!g.is_static()) {
        const MatrixXd IA = MatrixXd::Identity(g.n_states(), g.n_states()) - g.A;
        v += g.C * IA.partialPivLu().solve(g.B * u);
      }
      y[j] = v;
    }
  } else {
    // The peak at t = kT + tau, or the left limit at a sampling instant (from the period
    // before): take whichever the mix attains with the larger norm (both give minorants).
    const long kk = static_cast<long>(std::floor(r.time / mix.T + 1e-12));
    const double tau = std::max(0.0, r.time - static_cast<double>(kk) * mix.T);
    auto at = [&](long kp, double tp) {
      std::vector<VectorXd> v;
      VectorXd ym = VectorXd::Zero(static_cast<Index>(m.outputs.size()));
      for (std::size_t j = 0; j < loops.size(); ++j) {
        v.push_back(sampled_step_output(*loops[j], m.inputs, m.outputs, u, kp, tp));
        ym += lu(static_cast<Index>(j)) * v.back();
      }
      return std::pair{v, ym.norm()};
    };
    auto a = at(kk, tau);
    if (kk > 0 && tau <= 1e-9 * mix.T) {
      auto b = at(kk - 1, mix.T);
      if (b.second > a.second) a = std::move(b);
    }
    y = std::move(a.first);
  }
  VectorXd ymix = VectorXd::Zero(static_cast<Index>(m.outputs.size()));
  for (std::size_t j = 0; j < loops.size(); ++j) ymix += lu(static_cast<Index>(j)) * y[j];
  const double ny = ymix.norm();
  if (!(ny > 0.0)) return out;
  for (std::size_t j = 0; j < loops.size(); ++j) out.c(static_cast<Index>(j)) = ymix.dot(y[j]) / ny;
  return out;
}

Cut p2p_cut_sampled(const SampledLoop& mix, const std::vector<StateSpace>& sel,
                    const MeasureSpec& m, const VectorXd& lu) {
  const PeakToPeak r = peak_to_peak_sampled(mix, m.inputs, m.outputs, kRelTol);
  Cut out;
  out.value = r.upper;
  const auto k = static_cast<Index>(sel.size());
  out.c = VectorXd::Zero(k);
  const Index row = r.output;
  double rho = 0.0;
  for (const auto& g : sel)
    if (!g.is_static()) rho = std::max(rho, g.A.eigenvalues().cwiseAbs().maxCoeff());
  const long horizon =
      rho > 0.0 ? std::clamp<long>(static_cast<long>(std::ceil(40.0 / std::max(1e-12, 1.0 - rho))),
                                   100, 200000)
                : 1;
  for (Index q = 0; q < sel.front().n_inputs(); ++q) {
    std::vector<VectorXd> x;
    double hmix = 0.0;
    for (Index j = 0; j < k; ++j) {
      const StateSpace& g = sel[static_cast<std::size_t>(j)];
      hmix += lu(j) * g.D(row, q);
      x.push_back(g.B.col(q));
    }
    const double s0 = hmix > 0.0 ? 1.0 : (hmix < 0.0 ? -1.0 : 0.0);
    for (Index j = 0; j < k; ++j) out.c(j) += s0 * sel[static_cast<std::size_t>(j)].D(row, q);
    VectorXd h(k);
    for (long t = 0; t < horizon; ++t) {
      double hm = 0.0;
      for (Index j = 0; j < k; ++j) {
        const StateSpace& g = sel[static_cast<std::size_t>(j)];
        if (g.is_static()) {
          h(j) = 0.0;
          continue;
        }
        auto& xj = x[static_cast<std::size_t>(j)];
        h(j) = g.C.row(row).dot(xj);
        hm += lu(j) * h(j);
        xj = g.A * xj;
      }
      const double s = hm > 0.0 ? 1.0 : (hm < 0.0 ? -1.0 : 0.0);
      out.c += s * h;
    }
  }
  return out;
}

}  // namespace

SampledLoop mixed_sampled_loop(const std::vector<const SampledLoop*>& loops,
                               const VectorXd& lambda) {
  const SampledLoop* first = nullptr;
  std::vector<const StateSpace*> H, hold;
  double rho = 0.0;
  for (std::size_t j = 0; j < loops.size(); ++j) {
    H.push_back(loops[j] ? &loops[j]->H : nullptr);
    hold.push_back(loops[j] ? &loops[j]->hold : nullptr);
    if (loops[j] && lambda(static_cast<Index>(j)) > 0.0) {
      if (!first) first = loops[j];
      rho = std::max(rho, loops[j]->spectral_radius);
    }
  }
  if (!first) throw InputError("mixed_sampled_loop: every weight is zero");
  SampledLoop m = *first;
  m.H = mixed_loop(H, lambda);
  m.hold = mixed_loop(hold, lambda);
  m.spectral_radius = rho;
  m.stable = true;  // every mixed loop is stable
  m.message.clear();
  return m;
}

ExactLambdaResult optimize_exact_lambda_sampled(const SpecFile& spec,
                                                const std::vector<const SampledLoop*>& loops,
                                                const VectorXd& lambda0) {
  const std::size_t n_specs = spec.specs.size();
  std::vector<std::size_t> used;
  std::vector<const SampledLoop*> used_loops;
  for (std::size_t j = 0; j < loops.size(); ++j)
    if (loops[j]) used.push_back(j), used_loops.push_back(loops[j]);
  if (used.empty()) throw InputError("optimize_exact_lambda_sampled: no usable sample");
  std::vector<std::vector<StateSpace>> sel(n_specs), sel2(n_specs);
  std::vector<MatrixXd> gram(n_specs);
  for (std::size_t k = 0; k < n_specs; ++k) {
    const MeasureSpec& m = spec.specs[k];
    for (const SampledLoop* l : used_loops) {
      if (m.measure == MeasureKind::kRobust) {
        sel[k].push_back(select_channels(l->H, m.inputs, m.effort_outputs));
        sel2[k].push_back(select_channels(l->H, m.inputs, m.error_outputs));
      } else {
        sel[k].push_back(select_channels(l->H, m.inputs, m.outputs));
      }
    }
    if (m.measure == MeasureKind::kH2) gram[k] = h2_gram(sel[k], used_loops.front()->T);
  }
  // One mixed loop per evaluation, made before its specs' cuts run (in parallel).
  std::optional<SampledLoop> mix_cache;
  const auto prepare = [&](const VectorXd& lu) { mix_cache = mixed_sampled_loop(used_loops, lu); };
  return kelley(
      spec, loops.size(), used, lambda0,
      [&](std::size_t k, const VectorXd& lu) {
        const MeasureSpec& m = spec.specs[k];
        const SampledLoop& mix = *mix_cache;
        Cut c;
        switch (m.measure) {
          case MeasureKind::kHinf:
            c = hinf_cut_sampled(mix, sel[k], m.inputs, m.outputs);
            break;
          case MeasureKind::kH2: {
            c.value = h2_norm_sampled(mix, m.inputs, m.outputs);
            const double q = lu.dot(gram[k] * lu);
            c.c = q > 0.0 ? VectorXd(gram[k] * lu / std::sqrt(q)) : VectorXd::Zero(lu.size());
            c.c *= 1.0 - kH2CutAccuracy;
            break;
          }
          case MeasureKind::kStepPeak:
            c = step_cut_sampled(mix, used_loops, m, lu);
            break;
          case MeasureKind::kPeakToPeak:
            c = p2p_cut_sampled(mix, sel[k], m, lu);
            break;
          case MeasureKind::kRobust: {
            const Cut a = hinf_cut_sampled(mix, sel[k], m.inputs, m.effort_outputs);
            const Cut b = hinf_cut_sampled(mix, sel2[k], m.inputs, m.error_outputs);
            c.value = m.delta_D * a.value + m.delta_x * b.value;
            c.c = m.delta_D * a.c + m.delta_x * b.c;
            break;
          }
        }
        return c;
      },
      prepare);
}

}  // namespace ccs
