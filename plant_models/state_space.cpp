#include "plant_models/state_space.h"

#include "plant_models/frequency_response.h"

#include <fmt/format.h>

#include <Eigen/LU>
#include <algorithm>
#include <cmath>
#include <limits>
#include <mutex>
#include <unsupported/Eigen/MatrixFunctions>
#include <vector>

#include "plant_models/errors.h"
#include "plant_models/stability.h"

extern "C" {
// SLICOT TB01PD: minimal, controllable or observable block Hessenberg realization.
void tb01pd_(const char* job, const char* equil, const int* n, const int* m, const int* p,
             double* a, const int* lda, double* b, const int* ldb, double* c, const int* ldc,
             int* nr, const double* tol, int* iwork, double* dwork, const int* ldwork, int* info,
             std::size_t job_len, std::size_t equil_len);
void tb01id_(const char* job, const int* n, const int* m, const int* p, double* maxred, double* a,
             const int* lda, double* b, const int* ldb, double* c, const int* ldc, double* scale,
             int* info, std::size_t);
}

namespace ccs {

StateSpace StateSpace::gain(const Eigen::MatrixXd& D) {
  return StateSpace{Eigen::MatrixXd(0, 0), Eigen::MatrixXd(0, D.cols()),
                    Eigen::MatrixXd(D.rows(), 0), D};
}

void StateSpace::validate(const std::string& what) const {
  const auto n = A.rows();
  auto shape = [](const Eigen::MatrixXd& m) { return fmt::format("{} x {}", m.rows(), m.cols()); };
  if (A.cols() != n)
    throw InputError(fmt::format("{}: A must be square but is {}", what, shape(A)));
  if (B.rows() != n)
    throw InputError(fmt::format("{}: B has {} rows but A is {}", what, B.rows(), shape(A)));
  if (C.cols() != n)
    throw InputError(fmt::format("{}: C has {} columns but A is {}", what, C.cols(), shape(A)));
  if (D.rows() != C.rows() || D.cols() != B.cols())
    throw InputError(fmt::format("{}: D must be {} x {} (rows of C x columns of B) but is {}", what,
                                 C.rows(), B.cols(), shape(D)));
  for (const auto* m : {&A, &B, &C, &D})
    if (!m->allFinite()) throw InputError(fmt::format("{}: matrices hold NaN or inf", what));
}

Eigen::VectorXcd poles(const StateSpace& sys) {
  if (sys.is_static()) return Eigen::VectorXcd(0);
  return eigenvalues_balanced(sys.A);
}

double max_real_pole(const StateSpace& sys) {
  if (sys.is_static()) return -std::numeric_limits<double>::infinity();
  return poles(sys).real().maxCoeff();
}

Eigen::MatrixXd dc_gain(const StateSpace& sys) {
  if (sys.is_static()) return sys.D;
  Eigen::FullPivLU<Eigen::MatrixXd> lu(sys.A);
  if (!lu.isInvertible())
    throw NumericalError("dc_gain: A is singular (a pole at s = 0); the DC gain is infinite");
  return sys.D - sys.C * lu.solve(sys.B);
}

Eigen::MatrixXcd freq_response(const StateSpace& sys, double w) {
  return FrequencyResponse(sys).at(std::complex<double>(0.0, w));
}

FrequencyResponse::FrequencyResponse(const StateSpace& sys)
    : A_(-sys.A.cast<std::complex<double>>()),
      B_(sys.B.cast<std::complex<double>>()),
      C_(sys.C.cast<std::complex<double>>()),
      D_(sys.D.cast<std::complex<double>>()),
      M_(sys.n_states(), sys.n_states()),
      X_(sys.n_states(), sys.n_inputs()),
      lu_(sys.n_states()) {}

Eigen::MatrixXcd FrequencyResponse::at(std::complex<double> s) const {
  if (A_.rows() == 0) return D_;
  M_ = A_;
  M_.diagonal().array() += s;
  lu_.compute(M_);
  X_.noalias() = lu_.solve(B_);
  Eigen::MatrixXcd G = D_;
  G.noalias() += C_ * X_;
  return G;
}

StateSpace series(const StateSpace& g1, const StateSpace& g2) {
  if (g2.n_inputs() != g1.n_outputs())
    throw InputError(fmt::format("series: g1 has {} outputs but g2 has {} inputs", g1.n_outputs(),
                                 g2.n_inputs()));
  const auto n1 = g1.n_states(), n2 = g2.n_states();
  StateSpace s;
  s.A = Eigen::MatrixXd::Zero(n1 + n2, n1 + n2);
  s.A.topLeftCorner(n1, n1) = g1.A;
  s.A.bottomLeftCorner(n2, n1) = g2.B * g1.C;
  s.A.bottomRightCorner(n2, n2) = g2.A;
  s.B.resize(n1 + n2, g1.n_inputs());
  s.B << g1.B, g2.B * g1.D;
  s.C.resize(g2.n_outputs(), n1 + n2);
  s.C << g2.D * g1.C, g2.C;
  s.D = g2.D * g1.D;
  return s;
}

StateSpace parallel(const StateSpace& g1, const StateSpace& g2, double a, double b) {
  if (g1.n_inputs() != g2.n_inputs() || g1.n_outputs() != g2.n_outputs())
    throw InputError(fmt::format("parallel: sizes differ ({} x {} versus {} x {})", g1.n_outputs(),
                                 g1.n_inputs(), g2.n_outputs(), g2.n_inputs()));
  const auto n1 = g1.n_states(), n2 = g2.n_states();
  StateSpace s;
  s.A = Eigen::MatrixXd::Zero(n1 + n2, n1 + n2);
  s.A.topLeftCorner(n1, n1) = g1.A;
  s.A.bottomRightCorner(n2, n2) = g2.A;
  s.B.resize(n1 + n2, g1.n_inputs());
  s.B << g1.B, g2.B;
  s.C.resize(g1.n_outputs(), n1 + n2);
  s.C << a * g1.C, b * g2.C;
  s.D = a * g1.D + b * g2.D;
  return s;
}

namespace {

// TB01PD on one (coupled) system.
StateSpace minimal_realization_tb01pd(const StateSpace& sys, double tol) {
  const int n = static_cast<int>(sys.n_states());
  if (n == 0) return sys;
  const int m = static_cast<int>(sys.n_inputs());
  const int p = static_cast<int>(sys.n_outputs());
  const int mp = std::max({m, p, 1});
  // TB01PD works in place and needs B as n x max(m,p) and C as max(m,p) x n (dual system).
  Eigen::MatrixXd A = sys.A;
  Eigen::MatrixXd B = Eigen::MatrixXd::Zero(n, mp);
  B.leftCols(m) = sys.B;
  Eigen::MatrixXd C = Eigen::MatrixXd::Zero(mp, n);
  C.topRows(p) = sys.C;
  const int lda = std::max(1, n), ldb = std::max(1, n), ldc = mp;
  const int ldwork = std::max(1, n + std::max({n, 3 * m, 3 * p})) * 4;
  std::vector<int> iwork(static_cast<std::size_t>(n + mp));
  std::vector<double> dwork(static_cast<std::size_t>(ldwork));
  int nr = 0, info = 0;
  {
    // TB01PD reaches SLICOT's MB01PD, which keeps lazily set SAVE variables (machine constants):
    // one call at a time, since the design evaluates its samples on several threads.
    static std::mutex tb01pd_mutex;
    const std::lock_guard<std::mutex> lock(tb01pd_mutex);
    tb01pd_("M", "S", &n, &m, &p, A.data(), &lda, B.data(), &ldb, C.data(), &ldc, &nr, &tol,
            iwork.data(), dwork.data(), &ldwork, &info, 1, 1);
  }
  if (info != 0)
    throw NumericalError(fmt::format("minimal_realization: SLICOT TB01PD info = {}", info));
  StateSpace r;
  r.A = A.topLeftCorner(nr, nr);
  r.B = B.topLeftCorner(nr, m);
  r.C = C.topLeftCorner(p, nr);
  r.D = sys.D;
  return r;
}

}  // namespace

StateSpace minimal_realization(const StateSpace& sys, double tol) {
  sys.validate("minimal_realization");
  if (sys.n_states() == 0) return sys;
  // Part by part where the system decouples exactly (decoupled_blocks): the McMillan degree
  // adds up over the parts, so the reduced parts side by side are minimal, and the entries
  // that couple no parts stay exact zeros. A staircase transformation of the whole would mix
  // the parts' states, and the measures (specs/hinf_norm.h) could then no longer split the
  // loops it closes (the combined K* of three decoupled axes became one coupled 18-state loop).
  const std::vector<DecoupledBlock> blocks = decoupled_blocks(sys);
  if (blocks.size() == 1) return minimal_realization_tb01pd(sys, tol);
  // Each part with the rank tolerance TB01PD's default gives the whole system (N^2 eps for N
  // states), not its own smaller one (a coupling of 14 eps to an unobservable mode passed a
  // 4-state part's 16 eps, not the whole 13-state system's 169 eps). TB01PD still judges rank
  // against each part's own norms, so parts of very different scales can keep a state that
  // the whole would drop, or the other way round; the transfer function is the same.
  const double n_all = static_cast<double>(sys.n_states());
  const double part_tol = tol > 0.0 ? tol : n_all * n_all * std::numeric_limits<double>::epsilon();
  std::vector<StateSpace> reduced;
  Eigen::Index nr = 0;
  for (const DecoupledBlock& b : blocks) {
    // A part without inputs or outputs is all uncontrollable or unobservable states: none kept.
    reduced.push_back(b.inputs.empty() || b.outputs.empty()
                          ? StateSpace{}
                          : minimal_realization_tb01pd(b.sys, part_tol));
    nr += reduced.back().n_states();
  }
  StateSpace r;
  r.A = Eigen::MatrixXd::Zero(nr, nr);
  r.B = Eigen::MatrixXd::Zero(nr, sys.n_inputs());
  r.C = Eigen::MatrixXd::Zero(sys.n_outputs(), nr);
  r.D = sys.D;
  Eigen::Index at = 0;
  for (std::size_t k = 0; k < blocks.size(); ++k) {
    const StateSpace& rk = reduced[k];
    const Eigen::Index nk = rk.n_states();
    if (nk == 0) continue;
    r.A.block(at, at, nk, nk) = rk.A;
    r.B(Eigen::seqN(at, nk), blocks[k].inputs) = rk.B;
    r.C(blocks[k].outputs, Eigen::seqN(at, nk)) = rk.C;
    at += nk;
  }
  return r;
}

namespace {

// The exponents e of the diagonal similarity D = diag(2^e) that TB01ID chooses to equalize the
// row and column norms of [A B; C 0] (its factors, powers of 10, rounded to powers of two).
Eigen::VectorXi balancing_exponents(const StateSpace& sys) {
  const int n = static_cast<int>(sys.n_states());
  const int m = static_cast<int>(sys.n_inputs()), p = static_cast<int>(sys.n_outputs());
  Eigen::MatrixXd A = sys.A;
  Eigen::MatrixXd B = Eigen::MatrixXd::Zero(n, std::max(m, 1));
  B.leftCols(m) = sys.B;
  Eigen::MatrixXd C = Eigen::MatrixXd::Zero(std::max(p, 1), n);
  C.topRows(p) = sys.C;
  double maxred = 0.0;  // SLICOT default (10)
  Eigen::VectorXd scale(n);
  int info = 0;
  const int ldc = std::max(p, 1);
  tb01id_(m > 0 && p > 0 ? "A" : (m > 0 ? "B" : (p > 0 ? "C" : "N")), &n, &m, &p, &maxred, A.data(),
          &n, B.data(), &n, C.data(), &ldc, scale.data(), &info, 1);
  if (info != 0) throw NumericalError(fmt::format("balanced: SLICOT TB01ID info = {}", info));
  Eigen::VectorXi e(n);
  for (int i = 0; i < n; ++i) {
    const double d = scale(i);
    e(i) = d > 0.0 && std::isfinite(d) ? static_cast<int>(std::lround(std::log2(d))) : 0;
  }
  return e;
}

// D^-1 A D, D^-1 B, C D for D = diag(2^e): exact unless an entry leaves the normal range.
bool apply_scaling(const StateSpace& sys, const Eigen::VectorXi& e, StateSpace& s) {
  const Eigen::Index n = sys.n_states(), m = sys.n_inputs(), p = sys.n_outputs();
  s = sys;
  for (Eigen::Index j = 0; j < n; ++j)
    for (Eigen::Index i = 0; i < n; ++i) s.A(i, j) = std::ldexp(sys.A(i, j), e(j) - e(i));
  for (Eigen::Index j = 0; j < m; ++j)
    for (Eigen::Index i = 0; i < n; ++i) s.B(i, j) = std::ldexp(sys.B(i, j), -e(i));
  for (Eigen::Index j = 0; j < n; ++j)
    for (Eigen::Index i = 0; i < p; ++i) s.C(i, j) = std::ldexp(sys.C(i, j), e(j));
  auto exact = [](const Eigen::MatrixXd& in, const Eigen::MatrixXd& out) {
    for (Eigen::Index k = 0; k < in.size(); ++k)
      if (in.data()[k] != 0.0 && std::fpclassify(out.data()[k]) != FP_NORMAL) return false;
    return true;
  };
  return exact(sys.A, s.A) && exact(sys.B, s.B) && exact(sys.C, s.C);
}

}  // namespace

std::vector<DecoupledBlock> decoupled_blocks(const StateSpace& sys) {
  using Eigen::Index;
  const Index n = sys.n_states(), m = sys.n_inputs(), p = sys.n_outputs();
  // Union-find over the nodes 0..n-1 (states), n..n+m-1 (inputs), n+m..n+m+p-1 (outputs).
  std::vector<Index> parent(static_cast<std::size_t>(n + m + p));
  for (std::size_t i = 0; i < parent.size(); ++i) parent[i] = static_cast<Index>(i);
  auto root = [&](Index a) {
    while (parent[static_cast<std::size_t>(a)] != a) {
      auto& pa = parent[static_cast<std::size_t>(a)];
      pa = parent[static_cast<std::size_t>(pa)];
      a = pa;
    }
    return a;
  };
  auto join = [&](Index a, Index b) {
    a = root(a), b = root(b);
    if (a != b) parent[static_cast<std::size_t>(std::max(a, b))] = std::min(a, b);
  };
  auto link = [&](const Eigen::MatrixXd& M, Index row0, Index col0) {
    for (Index j = 0; j < M.cols(); ++j)
      for (Index i = 0; i < M.rows(); ++i)
        if (M(i, j) != 0.0) join(row0 + i, col0 + j);
  };
  link(sys.A, 0, 0);
  link(sys.B, 0, n);
  link(sys.C, n + m, 0);
  link(sys.D, n + m, n);
  // The smaller root wins every join, so a part's root is its smallest node: parts come out
  // in the documented order.
  std::vector<DecoupledBlock> blocks;
  std::vector<Index> block_of(parent.size(), -1);
  for (Index v = 0; v < n + m + p; ++v) {
    const Index r = root(v);
    Index& b = block_of[static_cast<std::size_t>(r)];
    if (b < 0) {
      b = static_cast<Index>(blocks.size());
      blocks.emplace_back();
    }
    DecoupledBlock& blk = blocks[static_cast<std::size_t>(b)];
    if (v < n) {
      blk.states.push_back(v);
    } else if (v < n + m) {
      blk.inputs.push_back(v - n);
    } else {
      blk.outputs.push_back(v - n - m);
    }
  }
  for (DecoupledBlock& blk : blocks) {
    blk.sys.A = sys.A(blk.states, blk.states);
    blk.sys.B = sys.B(blk.states, blk.inputs);
    blk.sys.C = sys.C(blk.outputs, blk.states);
    blk.sys.D = sys.D(blk.outputs, blk.inputs);
  }
  return blocks;
}

StateSpace balanced(const StateSpace& sys) {
  if (sys.n_states() == 0) return sys;
  // TB01ID chooses the scaling; it is applied exactly (powers of two), so the transfer function
  // of the result is that of the input to the last bit. Never for sane scalings does an entry
  // leave the normal range; if one would, the input is kept.
  StateSpace s;
  if (!apply_scaling(sys, balancing_exponents(sys), s)) return sys;
  return s;
}

Eigen::VectorXd balancing_scaling(const StateSpace& sys) {
  Eigen::VectorXd d = Eigen::VectorXd::Ones(sys.n_states());
  if (sys.n_states() == 0) return d;
  const Eigen::VectorXi e = balancing_exponents(sys);
  StateSpace s;
  if (!apply_scaling(sys, e, s)) return d;
  for (Eigen::Index i = 0; i < d.size(); ++i) d(i) = std::ldexp(1.0, e(i));
  return d;
}

StateSpace discretize_zoh(const StateSpace& sys, double T) {
  if (!(T > 0.0) || !std::isfinite(T))
    throw InputError(fmt::format("discretize_zoh: sample time must be > 0 s, found {}", T));
  if (sys.is_static()) return sys;
  const auto n = sys.n_states(), m = sys.n_inputs();
  // The exponential is taken of the balanced system (an exact power-of-two similarity D) and
  // mapped back exactly: states scaled by 1e-7 and 1e7 in one model would otherwise make
  // ||A T|| huge and the scaling-and-squaring lose everything (or overflow).
  const Eigen::VectorXi e = balancing_exponents(sys);
  StateSpace s;
  const bool scaled = apply_scaling(sys, e, s);
  if (!scaled) s = sys;
  Eigen::MatrixXd M = Eigen::MatrixXd::Zero(n + m, n + m);
  M.topLeftCorner(n, n) = s.A * T;
  // Each input column scaled by a power of two to the size of A T (at least 1) and scaled back
  // exactly: expm([A B f; 0 0] T) = [Ad, Bd f; 0 I]. The squarings are set by the whole matrix,
  // so a column with ||B_j T|| = 1e7 (a motor's gain in SI units) would add ~23 squarings, each
  // adding its rounding to Ad and to every other column.
  const double a_size = std::max(1.0, M.topLeftCorner(n, n).cwiseAbs().colwise().sum().maxCoeff());
  Eigen::VectorXi f = Eigen::VectorXi::Zero(m);
  for (Eigen::Index j = 0; j < m; ++j) {
    const double bj = T * s.B.col(j).cwiseAbs().sum();
    if (bj > 0.0 && std::isfinite(bj)) {
      int ex = 0;
      std::frexp(bj / a_size, &ex);
      f(j) = -ex;
    }
    for (Eigen::Index i = 0; i < n; ++i) M(i, n + j) = std::ldexp(s.B(i, j) * T, f(j));
  }
  const Eigen::MatrixXd E = M.exp();  // scaling and squaring with Pade approximants
  if (!E.allFinite()) throw NumericalError("discretize_zoh: the matrix exponential overflowed");
  StateSpace d{E.topLeftCorner(n, n), E.topRightCorner(n, m), sys.C, sys.D};
  for (Eigen::Index j = 0; j < m; ++j)
    for (Eigen::Index i = 0; i < n; ++i) d.B(i, j) = std::ldexp(d.B(i, j), -f(j));
  if (scaled) {
    for (Eigen::Index j = 0; j < n; ++j)
      for (Eigen::Index i = 0; i < n; ++i) d.A(i, j) = std::ldexp(d.A(i, j), e(i) - e(j));
    for (Eigen::Index j = 0; j < m; ++j)
      for (Eigen::Index i = 0; i < n; ++i) d.B(i, j) = std::ldexp(d.B(i, j), e(i));
  }
  return d;
}

}  // namespace ccs
