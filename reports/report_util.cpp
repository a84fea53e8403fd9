#include "reports/report_util.h"

#include <fmt/format.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdint>

#include <nettle/sha2.h>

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

}  // namespace ccs::reports_detail
