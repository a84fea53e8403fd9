// The double-double product of the H-infinity certificate; see specs/detail/double_double.h.
// Compiled with -ffp-contract=off (specs/CMakeLists.txt): in the FMA kernel the compiler may
// otherwise fuse a b + s, which would change the bits of TwoSum and of the error terms.
#include "specs/detail/double_double.h"

#include <cassert>
#include <cmath>

namespace ccs::specs_detail {

namespace {

using Eigen::Index;
using Eigen::MatrixXd;

// Every element sees the operations of the textbook loop (for i, j: for k ascending) in the
// same order; the loop over a column of A runs innermost so that the elements of a column of
// C are independent and their TwoSum chains interleave (the k-innermost loop waited on each
// TwoSum's latency: 15 % of the default spec's design, before this order).
inline __attribute__((always_inline)) void dd_gemm_kernel(MatrixXd& hi, MatrixXd& lo,
                                                          const MatrixXd& A, const MatrixXd& B,
                                                          double sign) {
  assert(hi.rows() == A.rows() && hi.cols() == B.cols() && lo.rows() == A.rows() &&
         lo.cols() == B.cols() && A.cols() == B.rows());
  assert(sign == 1.0 || sign == -1.0);  // the products are exact only for these
  // No operand may be hi or lo (empty matrices share the null pointer: nothing to alias).
  assert(hi.size() == 0 ||
         (hi.data() != lo.data() && A.data() != hi.data() && A.data() != lo.data() &&
          B.data() != hi.data() && B.data() != lo.data()));
  const Index rows = A.rows(), inner = A.cols();
  for (Index j = 0; j < B.cols(); ++j) {
    double* const h = hi.col(j).data();
    double* const l = lo.col(j).data();
    for (Index k = 0; k < inner; ++k) {
      const double b = B(k, j);
      const double* const a_col = A.col(k).data();
      for (Index i = 0; i < rows; ++i) {
        const double a = sign * a_col[i];
        const double p = a * b;
        const double ep = std::fma(a, b, -p);
        double e;
        two_sum(h[i], p, h[i], e);
        l[i] += e + ep;
      }
    }
    for (Index i = 0; i < rows; ++i) two_sum(h[i], l[i], h[i], l[i]);
  }
}

}  // namespace

#if defined(__x86_64__) && defined(__GNUC__)
#define CCS_DD_GEMM_FMA 1
#endif

void dd_gemm_portable(MatrixXd& hi, MatrixXd& lo, const MatrixXd& A, const MatrixXd& B,
                      double sign) {
  dd_gemm_kernel(hi, lo, A, B, sign);
}

#ifdef CCS_DD_GEMM_FMA
bool dd_gemm_fma_available() {
  __builtin_cpu_init();  // needed only before constructors have run; harmless after
  return __builtin_cpu_supports("fma");
}

__attribute__((target("fma"))) void dd_gemm_fma(MatrixXd& hi, MatrixXd& lo, const MatrixXd& A,
                                                const MatrixXd& B, double sign) {
  dd_gemm_kernel(hi, lo, A, B, sign);
}
#else
bool dd_gemm_fma_available() { return false; }

void dd_gemm_fma(MatrixXd& hi, MatrixXd& lo, const MatrixXd& A, const MatrixXd& B, double sign) {
  dd_gemm_kernel(hi, lo, A, B, sign);
}
#endif

void dd_gemm(MatrixXd& hi, MatrixXd& lo, const MatrixXd& A, const MatrixXd& B, double sign) {
  static const bool fma = dd_gemm_fma_available();
  if (fma)
    dd_gemm_fma(hi, lo, A, B, sign);
  else
    dd_gemm_portable(hi, lo, A, B, sign);
}

}  // namespace ccs::specs_detail
