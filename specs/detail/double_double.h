#pragma once
// Internal to specs/ and its tests: the double-double product of the H-infinity certificate
// (hinf_norm.cpp), with its two kernels callable on their own so that the tests can compare
// them bit for bit with the textbook loop.

#include <Eigen/Core>

namespace ccs::specs_detail {

/// A matrix in double-double: the unevaluated sum hi + lo (|lo| <= ulp(hi) / 2 elementwise once
/// renormalized). The H-infinity certificate's X and blocks (hinf_norm.cpp) and the step peak's
/// transition matrices (measures.cpp, accurate_exp.h) are carried so.
struct DD {
  Eigen::MatrixXd hi, lo;
  DD(Eigen::Index r, Eigen::Index c)
      : hi(Eigen::MatrixXd::Zero(r, c)), lo(Eigen::MatrixXd::Zero(r, c)) {}
  explicit DD(const Eigen::MatrixXd& h) : hi(h), lo(Eigen::MatrixXd::Zero(h.rows(), h.cols())) {}
  [[nodiscard]] Eigen::MatrixXd value() const { return hi + lo; }
  [[nodiscard]] Eigen::MatrixXd abs() const { return hi.cwiseAbs() + lo.cwiseAbs(); }
};

/// TwoSum (Knuth): s = fl(a + b) and e with s + e = a + b exactly (no overflow). Shared by the
/// product below and hinf_norm.cpp's double-double sums.
inline __attribute__((always_inline)) void two_sum(double a, double b, double& s, double& e) {
  s = a + b;
  const double bb = s - a;
  e = (a - (s - bb)) + (b - bb);
}

/// hi + lo += sign * A B for sign = +1 or -1, every element accumulated by Dot2 (each product
/// a b split exactly into p + e by fma, p added by TwoSum, the errors summed into lo, k
/// ascending; one TwoSum at the end renormalizes hi + lo), so |error| <= (K eps)^2 sum |a||b|
/// for K terms. Chooses dd_gemm_fma() where the CPU has FMA, else dd_gemm_portable(); both
/// give the same bits.
/// Preconditions: hi and lo are A.rows() x B.cols(), A.cols() == B.rows(), sign is +1 or -1,
/// and neither A nor B is hi or lo (checked by assert; empty ones may share Eigen's null
/// pointer). A and B may be the same matrix (a square: both are only read).
void dd_gemm(Eigen::MatrixXd& hi, Eigen::MatrixXd& lo, const Eigen::MatrixXd& A,
             const Eigen::MatrixXd& B, double sign);

/// The kernel for any CPU (std::fma is then libm's, correctly rounded in software or by the
/// instruction).
void dd_gemm_portable(Eigen::MatrixXd& hi, Eigen::MatrixXd& lo, const Eigen::MatrixXd& A,
                      const Eigen::MatrixXd& B, double sign);

/// True if this CPU runs dd_gemm_fma() (x86-64 with FMA and the OS's AVX state; GCC or Clang).
[[nodiscard]] bool dd_gemm_fma_available();

/// The same kernel compiled for FMA: std::fma is the instruction and the loop over a column is
/// vectorized. Precondition: dd_gemm_fma_available().
void dd_gemm_fma(Eigen::MatrixXd& hi, Eigen::MatrixXd& lo, const Eigen::MatrixXd& A,
                 const Eigen::MatrixXd& B, double sign);

}  // namespace ccs::specs_detail
