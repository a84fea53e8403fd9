#pragma once
// Closed-loop specification measures phi(H) of Table I (paper Sec. 3.3, Eq. (44)): each is a
// norm of the closed loop H, hence convex in H, and H is affine in R = K (I - P_yu K)^-1
// (Eq. (47)-(48)), which is what makes the convex-combination design work.
//
// Every function takes the already-selected subsystem (the caller picks the rows/columns of
// H for the spec). H must be stable by the project's rule (plant_models/stability.h).
// Every measure returns a certified interval: an attained (lower) value and an upper bound
// that is proven, not estimated; verdicts use the upper bound (H2 is computed from two
// Gramians that must agree to 1e-8, see h2_norm). Signals keep their SI units: a norm of a map
// from w [N] to e [m] is in m/N (hinf, peak_to_peak), m/N/sqrt(s) (h2), and step_peak is in
// the output's unit for a step of input_scale [input unit].
//
// All functions first balance the realization (plant_models/state_space.h: balanced(), an
// exact diagonal similarity by powers of two), so gains of 1e7 and outputs of 1e-7 cost no
// accuracy.

#include <Eigen/Core>

#include "plant_models/state_space.h"
#include "specs/hinf_norm.h"

namespace ccs {

/// H2 norm sqrt(trace(C Wc C^T)), A Wc + Wc A^T + B B^T = 0 (controllability Gramian). The
/// observability Gramian gives the same trace; both are computed and must agree to 1e-8
/// relative (else NumericalError), and the returned value is their mean. B B', the residuals
/// and the traces are formed in double-double, each trace carries the first-order correction
/// through the other Gramian, and the Gramians are refined until that correction is below
/// 1e-12 of the trace (specs/detail/lyapunov_refine.h): within 1e-11 of a quadruple-precision
/// Kronecker solve on random hard, cancelling, non-normal and lightly damped loops
/// (tests/specs/test_h2_accuracy.cpp; 4e-9 low before on a cancelling loop).
/// @throws InputError if H does not validate, is not stable, or D != 0 (the H2 norm is then
///         infinite); NumericalError if the Gramians disagree or their refinement stalls
///         above 1e-10 of the trace.
[[nodiscard]] double h2_norm(const StateSpace& H);

struct StepPeak {
  double peak = 0.0;         // attained: ||y(time)||_2, or the final value when that is the sup
  double upper = 0.0;        // certified: ||y(t)||_2 <= upper for every t >= 0
  double time = 0.0;         // s; +inf if the peak is the final value (approached, not attained)
  double final_value = 0.0;  // ||y(inf)||_2 = ||(D - C A^-1 B) u||_2
  long periods = 0;  // step_peak_sampled: sampling periods marched before the tail bound closed
  [[nodiscard]] double gap() const { return peak > 0.0 ? upper / peak - 1.0 : 0.0; }
};

/// Peak of the Euclidean norm of the step response y(t) = D u + C A^-1 (e^{At} - I) B u, for
/// the step u(t) = input_scale (all inputs at once; empty = ones), as a certified interval
/// [peak, upper] with upper / peak - 1 <= rel_tol (to the floating-point bound below).
/// Method (see measures.cpp): y(t) = y_inf + C z(t), z(t) = e^{At} A^-1 B u, is sampled
/// exactly on an adaptive grid of dyadic steps. Two bounds make the result rigorous, both
/// from the Lyapunov metric V(z) = z'Pz, A'P + PA = -Q with Q = I, or Q = diag(P)^-1 of that
/// first solution, or the modal metric below, whichever is best conditioned (a stiff loop;
/// A'P + PA checked negative definite beyond its rounding): V never increases along a
/// trajectory, so
///   (i)  on [t, t + h]:  ||y|| <= max(||y(t)||, ||y(t+h)||) + h^2/8 M
///        (the linear-interpolation error bound), with sup ||y''|| <= M the smaller of
///        kappa ||A^2 z(t)||_P (kappa = max ||C z|| over V(z) = 1) and the Taylor bound
///        ||C A^2 z(t)|| + h kappa ||A^3 z(t)||_P, whose leading term is the true curvature;
///   (ii) for every t' >= t:  ||y(t')|| <= ||y_inf|| + kappa ||z(t)||_P  (the tail).
/// Intervals whose bound (i) exceeds the best sample are halved until it does not; the time
/// march stops when (ii) drops below it. The step grows as the response settles, so lightly
/// damped loops (damping ratio 1e-4 and below) need ~1/zeta samples, not millions. The
/// transition matrices of the long steps, and e^{At} of the attained value, are squared in
/// double-double (a double scaling and squaring is off by ~eps ||A t||, 1e-9 on a stiff loop).
/// The attained value's A t is not rounded (accurate_exp(A, t)), and z0 = A^-1 B u and y_inf
/// are refined to double-double (a residual in double-double, two steps): on a stiff loop whose
/// modes are coupled either rounding alone had moved the attained value by up to 5e-10, above
/// the true sup (tests/specs: 24 such loops against their closed form in quad precision). The
/// march's steps are powers of two (A h exact): with h0 = 1 / rho(A) its own bound was below
/// the quad peak on 3 of those loops (`upper` covered it only through the attained value).
/// There the Lyapunov metrics are conditioned like the coupling (sqrt(cond P) up to 1e7), and
/// the march declined half those loops (more than 5e6 samples) and bounded the others up to 67 %
/// high; where they are badly conditioned the modal metric P = Re(V^-H V^-1) (V: A's
/// eigenvectors, sqrt(cond P) <= cond V) is tried as well and the best conditioned one that
/// passes the check is used: every test loop bounded, within 3.9e-5.
/// The floating-point error of the exact-step propagation is bounded (first order, per step)
/// and added to every sampled value; where that error alone keeps an interval above the best
/// sample, halving stops once the curvature term is below it, and the interval's bound is
/// reported as it is. That floor, not rel_tol, then sets the gap: up to ~2e-6 relative on the
/// randomized tests (lightly damped modes, states scaled over 1e-5..1e5), ~1e-9 on Table II.
/// The attained value `peak` is the local maximum of ||y|| around the best sample (a golden-
/// section search located on the response's Taylor series there, then e^{At} at its last two
/// points: three matrix exponentials; on e^{At} throughout where the series' terms are not
/// bounded, ||A||_1 h > 1); with polish_peak = false it is
/// ||y|| at the best sample itself (one exponential), for a caller that uses `upper` alone (a
/// search). `upper` is then the same number unless the polished peak, recomputed from e^{At}
/// rather than taken from the march, exceeds the march's bound, which lies rel_tol / 2 above
/// the best sample: only the exponential's rounding could do that (tests/specs compare the two
/// modes bit for bit on random loops at both gaps the design uses).
/// The march also stops where the state is below its own propagation error bound, with (ii)
/// there as the bound of the rest (the error floor, not rel_tol, sets the gap).
/// @throws InputError if H is invalid or not stable, or input_scale has the wrong size.
/// @throws NumericalError if the Lyapunov metric fails its check, or more than 5e6 samples
///         would be needed (the measure cannot be computed for this loop).
[[nodiscard]] StepPeak step_peak(const StateSpace& H,
                                 const Eigen::VectorXd& input_scale = Eigen::VectorXd(),
                                 double rel_tol = 1e-10, bool polish_peak = true);

struct PeakToPeak {
  double norm = 0.0;        // attained lower bound: max_i sum_j (|D_ij| + ||h_ij||_1)
  double upper = 0.0;       // certified upper bound of the same
  Eigen::Index output = 0;  // the row i attaining `norm`
  [[nodiscard]] double gap() const { return norm > 0.0 ? upper / norm - 1.0 : 0.0; }
};

/// L-infinity-induced (peak-to-peak) norm: max over outputs i of sum_j (|D_ij| + ||h_ij||_1),
/// h_ij(t) = C_i e^{At} B_j, as a certified interval [norm, upper]. ||h_ij||_1 is summed over
/// the sampling intervals of the impulse response (adaptive dyadic steps, as step_peak): on an
/// interval where h keeps its sign -- certified when min(|h(a)|, |h(b)|) exceeds the
/// interpolation bound h^2/8 kappa_i ||A^2 x(a)||_P -- the integral is exact, |s(b) - s(a)|
/// with the step response s = C_i A^-1 x + const. Other intervals are halved (down to 2^-24
/// of the step) and the few left are bounded from both sides. After the last sample the tail
/// int_T^inf |h| lies in [|s(inf) - s(T)|, kappa_i ||x(T)||_P G], G an upper bound on
/// int_0^inf ||e^{As}||_P ds: 2 / r (r the decay rate of V), or, where the propagation error
/// makes the tail matter, min over dyadic H of H / (1 - ||e^{AH}||_P) (the true decay). The
/// march ends when the state's share of that tail is below rel_tol / 20 of the value, or when
/// the state is below its own propagation error bound. The propagation error is bounded to
/// first order per piece; on lightly damped loops whose metric is badly conditioned that bound,
/// not rel_tol, sets the gap upper / norm - 1: up to ~8e-2 on the randomized tests (damping
/// 1e-4..3e-3 in realizations of condition ~1e3; tests/specs/test_peak_to_peak_certified.cpp).
/// Each pair is measured on its minimal realization (SLICOT TB01PD), an orthogonal staircase
/// computed in double: the interval is that realization's, which on a stiff loop whose modes
/// are coupled (fast rates 1e5..1e7 mixed with a slow pair) has an ||h||_1 up to 2.3e-6 off the
/// given pair's (tests/specs: 24 such loops against the given system's norm in quad). There the
/// interval is also wide: the upper bound up to 1.2e4 times the norm, the attained value up to
/// 5.7e-4 below. (Measuring the given pair where the order does not drop was tried: in its
/// coordinates the bounds reached 6e6 times the norm and one metric failed its check.)
/// @throws InputError if H is invalid or not stable.
/// @throws NumericalError as step_peak.
[[nodiscard]] PeakToPeak peak_to_peak(const StateSpace& H, double rel_tol = 1e-10);

struct RobustMeasure {
  double value = 0.0;  // delta_D ||T_uw||_inf + delta_x ||T_ew||_inf from the certified upper
                       // bounds of the two norms; robust if < 1
  double lower = 0.0;  // the same from the attained lower values
  HinfNorm T_uw_norm;  // ||T_u<-w||_inf
  HinfNorm T_ew_norm;  // ||T_e<-w||_inf
};

/// The paper's phi_ROBUST (Table I; ref. [16]) = delta_D ||T_uw||_inf + delta_x ||T_ew||_inf.
/// Small gain: the mass matrix is known up to a multiplicative uncertainty M (I + Delta_D),
/// ||Delta_D|| <= delta_D, which injects Delta_D times the commanded acceleration, i.e. the
/// control u, back as a disturbance w; the Coriolis/gravity model errors are bounded by delta_x
/// times the state error e and enter at w too. The loop seen by the uncertainty is therefore
/// [Delta_D, Delta_x] [T_uw; T_ew], and its gain is at most the sum above, so value < 1
/// guarantees robust stability (and the margin, robust performance). Both norms are convex in
/// H, so the sum is a convex spec.
/// mode: of both norms (specs/hinf_norm.h); with HinfMode::kEstimate `value` is not proven.
/// @throws InputError if delta_D or delta_x is negative, or as hinf_norm.
[[nodiscard]] RobustMeasure robust_measure(const StateSpace& T_uw, const StateSpace& T_ew,
                                           double delta_D, double delta_x, double rel_tol = 1e-10,
                                           HinfMode mode = HinfMode::kCertified);

}  // namespace ccs
