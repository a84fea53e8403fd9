#pragma once
// The H-infinity norm ||H||_inf = sup sigma_max(H) on the imaginary axis (continuous time) or
// on the unit circle (discrete time), as a certified interval [lower, upper]:
//
//   lower  sigma_max(H(j w*)) evaluated here at the witness frequency w* (attained, so the
//          norm is >= lower whatever went wrong elsewhere). w* comes from SLICOT AB13DD
//          (Bruinsma-Steinbuch with structure-exploiting Hamiltonian eigenvalues), refined and
//          re-searched here if the certificate below fails.
//   upper  gamma for which a bounded-real-lemma certificate holds: a symmetric X (the
//          stabilizing solution of the regularized H-infinity Riccati equation, SLICOT
//          SB02OD; where it and an ordered Schur form find none, as just above a peak at w = 0,
//          continued from a gamma farther from the norm by Newton's method) with
//            continuous: M = [A'X + XA + C'C, XB + C'D; B'X + D'C, D'D - gamma^2 I] < 0
//            discrete:   M = [A'XA - X + C'C, A'XB + C'D; B'XA + D'C, B'XB + D'D - gamma^2 I] < 0
//          checked in floating point with an a-priori bound on the rounding error of forming
//          M and of the symmetric eigenvalue solver. M < 0 implies |H u|^2 < gamma^2 |u|^2 at
//          every frequency (take x = (jw I - A)^-1 B u, resp. (e^{jw} I - A)^-1 B u, in v'Mv),
//          so the norm is < upper. The certificate does not trust the eigenvalue heuristics
//          that found w*: a missed peak makes the certificate fail, and the search continues.
//
// A map whose parts decouple exactly (plant_models/state_space.h decoupled_blocks, e.g. the
// three axes of a diagonal gain) is measured part by part: ||H||_inf = max_k ||H_k||_inf, each
// part certified on its own realization. Certified parts are memoized by the exact bytes of
// their realization (with the domain and rel_tol), so the same axis loop met again in another
// spec or at another servo rate costs a lookup; the memo is process-wide, thread-safe, bounded
// (4096 entries or 16 MB of keys, then cleared) and returns what the computation returned for
// those bytes. Stability is judged on every call, on the whole map.
//
// Verdicts use `upper`. The relative gap upper/lower - 1 is rel_tol when the certificate
// holds at the first try; badly conditioned (very lightly damped) maps may need a wider gap,
// which is reported. Units: those of the map (output unit per input unit); frequencies rad/s.

#include <string>

#include "plant_models/state_space.h"

namespace ccs {

/// What a caller needs of the norm. kCertified: the interval above. kEstimate: for a search
/// that certifies what it keeps (synthesis/sample_generation.h, synthesis/structured.h): the
/// same peak search (the DC value, the poles, AB13DD) and upper = lower (1 + rel_tol), without
/// the bounded-real-lemma certificate, so `upper` is NOT a proven bound (certified = false).
/// It is the number the certified computation returns whenever its first certificate holds
/// (certificate_tries == 1, the common case; tests/specs/test_hinf_estimate.cpp), without the
/// certificate's Riccati solution, Newton refinement and check. Where AB13DD fails, the
/// certified computation runs instead.
enum class HinfMode { kCertified, kEstimate };

struct HinfNorm {
  double lower = 0.0;           // attained: sigma_max at peak_frequency
  double upper = 0.0;           // certified: ||H||_inf < upper (== lower only for H = 0);
                                // with HinfMode::kEstimate, lower (1 + rel_tol) unproven
  bool certified = true;        // false: upper is an estimate (HinfMode::kEstimate)
  double peak_frequency = 0.0;  // rad/s; +inf if the peak is the w -> inf limit sigma_max(D)
  int certificate_tries = 0;    // bounded-real-lemma checks the computation of this value
                                // made (summed over the parts; a memo hit reports the count of
                                // the computation it returns)
  [[nodiscard]] double gap() const { return lower > 0.0 ? upper / lower - 1.0 : 0.0; }
};

/// Continuous-time H-infinity norm of a stable H, certified as described above.
/// @param rel_tol target relative gap upper/lower - 1, in [1e-14, 1e-2].
/// @throws InputError if H is invalid or not stable (plant_models/stability.h), or rel_tol is
///         out of range.
/// @throws NumericalError if no certificate holds within a gap of 1e-3 (the norm cannot be
///         certified; message names the best interval).
[[nodiscard]] HinfNorm hinf_norm(const StateSpace& H, double rel_tol = 1e-10,
                                 HinfMode mode = HinfMode::kCertified);

/// Discrete-time H-infinity norm of a stable x[k+1] = A x[k] + B u[k], y = C x + D u with
/// sample time T (s): sup over theta in [0, pi] of sigma_max(H(e^{j theta})). The peak
/// frequency is reported in rad/s (theta / T, at most pi / T). As hinf_norm otherwise.
[[nodiscard]] HinfNorm hinf_norm_discrete(const StateSpace& H, double T, double rel_tol = 1e-10,
                                          HinfMode mode = HinfMode::kCertified);

/// The bounded-real-lemma check alone: does the certificate prove ||H||_inf < gamma?
/// `margin` is the smallest eigenvalue of -S M S (S a diagonal scaling by powers of two) and
/// `error_bound` the bound on its rounding error; holds = margin > error_bound.
struct HinfCertificate {
  bool holds = false;
  double margin = 0.0;
  double error_bound = 0.0;
  std::string reason;  // why it does not hold (Riccati failure, or margin below the error)
};
[[nodiscard]] HinfCertificate certify_hinf_bound(const StateSpace& H, double gamma,
                                                 bool discrete = false);

/// Empties the memo of certified parts (benchmarks call it so that every run starts cold, as
/// a new process does).
void clear_hinf_memo();

/// sigma_max(H(j w)) (continuous) or sigma_max(H(e^{j w T})) (discrete, T > 0), w in rad/s;
/// w = +inf gives sigma_max(D) (continuous only).
[[nodiscard]] double sigma_max_at(const StateSpace& H, double w, double T = 0.0);

}  // namespace ccs
