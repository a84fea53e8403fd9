#pragma once
// Internal helpers shared by the report writers (not part of the public API).

#include <Eigen/Core>
#include <string>
#include <string_view>
#include <vector>

#include "plant_models/generalized_plant.h"
#include "specs/spec_file.h"
#include "synthesis/design.h"
#include "synthesis/verify.h"

namespace ccs::reports_detail {

/// The LP was solved (the pipeline stops before it when no sample is usable).
[[nodiscard]] bool has_lp(const DesignResult& r);
/// K* was formed (lambda, R*, Eq. 53) and checked.
[[nodiscard]] bool has_kstar(const DesignResult& r);

/// Unit of a named channel: the z unit of the z channel of that name (y and u channels of the
/// frenet_error plant reappear in z), else "".
[[nodiscard]] std::string channel_unit(const GeneralizedPlant& p, const std::string& name);

/// %.17g (round-trip) for finite values, "null" otherwise.
[[nodiscard]] std::string num17(double v);

/// Writes all of `bytes` to the open file descriptor `fd`, again after EINTR. Returns 0, or the
/// errno of the write that failed.
[[nodiscard]] int write_all(int fd, std::string_view bytes) noexcept;

/// @throws InputError "output folder: cannot <what> '<path>': <strerror(err)>", the outputs'
/// message for a file operation that failed.
[[noreturn]] void throw_output_error(std::string_view what, const std::string& path, int err);

/// SHA-256 of the bytes (Nettle), as 64 lowercase hex digits (FIPS 180-4).
[[nodiscard]] std::string sha256_hex(std::string_view bytes);

/// Poles as (re, im) sorted by real part, then imaginary part (a stable order for the outputs),
/// with an imaginary part below 1e-9 |pole| (eigensolver rounding of a real pole) set to 0.
[[nodiscard]] std::vector<std::pair<double, double>> sorted_poles(const Eigen::VectorXcd& p);

/// The paper's sign convention sentence for this plant.
[[nodiscard]] std::string sign_convention(const GeneralizedPlant& p);

/// The name of a verification status as design.json and report.md print it ("passed",
/// "failed_limits", "refused_singular", "simulation_failed", "not_simulated"). The reports own
/// this switch, without a default, so that -Wswitch names any status added to synthesis/verify.h
/// that the outputs would otherwise print as "?".
[[nodiscard]] const char* verification_status_name(VerificationStatus s);

/// The indices of the points of the polyline (x_i, y_i) (x increasing) that a plot needs: the
/// first, the last, and enough between them that every dropped point lies within tol (in y)
/// of the chord between the kept points around it. Greedy, O(n) for strictly increasing, finite
/// data (the chord's admissible slopes narrowed point by point), else O(n x longest chord).
[[nodiscard]] std::vector<std::size_t> decimate_polyline(const std::vector<double>& x,
                                                         const std::vector<double>& y, double tol);

/// One of the answers the report sets side by side (with [samples] generate or [structured]):
/// the given samples' best mix, K*, the structured gain.
struct Answer {
  std::string name;  // "given samples", "K*", "structured gain (diagonal_pd)"
  std::string how;   // how it was found, in a few words
  std::string mix;   // the nonzero weights ("K1 = 1"), or "" (the structured gain)
  // max_k value_k / alpha_k in the design's domain (exact, or the LP bound when `exact` is
  // false) and on the other one (NaN when not evaluated)
  double worst = 0.0;
  bool exact = true;
  double worst_other = 0.0;
  // Every spec met in the design's domain, and on the other one, by the design's rule
  // (synthesis/design.h spec_met: the upper bounds and the attained values).
  bool meets = false;
  bool meets_other = false;
  std::string certificate;       // what bounds it from below, or why there is none
  std::string verification;      // its run on the nonlinear machine, "" if none
  int verification_passed = -1;  // 1 passed, 0 failed, -1 not checked (no limits / no run)
};

/// The answers of a design that has them (generation or a structured gain), else none.
/// `verification` may be null.
[[nodiscard]] std::vector<Answer> design_answers(const SpecFile& spec, const DesignResult& r,
                                                 const VerificationReport* verification);

}  // namespace ccs::reports_detail
