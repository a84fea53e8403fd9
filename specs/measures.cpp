#include "specs/measures.h"

#include <fmt/format.h>

#include <Eigen/Dense>
#include <algorithm>
#include <cmath>
#include <complex>
#include <cstddef>
#include <limits>
#include <unsupported/Eigen/MatrixFunctions>
#include <vector>

#include "plant_models/errors.h"
#include "plant_models/lyapunov.h"

extern "C" {
// Fortran prototypes; the trailing size_t are gfortran's hidden CHARACTER lengths.
void tb01id_(const char* job, const int* n, const int* m, const int* p, double* maxred, double* a,
             const int* lda, double* b, const int* ldb, double* c, const int* ldc, double* scale,
             int* info, std::size_t);
void dgeev_(const char* jobvl, const char* jobvr, const int* n, double* a, const int* lda,
            double* wr, double* wi, double* vl, const int* ldvl, double* vr, const int* ldvr,
            double* work, const int* lwork, int* info, std::size_t, std::size_t);
}

namespace ccs {

namespace {

using Eigen::Index;
using Eigen::MatrixXcd;
using Eigen::MatrixXd;
using Eigen::VectorXd;
using cd = std::complex<double>;

constexpr double kEps = std::numeric_limits<double>::epsilon();
constexpr double kInf = std::numeric_limits<double>::infinity();

// Time grid of step_peak / peak_to_peak (see measures.h for why these values).
constexpr double kTheta = 0.25;         // max phase/decay of the fastest active mode per sample
constexpr double kDecayHorizon = 45.0;  // time constants after which a mode is dropped
constexpr double kMaxSamples = 5e6;

// Balanced realization of a validated, stable H with its poles.
struct System {
  MatrixXd A, B, C, D;
  Eigen::VectorXcd poles;
  Index n = 0, m = 0, p = 0;
};

System prepare(const StateSpace& H, const char* fn) {
  H.validate(fn);
  System s{H.A, H.B, H.C, H.D, {}, H.n_states(), H.n_inputs(), H.n_outputs()};
  if (s.n == 0) return s;
  if (s.m > 0 && s.p > 0) {
    const int n = static_cast<int>(s.n), m = static_cast<int>(s.m), p = static_cast<int>(s.p);
    double maxred = 0.0;  // SLICOT default (10)
    VectorXd scale(s.n);
    int info = 0;
    tb01id_("A", &n, &m, &p, &maxred, s.A.data(), &n, s.B.data(), &n, s.C.data(), &p, scale.data(),
            &info, 1);
    if (info != 0) throw NumericalError(fmt::format("{}: balancing (TB01ID) info = {}", fn, info));
  }
  s.poles = s.A.eigenvalues();
  Index worst = 0;
  const double max_re = s.poles.real().maxCoeff(&worst);
  // A pole within rounding of the axis counts as unstable: the norm would be ~1/eps or infinite.
  if (!(max_re < -100.0 * kEps * s.A.norm())) {
    throw InputError(fmt::format(
        "{}: the closed loop is not stable: pole at {:.6g}{:+.6g}i (the measure is only defined "
        "for a Hurwitz A)",
        fn, s.poles(worst).real(), s.poles(worst).imag()));
  }
  return s;
}

double sigma_max(const MatrixXcd& G) {
  if (G.size() == 0) return 0.0;
  if (G.size() == 1) return std::abs(G(0, 0));
  Eigen::JacobiSVD<MatrixXcd> svd(G);
  return svd.singularValues()(0);
}

double sigma_max_at(const System& s, double w) {
  if (std::isinf(w) || s.n == 0) return sigma_max(s.D.cast<cd>());
  MatrixXcd M = -s.A.cast<cd>();
  M.diagonal().array() += cd(0.0, w);
  const MatrixXcd G = s.C.cast<cd>() * M.partialPivLu().solve(s.B.cast<cd>()) + s.D.cast<cd>();
  return sigma_max(G);
}

// Eigenvalues by LAPACK dgeev (which balances the matrix first).
Eigen::VectorXcd eigenvalues_balanced(MatrixXd M) {
  const int n = static_cast<int>(M.rows());
  std::vector<double> wr(n), wi(n);
  int lwork = -1, info = 0, one = 1;
  double wq = 0.0, dummy = 0.0;
  dgeev_("N", "N", &n, M.data(), &n, wr.data(), wi.data(), &dummy, &one, &dummy, &one, &wq, &lwork,
         &info, 1, 1);
  lwork = static_cast<int>(wq);
  std::vector<double> work(static_cast<std::size_t>(lwork));
  dgeev_("N", "N", &n, M.data(), &n, wr.data(), wi.data(), &dummy, &one, &dummy, &one, work.data(),
         &lwork, &info, 1, 1);
  if (info != 0) {
    throw NumericalError(
        fmt::format("hinf_norm: Hamiltonian eigenvalues failed (dgeev info "
                    "= {})",
                    info));
  }
  Eigen::VectorXcd ev(n);
  for (int i = 0; i < n; ++i) ev(i) = cd(wr[i], wi[i]);
  return ev;
}

// Frequencies w >= 0 where sigma_max(H(jw)) = gamma: the imaginary-axis eigenvalues of
// [A + B R^-1 D^T C, B R^-1 B^T; -C^T (I + D R^-1 D^T) C, -(A + B R^-1 D^T C)^T],
// R = gamma^2 I - D^T D (the push-through form of Boyd-Balakrishnan-Kabamba 1989).
std::vector<double> crossing_frequencies(const System& s, double gamma) {
  const Index n = s.n;
  const MatrixXd R = gamma * gamma * MatrixXd::Identity(s.m, s.m) - s.D.transpose() * s.D;
  const Eigen::LLT<MatrixXd> llt(R);
  const MatrixXd Ah = s.A + s.B * llt.solve(s.D.transpose() * s.C);
  MatrixXd G = s.B * llt.solve(s.B.transpose());
  MatrixXd Q =
      s.C.transpose() * (MatrixXd::Identity(s.p, s.p) + s.D * llt.solve(s.D.transpose())) * s.C;
  // Similarity diag(I, beta I) to balance the off-diagonal blocks (the spectrum is unchanged).
  const double gn = G.norm(), qn = Q.norm();
  if (gn > 0.0 && qn > 0.0) {
    const double beta = std::sqrt(qn / gn);
    G *= beta;
    Q /= beta;
  }
  MatrixXd Ham(2 * n, 2 * n);
  Ham << Ah, G, -Q, -Ah.transpose();
  const Eigen::VectorXcd ev = eigenvalues_balanced(Ham);
  const double abs_tol = 1e3 * kEps * Ham.norm();
  std::vector<double> w;
  for (Index i = 0; i < ev.size(); ++i) {
    const double re = std::abs(ev(i).real()), im = ev(i).imag();
    if (im >= 0.0 && re <= 1e-8 * std::abs(ev(i)) + abs_tol) w.push_back(im);
  }
  std::sort(w.begin(), w.end());
  return w;
}

// Piecewise-uniform sampling grid: within each segment every still-active mode turns by at
// most kTheta per sample; Phi = e^{A h}, Gam = int_0^h e^{A s} ds Bcols.
struct Segment {
  double t0 = 0.0, h = 0.0;
  long steps = 0;
  MatrixXd Phi, Gam;
};

std::vector<Segment> make_grid(const System& s, const MatrixXd& Bcols, const char* fn) {
  const Index n = s.n;
  std::vector<double> T(n);
  for (Index i = 0; i < n; ++i) T[i] = kDecayHorizon / -s.poles(i).real();
  std::vector<double> ends(T);
  std::sort(ends.begin(), ends.end());
  std::vector<std::pair<double, double>> spans;  // (end, rho)
  double start = 0.0;
  for (double end : ends) {
    if (!(end > start)) continue;
    double rho = 0.0;
    for (Index i = 0; i < n; ++i) {
      if (T[i] >= end) rho = std::max(rho, std::abs(s.poles(i)));
    }
    if (!spans.empty() && spans.back().second == rho) {
      spans.back().first = end;
    } else {
      spans.emplace_back(end, rho);
    }
    start = end;
  }
  std::vector<Segment> grid;
  double total = 0.0;
  start = 0.0;
  const Index m = Bcols.cols();
  MatrixXd aug = MatrixXd::Zero(n + m, n + m);
  for (const auto& [end, rho] : spans) {
    Segment seg;
    seg.t0 = start;
    const double len = end - start;
    seg.steps = std::max(1L, static_cast<long>(std::ceil(len * rho / kTheta)));
    total += static_cast<double>(seg.steps);
    if (total > kMaxSamples) {
      throw NumericalError(fmt::format(
          "{}: the closed loop spans too many time scales (fastest pole |lambda| = {:.3g} rad/s, "
          "slowest decay {:.3g} 1/s): more than {:.0g} samples needed",
          fn, s.poles.cwiseAbs().maxCoeff(), -s.poles.real().maxCoeff(), kMaxSamples));
    }
    seg.h = len / static_cast<double>(seg.steps);
    aug.topLeftCorner(n, n) = s.A * seg.h;
    aug.topRightCorner(n, m) = Bcols * seg.h;
    const MatrixXd E = aug.exp();
    seg.Phi = E.topLeftCorner(n, n);
    seg.Gam = E.topRightCorner(n, m);
    grid.push_back(std::move(seg));
    start = end;
  }
  return grid;
}

// State step response x(t) = int_0^t e^{A s} ds b, exactly (not from the recursion).
VectorXd step_state(const MatrixXd& A, const VectorXd& b, double t) {
  const Index n = A.rows();
  MatrixXd aug = MatrixXd::Zero(n + 1, n + 1);
  aug.topLeftCorner(n, n) = A * t;
  aug.topRightCorner(n, 1) = b * t;
  return aug.exp().topRightCorner(n, 1);
}

// Root of f on [a, b] with f(a) f(b) < 0 (Illinois variant of regula falsi, bisection as a
// fallback), to |b - a| <= tol.
template <class F>
double find_root(F&& f, double a, double b, double fa, double fb, double tol) {
  int side = 0;
  for (int it = 0; it < 100 && std::abs(b - a) > tol; ++it) {
    double c = (a * fb - b * fa) / (fb - fa);
    if (!(c > std::min(a, b) && c < std::max(a, b))) c = 0.5 * (a + b);
    if (it % 8 == 7) c = 0.5 * (a + b);  // guarantees the bracket shrinks
    const double fc = f(c);
    if (fc == 0.0) return c;
    if ((fc > 0) == (fb > 0)) {
      b = c;
      fb = fc;
      if (side == -1) fa *= 0.5;
      side = -1;
    } else {
      a = c;
      fa = fc;
      if (side == 1) fb *= 0.5;
      side = 1;
    }
  }
  return std::abs(fa) < std::abs(fb) ? a : b;
}

}  // namespace

double h2_norm(const StateSpace& H) {
  const System s = prepare(H, "h2_norm");
  if (s.D.size() > 0 && s.D.cwiseAbs().maxCoeff() != 0.0) {
    throw InputError(fmt::format(
        "h2_norm: the H2 norm is infinite because D != 0 (max |D_ij| = {:.3e}); an H2 spec "
        "needs a strictly proper map",
        s.D.cwiseAbs().maxCoeff()));
  }
  if (s.n == 0 || s.m == 0 || s.p == 0) return 0.0;
  // Controllability and observability Gramians give the same trace; both are computed, as
  // an independent check of the Lyapunov solutions.
  const MatrixXd Wc = solve_lyapunov(s.A, s.B * s.B.transpose()).X;
  const MatrixXd Wo = solve_lyapunov(s.A.transpose(), s.C.transpose() * s.C).X;
  const double tc = (s.C * Wc * s.C.transpose()).trace();
  const double to = (s.B.transpose() * Wo * s.B).trace();
  if (!(std::abs(tc - to) <= 1e-8 * std::max(std::abs(tc), std::abs(to)) + 1e-300)) {
    throw NumericalError(fmt::format(
        "h2_norm: controllability and observability Gramians disagree (trace {:.12e} vs "
        "{:.12e}): the Lyapunov equations are ill-conditioned",
        tc, to));
  }
  return std::sqrt(std::max(0.5 * (tc + to), 0.0));
}

HinfNorm hinf_norm(const StateSpace& H, double rel_tol) {
  if (!(rel_tol >= 1e-14 && rel_tol <= 1e-1)) {
    throw InputError(fmt::format("hinf_norm: rel_tol must be in [1e-14, 1e-1]; found {}", rel_tol));
  }
  const System s = prepare(H, "hinf_norm");
  HinfNorm out;
  if (s.m == 0 || s.p == 0) return out;
  out.norm = sigma_max(s.D.cast<cd>());
  out.peak_frequency = kInf;
  if (s.n == 0) {
    if (out.norm == 0.0) out.peak_frequency = 0.0;
    return out;
  }
  // Starting lower bound: DC, the poles' magnitudes and imaginary parts, and n + 1 distinct
  // frequencies (a nonzero H of order n cannot vanish at all of them, so gamma = 0 here means
  // H = 0).
  std::vector<double> w0{0.0};
  for (Index i = 0; i < s.n; ++i) {
    w0.push_back(std::abs(s.poles(i)));
    if (s.poles(i).imag() > 0.0) w0.push_back(s.poles(i).imag());
  }
  const double wscale = 1.0 + s.poles.cwiseAbs().maxCoeff();
  for (Index k = 1; k <= s.n + 1; ++k) w0.push_back(wscale * static_cast<double>(k) / 3.0);
  for (double w : w0) {
    const double g = sigma_max_at(s, w);
    if (g > out.norm) {
      out.norm = g;
      out.peak_frequency = w;
    }
  }
  if (out.norm == 0.0) {
    out.peak_frequency = 0.0;
    return out;
  }
  for (int it = 0; it < 100; ++it) {
    out.iterations = it + 1;
    const double gamma = (1.0 + rel_tol) * out.norm;
    const std::vector<double> w = crossing_frequencies(s, gamma);
    if (w.empty()) return out;  // certified: norm <= gamma
    // sigma_max > gamma between consecutive crossings; evaluating every midpoint (and beyond
    // the ends) covers the bands whatever the parity of the detected crossings.
    std::vector<double> mids{0.5 * w.front(), 2.0 * w.back() + 1.0};
    for (std::size_t k = 0; k + 1 < w.size(); ++k) mids.push_back(0.5 * (w[k] + w[k + 1]));
    double best = 0.0, wbest = 0.0;
    for (double wm : mids) {
      const double g = sigma_max_at(s, wm);
      if (g > best) {
        best = g;
        wbest = wm;
      }
    }
    // No band above gamma_lb: the "crossings" were a near-double eigenvalue at the peak
    // itself (sigma within rounding of gamma_lb there), so gamma_lb is the norm.
    if (!(best > out.norm)) return out;
    out.norm = best;
    out.peak_frequency = wbest;
  }
  throw NumericalError(fmt::format(
      "hinf_norm: no convergence in 100 Hamiltonian iterations (last bound {:.12e} at {:.6g} "
      "rad/s)",
      out.norm, out.peak_frequency));
}

StepPeak step_peak(const StateSpace& H, const VectorXd& input_scale) {
  const System s = prepare(H, "step_peak");
  VectorXd u = input_scale.size() == 0 ? VectorXd::Ones(s.m) : input_scale;
  if (u.size() != s.m) {
    throw InputError(
        fmt::format("step_peak: input_scale has {} entries but H has {} inputs", u.size(), s.m));
  }
  if (!u.allFinite()) throw InputError("step_peak: input_scale holds NaN or inf");
  StepPeak out;
  const VectorXd Du = s.D * u;
  out.peak = Du.norm();  // y(0) = D u
  out.time = 0.0;
  if (s.n == 0 || s.p == 0) {
    out.final_value = out.peak;
    return out;
  }
  const VectorXd b = s.B * u;
  const VectorXd yinf = Du - s.C * s.A.partialPivLu().solve(b);
  out.final_value = yinf.norm();

  auto exact = [&](double t, VectorXd& y, VectorXd& yd) {
    const VectorXd x = step_state(s.A, b, t);
    y = s.C * x + Du;
    yd = s.C * (s.A * x + b);
  };

  struct Candidate {
    double a, b, ga, gb, bound;
  };
  std::vector<Candidate> cands;
  const std::vector<Segment> grid = make_grid(s, b, "step_peak");
  VectorXd x = VectorXd::Zero(s.n), xn(s.n), xd(s.n), y(s.p), yd(s.p);
  double t = 0.0;
  y = Du;
  yd = s.C * b;
  double fa = y.norm(), ga = y.dot(yd), da = yd.norm();
  for (const Segment& seg : grid) {
    for (long k = 0; k < seg.steps; ++k) {
      xn.noalias() = seg.Phi * x;
      xn += seg.Gam.col(0);
      x = xn;
      const double tn = seg.t0 + static_cast<double>(k + 1) * seg.h;
      xd.noalias() = s.A * x;
      xd += b;
      y.noalias() = s.C * x;
      y += Du;
      yd.noalias() = s.C * xd;
      const double fb = y.norm(), gb = y.dot(yd), db = yd.norm();
      if (ga > 0.0 && gb <= 0.0) {
        cands.push_back({t, tn, ga, gb, std::max(fa, fb) + 2.0 * seg.h * std::max(da, db)});
      }
      t = tn;
      fa = fb;
      ga = gb;
      da = db;
    }
  }
  std::sort(cands.begin(), cands.end(),
            [](const Candidate& l, const Candidate& r) { return l.bound > r.bound; });
  VectorXd ye(s.p), yde(s.p);
  for (const Candidate& c : cands) {
    if (c.bound <= out.peak) break;
    double tstar = c.b;
    if (c.gb < 0.0) {
      auto g = [&](double tt) {
        exact(tt, ye, yde);
        return ye.dot(yde);
      };
      tstar = find_root(g, c.a, c.b, c.ga, c.gb, 1e-9 * (c.b - c.a));
    }
    exact(tstar, ye, yde);
    if (ye.norm() > out.peak) {
      out.peak = ye.norm();
      out.time = tstar;
    }
  }
  if (out.final_value >= out.peak) {
    out.peak = out.final_value;
    out.time = kInf;
  }
  return out;
}

PeakToPeak peak_to_peak(const StateSpace& H) {
  const System s = prepare(H, "peak_to_peak");
  PeakToPeak out;
  if (s.m == 0 || s.p == 0) return out;
  MatrixXd l1 = s.D.cwiseAbs();  // p x m: |D_ij| + ||h_ij||_1
  if (s.n > 0) {
    const MatrixXd Sinf = -s.C * s.A.partialPivLu().solve(s.B);  // s_ij(inf)
    const VectorXd cnorm = s.C.rowwise().norm();
    const std::vector<Segment> grid = make_grid(s, s.B, "peak_to_peak");
    // Per (i, j): last sample with a significant h (value, time), last extremum of s.
    MatrixXd h_last = s.C * s.B, t_last = MatrixXd::Zero(s.p, s.m);
    MatrixXd s_ext = MatrixXd::Zero(s.p, s.m), tv = MatrixXd::Zero(s.p, s.m);
    MatrixXd X = MatrixXd::Zero(s.n, s.m), Xn(s.n, s.m), Z(s.n, s.m), Hs(s.p, s.m);
    VectorXd znorm = s.B.colwise().norm().transpose();
    // |h| below the rounding of forming C_i z_j is no sign information.
    auto noise = [&](Index i, Index j) { return 64.0 * kEps * cnorm(i) * znorm(j); };
    for (Index i = 0; i < s.p; ++i)
      for (Index j = 0; j < s.m; ++j)
        if (std::abs(h_last(i, j)) <= noise(i, j)) h_last(i, j) = 0.0;
    double t = 0.0;
    for (const Segment& seg : grid) {
      for (long k = 0; k < seg.steps; ++k) {
        Xn.noalias() = seg.Phi * X;
        Xn += seg.Gam;
        X = Xn;
        const double tn = seg.t0 + static_cast<double>(k + 1) * seg.h;
        Z.noalias() = s.A * X;
        Z += s.B;
        Hs.noalias() = s.C * Z;
        znorm = Z.colwise().norm().transpose();
        for (Index j = 0; j < s.m; ++j) {
          for (Index i = 0; i < s.p; ++i) {
            const double hv = Hs(i, j);
            if (std::abs(hv) <= noise(i, j)) continue;
            if (h_last(i, j) != 0.0 && (hv > 0.0) != (h_last(i, j) > 0.0)) {
              const VectorXd bj = s.B.col(j);
              const auto Ci = s.C.row(i);
              auto hfun = [&](double tt) {
                const VectorXd xs = step_state(s.A, bj, tt);
                return Ci.dot(s.A * xs + bj);
              };
              // s_ij is stationary at the root, so a loose root tolerance is exact enough.
              const double r =
                  find_root(hfun, t_last(i, j), tn, h_last(i, j), hv, 1e-6 * (tn - t_last(i, j)));
              const double sr = Ci.dot(step_state(s.A, bj, r));
              tv(i, j) += std::abs(sr - s_ext(i, j));
              s_ext(i, j) = sr;
            }
            h_last(i, j) = hv;
            t_last(i, j) = tn;
          }
        }
        t = tn;
      }
    }
    (void)t;
    tv += (Sinf - s_ext).cwiseAbs();
    l1 += tv;
  }
  const VectorXd rows = l1.rowwise().sum();
  out.norm = rows.maxCoeff(&out.output);
  return out;
}

RobustMeasure robust_measure(const StateSpace& T_uw, const StateSpace& T_ew, double delta_D,
                             double delta_x, double rel_tol) {
  if (!(delta_D >= 0.0) || !(delta_x >= 0.0) || std::isinf(delta_D) || std::isinf(delta_x)) {
    throw InputError(
        fmt::format("robust_measure: delta_D and delta_x must be finite and >= 0; found {} and {}",
                    delta_D, delta_x));
  }
  RobustMeasure out;
  out.T_uw_norm = hinf_norm(T_uw, rel_tol);
  out.T_ew_norm = hinf_norm(T_ew, rel_tol);
  out.value = delta_D * out.T_uw_norm.norm + delta_x * out.T_ew_norm.norm;  // phi_ROBUST
  return out;
}

}  // namespace ccs
