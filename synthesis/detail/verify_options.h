#pragma once
// Internal to synthesis/: the simulation settings and control law that the nonlinear
// verification (verify.cpp) and the Monte-Carlo campaign (campaign.cpp) both derive from the
// spec, so that a campaign draw runs exactly what the verification runs.

#include <memory>
#include <vector>

#include "control/control_law.h"
#include "specs/spec_file.h"
#include "synthesis/verify.h"
#include "verification/simulation.h"

namespace ccs::verify_detail {

/// The reference ticks of runs of `duration` s on `path` (tabulate_reference()); null where
/// they would take more than 256 MB or that memory cannot be had.
[[nodiscard]] std::shared_ptr<const ReferenceTicks> reference_ticks(const ReferencePath& path,
                                                                    double servo_rate_hz,
                                                                    double duration);

/// The verification's SimulationOptions for a run of `duration` s (servo rate, substeps, delay,
/// actuator limits, sensors, spindle, 1 kHz traces; no singularity scan: done once up front).
[[nodiscard]] SimulationOptions base_options(const SpecFile& spec, const VerificationSpec& v,
                                             double duration);

/// The machine's control law with the linear part `linear` and the verification's orientation
/// gains and estimator.
[[nodiscard]] ControlLawConfig law_config(const VerificationSpec& v,
                                          const DiscreteController& linear, bool gyro);

/// The imperfections of [verification.plant] (sensor_model left unset: the caller decides): the
/// encoder offsets and the spindle speed error times `direction` (+1, or -1 for the mirrored
/// plant); friction, drive lag and payload as they are.
[[nodiscard]] PlantImperfections imperfections_of(const PlantMismatchSpec& pm, int direction);

/// [verification.limits] against the worst over `runs`.
[[nodiscard]] std::vector<LimitCheck> limit_checks(
    const VerificationSpec& v, const std::vector<const SimulationResult*>& runs);

}  // namespace ccs::verify_detail
