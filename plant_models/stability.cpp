#include "plant_models/stability.h"

#include <fmt/format.h>

#include <cmath>
#include <cstddef>
#include <limits>
#include <vector>

#include "plant_models/errors.h"

extern "C" {
void dgeev_(const char* jobvl, const char* jobvr, const int* n, double* a, const int* lda,
            double* wr, double* wi, double* vl, const int* ldvl, double* vr, const int* ldvr,
            double* work, const int* lwork, int* info, std::size_t, std::size_t);
}

namespace ccs {

Eigen::VectorXcd eigenvalues_balanced(const Eigen::MatrixXd& A_in) {
  if (A_in.rows() != A_in.cols())
    throw NumericalError(
        fmt::format("eigenvalues: the matrix is {} x {}, not square", A_in.rows(), A_in.cols()));
  const int n = static_cast<int>(A_in.rows());
  if (n == 0) return Eigen::VectorXcd(0);
  if (!A_in.allFinite()) throw NumericalError("eigenvalues: the matrix holds NaN or inf");
  Eigen::MatrixXd A = A_in;
  std::vector<double> wr(static_cast<std::size_t>(n)), wi(static_cast<std::size_t>(n));
  int lwork = -1, info = 0, one = 1;
  double wq = 0.0, dummy = 0.0;
  dgeev_("N", "N", &n, A.data(), &n, wr.data(), wi.data(), &dummy, &one, &dummy, &one, &wq, &lwork,
         &info, 1, 1);
  lwork = std::max(1, static_cast<int>(wq));
  std::vector<double> work(static_cast<std::size_t>(lwork));
  dgeev_("N", "N", &n, A.data(), &n, wr.data(), wi.data(), &dummy, &one, &dummy, &one, work.data(),
         &lwork, &info, 1, 1);
  if (info != 0)
    throw NumericalError(fmt::format(
        "eigenvalues: LAPACK dgeev did not converge (info = {}) on a {} x {} matrix", info, n, n));
  Eigen::VectorXcd ev(n);
  for (int i = 0; i < n; ++i)
    ev(i) = std::complex<double>(wr[static_cast<std::size_t>(i)], wi[static_cast<std::size_t>(i)]);
  return ev;
}

namespace {

// Classifies poles given as equivalent continuous-time values q (q = s, or q = log z).
Stability classify(const Eigen::VectorXcd& poles, const Eigen::VectorXcd& q, double scale,
                   const char* var) {
  Stability st;
  st.poles = poles;
  std::string unstable, marginal;
  for (Eigen::Index i = 0; i < q.size(); ++i) {
    if (poles(i).imag() < 0.0) continue;  // the conjugate was reported
    const double re = q(i).real();
    if (re == -std::numeric_limits<double>::infinity()) continue;  // z = 0
    const double margin = kDampingMargin * std::abs(q(i)) + kRoundingMargin * scale;
    if (re >= 0.0) {
      unstable += (unstable.empty() ? "" : ", ") + format_pole(poles(i), var);
    } else if (!(re < -margin)) {
      marginal += (marginal.empty() ? "" : ", ") + format_pole(poles(i), var);
    }
  }
  if (!unstable.empty()) {
    st.status = StabilityClass::kUnstable;
    st.message = fmt::format("unstable modes at {}", unstable);
    if (!marginal.empty()) st.message += fmt::format("; marginal modes at {}", marginal);
  } else if (!marginal.empty()) {
    st.status = StabilityClass::kMarginal;
    st.message = fmt::format(
        "marginally stable modes at {} (decay rate within {:.0e} x |pole| of the stability "
        "boundary; such a loop is treated as not stable)",
        marginal, kDampingMargin);
  }
  return st;
}

}  // namespace

Stability continuous_stability(const Eigen::MatrixXd& A) {
  const Eigen::VectorXcd p = eigenvalues_balanced(A);
  if (p.size() == 0) {
    Stability st;
    st.abscissa = -std::numeric_limits<double>::infinity();
    return st;
  }
  const double rho = p.cwiseAbs().maxCoeff();
  Stability st = classify(p, p, rho, "s");
  st.abscissa = p.real().maxCoeff();
  return st;
}

Stability discrete_stability(const Eigen::MatrixXd& A) {
  const Eigen::VectorXcd p = eigenvalues_balanced(A);
  if (p.size() == 0) return Stability{};
  Eigen::VectorXcd q(p.size());
  for (Eigen::Index i = 0; i < p.size(); ++i) {
    // z = 0 (deadbeat) maps to -inf: stable.
    q(i) = std::abs(p(i)) == 0.0
               ? std::complex<double>(-std::numeric_limits<double>::infinity(), 0.0)
               : std::log(p(i));
  }
  Stability st = classify(p, q, 1.0, "z");
  st.abscissa = p.cwiseAbs().maxCoeff();
  return st;
}

std::string format_pole(std::complex<double> p, const char* var) {
  const double mag = std::abs(p);
  const double im = std::abs(p.imag()) <= 1e-9 * mag ? 0.0 : p.imag();
  if (im == 0.0) return fmt::format("{} = {:.6g}", var, p.real() + 0.0);
  return fmt::format("{} = {:.6g}{:+.6g}j", var, p.real() + 0.0, im);
}

}  // namespace ccs
