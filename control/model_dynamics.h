#pragma once
// The servo-path subset of the machine model's evaluate() (plant_models/pkm_dynamics.h): what a
// feedback-linearizing controller and a plant integrator need every tick, without the parts they
// do not need.
//
// evaluate() always computes J = (J^-1)^-1 by LU and a conditioning estimate of J^-1 (about half
// of its ~2 us). The forward dynamics of the plant use J^-1 only, and the control law maps task
// forces to the actuators by solving J^-T tau_qa = tau_x with an LU of J^-1 (the same
// factorization evaluate() would use), so both can skip that half. This is a WORKAROUND: the
// formulas below are a copy of evaluate()'s M, h, g and tau_gyro code (plant_models is not ours
// to edit); tests/control/test_model_dynamics.cpp checks that the two agree to rounding on many
// poses, so a change to one without the other fails the tests. Preferred fix: an option in
// plant_models' evaluate() to skip jacobian_and_conditioning(), then delete this file.

#include "plant_models/pkm_dynamics.h"

namespace ccs {

/// evaluate() without J and without the conditioning estimate: fills data.kin's pose level
/// (inverse_kinematics(): q_a, J^-1, G_i, ...), its velocity level (kinematic_rates()) and
/// data.M, data.h, data.g, data.tau_gyro, exactly as evaluate() does (same formulas, same order
/// of operations). Leaves data.kin.J, sigma_min, sigma_max, cond, det_Jinv_scaled, status and
/// data.kinetic_energy / potential_energy untouched (stale): call
/// jacobian_and_conditioning(machine, data.kin) when they are needed. ~1.1 us, no heap.
/// Preconditions: machine validated. @throws InputError as evaluate() (x outside the
/// workspace, x_dot or the spindle state not finite); check_pose() first to avoid throwing.
void evaluate_dynamics(const Machine& machine, const Vector6d& x, const Vector6d& xdot,
                       const SpindleState& spindle, PkmData& data);

}  // namespace ccs
