// One spec on one closed loop: selects the spec's channels of H and applies its measure.
#include <fmt/format.h>

#include "plant_models/errors.h"
#include "specs/measures.h"
#include "synthesis/design.h"

namespace ccs {

double evaluate_spec(const MeasureSpec& spec, const StateSpace& H) {
  // The measures are accurate to ~1e-10 relative; that is far below any threshold margin that
  // matters and keeps H-infinity bisection to a few dozen Hamiltonian eigenvalue tests.
  constexpr double kRelTol = 1e-10;
  switch (spec.measure) {
    case MeasureKind::kH2:
      return h2_norm(select_channels(H, spec.inputs, spec.outputs));
    case MeasureKind::kHinf:
      return hinf_norm(select_channels(H, spec.inputs, spec.outputs), kRelTol).norm;
    case MeasureKind::kStepPeak:
      return step_peak(select_channels(H, spec.inputs, spec.outputs), spec.input_scale).peak;
    case MeasureKind::kPeakToPeak:
      return peak_to_peak(select_channels(H, spec.inputs, spec.outputs)).norm;
    case MeasureKind::kRobust:
      return robust_measure(select_channels(H, spec.inputs, spec.effort_outputs),
                            select_channels(H, spec.inputs, spec.error_outputs), spec.delta_D,
                            spec.delta_x, kRelTol)
          .value;
  }
  throw InputError(fmt::format("{}: unknown measure", spec.key_path));
}

}  // namespace ccs
