#include "reports/report_util.h"

#include <fmt/format.h>
#include <unistd.h>

#include <algorithm>
#include <array>
#include <cerrno>
#include <cmath>
#include <cstdint>
#include <cstring>
#include <limits>

#include <nettle/sha2.h>

#include "plant_models/errors.h"

namespace ccs::reports_detail {

bool has_lp(const DesignResult& r) {
  return r.lp.lambda.size() == static_cast<Eigen::Index>(r.samples.size()) && !r.samples.empty();
}

bool has_kstar(const DesignResult& r) {
  return has_lp(r) && r.combined.K_star_discrete.D.size() > 0 &&
         r.combined.exact.size() == r.combined.bound.size() && !r.combined.exact.empty();
}

std::string channel_unit(const GeneralizedPlant& p, const std::string& name) {
  const int i = channel_index(p.z_names, name);
  if (i < 0 || static_cast<std::size_t>(i) >= p.z_units.size()) return "";
  return p.z_units[static_cast<std::size_t>(i)];
}

std::string num17(double v) { return std::isfinite(v) ? fmt::format("{:.17g}", v) : "null"; }

int write_all(int fd, std::string_view bytes) noexcept {
  for (std::size_t done = 0; done < bytes.size();) {
    const ssize_t n = ::write(fd, bytes.data() + done, bytes.size() - done);
    if (n < 0 && errno == EINTR) continue;
    if (n < 0) return errno;
    done += static_cast<std::size_t>(n);
  }
  return 0;
}

void throw_output_error(std::string_view what, const std::string& path, int err) {
  throw InputError(
      fmt::format("output folder: cannot {} '{}': {}", what, path, std::strerror(err)));
}

std::string sha256_hex(std::string_view bytes) {
  // Nettle's SHA-256 (with the CPU's SHA extensions where it has them).
  sha256_ctx ctx;
  sha256_init(&ctx);
  sha256_update(&ctx, bytes.size(), reinterpret_cast<const std::uint8_t*>(bytes.data()));
  std::array<std::uint8_t, SHA256_DIGEST_SIZE> digest{};
  sha256_digest(&ctx, digest.size(), digest.data());
  std::string out;
  out.reserve(2 * digest.size());
  for (const std::uint8_t b : digest) out += fmt::format("{:02x}", b);
  return out;
}

std::vector<std::pair<double, double>> sorted_poles(const Eigen::VectorXcd& p) {
  std::vector<std::pair<double, double>> v;
  v.reserve(static_cast<std::size_t>(p.size()));
  // An imaginary part below 1e-9 of the magnitude is the rounding of a real eigenvalue by the
  // eigensolver (the rule of format_pole, plant_models/stability.h): shown as 0.
  for (Eigen::Index i = 0; i < p.size(); ++i) {
    const double im = std::abs(p(i).imag()) < 1e-9 * std::abs(p(i)) ? 0.0 : p(i).imag();
    v.emplace_back(p(i).real(), im);
  }
  std::sort(v.begin(), v.end());
  return v;
}

std::string sign_convention(const GeneralizedPlant& p) {
  std::string s = "u = K y (positive feedback, paper Eq. 47; any minus sign lives in the plant)";
  if (p.kind == "frenet_error")
    s += "; the error plant is eps_ddot = -u + d (Eq. 40), so K = [K_p K_d] with positive entries "
         "gives eps_ddot + K_d eps_dot + K_p eps = d (Eq. 42)";
  return s;
}

const char* verification_status_name(VerificationStatus s) {
  switch (s) {
    case VerificationStatus::kPassed:
      return "passed";
    case VerificationStatus::kFailedLimits:
      return "failed_limits";
    case VerificationStatus::kRefusedSingular:
      return "refused_singular";
    case VerificationStatus::kSimulationFailed:
      return "simulation_failed";
    case VerificationStatus::kNotSimulated:
      return "not_simulated";
    case VerificationStatus::kUnstableLoop:
      return "unstable_loop";
  }
  // Only an out-of-range value (memory corruption) gets here; say so instead of guessing.
  return "invalid_status";
}

std::vector<std::size_t> decimate_polyline(const std::vector<double>& x,
                                           const std::vector<double>& y, double tol) {
  const std::size_t n = std::min(x.size(), y.size());
  std::vector<std::size_t> keep;
  if (n == 0) return keep;
  keep.push_back(0);
  // The chord from a to b passes within tol of every point between them iff its slope lies in
  // every interval [(y_i - y_a - tol) / (x_i - x_a), (y_i - y_a + tol) / (x_i - x_a)], a < i < b:
  // their intersection, kept as the chord grows, makes the test O(1) per point. The slopes
  // round differently from the chord's own values at the points, so the intervals use tol less
  // a rounding margin (a point within it is within tol by either formula, so a point closer
  // to tol than the margin may be kept where the point-by-point test drops it); where x is not
  // strictly increasing, a value is not finite, or tol is below the margin, every chord is
  // checked point by point.
  double y_max = 0.0;
  bool regular = true;  // x strictly increasing, x and y finite
  for (std::size_t i = 0; i < n; ++i) {
    y_max = std::max(y_max, std::abs(y[i]));
    if (!std::isfinite(x[i]) || !std::isfinite(y[i]) || (i > 0 && !(x[i] > x[i - 1])))
      regular = false;
  }
  const double tol_cone = tol - 64.0 * std::numeric_limits<double>::epsilon() * y_max;
  std::size_t a = 0;
  if (regular && tol_cone > 0.0) {
    double lo = -std::numeric_limits<double>::infinity(), hi = -lo;
    for (std::size_t b = 2; b < n; ++b) {
      const std::size_t i = b - 1;  // the newest point between a and b
      const double dxi = x[i] - x[a];
      lo = std::max(lo, (y[i] - y[a] - tol_cone) / dxi);
      hi = std::min(hi, (y[i] - y[a] + tol_cone) / dxi);
      const double slope = (y[b] - y[a]) / (x[b] - x[a]);
      if (!(slope >= lo && slope <= hi)) {
        a = b - 1;
        keep.push_back(a);
        lo = -std::numeric_limits<double>::infinity(), hi = -lo;
      }
    }
  } else {
    const auto chord_ok = [&](std::size_t from, std::size_t to) {
      const double dx = x[to] - x[from];
      for (std::size_t i = from + 1; i < to; ++i) {
        const double on_chord =
            dx != 0.0 ? y[from] + (y[to] - y[from]) * (x[i] - x[from]) / dx : y[from];
        if (!(std::abs(y[i] - on_chord) <= tol)) return false;
      }
      return true;
    };
    for (std::size_t b = 2; b < n; ++b)
      if (!chord_ok(a, b)) {
        a = b - 1;
        keep.push_back(a);
      }
  }
  if (n > 1) keep.push_back(n - 1);
  return keep;
}

namespace {

// max_k values_k / alpha_k; NaN if a value is missing.
double worst_normalized(const SpecFile& spec, const std::vector<double>& values) {
  if (values.size() != spec.specs.size() || values.empty())
    return std::numeric_limits<double>::quiet_NaN();
  double w = 0.0;
  for (std::size_t k = 0; k < values.size(); ++k) {
    if (std::isnan(values[k])) return std::numeric_limits<double>::quiet_NaN();
    w = std::max(w, values[k] / spec.specs[k].max);
  }
  return w;
}

// "K1 = 0.7, gen2 = 0.3" for the positive weights of the first lambda.size() samples; the
// index of the only one in *single (-1 if there are several).
std::string mix_text(const DesignResult& r, const Eigen::VectorXd& lambda, int* single) {
  std::string s;
  int count = 0;
  *single = -1;
  for (Eigen::Index j = 0; j < lambda.size() && static_cast<std::size_t>(j) < r.samples.size();
       ++j) {
    if (!(lambda(j) > 0.0)) continue;
    s += fmt::format("{}{} = {:.6g}", s.empty() ? "" : ", ",
                     r.samples[static_cast<std::size_t>(j)].name, lambda(j));
    *single = static_cast<int>(j);
    ++count;
  }
  if (count != 1) *single = -1;
  return s;
}

bool all_true(const std::vector<bool>& v) {
  return !v.empty() && std::all_of(v.begin(), v.end(), [](bool b) { return b; });
}

// 1 passed, 0 failed, -1 nothing checked (a stable loop and no limits set).
int passed_flag(bool passed, bool no_limits) { return !passed ? 0 : (no_limits ? -1 : 1); }

}  // namespace

std::vector<Answer> design_answers(const SpecFile& spec, const DesignResult& r,
                                   const VerificationReport* verification) {
  std::vector<Answer> out;
  if (!r.given && !r.structured) return out;
  const bool sampled_domain = spec.domain == DesignDomain::kSampled;
  constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();
  if (r.given && r.given->lambda.size() > 0) {
    const GivenSamplesAnswer& g = *r.given;
    Answer a;
    a.name = fmt::format("given samples");
    a.how = fmt::format("LP{}, on the given samples", g.exact ? ", then exact lambda" : "");
    int single = -1;
    a.mix = mix_text(r, g.lambda, &single);
    a.worst = g.worst_normalized;
    a.exact = g.exact;
    a.worst_other = kNaN;
    a.meets = a.worst <= 1.0 + kSpecTolerance;
    if (single >= 0) {
      // One sample: its own flags in both domains, with its attained values (spec_met).
      const SampleResult& smp = r.samples[static_cast<std::size_t>(single)];
      a.worst_other = worst_normalized(spec, sampled_domain ? smp.continuous : smp.sampled);
      a.meets = a.meets && all_true(smp.meets);
      a.meets_other = a.worst_other <= 1.0 + kSpecTolerance && all_true(smp.meets_other);
    }
    a.certificate = fmt::format("LP dual certificate {:.6g}", g.lp.certificate_bound);
    if (g.exact_lambda)
      a.certificate += fmt::format(
          "; exact lower bound {:.6g}: no mix of the given samples does "
          "better",
          g.exact_lambda->lower_bound);
    if (verification && single >= 0)
      for (const auto& run : verification->samples)
        if (run.name == r.samples[static_cast<std::size_t>(single)].name)
          a.verification =
              fmt::format("run as sample {} (the plant only): max true contour error {:.3g} m",
                          run.name, run.result.max_contour_error_true);
    out.push_back(std::move(a));
  }
  if (has_kstar(r)) {
    const CombinedResult& c = r.combined;
    // fmt::format, not string assignment from a literal: GCC 12 warns falsely (-Wrestrict,
    // -Wmaybe-uninitialized) on the inlined short-string copies of the latter.
    Answer a;
    a.name = fmt::format("K*");
    a.how = fmt::format("LP{}{}", r.exact_lambda ? ", then exact lambda" : "",
                        r.generation ? ", on the given and generated samples" : "");
    int single = -1;
    a.mix = mix_text(r, c.lambda, &single);
    a.worst = worst_normalized(spec, sampled_domain ? c.sampled : c.exact);
    a.worst_other = c.has_continuous || !sampled_domain
                        ? worst_normalized(spec, sampled_domain ? c.exact : c.sampled)
                        : kNaN;
    a.meets = r.meets_all;  // the verdict's: in the continuous domain also a stable sampled loop
    a.meets_other = sampled_domain ? c.has_continuous && all_true(c.meets) : c.sampled_meets_all;
    a.certificate =
        r.exact_lambda
            ? fmt::format("exact lower bound {:.6g} over these samples' mixes",
                          r.exact_lambda->lower_bound)
            : fmt::format("LP dual certificate {:.6g} (of the bound)", r.lp.certificate_bound);
    if (verification) {
      a.verification = verification->message;
      a.verification_passed = passed_flag(verification->passed, verification->limits.empty());
    }
    out.push_back(std::move(a));
  }
  if (r.structured && r.structured->K.size() > 0) {
    const StructuredResult& st = *r.structured;
    Answer a;
    a.name = fmt::format("structured gain ({})", st.form);
    a.how = fmt::format("NLopt COBYLA from K*'s DC gain and the best sample");
    a.worst = st.worst_normalized;
    a.worst_other = worst_normalized(spec, sampled_domain ? st.continuous : st.sampled);
    a.meets = st.meets_all;  // as K*: in the continuous domain also a stable sampled loop
    a.meets_other = all_true(sampled_domain ? st.meets : st.sampled_meets);
    a.certificate = fmt::format("none: a local search of a nonconvex problem");
    if (verification && verification->structured) {
      const StructuredVerification& sv = *verification->structured;
      a.verification = sv.message;
      // Not simulated for its shape: not checked; a run that stopped: failed.
      a.verification_passed =
          sv.simulated ? passed_flag(sv.passed, sv.limits.empty()) : (sv.runs.empty() ? -1 : 0);
    }
    out.push_back(std::move(a));
  }
  return out;
}

}  // namespace ccs::reports_detail
