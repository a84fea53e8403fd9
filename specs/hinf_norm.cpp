// Certified H-infinity norm: SLICOT AB13DD for the peak, a bounded-real-lemma certificate
// (SLICOT SB02OD for the candidate X, a rounding-error-bounded eigenvalue check of M) for the
// upper bound, and a re-search of the peak whenever the certificate fails. See hinf_norm.h.
#include "specs/hinf_norm.h"

#include <fmt/format.h>

#include <Eigen/Dense>
#include <algorithm>
#include <cmath>
#include <complex>
#include <cstddef>
#include <limits>
#include <mutex>
#include <optional>
#include <string>
#include <unordered_map>
#include <utility>
#include <vector>

#include "plant_models/errors.h"
#include "plant_models/stability.h"
#include "specs/detail/double_double.h"

extern "C" {
// Fortran prototypes; the trailing size_t are gfortran's hidden CHARACTER lengths.
void ab13dd_(const char* dico, const char* jobe, const char* equil, const char* jobd, const int* n,
             const int* m, const int* p, double* fpeak, double* a, const int* lda, double* e,
             const int* lde, double* b, const int* ldb, double* c, const int* ldc, double* d,
             const int* ldd, double* gpeak, const double* tol, int* iwork, double* dwork,
             const int* ldwork, std::complex<double>* cwork, const int* lcwork, int* info,
             std::size_t, std::size_t, std::size_t, std::size_t);
void sb02od_(const char* dico, const char* jobb, const char* fact, const char* uplo,
             const char* jobl, const char* sort, const int* n, const int* m, const int* p,
             double* a, const int* lda, double* b, const int* ldb, double* q, const int* ldq,
             double* r, const int* ldr, double* l, const int* ldl, double* rcond, double* x,
             const int* ldx, double* alfar, double* alfai, double* beta, double* s, const int* lds,
             double* t, const int* ldt, double* u, const int* ldu, const double* tol, int* iwork,
             double* dwork, const int* ldwork, int* bwork, int* info, std::size_t, std::size_t,
             std::size_t, std::size_t, std::size_t, std::size_t);
void dgees_(const char* jobvs, const char* sort, int (*select)(const double*, const double*),
            const int* n, double* a, const int* lda, int* sdim, double* wr, double* wi, double* vs,
            const int* ldvs, double* work, const int* lwork, int* bwork, int* info, std::size_t,
            std::size_t);
void sb03md_(const char* dico, const char* job, const char* fact, const char* trana, const int* n,
             double* a, const int* lda, double* u, const int* ldu, double* c, const int* ldc,
             double* scale, double* sep, double* ferr, double* wr, double* wi, int* iwork,
             double* dwork, const int* ldwork, int* info, std::size_t, std::size_t, std::size_t,
             std::size_t);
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
constexpr double kPi = 3.14159265358979323846;
// Widest gap upper/lower - 1 accepted before the norm is declared uncertifiable.
constexpr double kMaxGap = 1e-3;

// A balanced realization and its time domain; frequencies inside are rad/s (continuous) or
// rad/sample (discrete, theta in [0, pi]).
struct Sys {
  MatrixXd A, B, C, D;
  Index n = 0, m = 0, p = 0;
  bool discrete = false;
  Eigen::VectorXcd poles;
};

double sigma_max_matrix(const MatrixXcd& G) {
  if (G.size() == 0) return 0.0;
  if (G.size() == 1) return std::abs(G(0, 0));
  return Eigen::JacobiSVD<MatrixXcd>(G).singularValues()(0);
}

// sigma_max(H) at w (continuous: s = j w, w = inf gives D; discrete: z = e^{j w}).
double sigma_at(const Sys& s, double w) {
  if (s.n == 0 || (!s.discrete && std::isinf(w))) return sigma_max_matrix(s.D.cast<cd>());
  const cd z = s.discrete ? std::polar(1.0, w) : cd(0.0, w);
  MatrixXcd M = -s.A.cast<cd>();
  M.diagonal().array() += z;
  const MatrixXcd G = s.C.cast<cd>() * M.partialPivLu().solve(s.B.cast<cd>()) + s.D.cast<cd>();
  return sigma_max_matrix(G);
}

// sigma_max in extended precision (x87 long double, 64-bit mantissa) on the balanced
// realization: the reported attained value. Lightly damped, widely spread poles make
// (jw I - A) so ill-conditioned that a double evaluation can be off by 1e-8 relative.
double sigma_at_extended(const Sys& s, double w) {
  using CL = std::complex<long double>;
  using MCL = Eigen::Matrix<CL, Eigen::Dynamic, Eigen::Dynamic>;
  if (s.n == 0 || (!s.discrete && std::isinf(w))) return sigma_max_matrix(s.D.cast<cd>());
  MCL M = -s.A.cast<CL>();
  const CL z = s.discrete ? std::polar<long double>(1.0L, static_cast<long double>(w))
                          : CL(0.0L, static_cast<long double>(w));
  M.diagonal().array() += z;
  const MCL G = s.C.cast<CL>() * M.partialPivLu().solve(s.B.cast<CL>()) + s.D.cast<CL>();
  if (G.size() == 1) return static_cast<double>(std::abs(G(0, 0)));
  return static_cast<double>(Eigen::JacobiSVD<MCL>(G).singularValues()(0));
}

struct Peak {
  double value = 0.0;
  double w = 0.0;
};

void consider(const Sys& s, double w, Peak& best) {
  if (!(w >= 0.0)) return;
  if (s.discrete) w = std::min(w, kPi);
  const double g = sigma_at(s, w);
  if (g > best.value) best = {g, w};
}

// Peak estimate from SLICOT AB13DD; false if it fails (the caller searches by other means).
bool ab13dd_peak(const Sys& s, double tol, Peak& out) {
  const int n = static_cast<int>(s.n), m = static_cast<int>(s.m), p = static_cast<int>(s.p);
  MatrixXd A = s.A, B = s.B, C = s.C, D = s.D;
  double e_dummy = 0.0;
  double fpeak[2] = {0.0, 1.0}, gpeak[2] = {0.0, 1.0};
  const int minpm = std::min(p, m), maxpm = std::max(p, m);
  const int ldwork = 2 * std::max(1, 15 * n * n + p * p + m * m + (6 * n + 3) * (p + m) +
                                         4 * p * m + n * m + 22 * n + 7 * minpm) +
                     64 * (n + m + p);
  const int lcwork = 2 * std::max(1, (n + m) * (n + p) + 2 * minpm + maxpm) + 64;
  std::vector<int> iwork(static_cast<std::size_t>(std::max(1, n)));
  std::vector<double> dwork(static_cast<std::size_t>(ldwork));
  std::vector<cd> cwork(static_cast<std::size_t>(lcwork));
  const bool withd = D.size() > 0 && D.cwiseAbs().maxCoeff() > 0.0;
  const int lda = std::max(1, n), ldb = std::max(1, n), ldc = std::max(1, p), ldd = std::max(1, p);
  const int lde = 1;
  int info = 0;
  ab13dd_(s.discrete ? "D" : "C", "I", "N", withd ? "D" : "Z", &n, &m, &p, fpeak, A.data(), &lda,
          &e_dummy, &lde, B.data(), &ldb, C.data(), &ldc, D.data(), &ldd, gpeak, &tol, iwork.data(),
          dwork.data(), &ldwork, cwork.data(), &lcwork, &info, 1, 1, 1, 1);
  if (info != 0) return false;
  out.w = fpeak[1] == 0.0 ? kInf : fpeak[0] / fpeak[1];
  if (s.discrete && std::isinf(out.w)) out.w = kPi;
  out.value = sigma_at(s, out.w);  // our own evaluation: the witness, not AB13DD's number
  return std::isfinite(out.value);
}

// Golden-section search for a local maximum of sigma_max in log w around w0 (improvements
// only). Lightly damped peaks are ~zeta w wide, so the bracket shrinks to 1e-13 relative.
void polish(const Sys& s, Peak& best) {
  if (!(best.w > 0.0) || std::isinf(best.w)) return;
  const double g = 0.5 * (std::sqrt(5.0) - 1.0);
  double a = std::log(best.w / 1.05), b = std::log(best.w * 1.05);
  if (s.discrete) b = std::min(b, std::log(kPi));
  double x1 = b - g * (b - a), x2 = a + g * (b - a);
  double f1 = sigma_at(s, std::exp(x1)), f2 = sigma_at(s, std::exp(x2));
  for (int it = 0; it < 70 && (b - a) > 1e-14; ++it) {
    if (f1 > f2) {
      b = x2, x2 = x1, f2 = f1, x1 = b - g * (b - a), f1 = sigma_at(s, std::exp(x1));
    } else {
      a = x1, x1 = x2, f1 = f2, x2 = a + g * (b - a), f2 = sigma_at(s, std::exp(x2));
    }
  }
  if (f1 > best.value) best = {f1, std::exp(x1)};
  if (f2 > best.value) best = {f2, std::exp(x2)};
}

// Frequencies where sigma_max may exceed gamma: the imaginary parts of every eigenvalue of the
// Hamiltonian of gamma (Boyd-Balakrishnan-Kabamba), and the midpoints between the nearly
// imaginary ones. A discrete system is mapped to continuous time by the bilinear transform
// z = (1 + s) / (1 - s) first (theta = 2 atan(w)). Only a source of candidates: every
// candidate is evaluated, and only the certificate decides.
std::vector<double> hamiltonian_candidates(const Sys& s, double gamma) {
  MatrixXd A = s.A, B = s.B, C = s.C, D = s.D;
  const Index n = s.n;
  if (s.discrete) {
    const MatrixXd I = MatrixXd::Identity(n, n);
    const Eigen::PartialPivLU<MatrixXd> lu(A + I);
    const MatrixXd AiB = lu.solve(B);
    const MatrixXd CAi = (A + I).transpose().partialPivLu().solve(C.transpose()).transpose();
    D = D - C * AiB;
    A = (A - I) * lu.inverse();
    B = std::sqrt(2.0) * AiB;
    C = std::sqrt(2.0) * CAi;
    if (!A.allFinite() || !B.allFinite() || !C.allFinite() || !D.allFinite()) return {};
  }
  const MatrixXd R = gamma * gamma * MatrixXd::Identity(s.m, s.m) - D.transpose() * D;
  const Eigen::LDLT<MatrixXd> ldlt(R);
  if (ldlt.info() != Eigen::Success) return {};
  const MatrixXd Ah = A + B * ldlt.solve(D.transpose() * C);
  MatrixXd G = B * ldlt.solve(B.transpose());
  MatrixXd Q = C.transpose() * (MatrixXd::Identity(s.p, s.p) + D * ldlt.solve(D.transpose())) * C;
  const double gn = G.norm(), qn = Q.norm();
  if (gn > 0.0 && qn > 0.0) {
    const double beta = std::sqrt(qn / gn);
    G *= beta;
    Q /= beta;
  }
  MatrixXd Ham(2 * n, 2 * n);
  Ham << Ah, G, -Q, -Ah.transpose();
  if (!Ham.allFinite()) return {};
  Eigen::VectorXcd ev;
  try {
    ev = eigenvalues_balanced(Ham);
  } catch (const NumericalError&) {
    return {};
  }
  std::vector<double> w, near_axis;
  for (Index i = 0; i < ev.size(); ++i) {
    const double im = std::abs(ev(i).imag());
    w.push_back(im);
    if (std::abs(ev(i).real()) <= 1e-4 * std::abs(ev(i)) + 1e-10 * Ham.norm())
      near_axis.push_back(im);
  }
  std::sort(near_axis.begin(), near_axis.end());
  for (std::size_t k = 0; k + 1 < near_axis.size(); ++k)
    w.push_back(0.5 * (near_axis[k] + near_axis[k + 1]));
  if (s.discrete)
    for (double& x : w) x = 2.0 * std::atan(x);
  return w;
}

// A dense search: a log grid over the poles' range and fine grids across every lightly damped
// resonance. The last resort when neither AB13DD nor the Hamiltonian found the peak.
void dense_search(const Sys& s, Peak& best) {
  const Index n = s.n;
  double lo = kInf, hi = 0.0;
  for (Index i = 0; i < n; ++i) {
    cd q = s.poles(i);
    if (s.discrete) q = std::abs(q) > 0.0 ? std::log(q) : cd(-700.0, 0.0);
    const double a = std::abs(q);
    if (a > 0.0) lo = std::min(lo, a), hi = std::max(hi, a);
    const double zeta = a > 0.0 ? -q.real() / a : 1.0;
    if (zeta < 0.2 && std::abs(q.imag()) > 0.0) {
      const double wd = std::abs(q.imag()), bw = std::max(-q.real(), 1e-300);
      for (int k = -60; k <= 60; ++k) consider(s, wd + 0.05 * k * bw, best);
    }
  }
  if (!(hi > 0.0)) return;
  lo /= 100.0;
  hi *= 100.0;
  if (s.discrete) hi = std::min(hi, kPi), lo = std::min(lo, hi / 10.0);
  const int pts = 2000;
  for (int k = 0; k <= pts; ++k) consider(s, lo * std::pow(hi / lo, double(k) / pts), best);
  polish(s, best);
}

void require_stable(const StateSpace& H, bool discrete, const char* fn, Eigen::VectorXcd* poles) {
  const Stability st = discrete ? discrete_stability(H.A) : continuous_stability(H.A);
  if (!st.stable())
    throw InputError(fmt::format(
        "{}: the map is not stable ({}); the H-infinity norm is only defined for a stable map", fn,
        st.message));
  if (poles != nullptr) *poles = st.poles;
}

// The balanced realization of a map already validated and judged stable, with its poles.
Sys balanced_sys(const StateSpace& H, bool discrete, Eigen::VectorXcd poles) {
  const StateSpace b = balanced(H);
  return Sys{
      b.A, b.B, b.C, b.D, b.n_states(), b.n_inputs(), b.n_outputs(), discrete, std::move(poles)};
}

Sys make_sys(const StateSpace& H, bool discrete, const char* fn) {
  H.validate(fn);
  Eigen::VectorXcd poles;
  require_stable(H, discrete, fn, &poles);
  return balanced_sys(H, discrete, std::move(poles));
}

// Elementwise |M|.
MatrixXd absm(const MatrixXd& M) { return M.cwiseAbs(); }

double lambda_min_sym(const MatrixXd& S) {
  const Eigen::SelfAdjointEigenSolver<MatrixXd> es(S, Eigen::EigenvaluesOnly);
  if (es.info() != Eigen::Success) return -kInf;
  return es.eigenvalues()(0);
}

// The stabilizing solution X of the regularized H-infinity Riccati equation
//   Q + A'X + XA - (L + XB) R^-1 (L + XB)' = 0         (continuous)
//   X = A'XA - (L + A'XB)(R + B'XB)^-1 (L + A'XB)' + Q  (discrete)
// with Q = C'C + eps I, L = C'D, R = D'D - gamma^2 I (SLICOT SB02OD, generalized Schur method
// on the extended pencil, so the indefinite R is never inverted). Empty on failure.
MatrixXd riccati_candidate(const Sys& s, double gamma, const VectorXd& reg, int& info) {
  const int N = static_cast<int>(s.n), M = static_cast<int>(s.m), P = static_cast<int>(s.p);
  const int n2m = 2 * N + M;
  // SB02OD modifies its inputs internally (and restores them): pass copies.
  MatrixXd A = s.A, B = s.B;
  MatrixXd Q = s.C.transpose() * s.C;
  Q.diagonal() += reg;
  MatrixXd L = s.C.transpose() * s.D;
  MatrixXd R = s.D.transpose() * s.D - gamma * gamma * MatrixXd::Identity(s.m, s.m);
  MatrixXd X(s.n, s.n), S(n2m, n2m), T(n2m, 2 * N), U(2 * N, 2 * N);
  VectorXd alfar(2 * N), alfai(2 * N), beta(2 * N);
  std::vector<int> iwork(static_cast<std::size_t>(std::max({1, M, 2 * N}))),
      bwork(static_cast<std::size_t>(2 * N));
  const int ldwork = 4 * std::max({7 * (2 * N + 1) + 16, 16 * N, 2 * N + M, 3 * M}) + 8 * n2m * n2m;
  std::vector<double> dwork(static_cast<std::size_t>(ldwork));
  double rcond = 0.0, tol = 0.0;
  const int ldr = std::max(1, M), ldu = 2 * N;
  info = 0;
  sb02od_(s.discrete ? "D" : "C", "B", "N", "U", "N", "S", &N, &M, &P, A.data(), &N, B.data(), &N,
          Q.data(), &N, R.data(), &ldr, L.data(), &N, &rcond, X.data(), &N, alfar.data(),
          alfai.data(), beta.data(), S.data(), &n2m, T.data(), &n2m, U.data(), &ldu, &tol,
          iwork.data(), dwork.data(), &ldwork, bwork.data(), &info, 1, 1, 1, 1, 1, 1);
  if (info != 0 || !X.allFinite()) return MatrixXd();
  return 0.5 * (X + X.transpose());
}

// The n leftmost eigenvalues of a 2n x 2n Hamiltonian (dgees selection callback).
thread_local double g_select_below = 0.0;
int select_left(const double* wr, const double* /*wi*/) { return *wr < g_select_below ? 1 : 0; }

// Fallback candidate when SB02OD cannot count n stable eigenvalues (lightly damped modes put
// Hamiltonian eigenvalue pairs within rounding of the axis): the invariant subspace of the n
// leftmost eigenvalues of the Hamiltonian by an ordered real Schur form (LAPACK dgees), then
// X = U2 U1^-1. A discrete system is mapped to continuous time by the bilinear transform
// z = (1 + s)/(1 - s) first, which leaves the bounded-real-lemma X unchanged. Only a
// candidate: Newton refinement and the check decide.
MatrixXd hamiltonian_candidate(const Sys& s, double gamma, const VectorXd& reg) {
  MatrixXd A = s.A, B = s.B, C = s.C, D = s.D;
  const Index n = s.n;
  if (s.discrete) {
    const MatrixXd I = MatrixXd::Identity(n, n);
    const Eigen::PartialPivLU<MatrixXd> lu(A + I);
    const MatrixXd AiB = lu.solve(B);
    const MatrixXd CAi = (A + I).transpose().partialPivLu().solve(C.transpose()).transpose();
    D = D - C * AiB;
    A = (A - I) * lu.inverse();
    B = std::sqrt(2.0) * AiB;
    C = std::sqrt(2.0) * CAi;
    if (!A.allFinite() || !B.allFinite() || !C.allFinite() || !D.allFinite()) return MatrixXd();
  }
  const MatrixXd R = gamma * gamma * MatrixXd::Identity(s.m, s.m) - D.transpose() * D;
  const Eigen::LLT<MatrixXd> llt(R);
  if (llt.info() != Eigen::Success) return MatrixXd();
  const MatrixXd L = C.transpose() * D;
  const MatrixXd Ah = A + B * llt.solve(L.transpose());
  const MatrixXd G = B * llt.solve(B.transpose());
  MatrixXd Qh = C.transpose() * C + L * llt.solve(L.transpose());
  Qh.diagonal() += reg;
  MatrixXd H(2 * n, 2 * n);
  H << Ah, G, -Qh, -Ah.transpose();
  if (!H.allFinite()) return MatrixXd();
  Eigen::VectorXcd ev;
  try {
    ev = eigenvalues_balanced(H);
  } catch (const NumericalError&) {
    return MatrixXd();
  }
  std::vector<double> re(static_cast<std::size_t>(2 * n));
  for (Index i = 0; i < 2 * n; ++i) re[static_cast<std::size_t>(i)] = ev(i).real();
  std::sort(re.begin(), re.end());
  const double lo = re[static_cast<std::size_t>(n - 1)], hi = re[static_cast<std::size_t>(n)];
  if (!(lo < hi)) return MatrixXd();  // a pair straddles the split
  g_select_below = 0.5 * (lo + hi);
  const int n2 = static_cast<int>(2 * n);
  int sdim = 0, info = 0, lwork = -1;
  std::vector<double> wr(static_cast<std::size_t>(n2)), wi(static_cast<std::size_t>(n2));
  std::vector<int> bwork(static_cast<std::size_t>(n2));
  MatrixXd V(2 * n, 2 * n);
  double wq = 0.0;
  dgees_("V", "S", select_left, &n2, H.data(), &n2, &sdim, wr.data(), wi.data(), V.data(), &n2, &wq,
         &lwork, bwork.data(), &info, 1, 1);
  lwork = std::max(1, static_cast<int>(wq));
  std::vector<double> work(static_cast<std::size_t>(lwork));
  dgees_("V", "S", select_left, &n2, H.data(), &n2, &sdim, wr.data(), wi.data(), V.data(), &n2,
         work.data(), &lwork, bwork.data(), &info, 1, 1);
  if (info != 0 || sdim != static_cast<int>(n)) return MatrixXd();
  const MatrixXd U1 = V.topLeftCorner(n, n), U2 = V.bottomLeftCorner(n, n);
  const Eigen::FullPivLU<MatrixXd> lu1(U1.transpose());
  if (!lu1.isInvertible()) return MatrixXd();
  MatrixXd X = lu1.solve(U2.transpose()).transpose();  // X U1 = U2
  X = (0.5 * (X + X.transpose())).eval();
  return X.allFinite() ? X : MatrixXd();
}

// ---- Accurate matrix arithmetic (Ogita-Rump-Oishi: TwoProduct by fma, TwoSum) -----------
// The certificate matrix M is a small difference of large terms (A'X + XA nearly cancels
// C'C + W Rg^-1 W' when gamma is close to the norm): in plain double precision its rounding,
// and even the rounding of X itself, would swamp the margin. X, M11, M21, V and the Schur
// complement are therefore carried as unevaluated sums hi + lo ("double-double"): every
// product is accumulated by Dot2, with |error| <= (K eps)^2 sum |a||b| for K terms.
using specs_detail::DD;  // specs/detail/double_double.h
using specs_detail::two_sum;

// C += sign * A B (sign = +1 or -1, exact to the Dot2 bound; specs/detail/double_double.h).
void dd_gemm(DD& C, const MatrixXd& A, const MatrixXd& B, double sign = 1.0) {
  specs_detail::dd_gemm(C.hi, C.lo, A, B, sign);
}
void dd_gemm(DD& C, const MatrixXd& A, const DD& B, double sign = 1.0) {
  dd_gemm(C, A, B.hi, sign);
  dd_gemm(C, A, B.lo, sign);
}
void dd_gemm(DD& C, const DD& A, const MatrixXd& B, double sign = 1.0) {
  dd_gemm(C, A.hi, B, sign);
  dd_gemm(C, A.lo, B, sign);
}
void dd_gemm(DD& C, const DD& A, const DD& B, double sign = 1.0) {
  dd_gemm(C, A.hi, B, sign);
  dd_gemm(C, A.lo, B, sign);
}
void dd_add(DD& C, const MatrixXd& A, double sign = 1.0) {
  for (Index j = 0; j < A.cols(); ++j)
    for (Index i = 0; i < A.rows(); ++i) {
      double t, e;
      two_sum(C.hi(i, j), sign * A(i, j), t, e);
      two_sum(t, C.lo(i, j) + e, C.hi(i, j), C.lo(i, j));
    }
}
void dd_add(DD& C, const DD& A, double sign = 1.0) {
  dd_add(C, A.hi, sign);
  dd_add(C, A.lo, sign);
}
DD dd_transpose(const DD& A) {
  DD t(A.hi.cols(), A.hi.rows());
  t.hi = A.hi.transpose();
  t.lo = A.lo.transpose();
  return t;
}
// (A + A') / 2 exactly representable? No: symmetrize by mirroring the upper triangle, which
// keeps each stored entry (and its error bound) as computed.
void dd_mirror_upper(DD& A) {
  for (Index j = 0; j < A.hi.cols(); ++j)
    for (Index i = j + 1; i < A.hi.rows(); ++i) {
      A.hi(i, j) = A.hi(j, i);
      A.lo(i, j) = A.lo(j, i);
    }
}
void dd_scale(DD& A, const VectorXd& left, const VectorXd& right) {  // exact for powers of 2
  A.hi = left.asDiagonal() * A.hi * right.asDiagonal();
  A.lo = left.asDiagonal() * A.lo * right.asDiagonal();
}

// The blocks of the bounded-real-lemma matrix M(X, gamma) (hinf_norm.h) for X = X.hi + X.lo,
// all double-double, with elementwise bounds E on their difference to the exact blocks.
struct BrlBlocks {
  DD M11, M21, M22;
  MatrixXd E11, E21, E22;
  BrlBlocks(Index n, Index m) : M11(n, n), M21(m, n), M22(m, m) {}
};

BrlBlocks brl_blocks(const Sys& s, const DD& X, double gamma) {
  const Index n = s.n, m = s.m, p = s.p;
  BrlBlocks b(n, m);
  DD& M22 = b.M22;
  const MatrixXd aA = absm(s.A), aB = absm(s.B), aC = absm(s.C), aD = absm(s.D), aX = X.abs();
  // gamma^2 exactly as gamma * gamma = g2 + g2e.
  const double g2 = gamma * gamma, g2e = std::fma(gamma, gamma, -g2);
  for (Index i = 0; i < m; ++i) {
    M22.hi(i, i) = -g2;
    M22.lo(i, i) = -g2e;
  }
  dd_gemm(M22, s.D.transpose(), s.D);
  dd_gemm(b.M11, s.C.transpose(), s.C);
  dd_gemm(b.M21, s.D.transpose(), s.C);
  MatrixXd T11, T21, T22;  // sum |a||b| of the terms, for the (K eps)^2 part of the bound
  if (!s.discrete) {
    dd_gemm(b.M11, s.A.transpose(), X);
    dd_gemm(b.M11, X, s.A);
    dd_gemm(b.M21, s.B.transpose(), X);
    T11 = aA.transpose() * aX + aX * aA + aC.transpose() * aC;
    T21 = aB.transpose() * aX + aD.transpose() * aC;
    T22 = aD.transpose() * aD + g2 * MatrixXd::Identity(m, m);
  } else {
    DD XA(n, n), XB(n, m);
    dd_gemm(XA, X, s.A);
    dd_gemm(XB, X, s.B);
    dd_gemm(b.M11, s.A.transpose(), XA);
    dd_add(b.M11, X, -1.0);
    dd_gemm(b.M21, s.B.transpose(), XA);
    dd_gemm(M22, s.B.transpose(), XB);
    T11 = aA.transpose() * aX * aA + aX + aC.transpose() * aC;
    T21 = aB.transpose() * aX * aA + aD.transpose() * aC;
    T22 = aB.transpose() * aX * aB + aD.transpose() * aD + g2 * MatrixXd::Identity(m, m);
  }
  dd_mirror_upper(b.M11);
  dd_mirror_upper(M22);
  const double K = static_cast<double>(2 * n + p + m + 4);
  const double k2 = 8.0 * (K * kEps) * (K * kEps);  // nested products (discrete) count twice
  b.E11 = k2 * T11 + 4.0 * kEps * kEps * b.M11.abs();
  b.E21 = k2 * T21 + 4.0 * kEps * kEps * b.M21.abs();
  b.E22 = k2 * T22 + 4.0 * kEps * kEps * b.M22.abs();
  return b;
}

// The Schur complement of M at X, S = M11 - M12 M22^-1 M21 = M11 + M12 Z M21, with
// Z ~ (-M22)^-1 refined to double-double accuracy by one Newton-Schulz step and the products
// by Dot2. No factorization rounding enters S: ||Z - (-M22)^-1|| <= ||Z|| ||E|| / (1 - ||E||)
// for the Dot2 residual E = I - (-M22) Z, and that bound is carried into ES. False if -M22 is
// not (numerically) invertible.
struct Schur {
  MatrixXd S, ES;  // S rounded to double, ES an elementwise bound on |S - exact Schur|
  DD Z;            // ~ (-M22)^-1
  double z_norm = 0.0, dz = 0.0;  // ||Z||_2 (rounded up) and the bound on ||Z - (-M22)^-1||
  Schur(Index m) : Z(m, m) {}
};

bool schur_complement(const DD& M11, const DD& M21, const DD& M22, Schur& out) {
  const Index n = M11.hi.rows(), m = M22.hi.rows();
  const MatrixXd Mneg = -M22.value();
  const Eigen::FullPivLU<MatrixXd> lu(Mneg);
  if (!lu.isInvertible()) return false;
  out.Z = DD(lu.inverse());
  DD negM22 = M22;
  negM22.hi = -negM22.hi;
  negM22.lo = -negM22.lo;
  for (int it = 0; it < 2; ++it) {  // Z <- Z + Z (I - (-M22) Z), twice: to ~eps^2
    DD E(m, m);
    E.hi.setIdentity();
    dd_gemm(E, negM22, out.Z, -1.0);
    const MatrixXd z_hi = out.Z.hi;  // dd_gemm's A must not be its C
    dd_gemm(out.Z, z_hi, E.value());
  }
  DD E(m, m);
  E.hi.setIdentity();
  dd_gemm(E, negM22, out.Z, -1.0);
  const double km = static_cast<double>(2 * m + 2) * kEps;
  const double e_norm = E.value().norm() + 8.0 * km * km * (negM22.abs() * out.Z.abs()).norm();
  out.z_norm = (out.Z.hi.norm() + out.Z.lo.norm()) * (1.0 + 1e-12);
  if (!(e_norm < 0.5)) return false;
  out.dz = out.z_norm * e_norm / (1.0 - e_norm);
  // S = M11 + M21' Z M21.
  DD ZM(m, n);
  dd_gemm(ZM, out.Z, M21);
  DD Sd = M11;
  dd_gemm(Sd, dd_transpose(M21), ZM);
  out.S = Sd.value();
  out.S = (0.5 * (out.S + out.S.transpose())).eval();
  const double kn = static_cast<double>(m + n + 4) * kEps;
  const MatrixXd aM21 = M21.abs();
  out.ES = 2.0 * kEps * out.S.cwiseAbs() +
           8.0 * kn * kn * (M11.abs() + aM21.transpose() * out.Z.abs() * aM21) +
           0.5 * (Sd.hi - Sd.hi.transpose()).cwiseAbs() +
           out.dz * aM21.transpose() * MatrixXd::Ones(m, m) * aM21;
  return out.S.allFinite() && out.Z.hi.allFinite() && std::isfinite(out.dz);
}

// Newton refinement of SB02OD's X on the regularized Riccati equation
//   R(X) = S(X) + eps I  (continuous: A'X + XA + Q + W Rg^-1 W'; discrete: the DARE).
// Each step solves Ac' dX + dX Ac = -R(X) (Stein: Ac' dX Ac - dX = -R(X)) with SLICOT SB03MD,
// Ac = A + B (-M22)^-1 M21 the closed loop of the current X. The certificate needs the
// residual far below eps, which neither a backward-stable Schur method nor an X rounded to
// double gives when gamma is near the norm; so the residual is evaluated exactly as the
// certificate will (double-double blocks, Schur complement) and X is kept double-double.
// With fast = true the refinement ends once ||R||_F < 1e-3 min(eps), which usually leaves the
// check a margin of about eps (the last steps to ||R|| ~ 1e-20 eps were 40 % of the
// refinement on the default spec); the caller refines on (fast = false) if the check fails.
// Only a candidate either way: check_brl decides. Returns true if it ended at that residual,
// i.e. further steps may still help. (Newton steps in plain double precision first were
// tried and dropped: on one of the 1000 random discrete systems of the certified-norm test
// they led to an X that the double-double steps could not refine, and they saved nothing.)
// blocks_at_x gets brl_blocks(s, X, gamma) of the X it leaves (computed for its residual
// anyway, so that check_brl need not repeat them); it is empty only if brl_blocks threw.
bool newton_refine(const Sys& s, double gamma, const VectorXd& reg, DD& X, bool fast,
                   std::optional<BrlBlocks>& blocks_at_x) {
  const double stop_below = fast ? 1e-3 * reg.minCoeff() : 0.0;
  const int N = static_cast<int>(s.n);
  blocks_at_x.reset();
  auto residual = [&](const DD& Xc, MatrixXd& Ac, MatrixXd& R, std::optional<BrlBlocks>& out) {
    out.emplace(brl_blocks(s, Xc, gamma));
    const BrlBlocks& b = *out;
    Schur sc(s.m);
    if (!schur_complement(b.M11, b.M21, b.M22, sc)) return false;
    R = sc.S;
    R.diagonal() += reg;
    Ac = s.A + s.B * (sc.Z.hi * b.M21.hi);
    return R.allFinite() && Ac.allFinite();
  };
  std::vector<int> iwork(static_cast<std::size_t>(N * N + 1));
  const int ldwork = 4 * N * N + 16 * N + 16;
  std::vector<double> dwork(static_cast<std::size_t>(ldwork));
  MatrixXd U(s.n, s.n);
  VectorXd wr(s.n), wi(s.n);
  // dX from Ac' dX + dX Ac = -R (or the Stein equation); false if SB03MD fails.
  auto newton_step = [&](const MatrixXd& Ac, const MatrixXd& R, MatrixXd& dX) {
    MatrixXd A = Ac, C = -R;
    double scale = 1.0, sep = 0.0, ferr = 0.0;
    int info = 0;
    sb03md_(s.discrete ? "D" : "C", "X", "N", "N", &N, A.data(), &N, U.data(), &N, C.data(), &N,
            &scale, &sep, &ferr, wr.data(), wi.data(), iwork.data(), dwork.data(), &ldwork, &info,
            1, 1, 1, 1);
    if (info != 0 || !(scale > 0.0) || !C.allFinite()) return false;
    dX = (0.5 / scale) * (C + C.transpose());
    return true;
  };
  MatrixXd Ac, R, dX;
  if (!residual(X, Ac, R, blocks_at_x)) return false;
  double rn = R.norm();
  for (int it = 0; it < 30 && rn > 0.0; ++it) {
    if (rn < stop_below) return true;
    if (!newton_step(Ac, R, dX)) return false;
    // Damped Newton: near the norm the linearization is nearly singular and a full step can
    // overshoot; halve it until the residual decreases.
    DD Xn = X;
    MatrixXd Acn, Rn;
    std::optional<BrlBlocks> bn;
    double rnn = kInf;
    for (double t = 1.0; t >= 1.0 / 64.0; t *= 0.5) {
      DD Xt = X;
      dd_add(Xt, MatrixXd(t * dX));
      MatrixXd Act, Rt;
      std::optional<BrlBlocks> bt;
      if (!residual(Xt, Act, Rt, bt)) continue;
      const double r = Rt.norm();
      if (r < rnn)
        Xn = std::move(Xt), Acn = std::move(Act), Rn = std::move(Rt), bn = std::move(bt), rnn = r;
      if (rnn < rn) break;
    }
    if (!(rnn < rn)) return false;  // no progress: keep the better one
    X = std::move(Xn);
    blocks_at_x = std::move(bn);
    Ac = std::move(Acn);
    R = std::move(Rn);
    if (!(rnn < 0.9 * rn)) return false;
    rn = rnn;
  }
  return false;
}

// Rigorous check that M(X, gamma) < 0 for X = X.hi + X.lo (see hinf_norm.h), after an exact
// congruence by powers of two that gives both diagonal blocks a unit-sized diagonal:
//   -M = T' diag(-S, -M22) T,  T = [I 0; M22^-1 M21 I],  S = M11 - M12 M22^-1 M21,
//   lambda_min(-M) >= min(lambda_min(-S), lambda_min(-M22)) / (1 + ||M22^-1 M21||)^2,
// with lambda_min(-S) and lambda_min(-M22) the computed eigenvalues minus the solver's error
// (8 n eps ||.||) and the bounds on S (schur_complement) and on M22 (brl_blocks), and
// ||M22^-1 M21|| <= (||Z|| + dz) ||M21||.
struct BrlCheck {
  bool ok = false;
  double margin = -kInf;  // proven lower bound on lambda_min(-Ts' M Ts)
  double floor = kInf;    // the rounding part of that bound
  double needed = kInf;   // scaled margin that would clear the floor
  VectorXd sx;            // the state scaling of the check
  std::string reason;
};

// blocks: brl_blocks(s, X, gamma) if the caller has them (newton_refine), else computed here.
BrlCheck check_brl(const Sys& s, const DD& X, double gamma,
                   std::optional<BrlBlocks> blocks = std::nullopt) {
  BrlCheck r;
  const Index n = s.n, m = s.m;
  BrlBlocks b = blocks ? std::move(*blocks) : brl_blocks(s, X, gamma);
  if (!b.M11.hi.allFinite() || !b.M21.hi.allFinite() || !b.M22.hi.allFinite()) {
    r.reason = "the certificate matrix overflowed";
    return r;
  }
  auto pow2 = [](double d) {
    if (!(d > 0.0)) return 1.0;
    return std::ldexp(1.0, std::clamp(-std::ilogb(std::sqrt(d)), -400, 400));
  };
  VectorXd sx(n), su(m);
  for (Index i = 0; i < n; ++i) sx(i) = pow2(std::abs(b.M11.hi(i, i)));
  for (Index i = 0; i < m; ++i) su(i) = pow2(std::abs(b.M22.hi(i, i)));
  dd_scale(b.M11, sx, sx);
  dd_scale(b.M21, su, sx);
  dd_scale(b.M22, su, su);
  b.E11 = sx.asDiagonal() * b.E11 * sx.asDiagonal();
  b.E21 = su.asDiagonal() * b.E21 * sx.asDiagonal();
  b.E22 = su.asDiagonal() * b.E22 * su.asDiagonal();
  Schur sc(m);
  if (!schur_complement(b.M11, b.M21, b.M22, sc)) {
    r.reason = fmt::format("gamma^2 I - D'D{} is not invertible at gamma = {:.17g}",
                           s.discrete ? " - B'XB" : "", gamma);
    return r;
  }
  const double eM =
      1.01 * std::sqrt(b.E11.squaredNorm() + 2.0 * b.E21.squaredNorm() + b.E22.squaredNorm());
  const double eS = 1.01 * sc.ES.norm() + 8.0 * kEps * static_cast<double>(n) * sc.S.norm();
  const double lS_raw = lambda_min_sym(-sc.S);
  const MatrixXd M22 = b.M22.value();
  const double l22 =
      lambda_min_sym(-M22) - 8.0 * kEps * static_cast<double>(m) * M22.norm() - 1.01 * b.E22.norm();
  if (!(l22 > 0.0)) {
    r.reason = fmt::format("gamma^2 I - D'D{} is not positive definite at gamma = {:.17g}",
                           s.discrete ? " - B'XB" : "", gamma);
    return r;
  }
  const double K = (sc.z_norm + sc.dz) * (b.M21.hi.norm() + b.M21.lo.norm()) * (1.0 + 1e-12);
  const double t2 = (1.0 + K) * (1.0 + K);
  r.floor = eS / t2 + eM;
  r.margin = std::min(lS_raw - eS, l22) / t2 - eM;
  // The Schur complement of the exact Riccati solution is -diag(reg), i.e. -diag(reg sx^2)
  // after the scaling: a scaled regularization of `needed` would clear the floor.
  r.needed = 4.0 * r.floor * t2;
  r.sx = sx;
  r.ok = r.margin > 0.0;
  if (!r.ok)
    r.reason = fmt::format(
        "the bounded-real-lemma matrix at gamma = {:.17g} is not proven negative definite "
        "(Schur-complement eigenvalue {:.3g}, proven margin {:.3g}, rounding bound {:.3g})",
        gamma, lS_raw, r.margin, r.floor);
  return r;
}

// The stabilizing solution's candidate at gamma: SB02OD's, else the ordered Schur form's. Empty
// if neither finds one; info is SB02OD's.
MatrixXd stabilizing_candidate(const Sys& s, double gamma, const VectorXd& reg, int& info) {
  MatrixXd X0 = riccati_candidate(s, gamma, reg, info);
  if (X0.size() == 0) X0 = hamiltonian_candidate(s, gamma, reg);
  return X0;
}

// Candidate by continuation in gamma, for a gamma so close to the norm that the Hamiltonian's
// eigenvalues near the axis are within its rounding (a peak at w = 0 splits them only by
// ~sqrt(gamma - norm)): the stabilizing solution at a gamma' farther from the norm, where the
// Riccati solvers resolve them, then Newton's method down to gamma in steps (the stabilizing
// solution is continuous in gamma above the norm). Only a candidate: the check decides.
std::optional<DD> continued_candidate(const Sys& s, double gamma, double lower,
                                      const VectorXd& reg) {
  const double d = gamma / lower - 1.0;
  for (int j = 1; j <= 8; ++j) {
    const double dj = d * std::pow(4.0, j);
    if (!(dj < 1e-2)) break;
    int info = 0;
    const MatrixXd X0 = stabilizing_candidate(s, lower * (1.0 + dj), reg, info);
    if (X0.size() == 0) continue;
    DD X(X0);
    std::optional<BrlBlocks> blocks;
    for (int i = j - 1; i >= 0; --i)
      newton_refine(s, lower * (1.0 + d * std::pow(4.0, i)), reg, X, false, blocks);
    return X;
  }
  return std::nullopt;
}

// The bounded-real-lemma certificate for gamma; see hinf_norm.h. The regularization eps of
// Q = C'C + eps I makes the Schur complement of M exactly -eps I for the exact Riccati
// solution, so the margin to prove is eps; eps is chosen just above the rounding floor of the
// check (a larger eps would raise the regularized norm above gamma).
HinfCertificate certify(const Sys& s, double gamma, double lower) {
  HinfCertificate cert;
  if (!(gamma > 0.0) || !std::isfinite(gamma * gamma)) {
    cert.reason = fmt::format("gamma = {} is not a positive finite bound", gamma);
    return cert;
  }
  if (s.n == 0) {
    const double sd = sigma_max_matrix(s.D.cast<cd>());
    cert.holds =
        sd < gamma * (1.0 - 8.0 * kEps * static_cast<double>(std::max<Index>(1, s.m + s.p)));
    cert.margin = gamma - sd;
    if (!cert.holds) cert.reason = "gamma does not exceed sigma_max(D)";
    return cert;
  }
  if (sigma_max_matrix(s.D.cast<cd>()) >= gamma) {
    cert.reason = "gamma does not exceed sigma_max(D), the w -> inf limit";
    return cert;
  }
  // Exact rescaling: outputs by a power of two 2^-k ~ 1/gamma (so the bound to prove is
  // gamma' = gamma 2^-k in [0.5, 1)), then the state re-balanced (TB01ID). The certificate for
  // (sn, gamma') is a certificate for (s, gamma); the Riccati equation is well scaled.
  const int k = std::ilogb(gamma) + 1;
  Sys sn = s;
  sn.C = std::ldexp(1.0, -k) * s.C;
  sn.D = std::ldexp(1.0, -k) * s.D;
  {
    const StateSpace b = balanced(StateSpace{sn.A, sn.B, sn.C, sn.D});
    sn.A = b.A, sn.B = b.B, sn.C = b.C, sn.D = b.D;
  }
  const double gn = std::ldexp(gamma, -k);
  // The regularization raises the norm to sup ||[C; sqrt(eps) I](jw I - A)^-1 B|| (and the
  // discrete analogue), so eps chi^2 must stay well inside gamma^2 - lower^2, chi the peak
  // gain from u to the state. chi is only an estimate (AB13DD): a wrong one costs a failed
  // certificate, never a false one.
  Sys st = sn;
  st.C = MatrixXd::Identity(sn.n, sn.n);
  st.D = MatrixXd::Zero(sn.n, sn.m);
  st.p = sn.n;
  Peak chi;
  if (!ab13dd_peak(st, 1e-6, chi) || !(chi.value > 0.0)) chi.value = 1.0;
  const double ln = std::ldexp(lower, -k);
  const double room = lower > 0.0 && lower < gamma ? gn * gn - ln * ln : 1e-6 * gn * gn;
  const double eps_max = 0.05 * room / (chi.value * chi.value);
  VectorXd reg = VectorXd::Constant(sn.n, 0.2 * eps_max);
  for (int attempt = 0; attempt < 4; ++attempt) {
    int info = 0;
    std::optional<DD> X_start;
    if (const MatrixXd X0 = stabilizing_candidate(sn, gn, reg, info); X0.size() != 0)
      X_start.emplace(X0);
    else if (ln > 0.0 && ln < gn)
      X_start = continued_candidate(sn, gn, ln, reg);
    if (!X_start) {
      cert.reason = fmt::format(
          "no stabilizing solution of the H-infinity Riccati equation at gamma = {:.17g} "
          "(SLICOT SB02OD info = {}): gamma is at or below the norm, or too close to it",
          gamma, info);
      if (attempt == 0) return cert;
      reg *= 0.01;  // the weighted regularization was too strong
      continue;
    }
    // The fast refinement first; if it ended early and its X fails the check, refine on.
    DD X = std::move(*X_start);
    BrlCheck c;
    std::optional<BrlBlocks> blocks;  // brl_blocks at X, from the refinement
    if (newton_refine(sn, gn, reg, X, true, blocks)) {
      c = check_brl(sn, X, gn, std::exchange(blocks, std::nullopt));
      if (!c.ok) newton_refine(sn, gn, reg, X, false, blocks);
    }
    if (!c.ok) c = check_brl(sn, X, gn, std::exchange(blocks, std::nullopt));
    cert.margin = c.margin;
    cert.error_bound = c.floor;
    if (c.ok) {
      cert.holds = true;
      cert.reason.clear();
      return cert;
    }
    cert.reason = c.reason;
    if (!std::isfinite(c.needed) || c.sx.size() == 0) break;
    const double have = (reg.array() * c.sx.array().square()).minCoeff();  // scaled
    if (c.needed > have) {
      // The margin was below the rounding floor: raise the regularization by the factor the
      // check asks for. eps_max is a global bound (chi is the peak state gain at any
      // frequency, not at the peak of H), so more may still be feasible: the Riccati solution
      // and the check will tell.
      reg *= 2.0 * c.needed / have;
    } else {
      reg *= 0.01;  // enough margin in principle, so X is off: regularize less
    }
  }
  return cert;
}

HinfNorm hinf_core(const Sys& s, double rel_tol, const char* fn, HinfMode mode) {
  HinfNorm out;
  if (s.m == 0 || s.p == 0) return out;
  if (s.n == 0 || s.B.isZero(0.0) || s.C.isZero(0.0)) {
    // H = D: sigma_max by the SVD, whose backward error bounds the rounding.
    out.lower = sigma_max_matrix(s.D.cast<cd>());
    out.upper = out.lower * (1.0 + 8.0 * kEps * static_cast<double>(s.m + s.p));
    out.peak_frequency = out.lower > 0.0 && !s.discrete ? kInf : 0.0;
    return out;
  }
  Peak best{sigma_max_matrix(s.D.cast<cd>()), s.discrete ? kPi : kInf};
  if (s.discrete) best.value = sigma_at(s, kPi);
  if (s.n > 0) {
    // Cheap candidates first (DC, the poles), then AB13DD.
    consider(s, 0.0, best);
    for (Index i = 0; i < s.n; ++i) {
      cd q = s.poles(i);
      if (s.discrete) {
        consider(s, std::abs(std::arg(q)), best);
      } else {
        consider(s, std::abs(q), best);
        consider(s, std::abs(q.imag()), best);
      }
    }
    Peak ab;
    const bool ab_ok = ab13dd_peak(s, std::clamp(0.1 * rel_tol, 1e-13, 1e-6), ab);
    if (ab_ok && ab.value > best.value) best = ab;
    // The estimate: the gamma the certified loop below tries first, unproven. Without AB13DD's
    // peak (or with a zero one, which the loop below treats) the certified computation runs.
    if (mode == HinfMode::kEstimate && ab_ok && best.value > 0.0) {
      out.lower = best.value;
      out.upper = best.value * (1.0 + rel_tol);
      out.peak_frequency = best.w;  // discrete: rad/sample, converted by the caller
      out.certified = false;
      return out;
    }
  }
  if (best.value == 0.0) {
    // sigma_max exactly 0 at 2n+2 distinct frequencies: a rational map of order n with that
    // many zeros is identically zero (structural zeros give exact 0.0 in floating point).
    bool zero = true;
    for (Index k = 1; k <= 2 * s.n + 2 && zero; ++k) {
      const double w = s.discrete ? kPi * double(k) / double(2 * s.n + 3) : 0.37 * double(k);
      zero = sigma_at(s, w) == 0.0;
    }
    if (zero) {
      out.peak_frequency = 0.0;
      return out;
    }
  }
  bool searched_dense = false;
  for (int restart = 0; restart < 40; ++restart) {
    bool improved = false;
    for (double gap = rel_tol; gap <= kMaxGap * 1.0000001; gap *= std::sqrt(10.0)) {
      const double gamma = best.value * (1.0 + gap);
      const HinfCertificate c = certify(s, gamma, best.value);
      ++out.certificate_tries;
      if (c.holds) {
        const double ext = sigma_at_extended(s, best.w);
        out.lower = std::isfinite(ext) ? std::min(best.value, ext) : best.value;
        out.upper = gamma;
        out.peak_frequency = best.w;  // discrete: rad/sample, converted by the caller
        return out;
      }
      const double before = best.value;
      for (double w : hamiltonian_candidates(s, gamma)) consider(s, w, best);
      polish(s, best);
      if (best.value > before * (1.0 + 0.1 * rel_tol)) {
        improved = true;
        break;
      }
    }
    if (!improved) {
      if (searched_dense) break;
      const double before = best.value;
      dense_search(s, best);
      searched_dense = true;
      if (!(best.value > before * (1.0 + 0.1 * rel_tol))) break;
    }
  }
  throw NumericalError(fmt::format(
      "{}: the norm could not be certified: sigma_max reaches {:.12g} at {:.6g} rad/{}, but no "
      "bounded-real-lemma certificate holds within a relative gap of {:.0e} above it",
      fn, best.value, best.w, s.discrete ? "sample" : "s", kMaxGap));
}

}  // namespace

