// One spec on one closed loop: selects the spec's channels of H and applies its measure.
#include <fmt/format.h>

#include "plant_models/errors.h"
#include "specs/measures.h"
#include "specs/measures_sampled.h"
#include "synthesis/design.h"

namespace ccs {

SpecValue evaluate_spec(const MeasureSpec& spec, const StateSpace& H, double rel_tol,
                        bool need_lower, HinfMode hinf) {
  // Every measure returns a certified interval (H-infinity estimates aside, which a search asks
  // for); the relative gap is rel_tol unless the loop is so ill-conditioned that its
  // certificate needs more (then the wider gap is what it is).
  switch (spec.measure) {
    case MeasureKind::kH2: {
      const double v = h2_norm(select_channels(H, spec.inputs, spec.outputs));
      return {v, v};
    }
    case MeasureKind::kHinf: {
      const HinfNorm r = hinf_norm(select_channels(H, spec.inputs, spec.outputs), rel_tol, hinf);
      return {r.upper, r.lower, r.certified};
    }
    case MeasureKind::kStepPeak: {
      const StepPeak r =
          step_peak(select_channels(H, spec.inputs, spec.outputs), spec.input_scale, rel_tol,
                    /*polish_peak=*/need_lower);
      return {r.upper, r.peak};
    }
    case MeasureKind::kPeakToPeak: {
      const PeakToPeak r = peak_to_peak(select_channels(H, spec.inputs, spec.outputs), rel_tol);
      return {r.upper, r.norm};
    }
    case MeasureKind::kRobust: {
      const RobustMeasure r = robust_measure(select_channels(H, spec.inputs, spec.effort_outputs),
                                             select_channels(H, spec.inputs, spec.error_outputs),
                                             spec.delta_D, spec.delta_x, rel_tol, hinf);
      return {r.value, r.lower, r.T_uw_norm.certified && r.T_ew_norm.certified};
    }
  }
  throw InputError(fmt::format("{}: unknown measure", spec.key_path));
}

SpecValue evaluate_spec_sampled(const MeasureSpec& spec, const SampledLoop& loop, double rel_tol,
                                HinfMode hinf) {
  switch (spec.measure) {
    case MeasureKind::kH2: {
      const double v = h2_norm_sampled(loop, spec.inputs, spec.outputs);
      return {v, v};
    }
    case MeasureKind::kHinf: {
      const HinfNorm r = hinf_norm_sampled(loop, spec.inputs, spec.outputs, rel_tol, hinf);
      return {r.upper, r.lower, r.certified};
    }
    case MeasureKind::kStepPeak: {
      const StepPeak r =
          step_peak_sampled(loop, spec.inputs, spec.outputs, spec.input_scale, rel_tol);
      return {r.upper, r.peak};
    }
    case MeasureKind::kPeakToPeak: {
      const PeakToPeak r = peak_to_peak_sampled(loop, spec.inputs, spec.outputs, rel_tol);
      return {r.upper, r.norm};
    }
    case MeasureKind::kRobust: {
      const RobustMeasure r =
          robust_measure_sampled(loop, spec.inputs, spec.effort_outputs, spec.error_outputs,
                                 spec.delta_D, spec.delta_x, rel_tol, hinf);
      return {r.value, r.lower, r.T_uw_norm.certified && r.T_ew_norm.certified};
    }
  }
  throw InputError(fmt::format("{}: unknown measure", spec.key_path));
}

}  // namespace ccs
