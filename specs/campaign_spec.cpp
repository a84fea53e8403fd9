#include "specs/campaign_spec.h"

#include <fmt/format.h>

#include "specs/toml_util.h"

namespace ccs {

namespace {

using toml_util::Where;

double spread(const toml::table& t, std::string_view key, const Where& w, double fallback) {
  const double s = toml_util::get_double_or(t, key, w, fallback);
  // Beyond +-50 % a "tolerance" is a different machine, and 1 - s must stay a positive factor.
  if (!(s >= 0.0 && s <= 0.5))
    toml_util::fail(t.get(key), w.child(key),
                    fmt::format("must be a relative spread in [0, 0.5]; found {}", s));
  return s;
}

// A number (fixed) or [lo, hi] (uniform), both >= 0 and finite.
CampaignRange range(const toml::table& t, std::string_view key, const Where& w) {
  const toml::node* n = t.get(key);
  if (!n) return {};
  const Where kw = w.child(key);
  CampaignRange r;
  if (n->is_array()) {
    const Eigen::VectorXd v = toml_util::as_vector(*n, kw);
    if (v.size() != 2)
      toml_util::fail(
          n, kw, fmt::format("expected a number or a range [lo, hi]; found {} numbers", v.size()));
    r = {v(0), v(1), true};
  } else {
    const double x = toml_util::as_double(*n, kw);
    r = {x, x, true};
  }
  if (!(r.lo >= 0.0) || !(r.hi >= r.lo))
    toml_util::fail(n, kw, fmt::format("must be >= 0 with lo <= hi; found [{}, {}]", r.lo, r.hi));
  return r;
}

}  // namespace

CampaignSpec campaign_from_toml(const toml::table& t, const std::string& file) {
  const Where w{file, "campaign"};
  toml_util::check_known_keys(
      t, w,
      {"draws", "seed", "duration_s", "threads", "confidence", "min_pass_rate", "compare",
       "mass_spread", "inertia_spread", "geometry_spread", "spindle_rpm", "delay_probability",
       "quantization_m", "quantization_rad", "noise_m", "noise_rad", "encoder_noise_m",
       "encoder_noise_rad", "payload_kg"});
  CampaignSpec c;
  const long long draws = toml_util::get_integer_or(t, "draws", w, c.draws);
  if (draws < 1 || draws > kMaxCampaignDraws)
    toml_util::fail(
        t.get("draws"), w.child("draws"),
        fmt::format("must be an integer in [1, {}]; found {}", kMaxCampaignDraws, draws));
  c.draws = static_cast<int>(draws);
  const long long seed = toml_util::get_integer_or(t, "seed", w, 1);
  if (seed < 0) toml_util::fail(t.get("seed"), w.child("seed"), "must be an integer >= 0");
  c.seed = static_cast<unsigned long long>(seed);
  c.duration_s = toml_util::get_positive_or(t, "duration_s", w, 0.0);
  const long long threads = toml_util::get_integer_or(t, "threads", w, 0);
  if (threads < 0 || threads > 1024)
    toml_util::fail(
        t.get("threads"), w.child("threads"),
        fmt::format("must be an integer in [0, 1024] (0 = every core); found {}", threads));
  c.threads = static_cast<int>(threads);
  c.confidence = toml_util::get_double_or(t, "confidence", w, c.confidence);
  if (!(c.confidence >= 0.5 && c.confidence <= kMaxConfidence))
    toml_util::fail(t.get("confidence"), w.child("confidence"),
                    fmt::format("must be in [0.5, {}]; found {}", kMaxConfidence, c.confidence));
  c.min_pass_rate = toml_util::get_double_or(t, "min_pass_rate", w, 0.0);
  if (!(c.min_pass_rate >= 0.0 && c.min_pass_rate <= 1.0))
    toml_util::fail(t.get("min_pass_rate"), w.child("min_pass_rate"),
                    fmt::format("must be a fraction in [0, 1]; found {}", c.min_pass_rate));
  c.compare = toml_util::get_bool_or(t, "compare", w, false);
  c.mass_spread = spread(t, "mass_spread", w, c.mass_spread);
  c.inertia_spread = spread(t, "inertia_spread", w, 0.0);
  c.geometry_spread = spread(t, "geometry_spread", w, 0.0);
  c.spindle_rpm = range(t, "spindle_rpm", w);
  if (c.spindle_rpm.hi > 1e7)
    toml_util::fail(t.get("spindle_rpm"), w.child("spindle_rpm"),
                    fmt::format("must be at most 1e7 rpm; found {}", c.spindle_rpm.hi));
  c.delay_given = t.contains("delay_probability");
  c.delay_probability = toml_util::get_double_or(t, "delay_probability", w, 0.0);
  if (!(c.delay_probability >= 0.0 && c.delay_probability <= 1.0))
    toml_util::fail(t.get("delay_probability"), w.child("delay_probability"),
                    fmt::format("must be a probability in [0, 1]; found {}", c.delay_probability));
  c.quantization_m = range(t, "quantization_m", w);
  c.quantization_rad = range(t, "quantization_rad", w);
  c.noise_m = range(t, "noise_m", w);
  c.noise_rad = range(t, "noise_rad", w);
  c.encoder_noise_m = range(t, "encoder_noise_m", w);
  c.encoder_noise_rad = range(t, "encoder_noise_rad", w);
  c.payload_kg = range(t, "payload_kg", w);
  if (c.payload_kg.hi > 1e4)
    toml_util::fail(t.get("payload_kg"), w.child("payload_kg"),
                    fmt::format("must be at most 1e4 kg; found {}", c.payload_kg.hi));
  return c;
}

}  // namespace ccs