HinfCertificate certify_hinf_bound(const StateSpace& H, double gamma, bool discrete) {
  return certify(make_sys(H, discrete, "certify_hinf_bound"), gamma, 0.0);
}

double sigma_max_at(const StateSpace& H, double w, double T) {
  H.validate("sigma_max_at");
  Sys s{H.A, H.B, H.C, H.D, H.n_states(), H.n_inputs(), H.n_outputs(), T > 0.0, {}};
  return sigma_at(s, T > 0.0 ? w * T : w);
}

namespace {

// Certified norms memoized by the exact content of the realization (its sizes and the bytes of
// A, B, C, D, with the domain, rel_tol and the mode): hinf_core is a pure function of these, so
// a hit returns what the computation would. One design meets the same decoupled part many
// times (an axis's loop appears in the contour-velocity, lag-velocity and robust specs of every
// sample and in the servo sweep), and computes each once. Bounded: cleared when full (4096 entries
// or 16 MB of keys).
class HinfMemo {
 public:
  static std::string key(const StateSpace& H, bool discrete, double rel_tol, HinfMode mode) {
    const Eigen::Index dims[3] = {H.n_states(), H.n_inputs(), H.n_outputs()};
    std::string k;
    k.reserve(sizeof dims + sizeof rel_tol + 2 +
              sizeof(double) *
                  static_cast<std::size_t>(H.A.size() + H.B.size() + H.C.size() + H.D.size()));
    k.append(reinterpret_cast<const char*>(dims), sizeof dims);
    k.append(reinterpret_cast<const char*>(&rel_tol), sizeof rel_tol);
    k.push_back(discrete ? 'd' : 'c');
    k.push_back(mode == HinfMode::kCertified ? 'C' : 'E');
    for (const MatrixXd* M : {&H.A, &H.B, &H.C, &H.D})
      k.append(reinterpret_cast<const char*>(M->data()),
               sizeof(double) * static_cast<std::size_t>(M->size()));
    return k;
  }
  bool find(const std::string& k, HinfNorm& out) {
    const std::lock_guard<std::mutex> lock(mutex_);
    const auto it = map_.find(k);
    if (it == map_.end()) return false;
    out = it->second;
    return true;
  }
  void clear() {
    const std::lock_guard<std::mutex> lock(mutex_);
    map_.clear();
    bytes_ = 0;
  }
  void store(std::string k, const HinfNorm& v) {
    const std::lock_guard<std::mutex> lock(mutex_);
    if (map_.size() >= kCapacity || bytes_ + k.size() > kCapacityBytes) {
      map_.clear();
      bytes_ = 0;
    }
    bytes_ += k.size();
    map_.emplace(std::move(k), v);
  }

