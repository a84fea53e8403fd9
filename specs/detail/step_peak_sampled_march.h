#pragma once
// Internal to specs/ and its tests: step_peak_sampled() with the march's shortcut selectable, and
// the march's product.

#include <Eigen/Core>
#include <vector>

#include "specs/measures.h"
#include "specs/measures_sampled.h"

namespace ccs::specs_detail {

/// step_peak_sampled() (measures_sampled.h), which calls this with settle_from_ends = true.
/// With false, every period of the march is evaluated at all its points, as before the shortcut
/// that settles a period from its two ends: the tests compare the two bit for bit.
[[nodiscard]] StepPeak step_peak_sampled_march(const SampledLoop& loop,
                                               const std::vector<int>& inputs,
                                               const std::vector<int>& outputs,
                                               const Eigen::VectorXd& input_scale, double rel_tol,
                                               bool settle_from_ends);

/// out = M e for a column-major rows x n matrix M (col, its data), each row summed in column
/// order, out[r] = ((M(r,0) e0 + M(r,1) e1) + M(r,2) e2) + ...: the same sums whatever n is, with
/// n a compile-time constant up to 8 (a row's sum in a register, the rows vectorized). The
/// tests compare it bit for bit with that textbook loop.
void product_columns(const double* col, Eigen::Index rows, Eigen::Index n, const double* e,
                     double* out);

}  // namespace ccs::specs_detail
