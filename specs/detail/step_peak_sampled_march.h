#pragma once
// Internal to specs/ and its tests: step_peak_sampled() with the march's shortcut selectable.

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

}  // namespace ccs::specs_detail