 private:
  // Bounded in entries and in key bytes (a 50-state mixed loop's key is 25 kB).
  static constexpr std::size_t kCapacity = 4096;
  static constexpr std::size_t kCapacityBytes = std::size_t{16} << 20;
  std::size_t bytes_ = 0;
  std::mutex mutex_;
  std::unordered_map<std::string, HinfNorm> map_;
};

HinfMemo& hinf_memo() {
  static HinfMemo memo;
  return memo;
}

// ||H||_inf of a map whose parts decouple exactly (decoupled_blocks: every coupling entry an
// exact zero) is max_k ||H_k||_inf, and gamma bounds H iff it bounds every part, so each part
// is measured and certified on its own, smaller, realization: the upper bound is the largest
// part's certified bound, the lower the largest attained value, and the gap is no wider than
// that of the part attaining the bound. Stability stays judged on the whole A, by the
// project's rule (its rounding margin scales with the whole spectral radius).
HinfNorm hinf_decoupled(const StateSpace& H, bool discrete, double rel_tol, const char* fn,
                        HinfMode mode) {
  H.validate(fn);
  // Judged on every call, before any lookup: a part stored from a larger map was judged only
  // as part of that map's A.
  Eigen::VectorXcd poles;
  require_stable(H, discrete, fn, &poles);
  const std::vector<DecoupledBlock> blocks = decoupled_blocks(H);
  HinfMemo& memo = hinf_memo();
  HinfNorm out;
  bool any = false;
  for (const DecoupledBlock& b : blocks) {
    if (b.inputs.empty() || b.outputs.empty()) continue;  // no part of the map
    std::string k = HinfMemo::key(b.sys, discrete, rel_tol, mode);
    HinfNorm part;
    if (!memo.find(k, part)) {
      // One part is the whole map (in its own order), whose poles are known already.
      Eigen::VectorXcd part_poles = blocks.size() == 1     ? poles
                                    : b.sys.n_states() > 0 ? eigenvalues_balanced(b.sys.A)
                                                           : Eigen::VectorXcd();
      part = hinf_core(balanced_sys(b.sys, discrete, std::move(part_poles)), rel_tol, fn, mode);
      memo.store(std::move(k), part);
    }
    out.certificate_tries += part.certificate_tries;
    out.certified = out.certified && part.certified;
    out.upper = std::max(out.upper, part.upper);
    if (!any || part.lower > out.lower) {
      out.lower = part.lower;
      out.peak_frequency = part.peak_frequency;
    }
    any = true;
  }
  return out;
}

}  // namespace

void clear_hinf_memo() { hinf_memo().clear(); }

HinfNorm hinf_norm(const StateSpace& H, double rel_tol, HinfMode mode) {
  if (!(rel_tol >= 1e-14 && rel_tol <= 1e-2))
    throw InputError(fmt::format("hinf_norm: rel_tol must be in [1e-14, 1e-2]; found {}", rel_tol));
  return hinf_decoupled(H, false, rel_tol, "hinf_norm", mode);
}

HinfNorm hinf_norm_discrete(const StateSpace& H, double T, double rel_tol, HinfMode mode) {
  if (!(rel_tol >= 1e-14 && rel_tol <= 1e-2))
    throw InputError(
        fmt::format("hinf_norm_discrete: rel_tol must be in [1e-14, 1e-2]; found {}", rel_tol));
  if (!(T > 0.0) || !std::isfinite(T))
    throw InputError(fmt::format("hinf_norm_discrete: sample time must be > 0 s, found {}", T));
  HinfNorm out = hinf_decoupled(H, true, rel_tol, "hinf_norm_discrete", mode);
  out.peak_frequency /= T;
  return out;
}

}  // namespace ccs
