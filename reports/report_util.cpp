#include "reports/report_util.h"

#include <fmt/format.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdint>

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

namespace {

constexpr std::array<std::uint32_t, 64> kSha256K = {
    0x428a2f98, 0x71374491, 0xb5c0fbcf, 0xe9b5dba5, 0x3956c25b, 0x59f111f1, 0x923f82a4, 0xab1c5ed5,
    0xd807aa98, 0x12835b01, 0x243185be, 0x550c7dc3, 0x72be5d74, 0x80deb1fe, 0x9bdc06a7, 0xc19bf174,
    0xe49b69c1, 0xefbe4786, 0x0fc19dc6, 0x240ca1cc, 0x2de92c6f, 0x4a7484aa, 0x5cb0a9dc, 0x76f988da,
    0x983e5152, 0xa831c66d, 0xb00327c8, 0xbf597fc7, 0xc6e00bf3, 0xd5a79147, 0x06ca6351, 0x14292967,
    0x27b70a85, 0x2e1b2138, 0x4d2c6dfc, 0x53380d13, 0x650a7354, 0x766a0abb, 0x81c2c92e, 0x92722c85,
    0xa2bfe8a1, 0xa81a664b, 0xc24b8b70, 0xc76c51a3, 0xd192e819, 0xd6990624, 0xf40e3585, 0x106aa070,
    0x19a4c116, 0x1e376c08, 0x2748774c, 0x34b0bcb5, 0x391c0cb3, 0x4ed8aa4a, 0x5b9cca4f, 0x682e6ff3,
    0x748f82ee, 0x78a5636f, 0x84c87814, 0x8cc70208, 0x90befffa, 0xa4506ceb, 0xbef9a3f7, 0xc67178f2};

constexpr std::uint32_t rotr(std::uint32_t x, int n) { return (x >> n) | (x << (32 - n)); }

}  // namespace

std::string sha256_hex(std::string_view bytes) {
  std::array<std::uint32_t, 8> h = {0x6a09e667, 0xbb67ae85, 0x3c6ef372, 0xa54ff53a,
                                    0x510e527f, 0x9b05688c, 0x1f83d9ab, 0x5be0cd19};
  // Padding: 0x80, zeros, then the message length in bits as a big-endian 64-bit number.
  std::string msg(bytes);
  const std::uint64_t bit_len = static_cast<std::uint64_t>(bytes.size()) * 8u;
  msg.push_back(static_cast<char>(0x80));
  while (msg.size() % 64 != 56) msg.push_back('\0');
  for (int i = 7; i >= 0; --i) msg.push_back(static_cast<char>((bit_len >> (8 * i)) & 0xffu));

  std::array<std::uint32_t, 64> w{};
  for (std::size_t block = 0; block < msg.size(); block += 64) {
    for (int t = 0; t < 16; ++t) {
      const auto b = [&](int k) {
        return static_cast<std::uint32_t>(static_cast<unsigned char>(msg[block + 4 * t + k]));
      };
      w[t] = (b(0) << 24) | (b(1) << 16) | (b(2) << 8) | b(3);
    }
    for (int t = 16; t < 64; ++t) {
      const std::uint32_t s0 = rotr(w[t - 15], 7) ^ rotr(w[t - 15], 18) ^ (w[t - 15] >> 3);
      const std::uint32_t s1 = rotr(w[t - 2], 17) ^ rotr(w[t - 2], 19) ^ (w[t - 2] >> 10);
      w[t] = w[t - 16] + s0 + w[t - 7] + s1;
    }
    std::uint32_t a = h[0], b = h[1], c = h[2], d = h[3], e = h[4], f = h[5], g = h[6], hh = h[7];
    for (int t = 0; t < 64; ++t) {
      const std::uint32_t S1 = rotr(e, 6) ^ rotr(e, 11) ^ rotr(e, 25);
      const std::uint32_t ch = (e & f) ^ (~e & g);
      const std::uint32_t t1 = hh + S1 + ch + kSha256K[t] + w[t];
      const std::uint32_t S0 = rotr(a, 2) ^ rotr(a, 13) ^ rotr(a, 22);
      const std::uint32_t maj = (a & b) ^ (a & c) ^ (b & c);
      const std::uint32_t t2 = S0 + maj;
      hh = g;
      g = f;
      f = e;
      e = d + t1;
      d = c;
      c = b;
      b = a;
      a = t1 + t2;
    }
    h[0] += a;
    h[1] += b;
    h[2] += c;
    h[3] += d;
    h[4] += e;
    h[5] += f;
    h[6] += g;
    h[7] += hh;
  }
  std::string out;
  for (std::uint32_t v : h) out += fmt::format("{:08x}", v);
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
