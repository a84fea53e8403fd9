#pragma once
// Closed-loop specification measures phi(H) of Table I (paper Sec. 3.3, Eq. (44)): each is a
// norm of the closed loop H, hence convex in H, and H is affine in R = K (I - P_yu K)^-1
// (Eq. (47)-(48)), which is what makes the convex-combination design work.
//
// Every function takes the already-selected subsystem (the caller picks the rows/columns of
// H for the spec). H must be stable (A Hurwitz). Signals keep their SI units: a norm of a map
// from w [N] to e [m] is in m/N (hinf, peak_to_peak), m/N/sqrt(s) (h2), and step_peak is in
// the output's unit for a step of input_scale [input unit].
//
// All functions first balance the realization (SLICOT TB01ID, an exact diagonal similarity by
// powers of two), so gains of 1e7 and outputs of 1e-7 cost no accuracy.

#include <Eigen/Core>

#include "plant_models/state_space.h"

namespace ccs {

/// H2 norm sqrt(trace(C Wc C^T)), A Wc + Wc A^T + B B^T = 0 (controllability Gramian).
/// @throws InputError if H does not validate, is not stable, or D != 0 (the H2 norm is then
///         infinite).
[[nodiscard]] double h2_norm(const StateSpace& H);

struct HinfNorm {
  double norm = 0.0;            // sup_w sigma_max(H(jw)); a lower bound attained at peak_frequency
  double peak_frequency = 0.0;  // rad/s; +inf if the supremum is the w -> inf limit sigma_max(D)
  int iterations = 0;           // Hamiltonian eigenvalue tests performed
};

/// H-infinity norm by the Boyd-Balakrishnan / Bruinsma-Steinbuch iteration: gamma is above the
/// norm iff the Hamiltonian of gamma has no imaginary-axis eigenvalue; the imaginary
/// eigenvalues at gamma = (1 + rel_tol) * gamma_lb delimit the frequency bands where
/// sigma_max > gamma_lb, whose midpoints raise gamma_lb. On return the true norm lies in
/// [norm, (1 + rel_tol) norm], certified by a Hamiltonian without imaginary eigenvalues
/// (or, rarely, by detected crossings that enclose no band above the bound: a near-double
/// eigenvalue at the peak itself, where sigma_max is within rounding of the bound).
/// @throws InputError if H is invalid or not stable, or rel_tol is not in [1e-14, 1e-1].
/// @throws NumericalError if the iteration does not converge in 100 steps.
[[nodiscard]] HinfNorm hinf_norm(const StateSpace& H, double rel_tol = 1e-10);

struct StepPeak {
  double peak = 0.0;         // max over t >= 0 of ||y(t)||_2 (including the limit t -> inf)
  double time = 0.0;         // s; +inf if the peak is the final value (approached, not attained)
  double final_value = 0.0;  // ||y(inf)||_2 = ||(D - C A^-1 B) u||_2
};

/// Peak of the Euclidean norm of the step response y(t) = D u + C A^-1 (e^{At} - I) B u, for
/// the step u(t) = input_scale (all inputs at once; empty = ones).
/// Method: x(t) is sampled exactly (zero-order-hold recursion with e^{Ah}); the spacing in
/// each time segment is h = 0.25 / max |lambda_i| over the modes still active (a mode is
/// dropped after 45 of its time constants, e^-45 = 3e-20), so no active mode turns more than
/// 0.25 rad between samples. Every sample interval where d||y||^2/dt = 2 y^T y_dot changes sign
/// from + to - and whose bound ||y(t_k)|| + h max ||y_dot|| can beat the best peak so far is
/// refined by a bracketing root search on y^T y_dot with y(t) from e^{At} (not from the
/// recursion). Why the peak is not missed: a maximum can only hide inside one interval together
/// with a minimum (no sign change at the ends), which needs two extrema within 0.25 rad of the
/// fastest active mode; the value there exceeds the sampled ones by at most
/// h max ||y_dot|| (first order), and with 25 samples per period of the fastest oscillation
/// that is below 1e-3 of its amplitude - tight local maxima of well-damped closed loops are
/// far wider. The final value (t -> inf) is included.
/// @throws InputError if H is invalid or not stable, or input_scale has the wrong size.
/// @throws NumericalError if the time scales need more than 5e6 samples.
[[nodiscard]] StepPeak step_peak(const StateSpace& H,
                                 const Eigen::VectorXd& input_scale = Eigen::VectorXd());

struct PeakToPeak {
  double norm = 0.0;        // max_i sum_j (|D_ij| + ||h_ij||_1)
  Eigen::Index output = 0;  // the row i attaining it
};

/// L-infinity-induced (peak-to-peak) norm: max over outputs i of sum_j ||h_ij||_1, with the
/// impulse response h_ij(t) = C_i e^{At} B_j and the D term as |D_ij|. ||h_ij||_1 is the total
/// variation of the step response s_ij(t) = C_i A^-1 (e^{At} - I) B_j: the sign changes of
/// h_ij are located on the step_peak grid and refined by a root search, and between them the
/// integral is exact, |s_ij(t2) - s_ij(t1)| with s from e^{At}. After the last sample (all
/// modes decayed by e^-45) the tail |s(inf) - s(T)| is added, exact if h keeps its sign.
/// Accuracy: ~1e-12 relative; only pairs of sign changes closer than the sample spacing (0.25
/// rad of the fastest active mode) are not resolved, whose lobe is below h max|h| in area.
/// @throws InputError if H is invalid or not stable.
/// @throws NumericalError if the time scales need more than 5e6 samples.
[[nodiscard]] PeakToPeak peak_to_peak(const StateSpace& H);

struct RobustMeasure {
  double value = 0.0;  // delta_D ||T_uw||_inf + delta_x ||T_ew||_inf; robust if < 1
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
/// @throws InputError if delta_D or delta_x is negative, or as hinf_norm.
[[nodiscard]] RobustMeasure robust_measure(const StateSpace& T_uw, const StateSpace& T_ew,
                                           double delta_D, double delta_x, double rel_tol = 1e-10);

}  // namespace ccs
