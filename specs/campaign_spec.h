#pragma once
// The `[campaign]` table of a spec file: a Monte-Carlo campaign of K* on the nonlinear machine
// over the tolerances of the real one (synthesis/campaign.h runs it). Needs [verification]:
// every draw runs its path, sensors, limits and gyroscopic compensation.
//
// Each draw is a machine drawn around the controller's nominal [machine]: a "spread" s draws a
// factor uniformly in [1 - s, 1 + s] (a tolerance band, independent per quantity); a "range"
// is a number (fixed) or [lo, hi] (uniform). Friction, drive lag and encoder offsets of
// [verification.plant] are kept in every draw; its plant_mass_scale and scale factors are not
// (the spreads replace them).
//
// clang-format off
//   [campaign]
//   draws = 200               # number of draws (synthesize --campaign N overrides)
//   seed = 1                  # draw i is reproducible from (seed, i) alone
//   duration_s = 1.0          # machine time per draw (default: the verification path's)
//   threads = 0               # 0 = every core; results do not depend on it
//   confidence = 0.95         # of the pass rate's Clopper-Pearson interval, [0.5, 0.999999]
//   min_pass_rate = 0.0       # > 0: the lower confidence bound must reach it (else exit 1)
//   compare = false           # also run the structured gain and every sample on each drawn
//                             # machine (their pass rates beside K*'s; K*'s decides)
//   mass_spread = 0.05        # each body mass: m_carriage, m_rail, m_slider, m_link,
//                             # m_platform, m_rotor (the inertias follow)
//   inertia_spread = 0.0      # the inertia-only dimensions r_link, t_platform, r_rotor
//   geometry_spread = 0.0     # r_pf, l_tool, l_link, r_base (then the drive measures the pose
//                             # through the model's kinematics)
//   spindle_rpm = [150000, 250000]   # range, rpm
//   delay_probability = 0.5   # a one-tick computation delay with this probability
//   quantization_m = 1e-8     # range: slider encoder resolution (m)
//   quantization_rad = 0.0    # range: carriage encoder resolution (rad)
//   noise_m = [0, 1e-8]       # range: std dev of the pose noise (m)
//   noise_rad = 0.0           # range: ... of the angle noise (rad)
//   encoder_noise_m = [0, 2e-9]      # range: std dev of the slider encoders' noise (m)
//   encoder_noise_rad = [0, 1.6e-8]  # range: ... of the carriage encoders' noise (rad)
//   payload_kg = [0, 0.01]    # range: point mass at the tool tip
// A key that is not given keeps the verification's value ([verification] spindle_rpm,
// delay_ticks, quantization_*, noise_*, encoder_noise_*; [verification.plant] payload_kg) in
// every draw. The sensor noise of draw i is seeded from (seed, i) too.
// clang-format on

#include <string>

namespace toml {
inline namespace v3 {
class table;
}
}  // namespace toml

namespace ccs {

/// A range: lo == hi is a fixed value; not `given`, the verification's value is used.
struct CampaignRange {
  double lo = 0.0, hi = 0.0;
  bool given = false;
  [[nodiscard]] bool varies() const { return given && hi > lo; }
};

struct CampaignSpec {
  int draws = 100;
  unsigned long long seed = 1;
  double duration_s = 0.0;  ///< 0: the verification path's duration
  int threads = 0;          ///< 0: std::thread::hardware_concurrency()
  double confidence = 0.95;
  double min_pass_rate = 0.0;
  bool compare = false;
  double mass_spread = 0.05, inertia_spread = 0.0, geometry_spread = 0.0;
  CampaignRange spindle_rpm;  ///< rpm
  bool delay_given = false;   ///< delay_probability was given (else the verification's delay)
  double delay_probability = 0.0;
  CampaignRange quantization_m, quantization_rad, noise_m, noise_rad;  ///< m, rad
  CampaignRange encoder_noise_m, encoder_noise_rad;                    ///< m, rad
  CampaignRange payload_kg;  ///< not given: [verification.plant] payload_kg
  std::string key_path = "campaign";
};

/// The largest number of draws a campaign may ask for: every draw is kept in memory and written
/// to design.json (~1 kB of JSON each, so 100 MB at the limit), and a draw costs 0.1-2 s of CPU
/// (10,000 draws on 64 cores: minutes). MPI gathers 240 bytes per draw, 24 MB at the limit, far
/// below the 2 GiB its int counts allow.
inline constexpr int kMaxCampaignDraws = 100000;
/// The highest confidence of the pass rate's interval: closer to 1 the interval's tail equation
/// asks for probabilities below 5e-7, which no campaign of at most kMaxCampaignDraws resolves.
inline constexpr double kMaxConfidence = 0.999999;

/// Reads a `[campaign]` table. @throws InputError "file:line:col: campaign.key: ..." for
/// unknown keys, spreads outside [0, 0.5], ranges with lo > hi or negative, probabilities and
/// confidences outside their intervals, draws outside [1, kMaxCampaignDraws].
[[nodiscard]] CampaignSpec campaign_from_toml(const toml::table& table, const std::string& file);

}  // namespace ccs
